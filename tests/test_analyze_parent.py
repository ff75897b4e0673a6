"""`analyze_log`'s parent process (issue 17 goal 1): its faster series, Foxglove scene
and report plots give exactly what the plain constructions give.

The references here are the straightforward forms (one point, one edge, one row at a
time; matplotlib's own ``savefig``): the outputs of ``analyze_log`` with them swapped in
must be identical (analysis.mcap's decoded messages, summary.json, report.html).
"""

from __future__ import annotations

import io
import json
import re
import warnings
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import pytest
from mcap.reader import make_reader
from synthetic import synthetic_meta, synthetic_tick

import loaders.foxglove as fox
import loaders.foxglove_scene as scene
from ecmp_viz.analysis import report_plots
from ecmp_viz.pipeline import analyze
from ecmp_viz.scenario import scenario_from_dict
from ecmp_viz.spatial import quat_wxyz_from_matrix
from loaders.errors import LoaderError, LogWarning
from loaders.reader import LogReader
from loaders.writer import LogWriter

DEMO = Path(__file__).resolve().parents[1] / "assets" / "demo"

# ------------------------------------------------------------------ the plain constructions


def ref_points(points: Any) -> list[dict[str, float]]:
    return [scene.xyz(p) for p in points]


def ref_quat_xyzw(R: np.ndarray) -> dict[str, float]:
    w, x, y, z = quat_wxyz_from_matrix(R)
    return {k: round(float(v), scene.QUAT_DECIMALS) for k, v in zip("xyzw", (x, y, z, w))}


def ref_polygon_outline(poly: np.ndarray, z: float, rgb: Any, dashed: bool = False) -> dict:
    p = scene._lifted(poly, z)
    closed = np.vstack([p, p[:1]])
    if not dashed:
        return scene._line(closed, rgb)
    segs = []
    for a, b in zip(closed[:-1], closed[1:]):
        n = max(1, int(np.linalg.norm(b - a) / 0.02))
        for i in range(n):
            segs += [a + (b - a) * i / n, a + (b - a) * (i + 0.6) / n]
    return scene._line(segs, rgb, kind=2)


def ref_transforms(self: fox.LinkTransforms, t_ns: int, lf: Any) -> list[dict[str, Any]]:
    import pinocchio as pin

    st, r = lf.state, self.robot
    q = r.configuration(
        st.base_position_m, st.base_quat_wxyz, st.joint_positions[self._joint_index]
    )
    pin.framesForwardKinematics(r.model, r.data, q)
    out = []
    for parent, child in self.edges:
        M = r.data.oMf[self._fid[child]]
        if parent != scene.WORLD:
            M = r.data.oMf[self._fid[parent]].actInv(M)
        out.append(
            {
                "timestamp": scene.stamp(t_ns),
                "parent_frame_id": parent,
                "child_frame_id": child,
                "translation": scene.xyz(M.translation),
                "rotation": ref_quat_xyzw(M.rotation),
            }
        )
    return out


def ref_write(self: fox.AnalysisFoxglove, record: Any) -> None:
    """The scene of every record with its geometry frame built (the cones need one)."""
    t = int(record["t_ns"])
    i = int(np.searchsorted(self._times, t))
    if i >= len(self._times) or self._times[i] != t:
        return
    try:
        lf = self._log.frame(i)
    except LoaderError:
        return
    try:
        geom = scenario_from_dict(lf.scenario_dict(self._log.meta), "foxglove").frame
    except Exception:  # noqa: BLE001 - as the writer: no geometry, no cones
        geom = None
    self.channels.write_frame(lf, record, geom)


def ref_svg_of(fig: Any, salt: str) -> str:
    buf = io.StringIO()
    with matplotlib.rc_context({**report_plots._RC, "svg.hashsalt": salt}):
        fig.savefig(buf, format="svg", metadata={"Date": None})
    text = buf.getvalue()
    return re.sub(r"<metadata>.*?</metadata>\s*", "", text[text.index("<svg") :], flags=re.S)


def plain(monkeypatch: pytest.MonkeyPatch) -> None:
    """Swap the plain constructions in for the fast ones."""
    for mod in (scene, fox):
        monkeypatch.setattr(mod, "points_xyz", ref_points)
        monkeypatch.setattr(mod, "quat_xyzw", ref_quat_xyzw)
    monkeypatch.setattr(scene, "polygon_outline", ref_polygon_outline)
    monkeypatch.setattr(fox.LinkTransforms, "transforms", ref_transforms)
    monkeypatch.setattr(fox.AnalysisFoxglove, "write", ref_write)
    monkeypatch.setattr(report_plots, "svg_of", ref_svg_of)


