"""Readable, independent references of the ankle QP (eqs. 64–65): its matrices, a cvxpy +
Clarabel solve, and the residuals of a wrench.

The references the hot path of :mod:`ecmp_viz.control.ankle_qp` is tested and
benchmarked against; slow (milliseconds per solve), never used per tick. Nothing here
calls the hot path's code: the inputs, e_ankle (eq. 65), the e_z residual (eq. 58) and
the τ_c residual (eq. 59) are written again from the paper in plain numpy, so a bug in
the hot path's shared helpers (``_inputs``, ``AnkleQp._fill_common``, ``AnkleQp._result``)
shows up as a disagreement. Shared with the hot path are only the result/weight data
classes, the input error type and the contact constraints (2)–(7) of
:func:`ecmp_viz.geometry.constraints.contact_inequalities` (checked on their own in the
geometry tests).

- :func:`build_reference` writes the hard layout's QP (on u = k w) term by term
  from the paper's cost, for a matrix-by-matrix comparison with
  :meth:`AnkleQp.build`;
- :func:`solve_reference` solves eq. (64) with cvxpy + Clarabel, independently
  of the hot path's matrices and solver;
- :func:`wrench_residuals` evaluates eqs. (58), (59), (65) and the contact
  constraints of one stacked wrench (the hot path's reported residuals are
  checked against it).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from ecmp_viz.control.ankle_qp import AnkleQpError, AnkleQpResult, AnkleQpWeights
from ecmp_viz.geometry.constraints import contact_inequalities
from ecmp_viz.geometry.contacts import Contact

_EQ = 5  # daqp's sense flag of an equality row


@dataclass(frozen=True)
class _Tick:
    """The reference's own validated inputs of one tick (k = b²/m, eq. 65)."""

    com: np.ndarray
    k: float
    e_nom: np.ndarray
    e_des: np.ndarray
    d: np.ndarray | None
    e_z_cmd: float
    tau_c_cmd: np.ndarray


def _vec(name: str, v: ArrayLike, size: int) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (size,) or not np.all(np.isfinite(a)):
        raise AnkleQpError(name, f"must be {size} finite numbers, got {np.asarray(v)!r}")
    return a


def _tick(
    com_m: ArrayLike,
    b_s: float,
    mass_kg: float,
    e_nom_xy: ArrayLike,
    e_desired_xy: ArrayLike,
    direction_xy: ArrayLike | None,
    e_z_cmd_m: float,
    tau_c_cmd_nm: ArrayLike,
) -> _Tick:
    b, m = float(b_s), float(mass_kg)
    if not (math.isfinite(b) and b > 0.0 and math.isfinite(m) and m > 0.0):
        raise AnkleQpError("b_s", f"b and mass must be > 0, got b={b}, m={m}")
    e_z = float(e_z_cmd_m)
    if not math.isfinite(e_z):
        raise AnkleQpError("e_z_cmd_m", "must be finite")
    return _Tick(
        com=_vec("com_m", com_m, 3),
        k=b**2 / m,
        e_nom=_vec("e_nom_xy", e_nom_xy, 2),
        e_des=_vec("e_desired_xy", e_desired_xy, 2),
        d=None if direction_xy is None else _vec("direction_xy", direction_xy, 2),
        e_z_cmd=e_z,
        tau_c_cmd=_vec("tau_c_cmd_nm", tau_c_cmd_nm, 3),
    )


def _split(
    contacts: tuple[Contact, ...], wrench: np.ndarray
) -> list[tuple[np.ndarray, np.ndarray]]:
    """The stacked wrench as (f_i, τ_i) per contact (τ_i = 0 for a point contact)."""
    out, offs = [], 0
    for c in contacts:
        f = wrench[offs : offs + 3]
        tq = wrench[offs + 3 : offs + 6] if c.wrench_dim == 6 else np.zeros(3)
        out.append((f, tq))
        offs += c.wrench_dim
    return out


@dataclass(frozen=True)
class WrenchResiduals:
    """Eqs. (58), (59), (65) and the contact constraints evaluated at one wrench.

    Attributes:
        e_ankle_xy: x_xy − (b²/m) Σ f_i,xy (eq. 65) [m].
        e_z_residual_m: realised x_z − (b²/m) Σ f_i,z (eq. 58) minus e_z_cmd [m].
        tau_c_residual_nm: Σ (f_i × x_ic + τ_i) (eq. 59, x_ic = x − x_i) minus
            τ_c_cmd [N·m].
        max_violation: max(0, largest A_i w_i − b_i) over the contacts [N or N·m].
    """

    e_ankle_xy: np.ndarray
    e_z_residual_m: float
    tau_c_residual_nm: np.ndarray
    max_violation: float


