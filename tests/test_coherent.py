"""The coherent path (replayed walks, geometry/coherent.py) against frame-by-frame sets.

Every set of every frame is computed twice: by a :class:`CoherentProjector` fed the
frames in order (replaying the previous frame's bases under its certificate) and
from scratch (the shadow walk or its fallback chain, as before). They must agree
to the engine's tolerance, 1e-7 m Hausdorff (the shadow walk vs the reference
expansion, README), with the same limiting constraint and capture margins; and
each test checks that the replay really answered most sets (else it compares
the walk with itself).
"""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ecmp_viz.analysis.frame_analysis import analyze_frame
from ecmp_viz.geometry.coherent import CoherentProjector
from ecmp_viz.geometry.polygon import hausdorff
from ecmp_viz.geometry.sets import compute_sets
from ecmp_viz.pipeline.analyze import frame_input
from loaders.reader import LogReader
from tests.conftest import foot, frame, hand

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "assets" / "demo"
TOL_M = 1e-7


def _same_polygon(a: np.ndarray | None, b: np.ndarray | None, what: str) -> None:
    if a is None or b is None:
        assert a is None and b is None, what
        return
    if len(a) == 0 or len(b) == 0:
        assert len(a) == len(b) == 0, what
        return
    assert hausdorff(a, b) <= TOL_M, what


def _compare(old, new, where: str) -> None:
    for k in old.per_kind:
        _same_polygon(old.per_kind[k], new.per_kind[k], f"{where}: {k}")
    for k in ("feasible", "ankle", "recovering"):
        _same_polygon(getattr(old, k), getattr(new, k), f"{where}: {k}")
    assert old.limiting == new.limiting, where
    if old.limiting_info.contact != new.limiting_info.contact:
        assert _tie(old.limiting_info.active), (where, old.limiting_info.active)
    for k in ("capture_margin_ankle", "capture_margin_modulated", "limiting_distance"):
        a, b = getattr(old, k), getattr(new, k)
        assert (a is None) == (b is None), f"{where}: {k}"
        if a is not None:
            assert abs(a - b) <= TOL_M, f"{where}: {k}"
    assert old.phase == new.phase and old.in_feasible == new.in_feasible


def _tie(active) -> bool:  # noqa: ANN001
    """The two heaviest contacts of the limiting family carry shares within 10 %.

    There the limiting contact is decided by the interior-point LP's last digits: a
    1e-15 change of the probe direction moves a 49/49 double-stance split to 51/47
    (measured on balance-push-ankle at 0.64 s, with the frame-by-frame path alone).
    """
    if len(active) < 2:
        return False
    (k0, _c0, w0), (k1, _c1, w1) = active[0], active[1]
    return k0 == k1 and w1 >= 0.9 * w0


def _inputs(path: Path, start: int, n: int) -> list:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with LogReader(path) as log:
            stop = min(len(log), start + n)
            return [
                frame_input(log.frame(i), log.meta, str(path), None) for i in range(start, stop)
            ]


@pytest.mark.parametrize(
    "name, start, share",
    [
        ("balance-push.mcap", 55, 0.5),  # during the push: hip and height strategies
        ("walk-push.mcap", 30, 0.5),  # single/double support switches
        # a point contact (the hand on the bar); the realisable-wrench law's e_z / τ_c move
        # between these 10 ms frames during the hip phase: about a quarter of the sets
        # replay (23 % with the bar at (0.3, −0.4, 1.1) m, 36 % at (0.3, −0.6, 1.1) m)
        ("multi-contact.mcap", 55, 0.2),
        ("roller-board-ankle.mcap", 60, 0.15),  # μ = 0.09, falling: sets change fast
    ],
)
def test_demo_logs_coherent_equals_frame_by_frame(name, start, share):
    inputs = _inputs(DEMO / name, start, 40)
    proj = CoherentProjector()
    for inp in inputs:
        new = analyze_frame(inp, projector=proj)
        old = analyze_frame(inp)
        _compare(old, new, f"{name} t={inp.t_ns}")
    s = proj.stats
    assert s.total >= 5 * len(inputs)
    # these logs are at 50-100 Hz (10-20 ms between frames): still many sets replay
    assert s.replayed >= share * s.total, s


