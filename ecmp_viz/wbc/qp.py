"""Inverse-dynamics whole-body QP (the paper's Appendix C allows this variant).

Per 1 ms tick, with pinocchio dynamics and daqp:

    min_{a, w}  Σ_j ½ ‖W_j (A_j [a; w] − r_j)‖²                       (cf. eq. 98)
    s.t.  M_b a + h_b = J_bᵀ w            floating-base rows of eq. (85)
          J_i a + J̇_i v = −k_c J_i v      contacts keep still (damped)
          −τ_max ≤ M_q a + h_q − J_qᵀ w ≤ τ_max            (eq. 107, limits)
          A_i w_i ≤ b_i                    contact constraints (2)-(7), hand limits

Tasks, by weight (paper C.6: Q_c,1:2 > Q_c,3 > Q_c,4:6, Q_l > Q_x > Q_w):
    1. horizontal CoM force Σ f_i,xy = f_cmd,xy                    (eq. 94, 99)
    2. vertical CoM force Σ f_i,z = f_cmd,z   (height variation when relaxed)
       torque about the CoM Σ (f_i × (x − x_i) + τ_i) = τ_c_cmd     (eq. 59, 95; hip
       strategy when relaxed)
    3. posture: joint and base-orientation reference accelerations (eq. 102)
    4. contact-wrench regularisation (eq. 100 with w^d = 0).
Switching the hip (height) strategy off raises the torque (vertical force) task
above the horizontal one, so the QP then sacrifices the commanded horizontal
force instead of generating angular momentum (height change).

w_i is contact i's wrench at its frame origin, world-aligned axes ([f, τ] for a
surface contact, f for a point contact), the convention of
:func:`ecmp_viz.geometry.constraints.contact_inequalities`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import daqp
import numpy as np
import pinocchio as pin

from ecmp_viz.errors import EcmpVizError, SolverError
from ecmp_viz.geometry.constraints import contact_inequalities
from ecmp_viz.geometry.contacts import PointContact, SurfaceContact
from ecmp_viz.model.robot import RobotModel


class WbcInputError(EcmpVizError, ValueError):
    """A command or contact given to the whole-body controller is malformed."""


@dataclass(frozen=True)
class Strategies:
    """Which reaction strategies the QP may use (the ankle strategy is always on).

    Attributes:
        hip: allow a torque about the CoM different from τ_c_cmd (angular momentum).
        height: allow a vertical CoM force different from f_cmd,z (height variation).
    """

    hip: bool = True
    height: bool = True

    @classmethod
    def parse(cls, text: str) -> Strategies:
        """From the CLI comma list: ankle, hip, height, step, hhv (= hip,height), all."""
        names = {s.strip() for s in text.split(",") if s.strip()}
        valid = {"ankle", "hip", "height", "step", "hhv", "all"}
        if not names <= valid:
            raise WbcInputError(f"--strategies: unknown {sorted(names - valid)}; valid {valid}")
        if "hhv" in names or "all" in names:
            names |= {"hip", "height"}
        return cls(hip="hip" in names, height="height" in names)


@dataclass(frozen=True)
class ContactTask:
    """A contact the controller uses: a robot frame and its constraint geometry.

    Attributes:
        frame: robot frame whose origin is the contact position (e.g. ``left_sole``).
        contact: geometry (position, orientation, limits) at this tick.
        kinds: constraint kinds for surface contacts (None = all: CoP, friction,
            torsion); unilaterality is always included.
    """

    frame: str
    contact: SurfaceContact | PointContact
    kinds: tuple[str, ...] | None = None

    @property
    def dim(self) -> int:
        """Wrench dimension: 6 (surface) or 3 (point)."""
        return 3 if isinstance(self.contact, PointContact) else 6


@dataclass(frozen=True)
class WbcGains:
    """Task weights (on residuals in N, N·m, rad/s²) and reference gains.

    Attributes:
        w_force_xy: horizontal CoM force task [1/N²].
        w_force_z: vertical CoM force task [1/N²].
        w_torque: torque about the CoM task [1/(N·m)²].
        w_posture: joint reference accelerations [s⁴/rad²].
        w_base: base angular reference accelerations [s⁴/rad²].
        w_wrench: contact wrench regularisation.
        w_acc: acceleration regularisation.
        strict_factor: multiplies w_torque / w_force_z when hip / height is off.
        kp_joint, kd_joint: posture PD [1/s², 1/s].
        kp_base, kd_base: base orientation PD [1/s², 1/s].
        kd_contact: contact velocity damping [1/s].
    """

    w_force_xy: float = 1.0
    w_force_z: float = 1e-2
    w_torque: float = 3e-2
    w_posture: float = 1e-3
    w_base: float = 1e-2
    w_wrench: float = 1e-7
    w_acc: float = 1e-7
    strict_factor: float = 1e3
    kp_joint: float = 100.0
    kd_joint: float = 20.0
    kp_base: float = 100.0
    kd_base: float = 20.0
    kd_contact: float = 20.0


@dataclass(frozen=True)
class WbcCommand:
    """What the balance/recovery layer asks of the whole-body controller.

    Attributes:
        f_cmd: commanded CoM force (contact forces only) [N], world, (3,) (eq. 94).
        tau_c_cmd: commanded torque about the CoM [N·m], world axes, (3,) (eq. 95).
        q_ref: reference configuration (pinocchio layout) for the posture task;
            its base orientation is the base-orientation reference.
        v_ref: reference velocity (default zero).
    """

    f_cmd: np.ndarray
    tau_c_cmd: np.ndarray
    q_ref: np.ndarray
    v_ref: np.ndarray | None = None


@dataclass(frozen=True)
class WbcResult:
    """One tick's solution, with what it realises.

    Attributes:
        tau: joint torques [N·m] (pinocchio joint order).
        a: generalised accelerations (pinocchio convention).
        wrenches: {frame: w_i} contact wrenches (world axes, at the frame).
        f_realized: Σ f_i [N] (the CoM force the QP delivers).
        tau_c_realized: Σ (f_i × (x − x_i) + τ_i) [N·m].
        status: daqp exit flag (1 = optimal).
        solve_time_s: wall time of the daqp call [s].
        build_time_s: wall time of dynamics + problem assembly [s].
        com: CoM used [m].
    """

    tau: np.ndarray
    a: np.ndarray
    wrenches: dict[str, np.ndarray]
    f_realized: np.ndarray
    tau_c_realized: np.ndarray
    status: int
    solve_time_s: float
    build_time_s: float
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def ok(self) -> bool:
        """True when daqp reports an optimal solution."""
        return self.status == 1


def _skew(r: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


class WholeBodyController:
    """The inverse-dynamics QP. One instance per robot; ``step`` once per tick."""

    def __init__(self, robot: RobotModel, gains: WbcGains | None = None) -> None:
        self.robot = robot
        self.gains = gains or WbcGains()
        self.model = robot.model
        self.data = robot.model.createData()
        n = robot.nv - 6
        self.tau_max = np.array(self.model.effortLimit[6:], dtype=float)
        if self.tau_max.shape != (n,):
            raise WbcInputError("effort limits missing from the model")
        self._last_x: np.ndarray | None = None

    def step(
        self,
        q: np.ndarray,
        v: np.ndarray,
        command: WbcCommand,
        contacts: Sequence[ContactTask],
        strategies: Strategies = Strategies(),
    ) -> WbcResult:
        """Solve one tick.

        Args:
            q, v: measured state (pinocchio conventions, see :mod:`ecmp_viz.model.robot`).
            command: commanded CoM force / torque and posture reference.
            contacts: active contacts (at least one).
            strategies: hip / height switches.

        Returns:
            The result; on a solver failure the torques are gravity compensation
            with zero contact forces and ``status`` != 1 (never raises for that).
        """
        t0 = time.perf_counter()
        g = self.gains
        model, data = self.model, self.data
        nv = model.nv
        nj = nv - 6
        if not contacts:
            raise WbcInputError("at least one contact is required")
        f_cmd = np.asarray(command.f_cmd, float).reshape(3)
        tau_c_cmd = np.asarray(command.tau_c_cmd, float).reshape(3)

        pin.computeAllTerms(model, data, q, v)  # M, nle, joint Jacobians, com
        M = np.triu(data.M) + np.triu(data.M, 1).T
        h = data.nle.copy()
        com = data.com[0].copy()
        pin.forwardKinematics(model, data, q, v, np.zeros(nv))
        pin.updateFramePlacements(model, data)

        dims = [c.dim for c in contacts]
        nw = int(sum(dims))
        nx = nv + nw
        Jc = np.zeros((nw, nv))
        bias = np.zeros(nw)
        S_f = np.zeros((3, nw))
        S_t = np.zeros((3, nw))
        ineq_A, ineq_b = [], []
        offs = 0
        for c, d in zip(contacts, dims, strict=True):
            fid = self.robot.frame_id(c.frame)
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            acc = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            Jc[offs : offs + d] = J[:d]
            bias[offs : offs + d] = acc.vector[:d] + g.kd_contact * (J[:d] @ v)
            x_i = data.oMf[fid].translation
            S_f[:, offs : offs + 3] = np.eye(3)
            S_t[:, offs : offs + 3] = -_skew(com - x_i)
            if d == 6:
                S_t[:, offs + 3 : offs + 6] = np.eye(3)
            A_i, b_i = contact_inequalities(c.contact, c.kinds)
            blk = np.zeros((A_i.shape[0], nx))
            blk[:, nv + offs : nv + offs + d] = A_i
            ineq_A.append(blk)
            ineq_b.append(b_i)
            offs += d

        # ---- cost: Σ W (A x - r)²
        H = np.zeros((nx, nx))
        f_lin = np.zeros(nx)

        def add(A_rows: np.ndarray, r: np.ndarray, w: np.ndarray | float, cols: slice) -> None:
            Aw = A_rows * (np.broadcast_to(w, r.shape)[:, None])
            H[cols, cols] += A_rows.T @ Aw
            f_lin[cols] -= Aw.T @ r

        ws = slice(nv, nx)
        w_tau = g.w_torque * (1.0 if strategies.hip else g.strict_factor)
        w_fz = g.w_force_z * (1.0 if strategies.height else g.strict_factor)
        add(S_f, f_cmd, np.array([g.w_force_xy, g.w_force_xy, w_fz]), ws)
        add(S_t, tau_c_cmd, w_tau, ws)
        # posture: joints and base angular acceleration (eq. 102)
        v_ref = np.zeros(nv) if command.v_ref is None else command.v_ref
        dq = pin.difference(model, command.q_ref, q)  # q ⊖ q_ref, tangent at q_ref
        a_ref = -g.kp_joint * dq[6:] - g.kd_joint * (v[6:] - v_ref[6:])
        Sel = np.zeros((nj, nv))
        Sel[:, 6:] = np.eye(nj)
        add(Sel, a_ref, g.w_posture, slice(0, nv))
        a_base_ref = -g.kp_base * dq[3:6] - g.kd_base * (v[3:6] - v_ref[3:6])
        Sb = np.zeros((3, nv))
        Sb[:, 3:6] = np.eye(3)
        add(Sb, a_base_ref, g.w_base, slice(0, nv))
        H[ws, ws] += g.w_wrench * np.eye(nw)
        H[:nv, :nv] += g.w_acc * np.eye(nv)

        # ---- constraints
        eq_A = np.zeros((6 + nw, nx))
        eq_b = np.zeros(6 + nw)
        eq_A[:6, :nv] = M[:6]
        eq_A[:6, nv:] = -Jc[:, :6].T
        eq_b[:6] = -h[:6]
        eq_A[6:, :nv] = Jc
        eq_b[6:] = -bias
        tq_A = np.hstack([M[6:], -Jc[:, 6:].T])
        A = np.vstack([eq_A, tq_A, *ineq_A])
        n_in = int(sum(b.shape[0] for b in ineq_b))
        bu = np.concatenate([eq_b, self.tau_max - h[6:], *ineq_b])
        bl = np.concatenate([eq_b, -self.tau_max - h[6:], np.full(n_in, -1e30)])
        sense = np.zeros(A.shape[0], dtype=np.int32)
        sense[: 6 + nw] = 5
        t1 = time.perf_counter()
        x, _, status, _ = daqp.solve(H, f_lin, A, bu, bl, sense)
        t2 = time.perf_counter()

        if status != 1:
            tau = np.clip(h[6:], -self.tau_max, self.tau_max)
            self._last_x = None
            zero = {c.frame: np.zeros(d) for c, d in zip(contacts, dims, strict=True)}
            return WbcResult(
                tau,
                np.zeros(nv),
                zero,
                np.zeros(3),
                np.zeros(3),
                int(status),
                t2 - t1,
                t1 - t0,
                com,
            )
        a, w = x[:nv], x[nv:]
        tau = M[6:] @ a + h[6:] - Jc[:, 6:].T @ w
        wrenches, offs = {}, 0
        for c, d in zip(contacts, dims, strict=True):
            wrenches[c.frame] = w[offs : offs + d].copy()
            offs += d
        return WbcResult(
            np.clip(tau, -self.tau_max, self.tau_max),
            a,
            wrenches,
            S_f @ w,
            S_t @ w,
            int(status),
            t2 - t1,
            t1 - t0,
            com,
        )


def check_result(result: WbcResult) -> WbcResult:
    """Raise :class:`SolverError` unless the QP solved (for callers that must not go on)."""
    if not result.ok:
        raise SolverError(f"whole-body QP failed with daqp exit flag {result.status}")
    return result
