"""The whole-body QP of one tick as data, and its plain (reference) assembly.

The QP (:mod:`ecmp_viz.wbc.qp` states it) in daqp's form, on x = [a; w]::

    min ½ xᵀ H x + fᵀ x    s.t.  bl ≤ A x ≤ bu   (rows with sense 5: bl = bu, equalities)

Rows, in this order: the 6 floating-base rows of eq. (85), the contact
"keeps still" rows (one per wrench coordinate), the joint-torque limits
(eq. 107), the contact inequalities (2)–(7) of every contact and, last, the
best-effort joint-limit rows (``n_limit`` of them; the solve drops them when
they make the problem infeasible).

Two builders fill a :class:`QpProblem`: the hot one of
:mod:`ecmp_viz.wbc.builder` (preallocated, only the changing blocks
rewritten) and :func:`build_reference` here, which writes the cost as
``Σ_j A_jᵀ W_j A_j`` over explicit task matrices and the contact rows from the
contacts placed in the world, as the docstrings of the paper's equations say.
A test compares the two matrix by matrix on states of real runs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from ecmp_viz.geometry.constraints import contact_inequalities
from ecmp_viz.wbc.strategies import ALL_BALANCE, Strategies
from ecmp_viz.wbc.tasks import ContactTask, WbcCommand, WbcGains, WbcInputError

if TYPE_CHECKING:
    from ecmp_viz.wbc.qp import WholeBodyController

#: daqp's sense flag of an equality row.
EQUALITY = 5
#: The lower bound of a one-sided row.
NO_LOWER = -1e30


@dataclass
class QpProblem:
    """One tick's QP (daqp form) and what turns its solution into torques.

    The hot builder owns and refills these arrays every tick: a problem is valid
    until the next build of the same contact list.

    Attributes:
        H: (nx, nx) Hessian; f: (nx,) gradient; A: (m, nx) rows; bu, bl: (m,)
            bounds; sense: (m,) int32 daqp flags (5 = equality).
        nv: generalised velocity dimension (x = [a (nv); w (nw)]).
        n_eq: equality rows (6 + nw), first.
        n_limit: joint-limit rows, last (best effort).
        frames: contact frames, in wrench order; dims: their wrench sizes (3 or 6).
        Jc: (nw, nv) contact Jacobians (world-aligned, at the frames).
        S_f, S_t: (3, nw) maps from w to Σ f_i and to the torque about the CoM
            Σ (f_i × (x − x_i) + τ_i) (eq. 59).
        M_q, h_q: joint rows of the mass matrix (nv − 6, nv) and of h(q, v).
    """

    H: np.ndarray
    f: np.ndarray
    A: np.ndarray
    bu: np.ndarray
    bl: np.ndarray
    sense: np.ndarray
    nv: int
    n_eq: int
    n_limit: int
    frames: tuple[str, ...]
    dims: tuple[int, ...]
    Jc: np.ndarray
    S_f: np.ndarray
    S_t: np.ndarray
    M_q: np.ndarray
    h_q: np.ndarray

    def without_limits(self) -> QpProblem:
        """The same problem without its joint-limit rows (views, no copies)."""
        if not self.n_limit:
            return self
        k = self.A.shape[0] - self.n_limit
        return QpProblem(
            self.H,
            self.f,
            self.A[:k],
            self.bu[:k],
            self.bl[:k],
            self.sense[:k],
            self.nv,
            self.n_eq,
            0,
            self.frames,
            self.dims,
            self.Jc,
            self.S_f,
            self.S_t,
            self.M_q,
            self.h_q,
        )


def task_weights(g: WbcGains, strategies: Strategies) -> tuple[np.ndarray, float]:
    """(W_f (3,), w_τ): the CoM-force and torque task weights for the strategy switches.

    A strategy that is off while the other one is on makes its task ``strict_factor``
    times heavier, so the QP gives up the horizontal force instead (module docstring of
    :mod:`ecmp_viz.wbc.qp`). The ankle-only variants (both off) keep the weights: the
    paper's ankle variant only sets Δe_hhv of eq. (70) to zero (sec. 6.1), and the
    recovery law commands a CoM wrench the contacts can realise
    (control/balance_law.py).
    """
    hhv = strategies.hhv
    w_tau = g.w_torque * (1.0 if strategies.hip or not hhv else g.strict_factor)
    w_fz = g.w_force_z * (1.0 if strategies.height or not hhv else g.strict_factor)
    return np.array([g.w_force_xy, g.w_force_xy, w_fz]), w_tau


def joint_limit_bounds(
    g: WbcGains, q_min: np.ndarray, q_max: np.ndarray, q: np.ndarray, v: np.ndarray
) -> tuple[list[int], list[float], list[float]]:
    """Joints near a position limit and their acceleration bounds (lo, hi) [rad/s²].

    a_j ≤ 2 (q_max − m − q_j − v_j T) / T² (and ≥ for q_min): at constant
    acceleration the joint stays ``joint_limit_margin_rad`` inside its limit for T.
    Only joints whose bound is below ``joint_limit_active_acc`` get a row.
    """
    T = g.joint_limit_horizon_s
    if T is None:
        return [], [], []
    qj, vj = q[7:], v[6:]
    k = 2.0 / (T * T)
    vT = vj * T  # once: both bounds subtract the same product
    hi = k * (q_max - g.joint_limit_margin_rad - qj - vT)
    lo = k * (q_min + g.joint_limit_margin_rad - qj - vT)
    cap = g.joint_limit_active_acc
    rows = np.nonzero((hi < cap) | (lo > -cap))[0]
    if not rows.size:  # no joint near a limit (most ticks)
        return [], [], []
    # a bound beyond the other one (already past a limit): keep the row feasible
    lo_r = np.minimum(lo[rows], hi[rows])
    return list(rows), list(lo_r), list(np.maximum(hi[rows], lo_r))


def _torque_about_com_map(p_world_contact: np.ndarray, com: np.ndarray, dim: int) -> np.ndarray:
    """(3, dim): w_i ↦ (x_i − x) × f_i + τ_i, column by column (eq. 59)."""
    out = np.zeros((3, dim))
    for k in range(3):
        e = np.zeros(3)
        e[k] = 1.0
        out[:, k] = np.cross(p_world_contact - com, e)
    if dim == 6:
        out[:, 3:] = np.eye(3)
    return out


def build_reference(
    wbc: WholeBodyController,
    command: WbcCommand,
    contacts: Sequence[ContactTask],
    strategies: Strategies = ALL_BALANCE,
) -> QpProblem:
    """Assemble the QP from scratch at the controller's last ``update`` (reference).

    Every array is new; the cost is ``½ Σ_j ‖A_j x − r_j‖²_{W_j}`` expanded as
    ``H = Σ A_jᵀ W_j A_j``, ``f = −Σ A_jᵀ W_j r_j`` over the task matrices
    ``A_j`` written out on the whole x (eqs. 94, 95, 99, 100, 102 and the frame
    tasks), and the contact rows come from each contact placed in the world
    (:meth:`ContactTask.world_contact`, then
    :func:`~ecmp_viz.geometry.constraints.contact_inequalities` in world axes).

    Raises:
        WbcInputError: no contact, or a frame task on a contact frame.
    """
    if not contacts:
        raise WbcInputError("at least one contact is required")
    g = wbc.gains
    model, data = wbc.model, wbc.data
    q, v = wbc._q, wbc._v
    M, h, com = wbc._M, wbc._h, wbc.com
    nv = model.nv
    nj = nv - 6
    dims = tuple(c.dim for c in contacts)
    nw = sum(dims)
    nx = nv + nw
    LWA = pin.LOCAL_WORLD_ALIGNED

    # per contact: Jacobian, drift J̇v, pose, placement in x
    Jc = np.zeros((nw, nv))
    bias = np.zeros(nw)
    S_f = np.zeros((3, nw))
    S_t = np.zeros((3, nw))
    ineq: list[tuple[np.ndarray, np.ndarray]] = []
    offs = 0
    for c, d in zip(contacts, dims, strict=True):
        fid = wbc.robot.frame_id(c.frame)
        J = pin.getFrameJacobian(model, data, fid, LWA)[:d]
        jdv = pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector[:d]
        Jc[offs : offs + d] = J
        # J a + J̇ v = a_des − k_c (J v − v_des)   (a_des = v_des = 0: keep still)
        a_des, v_des = np.zeros(d), np.zeros(d)
        motion = None if command.contact_motion is None else command.contact_motion.get(c.frame)
        if motion is not None:
            v_des = np.asarray(motion[0], float)[:d]
            a_des = np.asarray(motion[1], float)[:d]
        bias[offs : offs + d] = jdv + g.kd_contact * (J @ v - v_des) - a_des
        p, R = data.oMf[fid].translation.copy(), data.oMf[fid].rotation.copy()
        S_f[:, offs : offs + 3] = np.eye(3)
        S_t[:, offs : offs + d] = _torque_about_com_map(p, com, d)
        world = c.world_contact(p, R) if c.in_frame else c.contact
        A_w, b_w = contact_inequalities(world, c.kinds)
        A_rows = np.zeros((A_w.shape[0], nx))
        A_rows[:, nv + offs : nv + offs + d] = A_w
        ineq.append((A_rows, b_w))
        offs += d

    # ---- cost: explicit task matrices on x = [a; w]
    W_f, w_tau = task_weights(g, strategies)
    sel_w = np.hstack([np.zeros((nw, nv)), np.eye(nw)])
    sel_a = np.hstack([np.eye(nv), np.zeros((nv, nw))])
    v_ref = np.zeros(nv) if command.v_ref is None else np.asarray(command.v_ref, float)
    dq = pin.difference(model, command.q_ref, q)  # q ⊖ q_ref
    a_joint_ref = -g.kp_joint * dq[6:] - g.kd_joint * (v[6:] - v_ref[6:])
    a_base_ref = -g.kp_base * dq[3:6] - g.kd_base * (v[3:6] - v_ref[3:6])
    reg = np.concatenate([np.full(c.dim, c.regularization) for c in contacts])
    tasks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = [  # (A_j, r_j, diag W_j)
        (S_f @ sel_w, np.asarray(command.f_cmd, float).reshape(3), W_f),  # eqs. 94, 99
        (S_t @ sel_w, np.asarray(command.tau_c_cmd, float).reshape(3), np.full(3, w_tau)),
        (sel_a[6:], a_joint_ref, np.full(nj, g.w_posture)),  # eq. 102
        (sel_a[3:6], a_base_ref, np.full(3, g.w_base)),
        (sel_a, np.zeros(nv), np.full(nv, g.w_acc)),
        (sel_w, np.zeros(nw), g.w_wrench * reg),  # eq. 100, w^d = 0
    ]
    active = {c.frame for c in contacts}
    for ft in command.frame_tasks:
        if ft.frame in active:
            raise WbcInputError(f"frame task {ft.frame!r}: the frame is also a contact")
        fid = wbc.robot.frame_id(ft.frame)
        J = pin.getFrameJacobian(model, data, fid, LWA)
        jdv = pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector
        A_ft = np.hstack([J, np.zeros((6, nw))])
        r_ft = np.asarray(ft.a_des, float).reshape(6) - jdv
        tasks.append((A_ft, r_ft, np.broadcast_to(np.asarray(ft.weight, float), (6,)).copy()))
    H = sum(A_j.T @ (W_j[:, None] * A_j) for A_j, _r, W_j in tasks)
    f = -sum(A_j.T @ (W_j * r_j) for A_j, r_j, W_j in tasks)

    # ---- constraints
    M_b, M_q, h_b, h_q = M[:6], M[6:], h[:6], h[6:]
    rows: list[tuple[np.ndarray, np.ndarray, np.ndarray, int]] = [  # (A, lo, hi, sense)
        (np.hstack([M_b, -Jc[:, :6].T]), -h_b, -h_b, EQUALITY),  # eq. 85, base rows
        (np.hstack([Jc, np.zeros((nw, nw))]), -bias, -bias, EQUALITY),  # contacts still
        (  # eq. 107: −τ_max ≤ M_q a + h_q − J_qᵀ w ≤ τ_max
            np.hstack([M_q, -Jc[:, 6:].T]),
            -wbc.tau_max - h_q,
            wbc.tau_max - h_q,
            0,
        ),
    ]
    for A_rows, b_w in ineq:
        rows.append((A_rows, np.full(b_w.shape[0], NO_LOWER), b_w, 0))
    jl, lo, hi = joint_limit_bounds(g, wbc.q_min, wbc.q_max, q, v)
    if jl:
        A_jl = np.zeros((len(jl), nx))
        A_jl[np.arange(len(jl)), 6 + np.asarray(jl)] = 1.0
        rows.append((A_jl, np.asarray(lo), np.asarray(hi), 0))
    return QpProblem(
        H=np.asarray(H),
        f=np.asarray(f),
        A=np.vstack([r[0] for r in rows]),
        bu=np.concatenate([r[2] for r in rows]),
        bl=np.concatenate([r[1] for r in rows]),
        sense=np.concatenate([np.full(r[0].shape[0], r[3], np.int32) for r in rows]),
        nv=nv,
        n_eq=6 + nw,
        n_limit=len(jl),
        frames=tuple(c.frame for c in contacts),
        dims=dims,
        Jc=Jc,
        S_f=S_f,
        S_t=S_t,
        M_q=M_q,
        h_q=h_q,
    )
