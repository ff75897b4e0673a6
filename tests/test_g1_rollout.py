"""A Unitree G1 rollout end to end: MuJoCo -> ``import-rollout`` -> ``analyze``, against the physics.

G1 (example-robot-data ``g1_29dof_rev_1_0.urdf``) stands on 4 collision spheres
per foot, not on a box (tests/g1_sim.py). Each case is simulated once per
module, written as a rollout ``.npz`` with a feet TOML that names only the
frames and μ (sizes from the model, as a user writes it), imported and
analysed with the CLI (``--rate 50``). The truth is MuJoCo's: which spheres
touch the floor, the feet's tilt and slip, the first non-foot contact (the
fall); see examples/talos_rollouts.Truth.

Tolerances: the fall time within the physics' fall interval ± talos_sim.FALL_TOL_S
(0.05 s); a saturation no later than the physics' onset + ONSET_TOL_S (0.05 s)
and no earlier than the push − EARLY_TOL_S (0.02 s); geometry to 1e-6 m
(the sole from the URDF) and 1e-5 m (sets; MuJoCo's soft contact sinks the
soles 0.3 mm into the floor).
"""

from __future__ import annotations

import dataclasses
import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from g1_sim import (
    CASES,
    FOOT_LINKS,
    G1,
    build_model,
    feet_toml,
    foot_spheres,
    simulate,
    urdf_for_mujoco,
)
from talos_sim import assert_fall_time, first_onset

pytestmark = pytest.mark.skipif(not G1.is_file(), reason="example-robot-data G1 not installed")

ONSET_TOL_S = 0.05
EARLY_TOL_S = 0.02
RATE_HZ = 50


class Run:
    def __init__(self, rollout, log, summary):
        self.rollout, self.log, self.summary = rollout, log, summary
        self.truth, self.case = rollout.truth, rollout.case
        self.autopsy = summary["autopsy"]
        self.events = summary["contact_events"]

    def ev(self, kinds, contact=None):
        return [
            e
            for e in self.events
            if e["event"] in kinds and (contact is None or e["contact"] == contact)
        ]


@pytest.fixture(scope="module")
def g1(tmp_path_factory):
    """``g1(name) -> Run``: simulate, import and analyse a case once (the user's CLI)."""
    from ecmp_viz import cli

    root = tmp_path_factory.mktemp("g1")
    cache: dict[str, Run] = {}

    def get(name: str) -> Run:
        if name not in cache:
            if name.endswith("_noforce"):  # the same physics, logged without contact forces
                r = get(name[: -len("_noforce")]).rollout
                drop = ("contact_forces", "contact_names")
                arrays = {k: v for k, v in r.arrays.items() if k not in drop}
                r = dataclasses.replace(r, arrays=arrays, case=_renamed(r.case, name))
            else:
                r = simulate(CASES[name])
            npz = r.save(root)
            feet = root / f"feet_{name}.toml"
            feet.write_text(feet_toml(r.case.mu))
            log, out = root / f"{name}.mcap", root / f"{name}.res"
            argv = ["import-rollout", str(npz), "--model", str(G1), "--feet", str(feet)]
            assert cli.main([*argv, "--out", str(log)]) == 0
            assert cli.main(["analyze", str(log), "--out", str(out), "--rate", str(RATE_HZ),
                             "--workers", "1"]) == 0  # fmt: skip
            cache[name] = Run(r, log, json.loads((out / "summary.json").read_text()))
        return cache[name]

    return get


def _renamed(case, name):
    return dataclasses.replace(case, name=name, with_forces=False)


def _sphere_bottoms_from_urdf() -> dict[str, np.ndarray]:
    """Per foot link: (4, 3) lowest points of its collision spheres, read with ElementTree."""
    out = {}
    for link in ET.parse(G1).getroot().iter("link"):
        if link.get("name") in FOOT_LINKS.values():
            pts = []
            for col in link.findall("collision"):
                s = col.find("geometry/sphere")
                xyz = np.array([float(v) for v in col.find("origin").get("xyz").split()])
                pts.append(xyz - [0.0, 0.0, float(s.get("radius"))])
            out[link.get("name")] = np.array(pts)
    return out


