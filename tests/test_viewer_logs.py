"""The viewer opens other robots' logs: usable frames, the log's own robot, notes, the autopsy.

A Talos rollout is simulated in MuJoCo here and imported with our importer
(tests/talos_sim.py); an MJCF log and a log whose model is gone are
written directly. The checks use independent truth: the link names and mesh
files parsed from the URDF with ElementTree, the MJCF body poses from the
hinge's rotation by hand, the support polygon's geometry for the capture margin.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from helpers import free_port
from synthetic import synthetic_meta, synthetic_tick
from talos_sim import TALOS, talos_log  # noqa: E402

from ecmp_viz.errors import ScenarioError
from loaders.writer import LogWriter
from server.sources import frames_from_log

pytestmark = pytest.mark.skipif(not TALOS.is_file(), reason="example-robot-data not installed")


@pytest.fixture(scope="module")
def talos(tmp_path_factory) -> Path:
    return talos_log(tmp_path_factory.mktemp("talos"), steps=250, push_N=400.0)


@pytest.fixture(scope="module")
def app():
    from server.app import start

    a = start(port=free_port(), log_dir=None)
    yield a
    a.stop()


def _visual_mesh_links(urdf: Path) -> set[str]:
    root = ET.parse(urdf).getroot()
    return {
        link.get("name")
        for link in root.iter("link")
        if link.find("visual/geometry/mesh") is not None
    }


def test_a_dcm_without_a_desired_dcm_is_a_frame():
    from ecmp_viz.control.recovery import recover_from_dict
    from ecmp_viz.geometry.sets import compute_sets
    from ecmp_viz.scenario import scenario_from_dict

    d = {
        "mass": 80.0,
        "com": [0.0, 0.0, 0.9],
        "delta_z": 0.9,
        "dcm": [0.05, 0.0, 0.9],
        "k_nom": 3.0,
        "k_hhv": 5.0,
        "contacts": [{"name": "f", "position": [0, 0, 0], "half_length_x": 0.1,
                      "half_length_y": 0.05, "mu": 0.5}],
    }  # fmt: skip
    sc = scenario_from_dict(d)
    assert sc.frame.dcm is not None and sc.frame.dcm_desired is None
    assert not sc.frame.has_dcm  # no DCM *state*: no error, no recovering set
    assert compute_sets(sc.frame).polygons["recovering"] is None
    with pytest.raises(ScenarioError, match="dcm_desired"):
        recover_from_dict(d)  # the law needs the desired DCM: named, not a traceback
    with pytest.raises(ScenarioError, match="dcm"):
        scenario_from_dict({**{k: v for k, v in d.items() if k != "dcm"}, "dcm_desired": [0] * 3})


def test_imported_talos_log_plays_every_frame_with_a_capture_margin(talos):
    loaded = frames_from_log(talos)
    assert loaded.unusable == () and len(loaded.frames) == loaded.picked > 10
    # quiet double stance before the push (push from 0.12 s): the frame at 0.1 s
    f = loaded.frames[int(np.searchsorted([x.t_s for x in loaded.frames], 0.1 - 1e-9))]
    assert 0.05 < f.t_s < 0.12 and f.scenario.frame.dcm_desired is None
    assert len(f.scenario.frame.contacts) == 2
    # Independent truth: with both flat soles on the floor, e_z = 0 and τ_c = 0, the
    # ankle set of a frictional contact pair far from sliding is their convex hull
    # (the support polygon); the margin is ξ's distance to its nearest hull edge.
    from scipy.spatial import ConvexHull

    corners = np.concatenate([c.corners_world[:, :2] for c in f.scenario.frame.contacts])
    hull = corners[ConvexHull(corners).vertices]
    xi = f.scenario.frame.dcm[:2]
    edges = np.stack([hull, np.roll(hull, -1, axis=0)], axis=1)
    d = []
    for a, b in edges:
        t = np.clip(np.dot(xi - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
        d.append(np.linalg.norm(xi - (a + t * (b - a))))
    inside = all((b - a)[0] * (xi - a)[1] - (b - a)[1] * (xi - a)[0] >= 0 for a, b in edges)
    truth = min(d) if inside else -min(d)
    assert f.info["capture_margin_ankle_m"] == pytest.approx(truth, abs=2e-3)
    assert truth > 0.05
    # the 400 N push drives ξ out of the ankle set: the margin turns negative
    assert loaded.frames[-1].info["capture_margin_ankle_m"] < 0.0


def test_talos_log_shows_talos_with_its_meshes(app, talos):
    from server.robot import RobotView

    session = app.play_file(talos)
    assert app.wait_idle(timeout=60)
    robot = app.robot
    assert isinstance(robot, RobotView) and robot is not app._toro
    links = set(robot.link_names)
    truth = _visual_mesh_links(TALOS)
    assert len(truth) > 30
    # every mesh link of the URDF is drawn: its package:// mesh resolved to an installed file
    assert truth <= links and {"leg_left_6_link", "torso_2_link", "head_2_link"} <= links
    assert app.log_robot is not None and app.log_robot.note == ""
    assert not app._toro.base.visible  # our TORO model is not drawn for someone else's log
    # posed per frame: the base follows the log
    app.playback_panel._seek(len(session.frames) - 1)
    assert app.wait_idle()
    np.testing.assert_allclose(robot.base.position, session.frames[-1].base_position)
    # the DCM-error plot became the capture-margin plot (no desired DCM in this log)
    titles = [h.title for h in app.playback_panel.plots]
    assert titles[0].startswith("capture margin")
    assert "capture margin" in app.playback_panel.status.content
    # contact events on the timeline: the feet tilt after the push (CoP at the toes)
    ev = {(e.contact, e.event) for e in session.events}
    assert ("left_foot", "tilting") in ev and ("right_foot", "tilting") in ev
    assert "left_foot" in app.playback_panel.events.content
    assert ("left_foot", "tilting", False) in app.autopsy_view.drawn
    app.close_playback()
    assert app.robot is app._toro and app._toro.base.visible


def test_a_talos_tipping_over_its_toes_shows_the_cause_at_its_instant(app, tmp_path):
    """600 N for 0.1 s: Talos tips forward and falls; the physics (MuJoCo) is the truth."""
    log = talos_log(tmp_path, steps=600, push_N=600.0)
    a = np.load(tmp_path / "talos.npz")
    session = app.play_file(log)
    assert app.wait_idle(timeout=60)
    assert session.cause is not None
    constraint, contact, t_cause = session.cause
    assert constraint == "cop" and contact in ("left_foot", "right_foot")
    # truth 1: MuJoCo's contact forces put the CoP at the toe edge (x = +0.105 m of the
    # 0.21 m sole) from the cause on, about the sole centre: p_x = -τ_y / f_z
    k = int(round((t_cause + 0.04) / 0.002)) - 1
    j = 0 if contact == "left_foot" else 1
    w = a["contact_forces"][k, j]
    assert -w[4] / w[2] == pytest.approx(0.105, abs=0.01)
    k0 = int(round((t_cause - 0.1) / 0.002)) - 1  # before it: well inside the sole
    w0 = a["contact_forces"][k0, j]
    assert abs(-w0[4] / w0[2]) < 0.09
    # truth 2: the fall time (trunk tilted > 45°) from the simulated base orientation
    q = a["qpos"][:, 3:7]
    tilt = np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(q * q[0], axis=1)), 0, 1)))
    t_fall = a["time_s"][np.argmax(tilt > 45.0)] - a["time_s"][0]
    assert session.log.autopsy["fell"]
    assert session.log.autopsy["fall_time_s"] == pytest.approx(t_fall, abs=0.021)  # 50 Hz frames
    assert "cause: **cop**" in app.playback_panel.notes.content
    # in 3D: the cause contact's toe edge, highlighted from the cause's instant on
    i = int(np.searchsorted([f.t_s for f in session.frames], t_cause + 0.1))
    app.playback_panel._seek(i)
    assert app.wait_idle()
    assert (contact, "tilting", True) in app.autopsy_view.drawn
    f = session.frames[i]
    c = next(c for c in f.scenario.frame.contacts if c.name == contact)
    from server.autopsy_view import cop_edge_segments

    seg = cop_edge_segments(c, f.info["wrenches"][contact])
    toe = c.position + c.R_world_contact @ [0.105, 0.0, 0.0]
    assert len(seg) >= 1 and np.linalg.norm(seg[0].mean(axis=0)[:2] - toe[:2]) < 0.01
    app.playback_panel._seek(
        max(int(np.searchsorted([f.t_s for f in session.frames], t_cause)) - 3, 0)
    )
    assert app.wait_idle()
    assert not any(d[2] for d in app.autopsy_view.drawn)  # not before its instant
    app.close_playback()
    # the analysis playback reads analyze's autopsy: the same cause, at log rate
    from ecmp_viz.pipeline.analyze import analyze_log

    summary = analyze_log(log, tmp_path / "talos", workers=1)
    s2 = app.play_file(tmp_path / "talos" / "analysis.mcap")
    assert app.wait_idle(timeout=60)
    assert s2.cause is not None and s2.cause[:2] == (constraint, contact)
    assert s2.cause[2] == summary["autopsy"]["cause"]["t_s"]
    assert abs(s2.cause[2] - t_cause) <= 0.02 + 1e-9  # raw playback samples at 50 Hz
    assert {(e.contact, e.event) for e in s2.events} >= {(contact, "tilting")}
    app.playback_panel._seek(len(s2.frames) // 2)
    assert app.wait_idle()
    assert "capture margin" in app.playback_panel.status.content
    app.close_playback()


def _mjcf(tmp: Path) -> Path:
    import trimesh

    trimesh.creation.box(extents=(0.04, 0.06, 0.3)).export(tmp / "arm.stl")
    xml = """<mujoco model="tiny">
  <asset><mesh name="arm" file="arm.stl"/></asset>
  <worldbody>
    <body name="torso" pos="0 0 1">
      <freejoint name="root"/>
      <geom type="box" size="0.1 0.1 0.1" rgba="0.5 0.5 0.9 1"/>
      <geom type="box" size="0.1 0.1 0.1" group="3"/>
      <body name="arm" pos="0 0 -0.1">
        <joint name="shoulder" type="hinge" axis="0 1 0"/>
        <geom type="mesh" mesh="arm" pos="0 0 -0.15" rgba="0.9 0.5 0.5 1"/>
      </body>
    </body>
  </worldbody>
