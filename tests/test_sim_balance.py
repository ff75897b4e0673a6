"""Closed loop in MuJoCo: standing, a moderate push, and what the hip strategy buys.

Shortened runs (≤ 3 s simulated each) with the default balance law, the
paper's recovery law (eqs. 63–74); the scenario defaults are in
``test_sim_scenarios.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from ecmp_viz.sim.metrics import outcome
from ecmp_viz.sim.record import RECORD_FIELDS
from ecmp_viz.sim.runner import Simulation, scenario
from ecmp_viz.sim.world import Push
from ecmp_viz.wbc.qp import Strategies


def test_standing_three_seconds():
    rec = Simulation(scenario("stand")).run(3.0)
    out = outcome(rec)
    assert out.recovered and not out.fell and out.qp_failures == 0
    assert out.max_dcm_error_m < 1e-3
    # measured contact forces carry the weight (independent of the QP's plan)
    fz = rec["wrench_left_sole"][-1, 2] + rec["wrench_right_sole"][-1, 2]
    assert fz == pytest.approx(rec["meta"]["mass_kg"] * 9.81, rel=1e-3)
    # the record is complete and tick-aligned
    n = len(rec["time_ns"])
    assert n == 3000 and all(len(rec[k]) == n for k in RECORD_FIELDS)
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
