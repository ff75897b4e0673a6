"""Closed loop in MuJoCo: standing, a moderate push, and what the hip strategy buys.

Shortened runs (≤ 3 s simulated each); the stand-in DCM law of eq. (22)
drives the whole-body QP (the recovery law is wired in elsewhere).
"""

from __future__ import annotations

import numpy as np
import pytest

from ecmp_viz.sim.metrics import outcome
from ecmp_viz.sim.runner import RECORD_FIELDS, Simulation, scenario
from ecmp_viz.sim.world import Push
from ecmp_viz.wbc.qp import Strategies


def test_standing_five_seconds():
    rec = Simulation(scenario("stand")).run(5.0)
    out = outcome(rec)
    assert out.recovered and not out.fell and out.qp_failures == 0
    assert out.max_dcm_error_m < 1e-3
    # measured contact forces carry the weight (independent of the QP's plan)
    fz = rec["wrench_left_sole"][-1, 2] + rec["wrench_right_sole"][-1, 2]
    assert fz == pytest.approx(rec["meta"]["mass_kg"] * 9.81, rel=1e-3)
    # the record is complete and tick-aligned
    n = len(rec["time_ns"])
    assert n == 5000 and all(len(rec[k]) == n for k in RECORD_FIELDS)
    assert rec["time_ns"].dtype == np.int64 and rec["time_ns"][1] - rec["time_ns"][0] == 10**6


def test_moderate_push_is_recovered_ankle_only():
    push = Push(150.0, 180.0, 0.2, 0.3)  # 19.1 N·s from the front
    rec = Simulation(scenario("stand", push=push, strategies=Strategies.parse("ankle"))).run(2.5)
    out = outcome(rec)
    assert out.recovered, out
    assert out.max_dcm_error_m > 0.03  # the push did something
    # ground truth of the push is in the record
    dt = 1e-3
    assert np.sum(np.linalg.norm(rec["push_force"], axis=1)) * dt == pytest.approx(
        push.impulse_Ns, rel=2e-2
    )


def test_hip_strategy_extends_the_recoverable_push():
    push = Push(220.0, 180.0, 0.2, 0.3)  # 28 N·s: beyond the feet alone
    all_on = outcome(Simulation(scenario("stand", push=push)).run(2.5))
    ankle = outcome(
        Simulation(scenario("stand", push=push, strategies=Strategies.parse("ankle"))).run(1.5)
    )
    assert all_on.recovered, all_on
    assert not ankle.recovered and ankle.final_dcm_error_m > 0.15  # diverging


def test_balance_push_default_needs_hip_and_height():
    """Experiment #1 (wedge, 32.7 N·s frontal push): all strategies recover, ankle does not."""
    cfg = scenario("balance-push")
    assert cfg.push is not None and cfg.push.impulse_Ns == pytest.approx(32.7, abs=0.1)
    rec = Simulation(cfg).run(2.6)
    out = outcome(rec)
    assert not out.fell and out.max_slip_m < 5e-3 and out.max_tilt_rad < np.radians(2.0)
    assert out.final_dcm_error_m < 0.01, out
    ankle = Simulation(scenario("balance-push", strategies=Strategies.parse("ankle"))).run(1.6)
    assert outcome(ankle).final_dcm_error_m > 0.15
