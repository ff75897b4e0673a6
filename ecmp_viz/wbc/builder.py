"""The hot builder of the whole-body QP: one cached problem per contact list, filled in place.

Per contact list (:class:`CachedProblem`) H, f, A, the bounds and the senses are
allocated once, with everything that does not change between ticks already in
place: zeros, the equality senses, the force selection S_f, the wrench
regularisation, the contact rows of world-fixed contacts and all contact
right-hand sides. :meth:`CachedProblem.fill` rewrites only the state-dependent
blocks (dynamics rows, contact Jacobians and drifts, the torque map S_t, the
rotated rows of frame-attached contacts, the task gradient). Its arithmetic is
operation for operation the one runs were made with (per-contact products, the
same order of sums), so runs stay bit-identical; :func:`ecmp_viz.wbc.problem.
build_reference` is the plain assembly a test compares it with.

daqp copies its inputs: the arrays may be rewritten after the solve.
"""

from __future__ import annotations

import operator
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from ecmp_viz.geometry.constraints import contact_inequalities
from ecmp_viz.wbc.problem import EQUALITY, NO_LOWER, QpProblem, joint_limit_bounds, task_weights
from ecmp_viz.wbc.strategies import Strategies
from ecmp_viz.wbc.tasks import ContactTask, WbcCommand, WbcGains, WbcInputError

if TYPE_CHECKING:
    from ecmp_viz.wbc.qp import WholeBodyController

_LWA = pin.LOCAL_WORLD_ALIGNED
_get_jacobian = pin.getFrameJacobian
_get_drift = pin.getFrameClassicalAcceleration


class _ContactSlot:
    """One contact's place in a cached problem: views into its arrays."""

    __slots__ = (
        "task",
        "frame",
        "fid",
        "d",
        "offs",
        "jc",
        "bias",
        "st",
        "a_f",
        "a_t",
        "A_f",
        "A_t",
    )

    def __init__(
        self, task: ContactTask, fid: int, d: int, offs: int, lay: CachedProblem, rows: slice
    ) -> None:
        nv = lay.nv
        A_l, _b = contact_inequalities(task.contact, task.kinds)
        self.task, self.frame, self.fid, self.d, self.offs = task, task.frame, fid, d, offs
        self.jc = lay.Jc[offs : offs + d]
        self.bias = lay.bias[offs : offs + d]
        self.st = lay.S_t[:, offs : offs + 3]
        # local rows (force / torque columns) and their place in A
        self.A_f = A_l if d == 3 else A_l[:, :3]
        self.A_t: np.ndarray | None = None if d == 3 else A_l[:, 3:]
        self.a_f: np.ndarray | None = lay.A[rows, nv + offs : nv + offs + 3]
        self.a_t: np.ndarray | None = None if d == 3 else lay.A[rows, nv + offs + 3 : nv + offs + 6]


