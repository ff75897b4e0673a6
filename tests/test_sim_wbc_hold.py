"""A failed whole-body QP holds the last solution (decaying) instead of dropping the robot.

Failures are injected by wrapping daqp: the real solve runs, and on chosen
ticks its exit flag is replaced by -1 (infeasible). The reference is the same
run without injected failures; the old fallback (gravity compensation with
zero contact forces) is ``hold_max_ticks=0``.
"""

from __future__ import annotations

from dataclasses import replace

import daqp
import numpy as np
import pytest

import ecmp_viz.wbc.qp as qp
from ecmp_viz.sim.runner import scenario
from ecmp_viz.sim.walking import simulation_for
from ecmp_viz.wbc.hold import FailureHold

DURATION_S = 0.6


def _run(monkeypatch, hold_max_ticks: int, fail_tick):  # noqa: ANN001
    cfg = scenario("balance-push")
    gains = replace(cfg.wbc_gains or qp.WbcGains(), hold_max_ticks=hold_max_ticks)
    sim = simulation_for(replace(cfg, duration_s=DURATION_S, wbc_gains=gains))

    class _Daqp:
        @staticmethod
        def solve(*args):  # noqa: ANN002, ANN205
            x, fval, status, info = daqp.solve(*args)
            k = int(round(sim.d.time * 1000))
            return (x, fval, -1, info) if fail_tick(k) else (x, fval, status, info)

    monkeypatch.setattr(qp, "daqp", _Daqp)
    rec = sim.run()
    monkeypatch.setattr(qp, "daqp", daqp)
    return rec, sim


def every_5th(k: int) -> bool:
    return k > 100 and k % 5 == 0


@pytest.fixture(scope="module")
def reference():
    cfg = scenario("balance-push")
    return simulation_for(replace(cfg, duration_s=DURATION_S)).run()


def test_holding_keeps_the_robot_up_where_gravity_compensation_sinks(monkeypatch, reference):
    held, sim = _run(monkeypatch, 200, every_5th)
    old, _ = _run(monkeypatch, 0, every_5th)
    n_fail = sum(every_5th(k) for k in range(int(DURATION_S * 1000)))
    # counted: every injected failure, each one held
    assert int(np.sum(held["qp_status"] != 1)) == n_fail == sim.controller.wbc.hold.failures
    assert sim.controller.wbc.hold.held == n_fail and np.count_nonzero(held["qp_held"]) == n_fail
    assert set(held["qp_held"][held["qp_status"] != 1]) == {1}  # isolated failures
    z_ref = reference["com"][:, 2].min()
    # measured (2026-12-16): held 0.9451 m vs 0.9468 m without failures; the old
    # fallback sank to 0.8102 m over a second (already > 5 cm at 0.6 s)
    assert abs(held["com"][:, 2].min() - z_ref) < 0.01
    assert z_ref - old["com"][:, 2].min() > 0.03
    # torques stay near the unfailed run's (the fallback's jump by the whole contact load)
    d_held = np.abs(held["tau"] - reference["tau"]).max()
    d_old = np.abs(old["tau"] - reference["tau"]).max()
    assert d_held < 0.3 * d_old


def test_a_failed_tick_returns_the_last_torques_decayed_towards_gravity_compensation():
    hold = FailureHold(decay=0.5, max_ticks=2)
    tau_max = np.full(2, 100.0)
    assert hold.hold(("a",), np.zeros(2), tau_max) is None  # nothing solved yet
    h_good, tau_good = np.array([1.0, 2.0]), np.array([11.0, -8.0])
    w = {"a": np.array([0.0, 0.0, 700.0])}
    hold.remember(tau_good, np.ones(3), w, np.array([0, 0, 700.0]), np.zeros(3), h_good)
    h_now = np.array([3.0, 3.0])
    one = hold.hold(("a",), h_now, tau_max)
    assert one is not None and one.ticks == 1
    np.testing.assert_allclose(one.tau, h_now + 0.5 * (tau_good - h_good), rtol=0, atol=0)
    np.testing.assert_allclose(one.wrenches["a"], [0.0, 0.0, 350.0])
    two = hold.hold(("a",), h_now, tau_max)
    np.testing.assert_allclose(two.tau, h_now + 0.25 * (tau_good - h_good))
    assert hold.hold(("a",), h_now, tau_max) is None  # past max_ticks: fall back
    hold.remember(tau_good, np.ones(3), w, np.zeros(3), np.zeros(3), h_good)
    assert hold.hold(("b",), h_now, tau_max) is None  # another contact list: fall back
    assert (hold.failures, hold.held) == (5, 2)
