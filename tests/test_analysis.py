"""Per-frame analysis and `ecmp-viz analyze` (issue 6), against independent constructions."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import foot, frame
from scipy.optimize import linprog
from synthetic import synthetic_meta, synthetic_tick

from ecmp_viz import cli
from ecmp_viz.analysis.frame_analysis import (
    ControllerInfo,
    FrameInput,
    analyze_frame,
)
from ecmp_viz.analysis.summary import Series, push_events
from ecmp_viz.geometry.wrench import build_wrench_polyhedron
from ecmp_viz.pipeline.analyze import analyze_log, read_analysis_mcap
from loaders.writer import LogWriter


def wrenches_for(fr, e_xy):
    """Contact wrenches realising e_xy at the frame's (e_z, τ_c), from an LP (None if infeasible)."""
    P = build_wrench_polyhedron(fr, None)
    A_eq = np.vstack([P.C, P.E])
    b_eq = np.concatenate([P.d, np.asarray(e_xy) - P.e0])
    r = linprog(np.zeros(P.n), A_ub=P.A, b_ub=P.b, A_eq=A_eq, b_eq=b_eq, bounds=(None, None))
    if r.status != 0:
        return None
    return tuple(r.x[s] for s in P.slices)


def test_realised_ecmp_and_torque_from_measured_wrenches(double_support):
    fr = double_support.replace(e_z=-0.1, tau_c=np.array([4.0, -3.0, 1.0]))
    target = np.array([0.03, -0.05])
    w = wrenches_for(fr, target)
    assert w is not None
    res = analyze_frame(FrameInput(t_ns=0, frame=fr, wrenches=w))
    np.testing.assert_allclose(res.e_real, [*target, -0.1], atol=1e-9)
    np.testing.assert_allclose(res.tau_real, [4.0, -3.0, 1.0], atol=1e-7)
    assert res.in_feasible is True and res.feasible_distance < 0


def test_realised_ecmp_from_com_acceleration(single_support):
    acc = np.array([0.5, -0.2, 1.0])
    res = analyze_frame(FrameInput(t_ns=0, frame=single_support, com_acc=acc))
    expect = single_support.com - single_support.b**2 * (acc - np.array([0, 0, -9.81]))  # eq. 17
    np.testing.assert_allclose(res.e_real, expect, atol=1e-12)
    assert res.tau_real is None


def test_tilting_wrench_is_outside_the_feasible_set(single_support):
    c = single_support.contacts[0]
    fz = 700.0
    # CoP 5 cm beyond the toe: τ_y = −p_x f_z with p_x = 0.145 (eq. 4).
    w = np.array([0.0, 0.0, fz, 0.0, -0.145 * fz, 0.0])
    res = analyze_frame(FrameInput(t_ns=0, frame=single_support, wrenches=(w,)))
    assert res.in_feasible is False and res.feasible_distance > 0.01
    assert c.name == "left"


def test_limiting_constraint_cop_when_the_nominal_ecmp_leaves_the_foot(single_support):
    fr = single_support.replace(
        dcm=np.array([0.08, 0.09, 0.9]), dcm_desired=np.array([0.01, 0.09, 0.9])
    )
    res = analyze_frame(FrameInput(t_ns=0, frame=fr))
    # e_nom = e^d + (1 + b k) Δξ with e^d = ξ^d − (0, 0, Δz), k = 4 (eq. 63)
    expect = np.array([0.01, 0.09]) + (1 + fr.b * 4.0) * np.array([0.07, 0.0])
    np.testing.assert_allclose(res.probe, expect, atol=1e-12)
    assert res.limiting == "cop" and res.limiting_distance > 0


def test_limiting_constraint_friction_on_the_roller_board():
    cb = (-0.05, 0.05, -0.0475, 0.0475)
    feet = [
        foot("l", (0, 0.1, 0), mu=0.09, cop_bounds=cb),
        foot("r", (0, -0.1, 0), mu=0.09, cop_bounds=cb),
    ]
    fr = frame(feet, dcm=np.array([0.0, 0.05, 0.9]), dcm_desired=np.array([0.0, 0.0, 0.9]))
    ctl = ControllerInfo(e_nom_xy=np.array([0.0, 0.09]), e_z_cmd=0.0, tau_c_cmd=np.zeros(3))
    res = analyze_frame(FrameInput(t_ns=0, frame=fr, controller=ctl))
    assert res.limiting == "friction"  # 0.09 > μ~ x_z = 0.057, but well inside the CoP hull
    assert res.ankle is not None and len(res.ankle) >= 3


