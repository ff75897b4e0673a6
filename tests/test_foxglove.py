"""Foxglove draws our logs: checked by Foxglove's own reader and schemas, and by physics.

- An independent reader (``tests/js/validate_mcap.mjs``: Foxglove's ``@mcap/core``
  reads the file, ``@foxglove/schemas`` + ajv validate every message) checks
  analysis.mcap and a ``simulate --foxglove`` log: every message on every
  channel matches its schema (Foxglove's published one for ``foxglove.*``),
  the stored Foxglove schemas equal the published ones, SceneUpdate and
  FrameTransforms are well formed. The npm packages are installed by this
  test with ``npm ci`` from ``tests/js/package-lock.json`` (node and npm are
  needed; the test skips without node only outside CI).
- The link transforms (pinocchio FK of the URDF) composed from world to each
  sole agree with the sole pose MuJoCo logged (an independent model and
  engine), within 1e-5 m / 1e-5.
- The analytic cones (eqs. 30, 35, 43, 44) cut at the commanded e_z agree
  with the exact numeric per-constraint sets of /ecmp/analysis.
- Our typed JSON schemas (``jsonschema``) accept every message of the bundled
  demo logs and reject broken ones.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from jsonschema import Draft202012Validator
from mcap.reader import make_reader
from mcap.writer import Writer

from ecmp_viz import colors
from ecmp_viz.pipeline.analyze import analyze_log
from loaders import foxglove_schemas as fs
from loaders.foxglove import LinkTransforms
from loaders.schema import ANALYSIS_JSON_SCHEMA, JSON_SCHEMAS, LogMeta, validation_schema

ROOT = Path(__file__).resolve().parents[1]
JS = ROOT / "tests" / "js"
DEMO = ROOT / "assets" / "demo"
FOX_TOPICS = {"/foxglove/markers", "/tf", "/robot_description"}
ANALYSIS_TOPICS = FOX_TOPICS | {"/ecmp/analysis", "/foxglove/sets", "/foxglove/cones"}


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def node_validator():
    """``run(paths) -> reports`` with the npm packages installed from the lock file."""
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None or npm is None:
        if os.environ.get("CI"):
            pytest.fail("node and npm are required in CI (tests/js: Foxglove's reader)")
        pytest.skip("node/npm not installed")
    stamp = JS / "node_modules" / ".package-lock.json"
    lock = JS / "package-lock.json"
    if not stamp.is_file() or stamp.stat().st_mtime < lock.stat().st_mtime:
        r = subprocess.run(
            [npm, "ci", "--no-audit", "--no-fund", "--loglevel=error"],
            cwd=JS,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert r.returncode == 0, f"npm ci failed: {r.stderr[-2000:]}"

    def run(*paths: Path) -> list[dict]:
        r = subprocess.run(
            [node, str(JS / "validate_mcap.mjs"), *map(str, paths)],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert r.returncode == 0, r.stderr[-2000:]
        return json.loads(r.stdout)

    return run


@pytest.fixture(scope="module")
def walk_analysis(tmp_path_factory) -> Path:
    """analysis.mcap of the walking demo (single and double support) at 25 Hz."""
    out = tmp_path_factory.mktemp("fox_analysis")
    analyze_log(DEMO / "walk-push.mcap", out, rate_hz=25.0, workers=1)
    return out / "analysis.mcap"


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory) -> Path:
    """A short ``ecmp-viz simulate --foxglove`` log (the CLI flag end to end)."""
    out = tmp_path_factory.mktemp("fox_sim") / "run.mcap"
    r = subprocess.run(
        [sys.executable, "-m", "ecmp_viz.cli", "simulate", "balance-push", "--duration", "0.15"]
        + ["--foxglove", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr
    return out


def _messages(path: Path) -> dict[str, list[tuple[int, dict]]]:
    out: dict[str, list[tuple[int, dict]]] = {}
    with open(path, "rb") as f:
        for _s, ch, m in make_reader(f).iter_messages(log_time_order=True):
            out.setdefault(ch.topic, []).append((m.log_time, json.loads(m.data)))
    return out


# --------------------------------------------------------------------------- Foxglove's reader


def _check_report(rep: dict, topics: set[str]) -> None:
    assert "fatal" not in rep, rep.get("fatal")
    chans = rep["channels"]
    assert topics <= set(chans), sorted(chans)
    for topic, c in chans.items():
        assert c["message_encoding"] == "json" and c["schema_encoding"] == "jsonschema", topic
        assert c["invalid"] == 0, (topic, c["first_error"])
        assert c["typed_properties"] > 0, f"{topic}: schema without properties"
        assert c["foxglove_parse_error"] is None, (topic, c["foxglove_parse_error"])
        if c["schema"].startswith("foxglove."):
            assert c["foxglove_schema_known"] and c["matches_foxglove"], topic
        if topic != "/ecmp/disturbance":
            assert c["count"] > 0, topic
    assert rep["error_count"] == 0, rep["errors"]


def test_foxglove_reader_accepts_analysis_and_sim_log(node_validator, walk_analysis, sim_log):
    analysis, sim = node_validator(walk_analysis, sim_log)
    _check_report(analysis, ANALYSIS_TOPICS)
    _check_report(sim, FOX_TOPICS | set(JSON_SCHEMAS))
    # every link of the URDF is a frame of the transform tree, and nothing else
    import xml.etree.ElementTree as ET

    urdf = ET.parse(ROOT / "assets" / "toro" / "toro.urdf").getroot()
    links = sorted(lk.get("name") for lk in urdf.iter("link"))
    assert analysis["frames"] == links == sim["frames"]


def test_foxglove_parser_subset_flags_schemas_foxglove_cannot_read(node_validator, tmp_path):
    """Type lists, enums without a type, arrays of arrays, objects without properties:
    each makes Foxglove's JSON-channel parser give up on the channel, and is flagged."""
    bad = {
        "/type_list": {"a": {"type": ["number", "null"]}},
        "/enum": {"a": {"enum": ["x", "y"]}},
        "/nested_arrays": {"a": {"type": "array", "items": {"type": "array"}}},
        "/free_object": {"a": {"type": "object"}},
        "/ok": {"a": {"type": "number", "nullable": True}, "b": {"type": "string", "enum": ["x"]}},
    }
    path = tmp_path / "schemas.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        for topic, props in bad.items():
            schema = {"type": "object", "properties": props}
            sid = w.register_schema(topic, "jsonschema", json.dumps(schema).encode())
            w.add_message(w.register_channel(topic, "json", sid), 1, b'{"a": null}', 1)
        w.finish()
    (rep,) = node_validator(path)
    errs = {t: c["foxglove_parse_error"] for t, c in rep["channels"].items()}
    assert errs.pop("/ok") is None
    assert all(e and e.startswith("a") for e in errs.values()), errs