# ---------------------------------------------------------------------------
# The cases are what they are named for (physics only).


def test_the_simulated_cases_show_what_they_are_named_for(g1):
    for name in ("quiet", "push_survived"):
        r = g1(name).rollout
        assert r.truth.fall_time_s is None
        for foot, on in r.spheres_on.items():
            assert on.all(), (name, foot)  # all 4 spheres on the floor at every tick
            assert np.nanmax(r.truth.slip_mps[foot]) < 0.005
    tip = g1("tip_forward").rollout
    tr = tip.truth
    assert tr.fall_time_s is not None and tr.falling_from_s() < tr.fall_time_s
    for foot in FOOT_LINKS:
        only_toe, only_heel = tip.heel_toe_lift(foot, tr.fall_time_s)
        assert only_toe > 0.5 and only_heel == 0.0  # heels up, toes down: over the toes
        assert tr.pitch_rad[foot][np.searchsorted(tr.t_s, tr.fall_time_s) - 1] > np.deg2rad(20)
    assert first_onset(tr.slip_onset()) is None or (
        first_onset(tr.slip_onset()) > first_onset(tr.tilt_onset()) + 0.3
    )
    slide = g1("slide").rollout.truth
    assert slide.fall_time_s is not None
    assert first_onset(slide.slip_onset()) + 0.2 < first_onset(slide.tilt_onset())


# ---------------------------------------------------------------------------
# The sole the importer infers from the spheres, and the sets on it.


def test_the_sole_is_the_rectangle_inscribed_in_the_spheres(g1):
    """x from the heel to the toe spheres, y the heel pair's ±0.025 m (inside the toe
    pair's ±0.03 m): the trapezoid's inscribed rectangle, at the spheres' lowest points."""
    from loaders.reader import LogReader

    run = g1("quiet")
    bottoms = _sphere_bottoms_from_urdf()
    with LogReader(run.log) as r:
        spec = {c.name: c for c in r.meta.contacts}
        fr = r.frame(100)
    for name, link in FOOT_LINKS.items():
        p = bottoms[link]
        assert spec[name].type == "surface"
        assert spec[name].half_length_x_m == pytest.approx(np.ptp(p[:, 0]) / 2, abs=1e-9)
        heel, toe = p[p[:, 0] < p[:, 0].mean()], p[p[:, 0] > p[:, 0].mean()]
        hy = min(np.abs(heel[:, 1]).max(), np.abs(toe[:, 1]).max())
        assert spec[name].half_length_y_m == pytest.approx(hy, abs=1e-9)
    # the sole centre in the log is where MuJoCo has the mean of the sphere bottoms
    import mujoco

    m = build_model()
    d = mujoco.MjData(m)
    d.qpos[:] = run.rollout.arrays["qpos"][100]
    mujoco.mj_kinematics(m, d)
    for c in fr.contacts:
        gs = foot_spheres(m)[c.name]
        truth = np.mean([d.geom_xpos[g] - [0, 0, m.geom_size[g][0]] for g in gs], axis=0)
        np.testing.assert_allclose(c.position_m, truth, atol=1e-5)  # pinocchio vs MuJoCo


