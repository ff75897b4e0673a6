"""Simulation #1's recovery criterion (``metrics.push_outcome``) against the physics of
MuJoCo runs of the sweep's set-up (walk-in-place, a 0.1 s half-sine pelvis push 0.25 s
into the swing of footstep 2): a run that steps and stands is recovered, a run whose DCM
error crosses ``DIVERGED_DCM_M`` falls later. "Stands" and "falls" are judged from
quantities the criterion does not use: measured sole forces, the CoM height and speed,
the base tilt from the quaternion, body contacts, the feet's positions.

Two runs, ~50 s of CPU together.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from synthetic import standing_record

from ecmp_viz.sim.metrics import (
    DIVERGED_DCM_M,
    dcm_error_xy,
    diverged,
    fall,
    push_outcome,
)
from ecmp_viz.sim.record import record_until
from ecmp_viz.sim.runner import scenario
from ecmp_viz.sim.simulation import Simulation
from ecmp_viz.sim.world import Push
from ecmp_viz.wbc.qp import Strategies

G = 9.81


def _pushed(strategies: str, impulse_ns: float, direction_deg: float, seconds: float):
    """(record, push start [s], check-from [s], end [s]) of the sweep's trial, run for
    ``seconds`` from t = 0, stopped only by a body contact."""
    cfg = scenario("walk-in-place")
    w = cfg.walk
    t_push = w.swing_start_s(2) + 0.25
    t_check = w.swing_start_s(4) + w.t_ss_s
    peak = impulse_ns / (2.0 / np.pi * 0.1)  # half-sine: impulse = 2/π · peak · duration
    cfg = replace(
        cfg,
        strategies=Strategies.parse(strategies),
        push=Push(peak, direction_deg, 0.1, t_push),
    )
    sim = Simulation(cfg)
    rec = sim.run(seconds, stop=lambda r, k: bool(r.a["other_contacts"][k] > 0))
    rec["mass_kg"] = sim.robot.mass
    return rec, t_push, t_check, t_check + 0.3


def _tilt_deg(q_wxyz: np.ndarray) -> np.ndarray:
    """Angle of the base z axis from the world vertical [deg] (its zz entry)."""
    x, y = q_wxyz[:, 1], q_wxyz[:, 2]
    n2 = np.sum(q_wxyz**2, axis=1)
    return np.degrees(np.arccos(np.clip(1.0 - 2.0 * (x * x + y * y) / n2, -1.0, 1.0)))


def test_a_robot_that_steps_and_stands_is_recovered():
    """`all`, 15°, 49.4 N·s: one step of 0.46 m, then walking in place resumes at the new
    place and the robot stands (until 1.4 s after the sweep's end). Before the gait
    scheduler kept the adjusted reference until a late touchdown, ξ^d jumped back to the
    unadjusted plan for the tick before touchdown (|Δξ| 0.40 m) and the sweep called it
    a failure."""
    rec, t_push, t_check, t_end = _pushed("all", 49.392, 15.0, 7.0)
    t = rec["time_ns"] * 1e-9
    assert t[-1] >= 7.0 - 2e-3 and not np.any(rec["other_contacts"] > 0)
    # the push delivered its impulse (integral of the logged force, ±1 %)
    f = np.linalg.norm(rec["push_force"], axis=1)
    assert abs(np.trapezoid(f, t) - 49.392) < 0.5
    pre = (t > t_push - 0.1) & (t < t_push)
    last = t > t[-1] - 0.2
    mg = rec["mass_kg"] * G
    # it stepped: the swing foot landed ≥ 0.3 m from where it lifted off
    moved = np.linalg.norm(rec["left_sole_pos"][-1, :2] - rec["left_sole_pos"][pre][0, :2])
    assert moved > 0.3, moved
    # and stands: both soles carry weight (measured contact forces: each ≥ 15 % of mg,
    # the weight still shifting to the middle of the feet; together mg ± 5 %), the CoM at its pre-push height (±2 cm), still (< 2 cm/s),
    # between the feet, the base upright (< 5°)
    fl, fr = rec["wrench_left_sole"][last, 2], rec["wrench_right_sole"][last, 2]
    assert fl.min() > 0.15 * mg and fr.min() > 0.15 * mg, (fl.min(), fr.min(), mg)
    assert np.all(np.abs(fl + fr - mg) < 0.05 * mg)
    z0 = float(np.median(rec["com"][pre, 2]))
    assert np.all(np.abs(rec["com"][last, 2] - z0) < 0.02)
    assert np.linalg.norm(rec["com_vel"][last, :2], axis=1).max() < 0.02
    lo = np.minimum(rec["left_sole_pos"][-1, :2], rec["right_sole_pos"][-1, :2])
    hi = np.maximum(rec["left_sole_pos"][-1, :2], rec["right_sole_pos"][-1, :2])
    com = rec["com"][-1, :2]
    assert np.all(com > lo - 0.05) and np.all(com < hi + 0.05), (com, lo, hi)
    assert _tilt_deg(rec["base_quat_wxyz"][last]).max() < 5.0
    # the criterion agrees, on the sweep's horizon and on the longer one
    assert push_outcome(record_until(rec, t_end), t_check, t_end).recovered
    out = push_outcome(rec, t_check, t[-1])
    assert out.recovered and not out.fell, out
    # Δξ is against the current support: it stays far below the bound (0.12 m here) and
    # ξ^d moves continuously (≤ 5 cm a tick; the fallback to the plan jumped 0.37 m)
    assert dcm_error_xy(rec).max() < 0.2
    step = np.linalg.norm(np.diff(rec["dcm_desired"][:, :2], axis=0), axis=1)
    assert step.max() < 0.05, (step.max(), t[1:][np.argmax(step)])


def test_a_run_past_the_divergence_bound_falls_later():
    """`ankle`, 15°, 35.3 N·s (the sweep's boundary there is ~27 N·s): the DCM error
    crosses the bound while the robot still stands upright on its feet, and the robot
    falls (a body touches the floor, the CoM drops) later: the bound is an early verdict
    of a fall, not of a recoverable run."""
    rec, t_push, t_check, t_end = _pushed("ankle", 35.28, 15.0, 6.0)
    t = rec["time_ns"] * 1e-9
    err = dcm_error_xy(rec)
    k = int(np.argmax(err > DIVERGED_DCM_M))
    assert err[k] > DIVERGED_DCM_M and diverged(rec["dcm"][k], rec["dcm_desired"][k])
    assert not diverged(rec["dcm"][k - 1], rec["dcm_desired"][k - 1])
    pre = (t > t_push - 0.1) & (t < t_push)
    z0 = float(np.median(rec["com"][pre, 2]))
    # at the crossing: upright, CoM at height, no body contact
    assert abs(rec["com"][k, 2] - z0) < 0.02
    assert _tilt_deg(rec["base_quat_wxyz"][k : k + 1])[0] < 10.0
    assert not np.any(rec["other_contacts"][: k + 1] > 0)
    # the physical fall: a body other than the feet touched the floor, the CoM fell by
    # more than 30 % of its height, ≥ 0.3 s after the crossing
    touched = np.nonzero(rec["other_contacts"] > 0)[0]
    assert touched.size, "no body contact: the robot did not fall"
    assert rec["com"][touched[0], 2] < 0.7 * z0
    assert t[touched[0]] - t[k] > 0.3, (t[k], t[touched[0]])
    t_fall, _ = fall(rec)
    assert t_fall is not None and t_fall > t[k]
    assert not push_outcome(rec, t_check, t_end).recovered
    # the sweep's early stop at the crossing gives the same verdict
    assert not push_outcome(record_until(rec, float(t[k])), t_check, t_end).recovered


def test_push_outcome_needs_the_whole_horizon_and_no_divergence():
    rec = standing_record()
    assert push_outcome(rec, 0.8, 1.0).recovered
    assert not push_outcome(rec, 0.8, 1.2).recovered  # stopped before the end
    rec["dcm"][300:400, 0] = DIVERGED_DCM_M + 0.01  # diverged, then back on the reference
    assert not push_outcome(rec, 0.8, 1.0).recovered
    assert push_outcome(rec, 0.8, 1.0, diverged_m=0.5).recovered
    rec["dcm"][950:, 1] = 0.03  # 3 cm off at the end: not back on the plan
    assert not push_outcome(rec, 0.8, 1.0, diverged_m=0.5).recovered
    assert not diverged(np.array([0.2, 0.2, 5.0]), np.zeros(3))  # 0.28 m: z ignored
    assert diverged(np.array([0.3, 0.1, 0.0]), np.zeros(3))