def test_foxglove_reader_rejects_broken_messages(node_validator, tmp_path):
    """The validator is not a yes-machine: each defect below is reported."""
    from loaders.foxglove_scene import _entity, _sphere, scene_update, stamp

    path = tmp_path / "bad.mcap"
    ok = scene_update(5, [_entity(5, "com", spheres=[_sphere((0, 0, 1), 0.1, colors.COM)])])
    bad_quat = json.loads(json.dumps(ok))
    bad_quat["entities"][0]["spheres"][0]["pose"]["orientation"]["w"] = 2.0
    missing = json.loads(json.dumps(ok))
    del missing["entities"][0]["lines"]
    wrong_time = scene_update(6, ok["entities"])  # entity stamped 5 in a message at 6
    tf = {"timestamp": stamp(7), "translation": {"x": 0, "y": 0, "z": 0}}
    tf["rotation"] = {"x": 0, "y": 0, "z": 0, "w": 1}
    two_parents = {
        "transforms": [
            {**tf, "parent_frame_id": "world", "child_frame_id": "a"},
            {**tf, "parent_frame_id": "b", "child_frame_id": "a"},
        ]
    }
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        su = w.register_schema(fs.SCENE_UPDATE, "jsonschema", fs.schema_bytes(fs.SCENE_UPDATE))
        ft = w.register_schema(
            fs.FRAME_TRANSFORMS, "jsonschema", fs.schema_bytes(fs.FRAME_TRANSFORMS)
        )
        cs, ct = w.register_channel("/s", "json", su), w.register_channel("/tf", "json", ft)
        for t, ch, msg in (
            (5, cs, bad_quat),
            (5, cs, missing),
            (6, cs, wrong_time),
            (7, ct, two_parents),
        ):
            w.add_message(ch, log_time=t, data=json.dumps(msg).encode(), publish_time=t)
        w.finish()
    (rep,) = node_validator(path)
    assert rep["channels"]["/s"]["invalid"] == 1  # the missing field (schema)
    assert "lines" in rep["channels"]["/s"]["first_error"]
    text = " ".join(rep["errors"])
    assert "quaternion norm 2" in text
    assert "timestamp != log time" in text
    assert "second parent" in text
    assert "rooted at b" in text


