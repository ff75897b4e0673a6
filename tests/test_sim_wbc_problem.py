"""The whole-body QP as build → solve: hot builder vs reference builder, and Clarabel.

On the states of real runs (contact switching, frame tasks, moving support,
joint-limit rows, a world-fixed hand contact):

1. the hot, in-place builder (:meth:`WholeBodyController.build`) and the plain
   reference assembly (:func:`ecmp_viz.wbc.problem.build_reference`, task
   matrices Σ AᵀWA, contact rows from the contacts placed in the world) give the
   same H, f, A, bounds and senses, to 1e-12 of each matrix's scale (rounding);
2. daqp's solution of the hot problem is optimal: Clarabel (an interior-point
   solver, independent of daqp, gap/feasibility tolerance 1e-9) on the same
   problem reaches the same objective (1e-8 relative; measured ≤ 2.4e-9) and the
   same realised CoM force and torque (2e-3 N, 1e-3 N·m; measured ≤ 8e-4 N,
   2e-4 N·m). Joint torques are not compared: the cost is flat to ~1e-7 along
   some directions (the acceleration and wrench regularisations), and the two
   solvers' torques differ there by up to ~40 N·m at equal objective;
3. the result's residuals are those of the solution (recomputed here).
"""

from __future__ import annotations

from dataclasses import replace

import clarabel
import numpy as np
import pytest
import scipy.sparse as sp

from ecmp_viz.sim.runner import scenario
from ecmp_viz.sim.walking import simulation_for
from ecmp_viz.wbc.problem import EQUALITY, QpProblem
from ecmp_viz.wbc.qp import Strategies


def _close(name: str, hot: np.ndarray, ref: np.ndarray) -> None:
    assert hot.shape == ref.shape, name
    scale = max(1.0, float(np.max(np.abs(ref))))
    dev = float(np.max(np.abs(hot - ref))) if ref.size else 0.0
    assert dev <= 1e-12 * scale, f"{name}: max |hot - ref| = {dev:.3g} (scale {scale:.3g})"


def _compare(hot: QpProblem, ref: QpProblem) -> None:
    for name in ("H", "f", "A", "bu", "Jc", "S_f", "S_t", "M_q", "h_q"):
        _close(name, getattr(hot, name), getattr(ref, name))
    # one-sided rows: both at "no lower bound"
    _close("bl", np.maximum(hot.bl, -1e29), np.maximum(ref.bl, -1e29))
    np.testing.assert_array_equal(hot.sense, ref.sense)
    assert (hot.n_eq, hot.n_limit, hot.frames, hot.dims) == (
        ref.n_eq,
        ref.n_limit,
        ref.frames,
        ref.dims,
    )


def _clarabel(p: QpProblem) -> tuple[np.ndarray, float]:
    """min ½xᵀHx + fᵀx s.t. the rows, with Clarabel (equalities, then two-sided rows)."""
    eq = p.sense == EQUALITY
    has_lo = ~eq & (p.bl > -1e29)
    A = np.vstack([p.A[eq], p.A[~eq], -p.A[has_lo]])
    b = np.concatenate([p.bu[eq], p.bu[~eq], -p.bl[has_lo]])
    cones = [
        clarabel.ZeroConeT(int(eq.sum())),
        clarabel.NonnegativeConeT(A.shape[0] - int(eq.sum())),
    ]
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = 1e-9
    sol = clarabel.DefaultSolver(
        sp.triu(sp.csc_matrix(p.H)).tocsc(), p.f, sp.csc_matrix(A), b, cones, s
    ).solve()
    assert str(sol.status) in ("Solved", "AlmostSolved"), sol.status
    x = np.asarray(sol.x)
    return x, float(0.5 * x @ p.H @ x + p.f @ x)