def test_the_sets_are_inside_the_spheres_set_and_exact_for_the_rectangles(g1):
    """A quiet frame: the feasible set equals an independent LP on the log's rectangles
    (1e-6 m); it lies inside the direct LP of the 8 sphere point contacts (MuJoCo's
    positions, floor normal, same μ; 1e-5 m), equal to it forward and back (the toe and
    heel lines are exact) and at most the toe-width cut (5 mm) smaller sideways."""
    import mujoco
    from independent_lp import IndependentSetLP, check_polygon

    from ecmp_viz.geometry.constraints import KINDS
    from ecmp_viz.geometry.contacts import PointContact
    from ecmp_viz.geometry.sets import compute_sets
    from ecmp_viz.scenario import scenario_from_dict
    from loaders.reader import LogReader

    run = g1("quiet")
    k = 100
    with LogReader(run.log) as r:
        frame = scenario_from_dict(r.frame(k).scenario_dict(r.meta), source="g1").frame
    V = compute_sets(frame, coplanar=None).polygons["feasible"]
    check_polygon(IndependentSetLP(frame, KINDS), V, 1e-6)
    m = build_model()
    d = mujoco.MjData(m)
    d.qpos[:] = run.rollout.arrays["qpos"][k]
    mujoco.mj_kinematics(m, d)
    pts = [
        PointContact(f"{n}_{g}", d.geom_xpos[g] - [0, 0, m.geom_size[g][0]], [0, 0, 1.0],
                     0.0, 1e5, 1.0, 1e5)
        for n, gs in foot_spheres(m).items()
        for g in gs
    ]  # fmt: skip
    spheres = IndependentSetLP(frame.replace(contacts=tuple(pts)), KINDS)
    assert max(spheres.distance_inf(v) for v in V) <= 1e-5
    for a, gap in (((1, 0), 0.0), ((-1, 0), 0.0), ((0, 1), 0.005), ((0, -1), 0.005)):
        a = np.array(a, float)
        h = spheres.support(a) - float(np.max(V @ a))
        assert -1e-5 <= h <= gap + 1e-4, (a, h)


# ---------------------------------------------------------------------------
# The autopsy against the truth.


def test_quiet_stance_no_fall_no_saturation(g1):
    a = g1("quiet").autopsy
    assert a["fell"] is False and a["fall_time_s"] is None
    assert a["cause"]["constraint"] is None and a["first_saturation"] is None
    assert g1("quiet").events == []


def test_survived_push_no_fall_no_cause(g1):
    run = g1("push_survived")
    a = run.autopsy
    assert a["fell"] is False and a["cause"]["constraint"] is None
    # physics: every sphere stayed on the floor and nothing slid
    assert run.ev({"tilting", "sliding", "twisting", "lifting"}) == [], run.events


def test_tipping_over_the_toes_is_a_cop_fall(g1):
    run = g1("tip_forward")
    tr, a = run.truth, run.autopsy
    tilt = tr.tilt_onset()
    assert a["fell"] is True
    assert_fall_time(a, tr)
    assert a["cause"]["constraint"] == "cop", a["cause"]
    assert a["cause"]["contact"] in FOOT_LINKS
    fs = a["first_saturation"]
    assert fs is not None and fs["constraint"] == "cop"
    assert tr.push_s[0] - EARLY_TOL_S <= fs["t_s"] <= first_onset(tilt) + ONSET_TOL_S
    for foot, t in tilt.items():
        ev = run.ev({"tilting"}, foot)
        assert ev and min(e["t_start_s"] for e in ev) <= t + ONSET_TOL_S, (foot, t, run.events)
    # no sliding while the physics has the toes pivoting without slip
    assert not [e for e in run.ev({"sliding"}) if e["t_start_s"] < tr.fall_time_s - 0.3]


