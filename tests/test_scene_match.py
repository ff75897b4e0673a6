"""The explorer's robot, props, camera and hover read-out match the scene (issue 14).

The robot's pose comes from pinocchio (the stance IK); it is checked with
yourdfpy's forward kinematics of the URDF the viewer draws (another library,
another model file). The hover ray is checked against a pinhole projection
written out here; the read-out's margins against distances worked out by hand.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import viser.transforms as vtf  # noqa: E402 - required dependencies: missing, the suite fails
import yourdfpy  # noqa: E402

from ecmp_viz.geometry.sets import compute_sets
from server.camera import TOP_CLEAR_M, oblique, support_points, top_down
from server.props import BAR_RADIUS_M, bar_axis
from server.readout import camera_ray, readout, section_point
from server.records import bundled_scenarios
from server.stance import SWING_LIFT_M, scenario_stance
from server.teaching import LESSONS, lesson_scenarios
from server.whatif import Overrides, apply_overrides, summarize


@pytest.fixture(scope="module")
def scenes():
    b = bundled_scenarios()
    return {**b, **lesson_scenarios(b)}


@pytest.fixture(scope="module")
def urdf():
    from server.robot import TORO_URDF

    if not TORO_URDF.exists():
        pytest.skip("no TORO URDF")
    return yourdfpy.URDF.load(str(TORO_URDF), load_meshes=False, build_scene_graph=True)


def _world(urdf, stance, link: str) -> np.ndarray:
    urdf.update_cfg({j: stance.joints.get(j, 0.0) for j in urdf.actuated_joint_names})
    T_wb = vtf.SE3.from_rotation_and_translation(
        vtf.SO3(stance.base_wxyz), stance.base_position
    ).as_matrix()
    return T_wb @ urdf.get_transform(link, urdf.base_link)


def test_robot_stands_on_every_scenarios_contacts(scenes, urdf):
    checked = 0
    for name, sc in scenes.items():
        st = scenario_stance(sc.frame)
        assert st is not None, name
        for c in sc.frame.contacts:
            side = "left" if "left" in c.name else "right"
            link = f"{side}_hand" if c.kind == "point" else f"{side}_sole"
            T = _world(urdf, st, link)
            assert np.linalg.norm(T[:3, 3] - c.position) < 1e-3, (name, c.name)
            if c.kind == "surface":  # the sole lies on the contact's plane
                assert np.degrees(np.arccos(min(1.0, T[:3, 2] @ c.R_world_contact[:, 2]))) < 0.5
            checked += 1
    assert checked >= 25


def test_lesson_1_stands_on_one_foot_and_lesson_6_has_stepped(scenes, urdf):
    one = scenes[LESSONS[0].scene_name(0)]
    st = scenario_stance(one.frame)
    assert st.lifted == ("right_sole",)
    z_swing = _world(urdf, st, "right_sole")[2, 3]
    assert z_swing == pytest.approx(one.frame.contacts[0].position[2] + SWING_LIFT_M, abs=1e-3)
    step = scenes[LESSONS[5].scene_name(5)]
    assert _world(urdf, scenario_stance(step.frame), "right_sole")[0, 3] == pytest.approx(
        0.25, abs=1e-3
    )


def test_the_bar_stands_behind_the_hand(scenes):
    hand = next(c for c in scenes["multi_contact"].frame.contacts if c.kind == "point")
    axis = bar_axis(hand)
    # the bar's surface touches the contact point, on the side its normal points to
    assert np.linalg.norm(axis - hand.position) == pytest.approx(BAR_RADIUS_M)
    assert (hand.position - axis) @ hand.normal > 0


def test_lesson_captions_agree_with_the_limiting_constraint(scenes):
    named = 0
    for i, ls in enumerate(LESSONS):
        sc = scenes[ls.scene_name(i)]
        f = apply_overrides(sc.frame, ls.overrides)
        su = summarize(f, compute_sets(f, constraints=sc.constraints), sc.k_nom)
        if ls.limiting is not None:
            assert su.limiting == ls.limiting, ls.title
            named += 1
        # a caption that names a family as what binds must name the one Numbers shows
        for word in ("binds", "binding", "limiting"):
            if word in ls.caption:
                assert ls.limiting is not None, f"{ls.title}: says {word!r} but names no family"
    assert named >= 1


def test_lesson_7_hip_torque_hands_the_limit_to_friction(scenes):
    """Lesson 7's last sentence: with τ_c,y the CoP set moves (eq. 30), friction then binds."""
    i = 6
    sc = scenes[LESSONS[i].scene_name(i)]
    f = apply_overrides(sc.frame, Overrides(tau_c=(0.0, 20.0, 0.0)))
    sets = compute_sets(f, constraints=sc.constraints)
    su = summarize(f, sets, sc.k_nom)
    assert su.limiting == "friction" and su.recovering_empty
    # eq. (53): the friction section is the square ±μ/√2 (x_z − e_z) about the CoM
    half = 0.09 / math.sqrt(2.0) * (f.com[2] - f.e_z)
    fr = sets.polygons["friction"]
    assert np.ptp(fr[:, 0]) == pytest.approx(2 * half, abs=1e-6)
    assert half == pytest.approx(0.057, abs=5e-4)  # the caption's ±5.7 cm