def decoded(path: Path) -> tuple[list[tuple[Any, ...]], list[tuple[str, dict[str, str]]]]:
    with open(path, "rb") as f:
        r = make_reader(f)
        msgs = [
            (ch.topic, m.log_time, m.publish_time, m.sequence, json.loads(m.data))
            for _s, ch, m in r.iter_messages(log_time_order=True)
        ]
        meta = [(x.name, dict(x.metadata)) for x in r.iter_metadata()]
    return sorted(msgs, key=lambda x: (x[1], x[0], x[3])), meta


# ------------------------------------------------------------------ tests


def test_analyze_outputs_equal_those_of_the_plain_constructions(tmp_path, monkeypatch):
    """walk-push at every frame: single and double stance (cones and none), dashed ankle
    sets, the robot's links; every output identical with the plain constructions."""
    log = DEMO / "walk-push.mcap"
    fast = analyze.analyze_log(log, tmp_path / "fast", rate_hz=None, workers=1)
    with monkeypatch.context() as m:
        plain(m)
        slow = analyze.analyze_log(log, tmp_path / "plain", rate_hz=None, workers=1)
    assert fast == slow
    a, b = (
        decoded(tmp_path / "fast" / "analysis.mcap"),
        decoded(tmp_path / "plain" / "analysis.mcap"),
    )
    topics = {x[0] for x in a[0]}
    assert {"/tf", "/foxglove/sets", "/foxglove/cones", "/foxglove/markers"} <= topics
    assert any(x[0] == "/foxglove/cones" and x[4]["entities"] for x in a[0])  # single stance
    assert a == b
    for name in ("summary.json", "report.html"):
        assert (tmp_path / "fast" / name).read_bytes() == (tmp_path / "plain" / name).read_bytes()
    assert (tmp_path / "fast" / "report.html").read_text().count("<svg") >= 12


@pytest.mark.parametrize("seed", range(4))
def test_dashed_outline_and_points_equal_the_per_point_construction(seed):
    rng = np.random.default_rng(seed)
    k = int(rng.integers(3, 12))
    a = np.sort(rng.uniform(0, 2 * np.pi, k))
    poly = np.c_[np.cos(a), np.sin(a)] * rng.uniform(0.01, 0.4) + rng.normal(0, 0.2, 2)
    poly[0] = [-0.0, 1e-12]  # a negative zero and a tiny value survive as they are
    for dashed in (False, True):
        got = scene.polygon_outline(poly, float(rng.normal()), (10, 20, 30), dashed=dashed)
        want = ref_polygon_outline(poly, float(got["points"][0]["z"]), (10, 20, 30), dashed)
        assert json.dumps(got) == json.dumps(want)
    pts = rng.normal(0, 3, (50, 4))
    assert json.dumps(scene.points_xyz(pts)) == json.dumps(ref_points(pts))
    assert scene.points_xyz([]) == []
    for _ in range(20):
        q = rng.normal(size=4)
        R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        R *= np.sign(np.linalg.det(R))
        assert scene.quat_xyzw(R) == ref_quat_xyzw(R), q


def test_link_transforms_equal_the_per_edge_construction():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LogWarning)
        with LogReader(DEMO / "walk-push.mcap") as log:
            links, why = fox.LinkTransforms.for_log(log.meta, DEMO / "walk-push.mcap")
            assert links is not None, why
            for i in (0, 137, len(log) - 1):
                lf = log.frame(i)
                got = links.transforms(lf.log_time_ns, lf)
                assert json.dumps(got) == json.dumps(ref_transforms(links, lf.log_time_ns, lf))


def ref_row_sums(log: LogReader) -> dict[str, np.ndarray]:
    """The series' wrench sums, one row at a time (eq. 58's realised eCMP, τ_c about the
    CoM, the support centre)."""
    meta = log.meta
    b2m = (meta.delta_z_m / meta.gravity_mps2) / meta.mass_kg
    out: dict[str, list[Any]] = {k: [] for k in ("f", "tau", "e_real", "centre", "xi", "t")}
    for lf in log.iter_frames():
        if not lf.is_finite:
            continue
        x = lf.centroidal.com_m
        f, tau, ok = np.zeros(3), np.zeros(3), True
        act = [c for c in lf.contacts if c.active]
        for c in act:
            if c.wrench_N_Nm is None:
                ok = False
                break
            w = np.asarray(c.wrench_N_Nm, float)
            f += w[:3]
            tau += np.cross(w[:3], x - c.position_m) + w[3:6]
        out["f"].append(f if ok else np.full(3, np.nan))
        out["tau"].append(tau if ok else lf.centroidal.tau_c_Nm)
        out["e_real"].append(x - b2m * f if ok else np.full(3, np.nan))
        pos = [c.position_m for c in act]
        out["centre"].append(np.mean(pos, axis=0)[:2] if pos else np.full(2, np.nan))
        out["xi"].append(lf.centroidal.dcm_m[:2])
        out["t"].append((lf.log_time_ns - log.times_ns[0]) * 1e-9)
    return {k: np.array(v, float) for k, v in out.items()}