def test_tipping_sideways_rolls_on_the_outer_spheres(g1):
    """Pushed to the right: the left foot lifts, the right one rolls on its outer heel
    and toe spheres (y = -0.025, -0.03 m): its CoP lies between them, beyond the
    inscribed sole's edge, so the tilt is seen; the bounding rectangle (±0.03 m) would
    put it inside, by more than contact_state.REL_TOL, in the roll's first 0.1 s."""
    from ecmp_viz.analysis.contact_state import REL_TOL

    run = g1("tip_sideways")
    tr, a, r = run.truth, run.autopsy, run.rollout
    off = tr.liftoff()
    assert off["left_foot"] is not None and off["right_foot"] is None
    y = r.sphere_xyz["right_foot"][:, 1]
    on = r.spheres_on["right_foot"]
    outer_only = on[:, y < 0].all(axis=1) & ~on[:, y > 0].any(axis=1)
    rolling = outer_only & (tr.t_s > off["left_foot"]) & (tr.t_s < tr.falling_from_s())
    assert rolling.sum() > 100
    py = tr.cop_sole_m(r.arrays["contact_forces"])[rolling, 1, 1]
    assert np.all((py > -0.03 - 1e-3) & (py < -0.025)), (py.min(), py.max())
    # a bounding sole (±0.03 m) would not see the roll's first 0.1 s (CoP ≈ -0.028 m)
    assert np.all((py[:50] + 0.03) / 0.03 > REL_TOL), py[:50]
    assert a["fell"] is True
    assert_fall_time(a, tr)
    assert a["cause"]["constraint"] == "cop" and a["cause"]["contact"] == "right_foot", a
    lifts = run.ev({"lifting"}, "left_foot")
    assert lifts and min(e["t_start_s"] for e in lifts) <= off["left_foot"] + ONSET_TOL_S
    assert not [e for e in run.ev({"lifting"}, "right_foot") if e["t_start_s"] < off["left_foot"]]


def test_the_same_tip_without_contact_forces(g1):
    """From the sole motion only: the fall in the physics' interval, and never a cause
    the physics denies (the feet pivoted on their toes, they did not slide before)."""
    run = g1("tip_forward_noforce")
    tr, a = run.truth, run.autopsy
    assert a["fell"] is True
    assert_fall_time(a, tr)
    assert a["cause"]["constraint"] in (None, "cop"), a["cause"]
    fs = a["first_saturation"]
    if fs is not None:
        assert fs["constraint"] == "cop"
        assert tr.push_s[0] - EARLY_TOL_S <= fs["t_s"] <= first_onset(tr.tilt_onset()) + 0.15
    assert {e["source"] for e in run.events} <= {"kinematics"}


def test_sliding_on_low_friction_starts_as_friction(g1):
    run = g1("slide")
    tr, a = run.truth, run.autopsy
    slip = tr.slip_onset()
    assert a["fell"] is True
    assert_fall_time(a, tr)
    fs = a["first_saturation"]
    assert fs is not None and fs["constraint"] == "friction", fs
    assert tr.push_s[0] - EARLY_TOL_S <= fs["t_s"] <= first_onset(slip) + ONSET_TOL_S
    for foot, t in slip.items():
        ev = run.ev({"sliding"}, foot)
        assert ev and min(e["t_start_s"] for e in ev) <= t + ONSET_TOL_S, (foot, t, run.events)


def test_the_slide_is_a_slide_until_the_feet_lift(g1):
    """Physics: |f_t|/f_z = μ in the floor frame from the slip onset to the lift-off,
    while the feet rock onto their heels (the autopsy's cause should be friction)."""
    run = g1("slide")
    tr = run.truth
    f = run.rollout.arrays["contact_forces"]
    t0 = first_onset(tr.slip_onset())
    t1 = min(v for v in tr.liftoff().values() if v is not None)
    for j, foot in enumerate(FOOT_LINKS):
        sel = (tr.t_s > t0 + 0.05) & (tr.t_s < t1 - 0.01) & (f[:, j, 2] > 20)
        assert sel.sum() > 100
        ratio = np.hypot(f[sel, j, 0], f[sel, j, 1]) / f[sel, j, 2]
        np.testing.assert_allclose(ratio, run.case.mu, rtol=0.01)
        assert np.nanmin(tr.slip_mps[foot][sel]) > 0.02  # it never stops sliding
        assert tr.pitch_rad[foot][sel].min() < -np.deg2rad(5)  # ... and rocks onto the heels


