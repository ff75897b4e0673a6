"""The paper's experiments #1, #2, #4 under the recovery law (eqs. 63–74), logged to MCAP.

Each default push must be recovered with all strategies and not with ``ankle``
(roller board: not with ``ankle,hip`` either). Runs are shortened to what the
outcome needs: a recovered run until the DCM error has settled under 1 cm, a
failing run until the DCM error has clearly diverged (> 15 cm) or the robot
fell. Every run writes an MCAP log that ``loaders`` reads and analyses.
"""

from __future__ import annotations

import functools
import json
from dataclasses import replace

import numpy as np
import pytest

from ecmp_viz.pipeline.analyze import analyze_log, read_analysis_mcap
from ecmp_viz.pipeline.sim_log import write_log
from ecmp_viz.sim.metrics import outcome
from ecmp_viz.sim.runner import Simulation, scenario
from ecmp_viz.wbc.qp import Strategies
from loaders.reader import LogReader

#: (scenario, seconds for the recovered run, seconds for the failing run(s), failing strategies)
CASES = {
    "balance-push": (2.6, 1.8, ("ankle",)),
    # ankle only: the WBC no longer trades the commanded horizontal force for a strict
    # torque (the old reordering), so the feet and hand hold the DCM error at ~11 cm for
    # ~1 s before it diverges (> 15 cm from ~2.0 s)
    "multi-contact": (2.0, 2.5, ("ankle",)),
    "roller-board": (2.7, 2.2, ("ankle", "ankle,hip")),
}


@functools.lru_cache(maxsize=8)
def _run(name: str, strategies: str, seconds: float):
    """One run per (scenario, strategies, seconds) in this module (tests only read it)."""
    cfg = replace(scenario(name), strategies=Strategies.parse(strategies))
    return Simulation(cfg).run(seconds)