def _look_at_wxyz(position, target) -> np.ndarray:
    """R_world_camera of an OpenCV camera (z forward, y down) with world +z up."""
    z = np.asarray(target, float) - np.asarray(position, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return vtf.SO3.from_matrix(np.c_[x, y, z]).wxyz


def test_hover_ray_hits_the_projected_point():
    pos, target = np.array([1.2, -1.5, 1.4]), np.array([0.0, 0.0, 0.0])
    wxyz, fov, aspect = _look_at_wxyz(pos, target), 0.75, 1.6
    R = vtf.SO3(wxyz).as_matrix()
    rng = np.random.default_rng(3)
    for p in rng.uniform(-0.3, 0.3, (20, 3)) * [1, 1, 0]:
        c = R.T @ (p - pos)  # pinhole projection of p
        t = math.tan(fov / 2)
        u, v = 0.5 + 0.5 * c[0] / c[2] / (t * aspect), 0.5 + 0.5 * c[1] / c[2] / t
        o, d = camera_ray(pos, wxyz, fov, aspect, u, v)
        hit = section_point(o, d, 0.0)
        assert hit is not None and np.linalg.norm(hit - p) < 1e-9


def test_readout_margins_and_areas(scenes):
    f = scenes["single_support"].frame
    sets = compute_sets(f)
    foot = f.contacts[0]
    rows = {r.name: r for r in readout(foot.position[:2], sets)}
    # single support, e_z = 0, τ_c = 0: the CoP set is the sole (eq. 30's section at the sole)
    cop = rows["cop"]
    assert cop.area_m2 == pytest.approx(4 * foot.half_length_x * foot.half_length_y, rel=1e-6)
    d_edge = min(foot.half_length_x, foot.half_length_y)
    assert cop.inside and cop.margin_m == pytest.approx(d_edge, abs=1e-6)
    far = {r.name: r for r in readout(foot.position[:2] + [0.5, 0.0], sets)}
    assert not far["cop"].inside
    assert far["cop"].margin_m == pytest.approx(-(0.5 - foot.half_length_x), abs=1e-6)


def test_top_down_frames_the_support_and_clips_the_robot(scenes):
    f = scenes["double_support"].frame
    sets = compute_sets(f)
    v = top_down(f, sets, aspect=1.5)
    pts = support_points(f, sets)
    cam = np.array(v.position)
    t = math.tan(v.fov_rad / 2)
    for p in pts:  # every support point inside the vertical and horizontal half-angles
        d = p - cam
        assert abs(d[1]) / -d[2] <= t + 1e-9 and abs(d[0]) / -d[2] <= t * 1.5 + 1e-9
    # the near plane lies between the robot's pelvis and the soles
    assert cam[2] - v.near_m == pytest.approx(pts[:, 2].max() + TOP_CLEAR_M)
    ob = oblique(f, sets)
    assert ob.position[2] > ob.look_at[2] and ob.fov_rad == pytest.approx(0.75)