@pytest.fixture(scope="module")
def khz_log(tmp_path_factory) -> Path:
    """0.4 s of balance-push at 1 kHz, the push (from 0.6 s) moved to 0.1 s."""
    out = tmp_path_factory.mktemp("khz") / "bp.mcap"
    cmd = [sys.executable, "-m", "ecmp_viz.cli", "simulate", "balance-push", "--duration", "0.4"]
    cmd += ["--push", "102.7,180,0.5,0.1", "--out", str(out)]
    subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
    return out


def test_1khz_log_coherent_equals_frame_by_frame(khz_log):
    inputs = _inputs(khz_log, 100, 120)
    proj = CoherentProjector()
    for inp in inputs:
        _compare(analyze_frame(inp), analyze_frame(inp, projector=proj), f"t={inp.t_ns}")
    s = proj.stats
    assert s.replayed >= 0.8 * s.total, s


def test_box_clipped_sets_replay_and_equal_the_walk(khz_log):
    """A set reaching the ±10 m clip box (the CoP set of double stance alone) replays:
    its box edges are certified by the box, not by duals (degenerate at its corners),
    and every polygon and unbounded flag is the walk's."""
    from ecmp_viz.geometry.sets import project_kinds

    inputs = _inputs(khz_log, 100, 120)
    proj = CoherentProjector()
    clipped = 0
    for inp in inputs:
        for kind in ("cop", "friction"):
            new = project_kinds(inp.frame, (kind,), projector=proj, slot=kind)
            old = project_kinds(inp.frame, (kind,))
            _same_polygon(old.vertices, new.vertices, f"t={inp.t_ns} {kind}")
            assert new.unbounded == old.unbounded
            clipped += old.unbounded
    s = proj.stats
    assert clipped >= len(inputs)  # the test is about clipped sets
    assert s.replayed >= 0.9 * s.total, s


def test_a_box_edge_of_a_larger_box_is_refused(khz_log):
    """The memo of a box-clipped polygon replayed with a smaller box: its corners are
    outside the new box (primal check), so the walk answers, and gives the new box."""
    from ecmp_viz.geometry.sets import project_kinds

    a = _inputs(khz_log, 100, 1)[0].frame
    proj = CoherentProjector()
    first = project_kinds(a, ("cop",), projector=proj, slot="c")
    assert first.unbounded
    walked = proj.stats.walked
    new = project_kinds(a, ("cop",), box=2.0, projector=proj, slot="c")
    assert proj.stats.walked == walked + 1
    _same_polygon(project_kinds(a, ("cop",), box=2.0).vertices, new.vertices, "box 2 m")
    assert np.abs(new.vertices - a.com[:2]).max() <= 2.0 + 1e-9


def test_reused_highs_gives_the_limiting_of_a_new_instance(khz_log):
    """The limiting LP on the sequence's HiGHS (``clearSolver`` between frames) gives the
    same shares, bit for bit, as a new instance per frame."""
    from ecmp_viz.analysis.limiting import limiting_constraint

    proj = CoherentProjector()
    n = 0
    for inp in _inputs(khz_log, 100, 60):
        probe = inp.frame.com[:2] + np.array([0.3, -0.05])  # outside: rows active
        a = limiting_constraint(inp.frame, probe)
        b = limiting_constraint(inp.frame, probe, highs=proj.limiting_highs())
        assert (a.constraint, a.contact, a.active) == (b.constraint, b.contact, b.active)
        n += a.constraint is not None
    assert n >= 50


def _double(com, e_z, tau, yaw, tilt):
    return frame(
        [
            foot("left", (0.0, 0.1, 0.0), (0.0, tilt, yaw)),
            foot("right", (0.0, -0.1, 0.0)),
        ],
        com=com,
        e_z=e_z,
        tau_c=tau,
        dcm=np.array([com[0] + 0.02, com[1], com[2]]),
        dcm_desired=np.array([0.0, 0.0, com[2]]),
    )