def test_flight_frame_gives_empty_sets_and_no_crash(single_support):
    fr = single_support.replace(contacts=())
    res = analyze_frame(FrameInput(t_ns=5, frame=fr, com_acc=np.array([0, 0, -9.81])))
    assert res.phase == "flight" and len(res.feasible) == 0 and res.limiting is None


def test_estimated_push_from_the_momentum_balance():
    """A 0.1 s, 200 N push along +y, seen only through CoM motion and contact forces."""
    t = np.arange(0, 1.0, 1e-3)
    m = 79.2
    f_ext = np.zeros((len(t), 3))
    f_ext[(t >= 0.3) & (t < 0.4), 1] = 200.0
    fc = np.tile([0.0, 0.0, m * 9.81], (len(t), 1)) + np.column_stack([-20 * t, 0 * t, 0 * t])
    acc = (fc + f_ext + m * np.array([0, 0, -9.81])) / m
    vel = np.cumsum(acc, axis=0) * 1e-3
    s = Series(
        t_ns=(t * 1e9).astype(np.int64),
        com=np.zeros((len(t), 3)),
        com_vel=vel,
        dcm_error=np.zeros(len(t)),
        e_z=np.zeros(len(t)),
        tau_c=np.zeros((len(t), 3)),
        mass=m,
        contact_force=fc,
    )
    ev = push_events(s)
    assert len(ev) == 1 and ev[0].source == "estimated"
    assert ev[0].impulse_Ns == pytest.approx(20.0, rel=0.05)
    assert ev[0].direction_deg == pytest.approx(90.0, abs=2.0)
    assert ev[0].t_start_s == pytest.approx(0.3, abs=0.005)


def _synthetic_log(path, n=800):
    ticks = [synthetic_tick(i) for i in range(n)]
    with LogWriter(path, synthetic_meta()) as w:
        for i, tk in enumerate(ticks):
            w.write_tick(i * 1_000_000, **tk)
    return ticks


def test_analyze_log_end_to_end(tmp_path):
    log = tmp_path / "run.mcap"
    ticks = _synthetic_log(log)
    s = analyze_log(log, tmp_path / "out", rate_hz=50.0, workers=2)
    for k in (
        "frames",
        "duration_s",
        "fell",
        "max_dcm_error_m",
        "final_dcm_error_m",
        "min_e_z_m",
        "max_tau_c_Nm",
        "time_outside_feasible_s",
        "limiting_constraint",
        "phases",
        "warnings",
    ):
        assert k in s
    assert s["frames"] == 800 and s["analysed_frames"] == 40
    # The logged push, integrated independently from the generator's records.
    f = np.array(
        [tk["disturbance"]["force_N"] if tk.get("disturbance") else [0, 0, 0] for tk in ticks]
    )
    imp = np.trapezoid(f[:, :2], dx=1e-3, axis=0)
    (p,) = s["pushes"]
    assert p["impulse_Ns"] == pytest.approx(np.linalg.norm(imp), rel=0.02)
    recs = read_analysis_mcap(tmp_path / "out" / "analysis.mcap")
    assert (
        len(recs) == 40 and recs[0]["feasible"] and set(recs[0]["per_kind"]) >= {"cop", "friction"}
    )
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["frames"] == 800
    assert "<svg" in (tmp_path / "out" / "report.html").read_text()


def test_analyze_cli_bad_inputs(tmp_path, capsys):
    (tmp_path / "empty.mcap").write_bytes(b"")
    (tmp_path / "text.mcap").write_text("hello, not mcap")
    for name in ("empty.mcap", "text.mcap", "missing.mcap"):
        rc = cli.main(["analyze", str(tmp_path / name), "--out", str(tmp_path / "o")])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and name in err[0]


def test_analyze_truncated_log_keeps_the_frames_before_the_cut(tmp_path, capsys):
    log = tmp_path / "run.mcap"
    _synthetic_log(log, n=1500)
    data = log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    rc = cli.main(["analyze", str(cut), "--out", str(tmp_path / "o"), "--rate", "20"])
    out, err = capsys.readouterr()
    assert rc == 0
    s = json.loads(out)
    assert 0 < s["frames"] < 1500
    assert "warning" in err and "cut.mcap" in err