# --------------------------------------------------------------------------- physics and geometry


def _toro_meta() -> LogMeta:
    from loaders.reader import LogReader

    with LogReader(DEMO / "balance-push.mcap") as log:
        return log.meta


def _world_pose(tfs: list[dict], frame: str) -> tuple[np.ndarray, np.ndarray]:
    """Compose a FrameTransforms message from world down to ``frame``: (p, R)."""
    import pinocchio as pin

    by_child = {t["child_frame_id"]: t for t in tfs}
    chain = []
    while frame != "world":  # fails (KeyError) if a frame is not connected to world
        t = by_child[frame]
        chain.append(t)
        frame = t["parent_frame_id"]
    p, R = np.zeros(3), np.eye(3)
    for t in reversed(chain):
        q = t["rotation"]
        Ri = pin.Quaternion(q["w"], q["x"], q["y"], q["z"]).toRotationMatrix()
        pi = np.array([t["translation"][k] for k in "xyz"])
        p, R = p + R @ pi, R @ Ri
    return p, R


@pytest.mark.parametrize("which", ["sim", "analysis"])
def test_link_transforms_agree_with_mujoco_kinematics(which, sim_log, walk_analysis):
    """Every link's world pose from /tf (pinocchio FK of toro.urdf, composed parent by
    parent) vs MuJoCo's forward kinematics of toro.xml at the logged state: < 1e-5 m, < 1e-5.

    toro.xml's bodies and sites carry the URDF's link names (27 + 6 = 33 links).
    """
    import mujoco

    log = sim_log if which == "sim" else DEMO / "walk-push.mcap"
    src = _messages(log)
    meta = src["/ecmp/meta"][0][1]
    states = dict(src["/ecmp/state"])
    tfs = _messages(sim_log if which == "sim" else walk_analysis)["/tf"]
    m = mujoco.MjModel.from_xml_path(str(ROOT / "assets" / "toro" / "toro.xml"))
    d = mujoco.MjData(m)
    adr = {n: m.jnt_qposadr[m.joint(n).id] for n in meta["joint_names"]}
    n = 0
    for t, tf in tfs[:: max(1, len(tfs) // 15)]:
        st = states[t]
        d.qpos[:3], d.qpos[3:7] = st["base_position_m"], st["base_quat_wxyz"]  # MuJoCo: w first
        for name, q in zip(meta["joint_names"], st["joint_positions"]):
            d.qpos[adr[name]] = q
        mujoco.mj_kinematics(m, d)
        for child in {x["child_frame_id"] for x in tf["transforms"]}:
            p, R = _world_pose(tf["transforms"], child)
            if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, child) >= 0:
                p_mj, R_mj = d.body(child).xpos, d.body(child).xmat.reshape(3, 3)
            else:
                p_mj, R_mj = d.site(child).xpos, d.site(child).xmat.reshape(3, 3)
            assert np.linalg.norm(p - p_mj) < 1e-5, (t, child, p, p_mj)
            assert np.abs(R - R_mj).max() < 1e-5, (t, child)
            n += 1
    assert n >= 33 * 10


def _hausdorff(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric Hausdorff distance of two convex polygons' boundaries (vertex to edge)."""

    def one_way(p: np.ndarray, q: np.ndarray) -> float:
        e0, e1 = q, np.roll(q, -1, axis=0)
        d = e1 - e0
        worst = 0.0
        for v in p:
            s = np.clip(np.einsum("ij,ij->i", v - e0, d) / np.einsum("ij,ij->i", d, d), 0, 1)
            worst = max(worst, float(np.min(np.linalg.norm(e0 + s[:, None] * d - v, axis=1))))
        return worst

    return max(one_way(a, b), one_way(b, a))


def test_cones_cut_at_e_z_are_the_exact_per_constraint_sets(walk_analysis):
    """Analytic cones (eqs. 30, 35, 43, 44) vs the numeric exact sets: < 1e-4 m.

    The cone meshes hold vertices rounded to 1 µm; their section at the ankle set's
    e_z (the law's, ``controller.law``: where ``per_kind`` is, ``per_kind_section``) is
    compared with /ecmp/analysis ``per_kind`` (exact projection).
    """
    msgs = _messages(walk_analysis)
    records = dict(msgs["/ecmp/analysis"])
    ctl = dict(_messages(DEMO / "walk-push.mcap")["/ecmp/controller"])
    e_z_law = {t: m["law"]["e_z_m"] for t, m in ctl.items()}
    compared = 0
    for t, su in msgs["/foxglove/cones"]:
        for e in su["entities"]:
            kind = e["id"].split("/", 1)[1]
            tri = e["triangles"][0]
            pts = np.array([[p[k] for k in "xyz"] for p in tri["points"]])
            apex, base = pts[0], pts[1:]
            z = e_z_law[t]
            assert records[t]["per_kind_section"]["e_z"] == z
            s = (z - apex[2]) / (base[:, 2] - apex[2])
            section = apex[:2] + s[:, None] * (base[:, :2] - apex[:2])
            exact = np.asarray(records[t]["per_kind"][kind])
            assert _hausdorff(section, exact) < 1e-4, (t, kind)
            rgb = colors.SET_COLORS[kind]
            assert tri["color"]["r"] == rgb[0] / 255 and tri["color"]["a"] == 0.2
            compared += 1
    assert compared >= 20  # single-support frames of the walk, four kinds each


def test_sets_lie_at_their_heights_in_the_paper_colours(walk_analysis):
    msgs = _messages(walk_analysis)
    records = dict(msgs["/ecmp/analysis"])
    checked = 0
    for t, su in msgs["/foxglove/sets"]:
        rec = records[t]
        ents = {e["id"]: e for e in su["entities"]}
        assert su["deletions"][0]["type"] == 1  # clear, then draw this frame
        if len(rec["feasible"]) < 2:  # an empty feasible set is not drawn
            assert "set/feasible" not in ents
            checked += 1
            continue
        feas = ents["set/feasible"]["lines"][0]
        pts = np.array([[p[k] for k in "xyz"] for p in feas["points"]])
        np.testing.assert_allclose(pts[:-1, :2], rec["feasible"], atol=1e-6)
        np.testing.assert_allclose(pts[:, 2], rec["e_real"][2], atol=1e-6)
        assert pts[0].tolist() == pts[-1].tolist()  # closed strip
        assert feas["color"] == {"r": 0.0, "g": 0.0, "b": 0.0, "a": 1.0}
        if rec.get("recovering") and len(rec["recovering"]) >= 3:
            tri = ents["set/recovering"]["triangles"][0]
            assert len(tri["indices"]) == 3 * (len(rec["recovering"]) - 2)
        checked += 1
    assert checked == len(records) > 50


def test_robot_description_is_the_logged_urdf(walk_analysis):
    msgs = _messages(walk_analysis)
    ((_t, rd),) = msgs["/robot_description"]
    assert rd["data"] == (ROOT / "assets" / "toro" / "toro.urdf").read_text()


def test_no_model_no_links(tmp_path):
    """A log whose model cannot be found gets markers but no /tf, and says why."""
    meta = _toro_meta()
    from dataclasses import replace

    lt, why = LinkTransforms.for_log(replace(meta, model_path="nowhere/robot.urdf"), tmp_path)
    assert lt is None and "not found" in why
    lt, why = LinkTransforms.for_log(replace(meta, joint_names=meta.joint_names[1:]), None)
    assert lt is None and meta.joint_names[0] in why


# --------------------------------------------------------------------------- our typed schemas


@pytest.mark.parametrize("log", sorted(p.name for p in DEMO.glob("*.mcap")))
def test_typed_schemas_accept_every_demo_message(log):
    validators = {t: Draft202012Validator(validation_schema(s)) for t, s in JSON_SCHEMAS.items()}
    n = 0
    for topic, items in _messages(DEMO / log).items():
        for _t, msg in items:
            errs = list(validators[topic].iter_errors(msg))
            assert not errs, (topic, errs[0].message)
            n += 1
    assert n > 100


def test_typed_schemas_reject_broken_messages():
    msgs = _messages(DEMO / "walk-push.mcap")
    v = {t: Draft202012Validator(validation_schema(s)) for t, s in JSON_SCHEMAS.items()}
    ce = dict(msgs["/ecmp/centroidal"][0][1], com_m=[0.0, 1.0])
    assert not v["/ecmp/centroidal"].is_valid(ce)
    steps = [m for _t, m in msgs["/ecmp/controller"] if m.get("step")]
    assert steps, "the walk logs step quantities"
    bad = dict(steps[0], step=dict(steps[0]["step"], active="yes"))
    assert not v["/ecmp/controller"].is_valid(bad)
    meta = msgs["/ecmp/meta"][0][1]
    assert not v["/ecmp/meta"].is_valid(dict(meta, contacts=[{"name": "x", "type": "hand"}]))
    assert not v["/ecmp/meta"].is_valid(dict(meta, tags={"a": [1]}))


def test_analysis_schema_types_every_record(walk_analysis):
    v = Draft202012Validator(validation_schema(ANALYSIS_JSON_SCHEMA))
    records = [m for _t, m in _messages(walk_analysis)["/ecmp/analysis"]]
    for r in records:
        errs = list(v.iter_errors(r))
        assert not errs, errs[0].message
    typed = set(ANALYSIS_JSON_SCHEMA["properties"]) | set(
        ANALYSIS_JSON_SCHEMA["allOf"][0]["properties"]
    )
    assert typed == set(records[0])
    assert not v.is_valid(dict(records[0], limiting="gravity"))
    assert not v.is_valid(dict(records[0], feasible=[[0.0, 1.0, 2.0]]))
    assert not v.is_valid(dict(records[0], per_kind={"cop": [[0.0, "a"]]}))
    assert not v.is_valid(dict(records[0], e_real=[0.0, "x", 1.0]))
    assert v.is_valid(dict(records[0], e_real=None, limiting=None, ankle=None))


def test_background_writer_without_a_model_writes_markers_only(node_validator, tmp_path):
    """``open_log(..., background=True, foxglove=True)``: the child process writes the
    Foxglove channels too; a log without a robot model gets markers but no /tf;
    flight frames and point contacts are well formed."""
    from synthetic import synthetic_meta, synthetic_tick

    from loaders.writer import open_log

    path = tmp_path / "synthetic.mcap"
    with open_log(path, synthetic_meta(), background=True, foxglove=True) as w:
        for k in range(30):
            rec = synthetic_tick(k, hand=k % 3 == 0)
            if k % 10 == 5:
                rec["contacts"] = []  # flight: no contact entity at all (not an empty one)
            w.write_tick(1_000_000 * (k + 1), **rec)
    msgs = _messages(path)
    assert len(msgs["/foxglove/markers"]) == 30 and "/tf" not in msgs
    assert "/robot_description" not in msgs
    (rep,) = node_validator(path)
    _check_report(rep, {"/foxglove/markers"})


def test_mjcf_model_gives_world_to_body_transforms():
    """An MJCF robot (RL rollouts): no URDF to publish, world → body transforms that
    agree with MuJoCo's forward kinematics (< 1e-5 m)."""
    import mujoco

    from loaders.reader import LogReader

    with LogReader(DEMO / "balance-push.mcap") as log:
        meta, lf = log.meta, log.frame(150)
    from dataclasses import replace

    lt, why = LinkTransforms.for_log(
        replace(meta, model_format="mjcf", model_path="toro/toro.xml"), None
    )
    assert lt is not None and lt.urdf is None, why
    m = mujoco.MjModel.from_xml_path(str(ROOT / "assets" / "toro" / "toro.xml"))
    d = mujoco.MjData(m)
    d.qpos[:3], d.qpos[3:7] = lf.state.base_position_m, lf.state.base_quat_wxyz
    for name, q in zip(meta.joint_names, lf.state.joint_positions):
        d.qpos[m.jnt_qposadr[m.joint(name).id]] = q
    mujoco.mj_kinematics(m, d)
    tfs = lt.transforms(lf.log_time_ns, lf)
    assert {t["parent_frame_id"] for t in tfs} == {"world"}
    assert len(tfs) == m.nbody - 1  # every body but MuJoCo's world
    for t in tfs:
        p = np.array([t["translation"][k] for k in "xyz"])
        assert np.linalg.norm(p - d.body(t["child_frame_id"]).xpos) < 1e-5, t["child_frame_id"]