@pytest.mark.parametrize("name", sorted(CASES))
def test_default_push_needs_the_whole_body_strategies(name, tmp_path):
    seconds_ok, seconds_fail, failing = CASES[name]
    rec = _run(name, "all", seconds_ok)
    out = outcome(rec)
    # the "recovered": nothing but feet/hand touches, slip < 5 mm, tilt < 2°,
    # DCM error back under 1 cm within 3 s of the push end
    assert not out.fell and out.max_slip_m < 5e-3 and out.max_tilt_rad < np.radians(2.0), out
    assert out.final_dcm_error_m < 0.01 and out.settle_time_s is not None, out
    assert out.recovered, out
    assert out.max_dcm_error_m > 0.05  # the push did something
    assert np.any(rec["phase"] == 2), "the hip/height phase of eq. (74) was never entered"
    # the log is readable and analysable
    path = tmp_path / f"{name}.mcap"
    frames = write_log(rec, path, stride=5)
    with LogReader(path) as log:
        assert len(log) == frames == len(range(0, len(rec["time_ns"]), 5))
        f = log.frame(len(log) // 2)
        assert f.controller is not None and f.controller.phase in (
            "nominal",
            "ankle_saturated",
            "hip_height",
        )
        assert log.meta.tags["scenario"] == name
    summary = analyze_log(path, tmp_path / "an", rate_hz=10.0, workers=1)
    assert summary["frames"] == frames and summary["fell"] is False
    assert summary["max_dcm_error_m"] == pytest.approx(
        float(np.max(np.linalg.norm((rec["dcm"] - rec["dcm_desired"])[::5, :2], axis=1))),
        rel=1e-9,
    )
    assert json.loads((tmp_path / "an" / "summary.json").read_text())["frames"] == frames
    for strategies in failing:
        bad = outcome(_run(name, strategies, seconds_fail))
        assert not bad.recovered, (strategies, bad)
        assert bad.fell or bad.final_dcm_error_m > 0.15 or bad.max_slip_m > 5e-3, (strategies, bad)


def test_roller_board_needs_height_variation(tmp_path):
    """Exp. #2 (sec. 6.3): with μ = 0.09 the translational friction set limits; only a
    lowered vertical eCMP (more f_z) grows it. All strategies recover the default board
    jerk, ankle,hip does not (the runs are those of the test above)."""
    rec = _run("roller-board", "all", CASES["roller-board"][0])
    t = rec["time_ns"] * 1e-9
    push = rec["meta"]["push"]
    t0, t1 = push["start_s"], push["start_s"] + push["duration_s"]
    assert rec["meta"]["board_drive"] == "velocity"
    # the board was accelerated in −x under the robot and keeps the velocity ∫f dt / m
    v_board = np.gradient(rec["support_pos"][:, 0], t)
    assert v_board[-1] == pytest.approx(-push["impulse_Ns"] / rec["meta"]["mass_kg"], rel=0.02)
    recovery = (t > t0) & (t < t1 + 1.0)
    assert np.any(rec["phase"][recovery] == 2)  # hip_height (eq. 74)
    # the realised vertical eCMP is lowered below the ground and below eq. (22)'s e_z_nom;
    # the law commands the lowered e_z it needs (the realisable CoM wrench,
    # control/balance_law.py), so the commanded one follows the realised one
    ground = 0.5 * (rec["left_sole_pos"][:, 2] + rec["right_sole_pos"][:, 2])
    ez_real = rec["e_realized"][:, 2] - ground
    ez_cmd = rec["e_cmd"][:, 2] - ground
    ez_nom = rec["e_nom"][:, 2] - ground
    k = int(np.argmin(np.where(recovery, ez_real, np.inf)))
    assert ez_real[k] < -0.1 and ez_nom[k] - ez_real[k] > 0.1, (t[k], ez_real[k], ez_nom[k])
    assert ez_cmd[k] < -0.1 and abs(ez_cmd[k] - ez_real[k]) < 0.5 * abs(ez_real[k]), (
        t[k],
        ez_real[k],
        ez_cmd[k],
    )
    # ... and the analysis of the log names what limits. With the one definition
    # (the family active at the feasible point nearest the probe) that is the CoP bound
    # of the board (x ±0.05 m): along the push it ends the set before the friction
    # square (μ~ Δz ≈ 0.057 m at e_z = 0), which lowering e_z widens.
    path = tmp_path / "roller-board.mcap"
    write_log(rec, path, stride=10)
    summary = analyze_log(path, tmp_path / "an", rate_hz=20.0, workers=1)
    assert summary["min_e_z_m"] < -0.1  # from the measured wrenches
    assert any(p["phase"] == "hip_height" for p in summary["phases"]), summary["phases"]
    lim = summary["limiting_constraint"]
    assert lim["cop"] > max(v for k_, v in lim.items() if k_ != "cop"), lim
    during = [
        r
        for r in read_analysis_mcap(tmp_path / "an" / "analysis.mcap")
        if t1 + 0.05 <= r["t_ns"] * 1e-9 <= t1 + 0.4
    ]
    assert during and any(
        r["limiting"]["constraint"] == "cop" and r["limiting_distance"] > 0.0 for r in during
    ), [(r["t_ns"], r["limiting"], r["limiting_distance"]) for r in during]
    # without height variation the same board jerk is not recovered
    bad = outcome(_run("roller-board", "ankle,hip", CASES["roller-board"][1]))
    assert not bad.recovered and (bad.fell or bad.final_dcm_error_m > 0.15), bad


def test_measured_centroidal_rates_match_the_momentum_history():
    """τ_c and ẍ from Newton–Euler with the measured wrenches (record.py) against the
    finite differences of the model's l_c and ẋ (an independent computation)."""
    rec = Simulation(scenario("balance-push")).run(1.2)
    dt = 1e-3
    sl = slice(550, 1150)  # during the push
    dl = (np.diff(rec["l_c"], axis=0) / dt)[sl]
    dv = (np.diff(rec["com_vel"], axis=0) / dt)[sl]
    tau, acc = rec["tau_c_measured"][:-1][sl], rec["com_acc"][:-1][sl]
    assert np.abs(tau).max() > 30.0  # the hip strategy is at work
    assert np.abs(dl - tau).max() <= 0.02 * np.abs(tau).max() + 0.05
    assert np.abs(dv - acc).max() <= 0.02 * np.abs(acc).max() + 0.01


def test_standin_law_stays_selectable():
    rec = Simulation(scenario("stand", balance_law="standin")).run(0.5)
    assert rec["meta"]["balance_law"] == "standin" and outcome(rec).recovered
    assert np.all(rec["phase"] == 0)