steps = st.lists(
    st.tuples(
        st.floats(-1.0, 1.0),  # CoM x step [mm]
        st.floats(-1.0, 1.0),  # CoM y step [mm]
        st.floats(-5.0, 5.0),  # e_z step [mm]
        st.floats(-1.0, 1.0),  # τ_c x, y steps [N·m]
        st.booleans(),  # a jump (a new pose: the memo must not be trusted)
    ),
    min_size=5,
    max_size=25,
)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    steps=steps,
    tilt=st.sampled_from([0.0, 0.21]),
    hand_on=st.booleans(),
    yaw=st.floats(-0.3, 0.3),
)
def test_random_sequences_coherent_equals_frame_by_frame(steps, tilt, hand_on, yaw):
    com = np.array([0.0, 0.0, 0.9])
    e_z, tau = -0.02, np.zeros(3)
    proj = CoherentProjector()
    for dx, dy, dz, dt, jump in steps:
        if jump:
            com = np.array([0.04 * dx, 0.05 * dy, 0.9])
            tau = np.array([8.0 * dt, -8.0 * dt, 0.0])
        com = com + np.array([dx, dy, 0.0]) * 1e-3
        e_z += dz * 1e-3
        tau = tau + np.array([dt, -dt, 0.0])
        fr = _double(com, e_z, tau, yaw, tilt)
        if hand_on:
            fr = fr.replace(contacts=fr.contacts + (hand(),))
        new = compute_sets(fr, projector=proj, slot="s")
        old = compute_sets(fr)
        assert new.unknown == old.unknown
        for k, p in old.polygons.items():
            _same_polygon(p, new.polygons[k], k)
            assert new.unbounded[k] == old.unbounded[k], k


def test_a_memo_of_another_pose_is_refused():
    """Bases of a very different frame fail the certificate: the walk answers."""
    proj = CoherentProjector()
    a = _double(np.array([0.0, 0.0, 0.9]), 0.0, np.zeros(3), 0.0, 0.0)
    b = _double(np.array([0.05, 0.05, 0.9]), -0.3, np.array([20.0, -15.0, 3.0]), 0.3, 0.21)
    compute_sets(a, projector=proj, slot="s")
    walked = proj.stats.walked
    new = compute_sets(b, projector=proj, slot="s")
    old = compute_sets(b)
    assert proj.stats.walked > walked  # some certificates failed (and were not trusted)
    for k, p in old.polygons.items():
        _same_polygon(p, new.polygons[k], k)