def test_sliding_on_low_friction_is_a_friction_fall(g1):
    """The feet slide at |f_t| = μ f_z (floor frame) from the slip onset to the lift-off
    while rocking onto the heels (test above): friction read in the floor's frame, the
    sliding event lasts to the lift-off and the cause is friction (DESIGN.md contract 3)."""
    run = g1("slide")
    tr, a = run.truth, run.autopsy
    assert a["cause"]["constraint"] == "friction", a["cause"]
    off = tr.liftoff()
    for foot, t in tr.slip_onset().items():
        assert off[foot] is not None
        ev = run.ev({"sliding"}, foot)
        assert any(
            e["t_start_s"] <= t + ONSET_TOL_S and e["t_end_s"] >= off[foot] - ONSET_TOL_S
            for e in ev
        ), (foot, t, off[foot], run.events)


# ---------------------------------------------------------------------------
# The viewer draws the log's own robot: G1 with its STL meshes.


def test_the_viewer_draws_g1_with_its_meshes(g1):
    from helpers import free_port

    from server.app import start
    from server.robot import RobotView

    run = g1("quiet")
    root = ET.parse(G1).getroot()
    mesh_links = {
        link.get("name")
        for link in root.iter("link")
        if link.find("visual/geometry/mesh") is not None
    }
    assert len(mesh_links) > 25
    app = start(port=free_port(), log_dir=None)
    try:
        session = app.play_file(run.log)
        assert app.wait_idle(timeout=60)
        robot = app.robot
        assert isinstance(robot, RobotView) and robot is not app._toro
        # every mesh link of the URDF is drawn (its package:// STL resolved), no note
        assert mesh_links <= set(robot.link_names)
        assert app.log_robot is not None and app.log_robot.note == ""
        assert app.log_robot.choice.path == G1.resolve()
        # each drawn mesh has the triangles of its STL file (binary STL: count at byte 80)
        scene = robot.urdf.scene
        parents = scene.graph.transforms.parents
        for g, mesh in scene.geometry.items():
            link = parents[g]
            uri = root.find(f"link[@name='{link}']/visual/geometry/mesh").get("filename")
            stl = G1.parents[1] / "meshes" / uri.rsplit("/", 1)[-1]
            n_tri = int(np.frombuffer(stl.read_bytes()[80:84], "<u4")[0])
            assert len(mesh.faces) == n_tri, (link, len(mesh.faces), n_tri)
        app.playback_panel._seek(len(session.frames) - 1)
        assert app.wait_idle()
        np.testing.assert_allclose(robot.base.position, session.frames[-1].base_position)
    finally:
        app.stop()


# ---------------------------------------------------------------------------
# sole_from_points on other layouts (no simulation).


@pytest.mark.parametrize(
    "pts, centre, half",
    [
        # a rectangle of 4 points: itself
        ([(-0.1, -0.05, 0), (-0.1, 0.05, 0), (0.1, -0.05, 0), (0.1, 0.05, 0)], (0, 0, 0),
         (0.1, 0.05)),
        # toe wider than heel, and an off-centre row: the common y range, centred on it
        ([(0, 0.01, 0), (0, 0.05, 0), (0.2, 0.0, 0), (0.2, 0.07, 0)], (0.1, 0.03, 0),
         (0.1, 0.02)),
        # a higher point (an instep sphere 2 cm up) is not part of the sole
        ([(-0.1, -0.05, 0), (-0.1, 0.05, 0), (0.1, -0.05, 0), (0.1, 0.05, 0), (0, 0, 0.02)],
         (0, 0, 0), (0.1, 0.05)),
        # one point: a point-like square; a row along x: a strip POINT_SOLE_HALF_M wide
        ([(0.02, 0.01, -0.03)], (0.02, 0.01, -0.03), (0.005, 0.005)),
        ([(-0.05, 0.0, 0), (0.12, 0.0, 0)], (0.035, 0, 0), (0.085, 0.005)),
        # a triangle (one heel point): no width common to heel and toe -> a strip
        ([(0, 0, 0), (0.2, -0.04, 0), (0.2, 0.04, 0)], (0.1, 0, 0), (0.1, 0.005)),
    ],
)  # fmt: skip
def test_sole_from_points_is_inside_the_support_polygon(pts, centre, half):
    from scipy.spatial import ConvexHull, QhullError

    from loaders._robot import POINT_SOLE_HALF_M, sole_from_points

    s = sole_from_points("foot", np.array(pts, float))
    np.testing.assert_allclose(s.p_link_sole, centre, atol=1e-12)
    assert (s.half_length_x_m, s.half_length_y_m) == pytest.approx(half, abs=1e-12)
    p = np.array(pts, float)
    low = p[p[:, 2] <= p[:, 2].min() + 1e-3, :2]
    try:
        hull = ConvexHull(low)
    except (QhullError, ValueError):
        return  # a point or a row: nothing to be inside of
    corners = s.p_link_sole[:2] + np.array(
        [(sx * s.half_length_x_m, sy * s.half_length_y_m) for sx in (-1, 1) for sy in (-1, 1)]
    )
    if min(half) > POINT_SOLE_HALF_M:  # a true rectangle: its corners inside the hull
        eq = hull.equations
        assert np.all(corners @ eq[:, :2].T + eq[:, 2] <= 1e-12)