def wrench_residuals(
    contacts: tuple[Contact, ...],
    com_m: ArrayLike,
    b_s: float,
    mass_kg: float,
    e_z_cmd_m: float,
    tau_c_cmd_nm: ArrayLike,
    wrench: ArrayLike,
    kinds: tuple[str, ...] | None = None,
) -> WrenchResiduals:
    """What the stacked contact wrench ``wrench`` [N, N·m] realises, from the paper.

    e = x − (b²/m) Σ f_i (eqs. 58, 65) and τ_c = Σ (f_i × (x − x_i) + τ_i) (eq. 59),
    plus the largest violation of the contact constraints (2)–(7).
    """
    x = _vec("com_m", com_m, 3)
    b, m = float(b_s), float(mass_kg)
    k = b**2 / m
    w = np.asarray(wrench, dtype=float).reshape(-1)
    parts = _split(contacts, w)
    f_sum = np.sum([f for f, _ in parts], axis=0)
    e = x - k * f_sum  # eq. (58); its xy part is eq. (65)
    tau_c = np.sum(
        [np.cross(f, x - c.position) + tq for c, (f, tq) in zip(contacts, parts, strict=True)],
        axis=0,
    )
    viol, offs = 0.0, 0
    for c in contacts:
        A_i, b_i = contact_inequalities(c, kinds)
        viol = max(viol, float(np.max(A_i @ w[offs : offs + c.wrench_dim] - b_i)))
        offs += c.wrench_dim
    return WrenchResiduals(
        e_ankle_xy=e[:2],
        e_z_residual_m=float(e[2] - float(e_z_cmd_m)),
        tau_c_residual_nm=tau_c - _vec("tau_c_cmd_nm", tau_c_cmd_nm, 3),
        max_violation=viol,
    )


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
    p = _tick(com_m, b_s, mass_kg, e_nom_xy, e_desired_xy, direction_xy, e_z_cmd_m, tau_c_cmd_nm)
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
    violation_tol: float = 1e-3,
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
    the constraint ``e = e_nom``), ``violation_tol`` as in :class:`AnkleQp` (above it,
    or when Clarabel reports "optimal_inaccurate", the status is "inaccurate").
    e_ankle (eq. 65) and the e_z / τ_c residuals (eqs. 58, 59) are those of
    :func:`wrench_residuals` at the solution.
    """
    import cvxpy as cp

    w = weights or AnkleQpWeights()
    p = _tick(com_m, b_s, mass_kg, e_nom_xy, e_desired_xy, direction_xy, e_z_cmd_m, tau_c_cmd_nm)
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
        return _failed(n, time.perf_counter() - t0)
    u, status = sol
    snapped = False
    gap = float(np.linalg.norm(p.e_nom - (x[:2] - np.sum([f.value for f in forces], axis=0)[:2])))
    if equalities == "hard" and 0.0 < gap <= snap_m:
        sol2 = _solve(w.regularization * reg, cons + [e_ankle == p.e_nom])
        if sol2 is not None:
            (u, status), snapped = sol2, True
    dt = time.perf_counter() - t0
    wrench = u / k
    r = wrench_residuals(contacts, x, b_s, mass_kg, p.e_z_cmd, p.tau_c_cmd, wrench, kinds)
    ok = r.max_violation <= violation_tol and status == "optimal"
    return AnkleQpResult(
        e_ankle_xy=p.e_nom.copy() if snapped else r.e_ankle_xy,
        wrench=wrench,
        status="solved" if ok else "inaccurate",
        e_z_residual_m=r.e_z_residual_m,
        tau_c_residual_nm=r.tau_c_residual_nm,
        max_violation=r.max_violation,
        iterations=0,
        solve_time_s=dt,
        solver="clarabel",
        mode=equalities,
        nominal_feasible=snapped,
    )


def _failed(n: int, dt: float) -> AnkleQpResult:
    """A failed solve: NaN eCMP, wrench and residuals (as the hot path reports one)."""
    return AnkleQpResult(
        np.full(2, np.nan),
        np.full(n, np.nan),
        "failed",
        math.nan,
        np.full(3, np.nan),
        math.inf,
        0,
        dt,
        solver="clarabel",
    )