def _close(a, b, where: str) -> None:  # noqa: ANN001
    """JSON values equal, numbers within TOL_M (polygons vertex by vertex, any start)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            _close(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list) and a and isinstance(a[0], list) and len(a[0]) == 2:
        _same_polygon(np.array(a, float), np.array(b, float), where)
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert abs(a - b) <= TOL_M, (where, a, b)
    else:
        assert a == b, (where, a, b)


def test_analyze_log_coherent_equals_frame_by_frame(tmp_path):
    """The whole ``analyze``: summary.json and every analysis.mcap record."""
    import json

    from ecmp_viz.pipeline.analyze import analyze_log, read_analysis_mcap

    log = DEMO / "balance-push-ankle.mcap"
    outs = {}
    for coherent in (False, True):
        out = tmp_path / str(coherent)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            analyze_log(log, out, rate_hz=50, workers=1, coherent=coherent)
        outs[coherent] = (
            json.loads((out / "summary.json").read_text()),
            read_analysis_mcap(out / "analysis.mcap"),
        )
    (s0, r0), (s1, r1) = outs[False], outs[True]
    _close(s0, s1, "summary")
    assert len(r0) == len(r1) > 150
    flips = 0
    for i, (a, b) in enumerate(zip(r0, r1)):
        if a["limiting"]["contact"] != b["limiting"]["contact"]:
            flips += 1  # a double-stance tie (see _tie); the family must agree
            assert a["limiting"]["constraint"] == b["limiting"]["constraint"]
            b = {**b, "limiting": {**b["limiting"], "contact": a["limiting"]["contact"]}}
        _close(a, b, f"record {i}")
    assert flips <= 0.02 * len(r0), flips


def test_per_kind_sets_above_100hz_are_those_of_the_viewer_on_demand(khz_log, tmp_path):
    """At every frame of a 1 kHz log the per-constraint sets are computed once per 10 ms
    of log time; the other records say where (``per_kind_section``) and the viewer
    computes them there: the polygons of ``analyze_frame`` with every set."""
    from ecmp_viz.pipeline.analyze import analyze_log, read_analysis_mcap
    from server.analysis_source import frames_with_analysis

    out = tmp_path / "a"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        analyze_log(khz_log, out, rate_hz=None, workers=1)
        recs = read_analysis_mcap(out / "analysis.mcap")
        with LogReader(khz_log) as log:
            t = np.asarray(log.times_ns)
        loaded = frames_with_analysis(khz_log, out / "analysis.mcap")
    assert len(recs) == len(t)
    bins = (np.array([r["t_ns"] for r in recs]) - t[0]) // 10_000_000
    first = np.concatenate([[True], bins[1:] != bins[:-1]])
    assert [r["per_kind"] is not None for r in recs] == first.tolist()
    assert first.sum() == len(np.unique(bins)) and (~first).sum() >= 0.85 * len(recs)
    inputs = {inp.t_ns: inp for inp in _inputs(khz_log, 0, len(t))}
    checked = 0
    for k in range(3, len(recs), 37):
        pf = loaded.frames[k]
        full = analyze_frame(inputs[recs[k]["t_ns"]])
        s = pf.sets
        assert s is not None
        if recs[k]["per_kind"] is None:
            s = s.extra["complete"]()
            checked += 1
        for kind, poly in full.per_kind.items():
            _same_polygon(poly, s.polygons[kind], f"k={k} {kind}")
        _same_polygon(full.feasible, s.polygons["feasible"], f"k={k} feasible")
    assert checked >= 8
    from server.playback import SetsCache

    cache = SetsCache(loaded.frames)  # the viewer's path: completed once, then cached
    k = next(i for i, r in enumerate(recs) if r["per_kind"] is None)
    got, _dt = cache.get(k)
    assert set(got.polygons) >= {"cop", "friction", "torsion_upper", "torsion_lower"}
    assert cache.get(k) == (got, 0.0) and cache.status(k) == "ok"


def test_pipelined_analyze_log_equals_frame_by_frame(khz_log, tmp_path):
    """``analyze_log`` on 2 workers at every frame of a 1 kHz log — the workers started
    before the series is read, records streamed to analysis.mcap as the tasks return —
    against the frame-by-frame path in one process (every set of every frame)."""
    import json

    from ecmp_viz.pipeline.analyze import analyze_log, read_analysis_mcap, recorded_log_source

    outs = {}
    for coherent, workers in ((False, 1), (True, 2)):
        out = tmp_path / f"{coherent}{workers}"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            analyze_log(khz_log, out, rate_hz=None, workers=workers, coherent=coherent)
        assert sorted(p.name for p in out.iterdir()) == [
            "analysis.mcap",
            "report.html",
            "summary.json",
        ]
        assert recorded_log_source(out / "analysis.mcap") == str(khz_log)  # metadata last
        outs[coherent] = (
            json.loads((out / "summary.json").read_text()),
            read_analysis_mcap(out / "analysis.mcap"),
        )
    (s0, r0), (s1, r1) = outs[False], outs[True]
    _close({**s0, "set_rate_hz": 0}, {**s1, "set_rate_hz": 0}, "summary")
    assert len(r0) == len(r1) == s0["analysed_frames"] > 350
    assert [r["t_ns"] for r in r0] == sorted(r["t_ns"] for r in r1)
    with_kinds = 0
    for i, (a, b) in enumerate(zip(r0, r1)):
        if b["per_kind"] is None:  # above 100 Hz: the viewer computes them on demand
            a = {**a, "per_kind": None}
        else:
            with_kinds += 1
        if a["limiting"]["contact"] != b["limiting"]["contact"]:
            assert a["limiting"]["constraint"] == b["limiting"]["constraint"]
            b = {**b, "limiting": {**b["limiting"], "contact": a["limiting"]["contact"]}}
        _close(a, b, f"record {i}")
    assert 30 <= with_kinds <= 50