class CachedProblem:
    """The preallocated QP of one contact list (see the module docstring)."""

    def __init__(self, wbc: WholeBodyController, contacts: tuple[ContactTask, ...]) -> None:
        g = wbc.gains
        nv = wbc.model.nv
        nj = nv - 6
        self.contacts = contacts
        self.nv = nv
        self.dims = tuple(c.dim for c in contacts)
        self.frames = tuple(c.frame for c in contacts)
        self.nw = nw = int(sum(self.dims))
        self.nx = nx = nv + nw
        self.n_eq = n_eq = 6 + nw
        reg = np.concatenate([np.full(c.dim, c.regularization) for c in contacts])
        self.D_wrench = g.w_wrench * np.diag(reg)
        self.S_f = np.zeros((3, nw))
        self.S_t = np.zeros((3, nw))
        self.Jc = np.zeros((nw, nv))
        self.bias = np.zeros(nw)
        blocks, rows_b = [], []
        offs, r0 = 0, n_eq + nj
        for c, d in zip(contacts, self.dims, strict=True):
            A_l, b_i = contact_inequalities(c.contact, c.kinds)
            blocks.append((slice(r0, r0 + b_i.shape[0]), slice(nv + offs, nv + offs + d), A_l))
            rows_b.append(b_i)
            self.S_f[0, offs], self.S_f[1, offs + 1], self.S_f[2, offs + 2] = 1.0, 1.0, 1.0
            if d == 6:
                self.S_t[0, offs + 3], self.S_t[1, offs + 4], self.S_t[2, offs + 5] = 1.0, 1.0, 1.0
            offs += d
            r0 += b_i.shape[0]
        self.A = np.zeros((r0, nx))
        for rows, cols, A_l in blocks:  # world-fixed contacts keep these rows
            self.A[rows, cols] = A_l
        self.bu = np.empty(r0)
        self.bl = np.empty(r0)
        self.bu[n_eq + nj :] = np.concatenate(rows_b)
        self.bl[n_eq + nj :] = NO_LOWER
        self.sense = np.zeros(r0, dtype=np.int32)
        self.sense[:n_eq] = EQUALITY
        self.H = np.zeros((nx, nx))
        self.f = np.zeros(nx)
        diag = np.full(nv, g.w_acc)
        diag[3:6] += g.w_base
        diag[6:] += g.w_posture
        self.H_acc = np.diag(diag)
        self.H[:nv, :nv] = self.H_acc
        self._frame_tasks_written = False
        self._force: dict[tuple[bool, bool], tuple[np.ndarray, np.ndarray]] = {}
        self._w_tau: dict[tuple[bool, bool], float] = {}
        self.slots: list[_ContactSlot] = []
        offs = 0
        for c, d, (rows, _cols, _A) in zip(contacts, self.dims, blocks, strict=True):
            slot = _ContactSlot(c, wbc.robot.frame_id(c.frame), d, offs, self, rows)
            if not c.in_frame:  # world-fixed: its rows stay as written above
                slot.a_f = None
                slot.a_t = None
            self.slots.append(slot)
            offs += d
        # views of the blocks rewritten every tick
        self._A_base_a = self.A[:6, :nv]
        self._A_base_w = self.A[:6, nv:]
        self._A_still_a = self.A[6:n_eq, :nv]
        self._A_tau_a = self.A[n_eq : n_eq + nj, :nv]
        self._A_tau_w = self.A[n_eq : n_eq + nj, nv:]
        self._H_ww = self.H[nv:, nv:]
        self._H_aa = self.H[:nv, :nv]
        self._f_w = self.f[nv:]
        self._f_base = self.f[3:6]
        self._f_joint = self.f[6:nv]
        self.problem = QpProblem(
            self.H,
            self.f,
            self.A,
            self.bu,
            self.bl,
            self.sense,
            nv,
            n_eq,
            0,
            self.frames,
            self.dims,
            self.Jc,
            self.S_f,
            self.S_t,
            wbc._M[6:],
            wbc._h[6:],
        )

    def _weights(self, g: WbcGains, strategies: Strategies) -> tuple[np.ndarray, np.ndarray, float]:
        """(S_fᵀ W_f S_f, W_f, w_τ) for the switches (:func:`task_weights`, cached)."""
        key = (strategies.hip, strategies.height)  # both: the ankle-only case differs
        hit = self._force.get(key)
        if hit is None:
            W_f, w_tau = task_weights(g, strategies)
            hit = ((self.S_f.T * W_f) @ self.S_f, W_f)
            self._force[key] = hit
            self._w_tau[key] = w_tau
        w_tau = self._w_tau[key]
        return hit[0], hit[1], w_tau

    def fill(
        self, wbc: WholeBodyController, command: WbcCommand, strategies: Strategies
    ) -> QpProblem:
        """Write this tick's blocks at the controller's last ``update``; the problem."""
        g = wbc.gains
        model, data = wbc.model, wbc.data
        q, v = wbc._q, wbc._v
        nv = self.nv
        M, h, com = wbc._M, wbc._h, wbc.com
        kd = g.kd_contact
        motions = command.contact_motion
        oMf_all = data.oMf
        for s in self.slots:
            d = s.d
            J = _get_jacobian(model, data, s.fid, _LWA)
            acc = _get_drift(model, data, s.fid, _LWA).vector
            if d == 6:
                s.jc[...] = J
                s.bias[...] = acc + kd * J.dot(v)  # ndarray.dot: the same gemv as @, less overhead
            else:
                Jd = J[:d]
                s.jc[...] = Jd
                s.bias[...] = acc[:d] + kd * Jd.dot(v)
            motion = None if motions is None else motions.get(s.frame)
            if motion is not None:  # the support moves: track its velocity/acceleration
                v_des, a_des = motion
                s.bias[...] -= np.asarray(a_des, float)[:d] + kd * np.asarray(v_des, float)[:d]
            oMf = oMf_all[s.fid]
            r0, r1, r2 = (com - oMf.translation).tolist()
            # f × r = −[r]× f  (eq. 59), r = x − x_i
            st = s.st
            st[0, 1], st[0, 2] = r2, -r1
            st[1, 0], st[1, 2] = -r2, r0
            st[2, 0], st[2, 1] = r1, -r0
            if s.a_f is not None:  # rotate the contact's local rows into the world
                RT = oMf.rotation.T
                s.a_f[...] = s.A_f @ RT
                if s.a_t is not None and s.A_t is not None:
                    s.a_t[...] = s.A_t @ RT

        # ---- cost ½ Σ_j w_j ‖A_j x − r_j‖²
        S_t = self.S_t
        P_f, W_f, w_tau = self._weights(g, strategies)
        f_cmd = np.asarray(command.f_cmd, float).reshape(3)
        tau_c_cmd = np.asarray(command.tau_c_cmd, float).reshape(3)
        self._H_ww[...] = P_f + w_tau * (S_t.T @ S_t) + self.D_wrench
        self._f_w[...] = -(self.S_f.T @ (W_f * f_cmd)) - w_tau * (S_t.T @ tau_c_cmd)
        dq = pin.difference(model, command.q_ref, q)  # q ⊖ q_ref
        if command.v_ref is None:  # v − 0 is v: skip the subtraction
            a_ref = -g.kp_joint * dq[6:] - g.kd_joint * v[6:]
            a_base_ref = -g.kp_base * dq[3:6] - g.kd_base * v[3:6]
        else:
            v_ref = command.v_ref
            a_ref = -g.kp_joint * dq[6:] - g.kd_joint * (v[6:] - v_ref[6:])
            a_base_ref = -g.kp_base * dq[3:6] - g.kd_base * (v[3:6] - v_ref[3:6])
        f = self.f
        if self._frame_tasks_written:  # the acceleration block and f[:3] were changed
            self._H_aa[...] = self.H_acc
            f[:3] = 0.0
            self._frame_tasks_written = False
        self._f_base[...] = -g.w_base * a_base_ref
        self._f_joint[...] = -g.w_posture * a_ref
        if command.frame_tasks:
            H = self.H
            for ft in command.frame_tasks:
                if ft.frame in self.frames:
                    raise WbcInputError(f"frame task {ft.frame!r}: the frame is also a contact")
                fid = wbc.robot.frame_id(ft.frame)
                J = _get_jacobian(model, data, fid, _LWA)
                jdv = _get_drift(model, data, fid, _LWA)
                w_ft = ft.weight
                if type(w_ft) is float:  # a scalar weight: the same products, unbroadcast
                    W_col: float | np.ndarray = w_ft
                    W: float | np.ndarray = w_ft
                else:
                    W = np.broadcast_to(np.asarray(w_ft, float), (6,))
                    W_col = W[:, None]
                H[:nv, :nv] += J.T @ (W_col * J)
                f[:nv] += J.T @ (W * (jdv.vector - np.asarray(ft.a_des, float).reshape(6)))
            self._frame_tasks_written = True

        # ---- constraints: dynamics + contact equalities, torque limits (contact rows above)
        Jc, bu, bl = self.Jc, self.bu, self.bl
        n_eq, nj = self.n_eq, nv - 6
        # ufuncs with out=: the values of ``block[...] = -X`` etc., without the temporaries
        neg, sub = np.negative, np.subtract
        self._A_base_a[...] = M[:6]
        neg(Jc[:, :6].T, out=self._A_base_w)
        neg(h[:6], out=bu[:6])
        self._A_still_a[...] = Jc
        neg(self.bias, out=bu[6:n_eq])
        bl[:n_eq] = bu[:n_eq]
        M_q, h_q = M[6:], h[6:]
        self._A_tau_a[...] = M_q
        neg(Jc[:, 6:].T, out=self._A_tau_w)
        sub(wbc.tau_max, h_q, out=bu[n_eq : n_eq + nj])
        sub(wbc._neg_tau_max, h_q, out=bl[n_eq : n_eq + nj])  # −τ_max − h_q
        prob = self.problem
        prob.M_q, prob.h_q = M_q, h_q
        if g.joint_limit_horizon_s is None:
            return prob
        jl_rows, jl_lo, jl_hi = joint_limit_bounds(g, wbc.q_min, wbc.q_max, q, v)
        if not jl_rows:
            return prob
        # joints near a position limit: their rows after the contact rows (new arrays)
        n0, k = self.A.shape[0], len(jl_rows)
        A_j = np.zeros((n0 + k, self.nx))
        A_j[:n0] = self.A
        A_j[n0 + np.arange(k), 6 + np.asarray(jl_rows)] = 1.0
        return QpProblem(
            self.H,
            self.f,
            A_j,
            np.concatenate((bu, np.asarray(jl_hi, float))),  # = np.r_[bu, jl_hi]
            np.concatenate((bl, np.asarray(jl_lo, float))),
            np.concatenate((self.sense, np.zeros(k, dtype=np.int32))),
            nv,
            n_eq,
            k,
            self.frames,
            self.dims,
            Jc,
            self.S_f,
            S_t,
            M_q,
            h_q,
        )


class ProblemCache:
    """The :class:`CachedProblem` of each contact list a controller has seen (bounded)."""

    def __init__(self, max_lists: int = 8) -> None:
        self.max_lists = max_lists
        self._by_ids: dict[tuple[int, ...], CachedProblem] = {}
        self._last: CachedProblem | None = None

    def get(self, wbc: WholeBodyController, contacts: Sequence[ContactTask]) -> CachedProblem:
        """The cached problem of ``contacts`` (built on first use)."""
        if not contacts:
            raise WbcInputError("at least one contact is required")
        last = self._last
        if (
            last is not None
            and len(contacts) == len(last.contacts)
            and all(map(operator.is_, contacts, last.contacts))
        ):  # the same contacts as last tick (identity, C speed)
            return last
        key = tuple(map(id, contacts))
        lay = self._by_ids.get(key)
        if lay is None or any(a is not b for a, b in zip(lay.contacts, contacts, strict=True)):
            if len(self._by_ids) >= self.max_lists:
                self._by_ids.pop(next(iter(self._by_ids)))
            lay = CachedProblem(wbc, tuple(contacts))
            self._by_ids[key] = lay
        self._last = lay
        return lay