@pytest.mark.parametrize(
    ("name", "seconds", "strategies"),
    [
        ("balance-push", 0.7, Strategies()),  # the push acts from 0.325 s
        ("balance-push", 0.3, Strategies(hip=False, height=False)),
        ("multi-contact", 0.3, Strategies()),  # a world-fixed point contact (the hand)
        ("roller-board", 1.1, Strategies()),  # moving support; joint-limit rows from ~1 s
        ("walk-in-place", 1.2, Strategies(step=True)),  # single support, swing-foot task
    ],
)
def test_hot_builder_equals_reference_and_clarabel(name, seconds, strategies):
    cfg = scenario(name)
    sim = simulation_for(replace(cfg, strategies=replace(strategies, step=cfg.strategies.step)))
    wbc, fast = sim.controller.wbc, sim.controller.wbc.solve
    seen = {"ticks": 0, "frame_tasks": 0, "motion": 0, "limits": 0, "clarabel": 0}
    lists: set[tuple[str, ...]] = set()

    def checked(command, contacts, strat):
        ref = wbc.build_reference(command, contacts, strat)
        hot = wbc.build(command, contacts, strat)
        _compare(hot, ref)
        k = seen["ticks"]
        seen["ticks"] += 1
        seen["frame_tasks"] += bool(command.frame_tasks)
        seen["motion"] += command.contact_motion is not None
        seen["limits"] += hot.n_limit > 0
        lists.add(hot.frames)
        # copies: solve() rebuilds (and so rewrites) the cached arrays
        snap = replace(
            hot,
            H=hot.H.copy(),
            f=hot.f.copy(),
            A=hot.A.copy(),
            bu=hot.bu.copy(),
            bl=hot.bl.copy(),
            sense=hot.sense.copy(),
            Jc=hot.Jc.copy(),
            S_f=hot.S_f.copy(),
            S_t=hot.S_t.copy(),
        )
        res = fast(command, contacts, strat)
        assert res.ok and res.primal_residual <= 1e-6 and res.dual_residual <= 1e-6
        if k % 50 == 0 and not res.limits_dropped:
            x = np.concatenate([res.a, *res.wrenches.values()])
            obj = float(0.5 * x @ snap.H @ x + snap.f @ x)
            x_c, obj_c = _clarabel(snap)
            assert abs(obj - obj_c) <= 1e-8 * max(1.0, abs(obj_c)), (obj, obj_c)
            nv = snap.nv
            np.testing.assert_allclose(res.f_realized, snap.S_f @ x_c[nv:], rtol=0, atol=2e-3)
            # 2e-3 as the force: with the realisable τ_c command (balance_law.py) the torque
            # residual is ~0 and the cost is flat to 1e-8 along wrench redistributions
            # (roller board at ~1 s: 1.1e-3 N·m of 23.6 N·m between daqp and Clarabel)
            np.testing.assert_allclose(res.tau_c_realized, snap.S_t @ x_c[nv:], rtol=0, atol=2e-3)
            # the reported residuals, recomputed
            Ax = snap.A @ x
            viol = np.maximum(Ax - snap.bu, snap.bl - Ax)
            assert res.primal_residual == pytest.approx(max(0.0, viol.max()), abs=1e-15)
            seen["clarabel"] += 1
        return res

    wbc.solve = checked
    sim.run(seconds)
    assert seen["ticks"] == round(seconds * 1000)
    assert seen["clarabel"] >= seconds * 1000 // 50 - 2
    if name == "walk-in-place":
        assert seen["frame_tasks"] > 0 and len(lists) >= 2
    if name == "roller-board":
        assert seen["motion"] == seen["ticks"] and seen["limits"] > 0


def test_solve_reference_goes_through_the_same_solve_path():
    """solve_reference = build_reference + the one solve path: same result as solve()
    to the solver's tolerance (the assemblies differ only by rounding)."""
    sim = simulation_for(scenario("balance-push"))
    wbc = sim.controller.wbc
    calls: list[tuple] = []
    hot = wbc.solve

    def capture(command, contacts, strat):  # the controller's last QP input of the run
        calls[:] = [(command, list(contacts), strat)]
        return hot(command, contacts, strat)

    wbc.solve = capture
    sim.run(0.6)
    wbc.solve = hot
    cmd, contacts, strat = calls[0]
    a = wbc.solve(cmd, contacts, strat)
    b = wbc.solve_reference(cmd, contacts, strat)
    assert a.ok and b.ok
    np.testing.assert_allclose(a.tau, b.tau, rtol=0, atol=1e-4)
    np.testing.assert_allclose(a.f_realized, b.f_realized, rtol=0, atol=1e-4)
    assert b.primal_residual <= 1e-6 and b.dual_residual <= 1e-6


def test_infeasible_joint_limit_rows_are_dropped_by_the_one_solve_path():
    """A problem whose joint-limit rows cannot hold (bounds crossed) is solved again
    without them, in solve_problem itself; the result says so and equals the solve
    of the problem without those rows."""
    sim = simulation_for(scenario("balance-push"))
    wbc = sim.controller.wbc
    calls: list[tuple] = []
    hot = wbc.solve

    def capture(command, contacts, strat):  # the controller's last QP input of the run
        calls[:] = [(command, list(contacts), strat)]
        return hot(command, contacts, strat)

    wbc.solve = capture
    sim.run(0.2)
    wbc.solve = hot
    cmd, contacts, strat = calls[0]
    base = wbc.build(cmd, contacts, strat)
    nx = base.A.shape[1]
    row = np.zeros((1, nx))
    row[0, 6 + 3] = 1.0  # one joint's acceleration
    bad = replace(
        base,
        A=np.vstack([base.A, row, row]),
        # a_j <= -1 and a_j >= 2: infeasible together (daqp answers a single row with
        # crossed bounds as "optimal", with a primal residual: such rows are never built)
        bu=np.r_[base.bu, -1.0, 1e30],
        bl=np.r_[base.bl, -1e30, 2.0],
        sense=np.r_[base.sense, 0, 0].astype(np.int32),
        n_limit=2,
    )
    res = wbc.solve_problem(bad)
    assert res.ok and res.limits_dropped and res.primal_residual <= 1e-6
    ref = wbc.solve_problem(base)
    assert ref.ok and not ref.limits_dropped
    np.testing.assert_array_equal(res.tau, ref.tau)