</mujoco>"""
    p = tmp / "tiny.xml"
    p.write_text(xml)
    return p


def _write_log(path: Path, meta, n: int = 40, nan_at: tuple[int, ...] = ()) -> Path:
    with LogWriter(path, meta) as w:
        for i in range(n):
            rec = synthetic_tick(i * 20, n_joints=len(meta.joint_names), with_controller=False)
            if i in nan_at:
                rec["centroidal"] = dict(rec["centroidal"], com_m=[float("nan"), 0.0, 0.9])
            w.write_tick(i * 20_000_000, **rec)
    return path


def test_mjcf_log_shows_mujocos_geoms_posed_by_its_joints(app, tmp_path):
    from loaders.mjcf_visual import MjcfVisual
    from server.mjcf_robot import MjcfRobotView

    model = _mjcf(tmp_path)
    meta = replace(
        synthetic_meta(n_joints=1, with_controller=False),
        joint_names=("shoulder",),
        model_format="mjcf",
        model_path=str(model),
    )
    log = _write_log(tmp_path / "tiny.mcap", meta)
    session = app.play_file(log)
    assert app.wait_idle(timeout=60)
    assert isinstance(app.robot, MjcfRobotView) and app.log_robot.note == ""
    assert app.robot.link_names == ("torso", "arm")  # the group-3 (collision) box is not drawn
    # Independent truth for the kinematics: base at p (yaw 90°), shoulder at q about y.
    vis = MjcfVisual(model)
    p = np.array([0.3, -0.2, 0.95])
    yaw = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    q = 0.7
    pos, quat = vis.body_poses(p, yaw, {"shoulder": q})
    Rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[np.cos(q), 0, np.sin(q)], [0, 1, 0], [-np.sin(q), 0, np.cos(q)]])
    np.testing.assert_allclose(pos[0], p, atol=1e-12)
    np.testing.assert_allclose(pos[1], p + Rz @ [0, 0, -0.1], atol=1e-12)
    # the arm mesh's far end: 0.3 m below the shoulder, rotated by Rz Ry
    arm = next(g for g in vis.geoms if g.body == "arm")
    from ecmp_viz.spatial import matrix_from_quat_wxyz

    world = pos[1] + arm.vertices.astype(float) @ matrix_from_quat_wxyz(quat[1]).T
    box = np.array([[sx, sy, sz] for sx in (-0.02, 0.02) for sy in (-0.03, 0.03)
                    for sz in (-0.3, 0.0)])  # fmt: skip
    truth = pos[1] + box @ (Rz @ Ry).T
    np.testing.assert_allclose(np.sort(world, axis=0)[[0, -1]], np.sort(truth, axis=0)[[0, -1]],
                               atol=1e-5)  # fmt: skip
    assert len(session.frames) == 40
    app.close_playback()


def test_a_log_whose_model_is_gone_shows_a_note_and_still_the_sets(app, tmp_path):
    meta = replace(
        synthetic_meta(with_controller=False),
        model_format="urdf",
        model_path=str(tmp_path / "moved" / "robot.urdf"),
        model_xml=None,
    )
    log = _write_log(tmp_path / "gone.mcap", meta, nan_at=(3, 7))
    session = app.play_file(log)
    assert app.wait_idle(timeout=60)
    assert app.robot is None and app.log_robot is not None
    note = app.playback_panel.notes.content
    assert "robot model not found" in note and "moved" in note
    # the sets and the traces are still drawn
    assert len(app.current.sets.polygons["feasible"]) >= 3
    assert app.traces._handles
    # the NaN frames are counted and named in the GUI, not skipped silently
    assert [u.index for u in session.log.unusable] == [3, 7]
    assert "2 of 40 frames unusable" in note and "com\\_m" in note
    app.close_playback()


def test_strings_from_the_log_are_escaped_in_the_panel(app, tmp_path):
    evil = "<img src=x onerror=alert(1)>_x"
    meta = replace(
        synthetic_meta(with_controller=False),
        model_format="urdf",
        model_path=f"/nowhere/{evil}.urdf",
    )
    app.play_file(_write_log(tmp_path / "evil.mcap", meta))
    assert app.wait_idle(timeout=60)
    note = app.playback_panel.notes.content
    assert "<img" not in note and "&lt;img" in note
    app.close_playback()
    from ecmp_viz.analysis.events import Event
    from server.autopsy_view import events_html, unusable_markdown
    from server.sources import Unusable

    html = events_html(
        [Event(evil, "tilting", 0.1, 0.3, "cop", "wrench")], 0, 1, 0.2, ("cop", evil, 0.1)
    )
    assert "<img" not in html and "&lt;img" in html
    assert "<img" not in unusable_markdown([Unusable(1, 0.1, evil)], 3)
