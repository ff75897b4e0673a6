"""Readable references of the ankle QP (eqs. 64–65): its matrices, and a cvxpy + Clarabel solve.

The references the hot path of :mod:`ecmp_viz.control.ankle_qp` is tested and
benchmarked against; slow (milliseconds per solve), never used per tick:

- :func:`build_reference` writes the hard layout's QP (on u = k w) term by term
  from the paper's cost, for a matrix-by-matrix comparison with
  :meth:`AnkleQp.build`;
- :func:`solve_reference` solves eq. (64) with cvxpy + Clarabel, independently
  of the hot path's matrices and solver.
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

_EQ = 5  # daqp's sense flag of an equality row


def build_reference(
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
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The hard layout's QP ``(H, f, A, bu, bl, sense)`` on u = k w, written out plainly.

    With e = x_xy − S u (eq. 65; S sums the contacts' (f_x, f_y) columns), the cost
    of eq. (64) without its e_z and τ_c terms (they are equalities here) is

        Q1 ‖e_nom − e‖² + Q4 (d·(e^d − e))² + Q_r ‖u‖²
        = ½ uᵀ [2 Q1 SᵀS + 2 Q4 Sᵀd dᵀS + 2 Q_r I] u
          + [2 Q1 Sᵀ(e_nom − x_xy) + 2 Q4 (d·(e^d − x_xy)) Sᵀd]ᵀ u + const,

    the rows are the contact inequalities scaled by k (A_i u_i ≤ k b_i), then
    Z u = x_z − e_z_cmd (Z sums the f_z columns) and
    Σ ((x_i − x) × u_f,i + u_τ,i) = k τ_c_cmd (eq. 59).
    """
    w = weights or AnkleQpWeights()
    p = _inputs(com_m, b_s, mass_kg, e_nom_xy, e_desired_xy, direction_xy, e_z_cmd_m, tau_c_cmd_nm)
    x, k = p.com, p.k
    n = sum(c.wrench_dim for c in contacts)
    S = np.zeros((2, n))
    Z = np.zeros(n)
    G = np.zeros((3, n))
    rows, rhs = [], []
    offs = 0
    for c in contacts:
        S[:, offs : offs + 2] = np.eye(2)
        Z[offs + 2] = 1.0
        for j in range(3):  # u_f ↦ (x_i − x) × u_f, column by column
            e_j = np.zeros(3)
            e_j[j] = 1.0
            G[:, offs + j] = np.cross(c.position - x, e_j)
        if c.wrench_dim == 6:
            G[:, offs + 3 : offs + 6] = np.eye(3)
        A_i, b_i = contact_inequalities(c, kinds)
        row = np.zeros((A_i.shape[0], n))
        row[:, offs : offs + c.wrench_dim] = A_i
        rows.append(row)
        rhs.append(k * b_i)
        offs += c.wrench_dim
    H = 2.0 * w.ecmp * S.T @ S + 2.0 * w.regularization * np.eye(n)
    f = 2.0 * w.ecmp * S.T @ (p.e_nom - x[:2])
    if p.d is not None:
        Sd = S.T @ p.d
        H = H + 2.0 * w.orthogonal * np.outer(Sd, Sd)
        f = f + 2.0 * w.orthogonal * float(p.d @ (p.e_des - x[:2])) * Sd
    A_in = np.vstack(rows)
    eq = np.concatenate([[x[2] - p.e_z_cmd], k * p.tau_c_cmd])
    A = np.vstack([A_in, Z, G])
    bu = np.concatenate([*rhs, eq])
    bl = np.concatenate([np.full(A_in.shape[0], -np.inf), eq])
    sense = np.concatenate([np.zeros(A_in.shape[0], np.int32), np.full(4, _EQ, np.int32)])
    return H, f, A, bu, bl, sense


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
    forces: list[Any] = []
    torques: list[Any] = []
    cons: list[Any] = []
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
    u_sum: Any = sum(forces)
    e_ankle = x[:2] - u_sum[:2]  # eq. (65): x_xy − (b²/m) Σ f_xy
    k_tau_c: Any = 0  # k Σ (f_i × x_ic + τ_i), eq. (59)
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
    gap = float(np.linalg.norm(p.e_nom - (x[:2] - np.sum([f.value for f in forces], axis=0)[:2])))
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