def test_a_foot_with_only_mesh_collisions_is_named(tmp_path):
    """G1's pelvis collides through a mesh only: no sole to infer, a one-line error."""
    from loaders.errors import MappingError
    from loaders.rollout import import_rollout

    src = tmp_path / "r.npz"
    n = 29
    np.savez(src, qpos=np.tile(np.r_[0, 0, 0.8, 1, 0, 0, 0, np.zeros(n)], (3, 1)), dt_s=0.01)
    with pytest.raises(MappingError, match=r"'pelvis' has no collision box or sphere"):
        import_rollout(src, G1, tmp_path / "o.mcap", feet={"left_foot": {"frame": "pelvis"}})


def test_g1_as_mjcf_gets_the_same_soles(g1, tmp_path):
    """G1 as an MJCF (MuJoCo's own export of the URDF, as RL stacks ship it): pinocchio
    reads the kinematics, MuJoCo's geoms give the same sphere soles as the URDF."""
    import mujoco

    from loaders._import_common import load_robot
    from loaders.reader import LogReader
    from loaders.rollout import import_rollout

    spec = mujoco.MjSpec.from_string(urdf_for_mujoco())
    spec.worldbody.first_body().add_freejoint()
    xml = tmp_path / "g1.xml"
    xml.write_text(spec.to_xml())
    assert type(load_robot(xml)).__name__ == "RobotModel"  # the pinocchio path
    run = g1("quiet")
    feet = {n: {"frame": link} for n, link in FOOT_LINKS.items()}
    src = run.rollout.save(tmp_path)
    with LogReader(import_rollout(src, xml, tmp_path / "mjcf.mcap", feet=feet)) as a:
        with LogReader(run.log) as b:
            size = lambda r: [(c.half_length_x_m, c.half_length_y_m) for c in r.meta.contacts]  # noqa: E731
            np.testing.assert_allclose(size(a), size(b), atol=1e-12)
            fa, fb = a.frame(100), b.frame(100)
            for ca, cb in zip(fa.contacts, fb.contacts):
                np.testing.assert_allclose(ca.position_m, cb.position_m, atol=1e-9)


def test_forces_without_torques_are_said_to_hide_the_tilt(g1, tmp_path):
    """Isaac-style net foot forces (T, k, 3): the CoP is read at the sole centre, so the
    physics' toe pivot (heels up for most of the run) is invisible in them: a warning."""
    from loaders.errors import ImporterWarning
    from loaders.rollout import import_rollout

    run = g1("tip_forward")
    a = dict(run.rollout.arrays)
    a["contact_forces"] = a["contact_forces"][..., :3]
    src = tmp_path / "f3.npz"
    np.savez(src, **a)
    feet = {n: {"frame": link} for n, link in FOOT_LINKS.items()}
    with pytest.warns(ImporterWarning, match=r"forces only \(T, k, 3\).*cannot be seen"):
        import_rollout(src, G1, tmp_path / "f3.mcap", feet=feet)