def test_reduced_cop_bounds_survive_the_log(tmp_path):
    """Schema 1.1: a foot's reduced CoP area (exp. #2) reaches the analysed frame."""
    import dataclasses

    from ecmp_viz.scenario import frame_from_dict
    from loaders.reader import LogReader

    meta = synthetic_meta()
    cb = (-0.05, 0.05, -0.0475, 0.0475)
    feet = tuple(
        dataclasses.replace(c, cop_bounds_m=cb) if c.type == "surface" else c for c in meta.contacts
    )
    meta = dataclasses.replace(meta, contacts=feet)
    with LogWriter(tmp_path / "rb.mcap", meta) as w:
        for i in range(3):
            w.write_tick(i * 1_000_000, **synthetic_tick(i))
    with LogReader(tmp_path / "rb.mcap") as log:
        fr = frame_from_dict(log.scenario_dict(1))
    surf = [c for c in fr.contacts if c.kind == "surface"]
    assert surf and all(c.cop_box == cb for c in surf)


def test_analyze_cli_on_a_directory_runs_the_batch(tmp_path, capsys):
    logs = tmp_path / "logs"
    logs.mkdir()
    for k in range(2):
        _synthetic_log(logs / f"run{k}.mcap", n=300)
    (logs / "broken.mcap").write_bytes(b"\x89MCAP0\r\n garbage")
    rc = cli.main(
        ["analyze", str(logs), "--out", str(tmp_path / "res"), "--rate", "20", "--workers", "1"]
    )
    assert rc == 0
    import csv

    rows = list(csv.DictReader((tmp_path / "res" / "summary.csv").open()))
    assert sorted(r["status"] for r in rows) == ["error", "ok", "ok"]
    assert (tmp_path / "res" / "index.html").exists()
    assert json.loads((tmp_path / "res" / "run0" / "summary.json").read_text())["frames"] == 300


def test_nan_frames_are_skipped_and_counted(tmp_path):
    ticks = [synthetic_tick(i) for i in range(400)]
    bad = {50, 51, 300}
    for i in bad:
        ticks[i]["centroidal"] = dict(ticks[i]["centroidal"], com_m=[float("nan"), 0.0, 0.9])
    with LogWriter(tmp_path / "nan.mcap", synthetic_meta()) as w:
        for i, tk in enumerate(ticks):
            w.write_tick(i * 1_000_000, **tk)
    s = analyze_log(tmp_path / "nan.mcap", tmp_path / "out", rate_hz=None, workers=1)
    assert s["skipped_frames"] == len(bad)
    assert s["analysed_frames"] == 400 - len(bad)
    assert any("3 frame(s) with NaN" in w for w in s["warnings"])


def test_nan_frames_on_two_workers_equal_one_process(tmp_path):
    """The workers start before the series finds the NaN frames: their tasks are then
    replaced by those of the finite frames, and the records are those of one process."""
    ticks = [synthetic_tick(i) for i in range(400)]
    for i in (50, 51, 300):
        ticks[i]["centroidal"] = dict(ticks[i]["centroidal"], com_m=[float("nan"), 0.0, 0.9])
    with LogWriter(tmp_path / "nan.mcap", synthetic_meta()) as w:
        for i, tk in enumerate(ticks):
            w.write_tick(i * 1_000_000, **tk)
    recs = {}
    for workers in (1, 2):
        s = analyze_log(
            tmp_path / "nan.mcap", tmp_path / f"o{workers}", rate_hz=None, workers=workers
        )
        assert s["skipped_frames"] == 3 and s["analysed_frames"] == 397
        recs[workers] = read_analysis_mcap(tmp_path / f"o{workers}" / "analysis.mcap")
    ts = [r["t_ns"] for r in recs[2]]
    assert ts == [r["t_ns"] for r in recs[1]] and 50_000_000 not in ts
    assert [r["per_kind"] is None for r in recs[2]] == [r["per_kind"] is None for r in recs[1]]
    for a, b in zip(recs[1], recs[2]):
        assert a["limiting"] == b["limiting"] and a["phase"] == b["phase"]
        for k in ("feasible", "recovering"):
            assert (a[k] is None) == (b[k] is None)
            if a[k]:
                assert np.abs(np.array(a[k]) - np.array(b[k])).max() <= 1e-7