@pytest.mark.parametrize("controller", [True, False])
def test_series_sums_equal_the_row_by_row_reading(tmp_path, controller):
    """Rows with every wrench, a point contact without one (the logged τ_c, no e_real),
    flight (no support centre), NaN frames skipped: the same numbers bit for bit; without
    a controller the DCM error is taken about the support centre (SCHEMA.md)."""
    with LogWriter(tmp_path / "mix.mcap", synthetic_meta(with_controller=controller)) as w:
        for i in range(300):
            tk = synthetic_tick(i, with_controller=controller, hand=100 <= i < 150)
            if 200 <= i < 220:
                for c in tk["contacts"]:
                    c["active"] = False
            if i in (30, 250):
                tk["centroidal"] = dict(tk["centroidal"], com_m=[float("nan"), 0.0, 0.9])
            w.write_tick(i * 1_000_000, **tk)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LogWarning)
        with LogReader(tmp_path / "mix.mcap") as log:
            s, finite, skipped, _ = analyze._series(log, 1)
            ref = ref_row_sums(log)
    assert skipped == 2 and len(finite) == 298
    assert s.contact_force is None  # rows without a wrench: no Σ f series
    np.testing.assert_array_equal(s.tau_c, ref["tau"])
    np.testing.assert_array_equal(s.ecmp["e_real"], ref["e_real"][:, :2])
    np.testing.assert_array_equal(s.e_z, ref["e_real"][:, 2])
    assert np.isnan(s.e_z[99:149]).all() and np.isfinite(s.e_z[:99]).all()
    if not controller:
        want = analyze._support_reference_error(ref["xi"], ref["centre"], ref["t"])
        assert np.isnan(ref["centre"][199:219]).all()
        np.testing.assert_array_equal(s.dcm_error, want)


def test_support_centres_equal_the_per_row_mean():
    rng = np.random.default_rng(3)
    counts = [int(k) for k in rng.integers(0, 4, 200)]
    groups = [rng.normal(0, 1, (k, 3)) for k in counts]
    want = [g.mean(axis=0)[:2] if len(g) else np.full(2, np.nan) for g in groups]
    got = analyze._mean_positions(len(counts), counts, [p for g in groups for p in g])
    np.testing.assert_array_equal(got, np.array(want))
    assert analyze._mean_positions(0, [], []).shape == (0, 2)


def test_svg_of_draws_what_savefig_draws():
    t = np.linspace(0.0, 2.0, 3000)
    fig = report_plots.line_figure("τ_c <x> & y", t, {"a": np.sin(t), "b": None}, "N·m")
    ref = report_plots.line_figure("τ_c <x> & y", t, {"a": np.sin(t), "b": None}, "N·m")
    assert fig is not None and ref is not None
    assert report_plots.svg_of(fig, "s") == ref_svg_of(ref, "s")


_SCHEMA_ORDER = """
import sys, warnings
from loaders.foxglove import FoxgloveChannels
from loaders.reader import LogReader
class Rec:
    def __init__(self): self.n, self.out = 0, []
    def register_schema(self, name, *a): self.n += 1; self.out.append(name); return self.n
    def register_channel(self, topic, *a): self.n += 1; self.out.append(topic); return self.n
warnings.simplefilter("ignore")
with LogReader(sys.argv[1]) as log:
    r = Rec()
    FoxgloveChannels(r, log.meta, sys.argv[1], analysis=True)
print(r.out)
"""


def test_foxglove_schema_ids_do_not_depend_on_string_hashing():
    """analysis.mcap is the same file from run to run: its schemas are registered in a
    fixed order (not a set's, which changes with PYTHONHASHSEED)."""
    import os
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    outs = set()
    for seed in ("1", "2", "3"):
        env = {**os.environ, "PYTHONHASHSEED": seed, "PYTHONPATH": str(root)}
        cmd = [sys.executable, "-c", _SCHEMA_ORDER, str(DEMO / "walk-push.mcap")]
        outs.add(subprocess.run(cmd, check=True, capture_output=True, text=True, env=env).stdout)
    assert len(outs) == 1, outs
    assert "foxglove.FrameTransforms" in outs.pop()
