"""Readable cvxpy + Clarabel formulation of the ankle QP (eqs. 64–65).

The reference the hot path of :mod:`ecmp_viz.control.ankle_qp` is tested and
benchmarked against; slow (milliseconds per solve), never used per tick.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from ecmp_viz.control.ankle_qp import (
    AnkleQp,
    AnkleQpResult,
    AnkleQpWeights,
    _failed,
    _inputs,
)
from ecmp_viz.geometry.constraints import contact_inequalities
from ecmp_viz.geometry.contacts import Contact


def solve_reference(
    contacts: tuple[Contact, ...],
    com_m: ArrayLike,
    b_s: float,
    mass_kg: float,
    e_nom_xy: ArrayLike,
    e_desired_xy: ArrayLike,
    direction_xy: ArrayLike | None,
    e_z_cmd_m: float,
    tau_c_cmd_nm: ArrayLike,
    kinds: tuple[str, ...] | None = None,
    weights: AnkleQpWeights | None = None,
    equalities: Literal["hard", "residual"] = "hard",
    snap_m: float = 1e-3,
) -> AnkleQpResult:
    """Readable cvxpy + Clarabel formulation of eq. (64); tests and benchmarks only.

    Written term by term as in the paper (cross products by hand, constraints
    per contact from :func:`contact_inequalities`), independently of the
    hot path's matrices. For Clarabel's sake each contact's wrench is a
    variable in eCMP units, ``u_i = k w_i`` with ``k = b²/m`` (then
    ``e = x_xy − Σ u_i,xy`` exactly as eq. (65), and the weights are those of
    :class:`AnkleQpWeights`); written in Newtons the same problem carries
    weights of ~1e-12 and Clarabel reports inaccurate solutions.
    ``equalities="hard"`` makes the e_z and τ_c tasks constraints (Q2, Q3 →
    ∞), ``"residual"`` keeps them as the paper's weighted terms. ``snap_m``
    as in :class:`AnkleQp` (the feasibility of e_nom itself is tested with
    the constraint ``e = e_nom``).
    """
    import cvxpy as cp

    w = weights or AnkleQpWeights()
    p = _inputs(com_m, b_s, mass_kg, e_nom_xy, e_desired_xy, direction_xy, e_z_cmd_m, tau_c_cmd_nm)
    k = p.k
    x = p.com
    forces: list[cp.Variable] = []
    torques: list[cp.Variable | None] = []
    cons: list[cp.Constraint] = []
    for c in contacts:
        u_f = cp.Variable(3)  # k f_i
        forces.append(u_f)
        A_i, b_i = contact_inequalities(c, kinds)
        if c.wrench_dim == 6:
            u_t = cp.Variable(3)  # k τ_i
            torques.append(u_t)
            cons.append(A_i[:, :3] @ u_f + A_i[:, 3:] @ u_t <= k * b_i)
        else:
            torques.append(None)
            cons.append(A_i @ u_f <= k * b_i)
    u_sum: Any = sum(forces)  # a cvxpy expression
    e_ankle = x[:2] - u_sum[:2]  # eq. (65): x_xy − (b²/m) Σ f_xy
    k_tau_c: Any = 0  # k Σ (f_i × x_ic + τ_i), eq. (59); a cvxpy expression
    for c, f, tq in zip(contacts, forces, torques, strict=True):
        r = x - c.position  # x_ic
        cross = cp.hstack(
            [f[1] * r[2] - f[2] * r[1], f[2] * r[0] - f[0] * r[2], f[0] * r[1] - f[1] * r[0]]
        )
        k_tau_c = k_tau_c + cross + (tq if tq is not None else 0)
    cost = w.ecmp * cp.sum_squares(p.e_nom - e_ankle)
    ez_task = p.e_z_cmd - x[2] + u_sum[2]
    tau_task = k * p.tau_c_cmd - k_tau_c
    if equalities == "hard":
        cons += [ez_task == 0, tau_task == 0]
    else:
        cost += w.vertical * cp.square(ez_task)
        cost += w.torque * cp.sum_squares(tau_task)
    if p.d is not None:
        cost += w.orthogonal * cp.square(p.d @ (p.e_des - e_ankle))
    reg = sum(cp.sum_squares(f) for f in forces)
    reg = reg + sum(cp.sum_squares(t) for t in torques if t is not None)
    cost += w.regularization * reg
    n = sum(c.wrench_dim for c in contacts)
    t0 = time.perf_counter()

    def _solve(objective, constraints):
        prob = cp.Problem(cp.Minimize(objective), constraints)
        try:
            prob.solve(
                solver=cp.CLARABEL,
                tol_gap_abs=1e-12,
                tol_gap_rel=1e-12,
                tol_feas=1e-12,
                max_iter=500,
            )
        except cp.SolverError:
            return None
        if prob.status not in ("optimal", "optimal_inaccurate"):
            return None
        parts = []
        for f, tq in zip(forces, torques, strict=True):
            parts.append(f.value)
            if tq is not None:
                parts.append(tq.value)
        return np.concatenate(parts), prob.status

    sol = _solve(cost, cons)
    if sol is None:
        return _failed(n, time.perf_counter() - t0, 0)
    u, status = sol
    snapped = False
    f_sum: Any = sum(f.value for f in forces)
    gap = float(np.linalg.norm(p.e_nom - (x[:2] - f_sum[:2])))
    if equalities == "hard" and 0.0 < gap <= snap_m:
        sol2 = _solve(w.regularization * reg, cons + [e_ankle == p.e_nom])
        if sol2 is not None:
            (u, status), snapped = sol2, True
    dt = time.perf_counter() - t0
    helper = AnkleQp(contacts, kinds, w)
    helper._fill_common(p)
    res = helper._result(u, p, dt, 0, "clarabel", equalities)
    if snapped:
        res = replace(res, e_ankle_xy=p.e_nom.copy(), nominal_feasible=True)
    if status == "optimal_inaccurate" and res.status == "solved":
        res = replace(res, status="inaccurate")
    return res
