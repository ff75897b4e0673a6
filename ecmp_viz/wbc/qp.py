"""Inverse-dynamics whole-body QP (the paper's Appendix C allows this variant).

Per 1 ms tick, with pinocchio dynamics and daqp:

    min_{a, w}  Σ_j ½ ‖W_j (A_j [a; w] − r_j)‖²                       (cf. eq. 98)
    s.t.  M_b a + h_b = J_bᵀ w            floating-base rows of eq. (85)
          J_i a + J̇_i v = −k_c J_i v      contacts keep still (damped; relative to
                                           a moving support: WbcCommand.contact_motion)
          −τ_max ≤ M_q a + h_q − J_qᵀ w ≤ τ_max            (eq. 107, limits)
          a_j ≤ 2 (q_max − m − q_j − v_j T) / T² (and ≥ for q_min) joint limits
          A_i w_i ≤ b_i                    contact constraints (2)-(7), hand limits

Tasks, by weight (paper C.6: Q_c,1:2 > Q_c,3 > Q_c,4:6, Q_l > Q_x > Q_w):
    1. horizontal CoM force Σ f_i,xy = f_cmd,xy                    (eq. 94, 99)
    2. vertical CoM force Σ f_i,z = f_cmd,z   (height variation when relaxed)
       torque about the CoM Σ (f_i × (x − x_i) + τ_i) = τ_c_cmd     (eq. 59, 95; hip
       strategy when relaxed)
    3. posture: joint and base-orientation reference accelerations (eq. 102)
    4. contact-wrench regularisation (eq. 100 with w^d = 0).
Frame tasks (:class:`FrameTask`, e.g. the swing foot while walking) add
``½ ‖W (J_f a + J̇_f v − a_des)‖²`` to the cost; a foot is a contact (wrench
variables, "keeps still" rows) or a frame task, never both: contact switching
(double ↔ single support) is the caller choosing the contact list per tick.
Switching the hip (height) strategy off raises the torque (vertical force) task
above the horizontal one, so the QP then sacrifices the commanded horizontal
force instead of generating angular momentum (height change).

w_i is contact i's wrench at its frame origin, world-aligned axes ([f, τ] for a
surface contact, f for a point contact), the convention of
:func:`ecmp_viz.geometry.constraints.contact_inequalities`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import daqp
import numpy as np
import pinocchio as pin

from ecmp_viz.errors import EcmpVizError, SolverError
from ecmp_viz.geometry.constraints import contact_inequalities
from ecmp_viz.geometry.contacts import PointContact, SurfaceContact
from ecmp_viz.model.robot import RobotModel
from ecmp_viz.wbc.hold import FailureHold

_log = logging.getLogger(__name__)


class WbcInputError(EcmpVizError, ValueError):
    """A command or contact given to the whole-body controller is malformed."""


@dataclass(frozen=True)
class Strategies:
    """Which reaction strategies the QP may use (the ankle strategy is always on).

    Attributes:
        hip: allow a torque about the CoM different from τ_c_cmd (angular momentum).
        height: allow a vertical CoM force different from f_cmd,z (height variation).
        step: the step strategy (eqs. 75–78): touchdown adjustment while walking,
            step-in-place trigger while standing (``ecmp_viz.sim.walking``; scenarios
            without a walk config stand still whatever the flag).
    """

    hip: bool = True
    height: bool = True
    step: bool = False

    @property
    def hhv(self) -> bool:
        """The hip/height branch of the recovery law (eq. 74) is on."""
        return self.hip or self.height

    @property
    def names(self) -> tuple[str, ...]:
        """The enabled strategies, ankle first (for logs)."""
        flags = (("hip", self.hip), ("height", self.height), ("step", self.step))
        return ("ankle", *(n for n, on in flags if on))

    @classmethod
    def parse(cls, text: str) -> Strategies:
        """From the CLI comma list: ankle, hip, height, step, hhv (= hip,height), all."""
        names = {s.strip() for s in str(text).split(",") if s.strip()}
        valid = ("ankle", "hip", "height", "step", "hhv", "all")
        if not names or not names <= set(valid):
            bad = sorted(names - set(valid)) or [text]
            raise WbcInputError(f"--strategies: unknown {bad}; valid: {', '.join(valid)}")
        if "hhv" in names or "all" in names:
            names |= {"hip", "height"}
        if "all" in names:
            names.add("step")
        return cls(hip="hip" in names, height="height" in names, step="step" in names)


@dataclass(frozen=True)
class ContactTask:
    """A contact the controller uses: a robot frame and its constraint geometry.

    Attributes:
        frame: robot frame whose origin is the contact position (e.g. ``left_sole``).
        contact: constraint geometry. With ``in_frame=True`` (default) it is given
            in the frame's own coordinates (position at the origin) and moves with
            the measured frame pose; with ``in_frame=False`` it is fixed in the
            world (e.g. the hand's point contact on the bar).
        kinds: constraint kinds for surface contacts (None = all: CoP, friction,
            torsion); unilaterality is always included.
        in_frame: see ``contact``.
        regularization: multiplier of the wrench regularisation weight (eq. 100)
            for this contact (larger: the QP uses this contact less).
    """

    frame: str
    contact: SurfaceContact | PointContact
    kinds: tuple[str, ...] | None = None
    in_frame: bool = True
    regularization: float = 1.0

    def __post_init__(self) -> None:
        if self.in_frame and np.linalg.norm(self.contact.position) > 1e-12:
            raise WbcInputError(
                f"contact {self.contact.name!r}: a frame-attached contact must sit at the "
                "frame origin (position 0 in frame coordinates)"
            )

    @property
    def dim(self) -> int:
        """Wrench dimension: 6 (surface) or 3 (point)."""
        return 3 if isinstance(self.contact, PointContact) else 6

    def world_contact(self, p_world_frame: np.ndarray, R_world_frame: np.ndarray):
        """The contact in the world for a frame pose (for the ankle QP / logging)."""
        if not self.in_frame:
            return self.contact
        return self.contact.transformed(R_world_frame, p_world_frame)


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
        joint_limit_horizon_s: T of the joint-limit rows: each joint may not reach
            its position limit (less ``joint_limit_margin_rad``) within T at constant
            acceleration (the paper's whole-body controller respects joint limits;
            without them a straightening knee hits MuJoCo's limit and the impact
            kicks the feet). None (default): no joint-limit rows; the roller-board
            scenario turns them on (``ScenarioConfig.wbc_gains``; enabled everywhere
            they make ``stand-step`` fall, not yet understood).
        joint_limit_margin_rad: [rad].
        joint_limit_active_acc: a joint's row is added only when its bound is
            below this acceleration [rad/s²] (far from a limit it cannot bind).
            The rows are best effort: when they make the QP infeasible (e.g. a
            stance ankle already at its limit), the tick is solved without them.
        hold_decay: a tick whose QP fails holds the last optimal torques, their
            deviation from gravity compensation scaled by ``hold_decay`` per failed
            tick (0.98: about 50 ms at 1 kHz; :mod:`ecmp_viz.wbc.hold`).
        hold_max_ticks: ... for at most this many failed ticks in a row; then
            gravity compensation with zero contact forces.
    """

    w_force_xy: float = 10.0
    w_force_z: float = 1e-2
    w_torque: float = 3e-2
    w_posture: float = 1e-3
    w_base: float = 1e-2
    w_wrench: float = 1e-7
    w_acc: float = 1e-7
    strict_factor: float = 1e6
    kp_joint: float = 100.0
    kd_joint: float = 20.0
    kp_base: float = 100.0
    kd_base: float = 20.0
    kd_contact: float = 20.0
    joint_limit_horizon_s: float | None = None
    joint_limit_margin_rad: float = 0.02
    joint_limit_active_acc: float = 50.0
    hold_decay: float = 0.98
    hold_max_ticks: int = 200


@dataclass(frozen=True)
class FrameTask:
    """Track a frame's spatial acceleration: ``J a + J̇ v = a_des`` (weighted, soft).

    Attributes:
        frame: robot frame (e.g. ``left_sole`` while it swings).
        a_des: desired classical acceleration (6,) [linear m/s², angular rad/s²],
            world-aligned at the frame origin (a PD on the trajectory is the caller's).
        weight: weight per row [s⁴/m²] (scalar or (6,)).
    """

    frame: str
    a_des: np.ndarray
    weight: float | np.ndarray = 1.0


@dataclass(frozen=True)
class WbcCommand:
    """What the balance/recovery layer asks of the whole-body controller.

    Attributes:
        f_cmd: commanded CoM force (contact forces only) [N], world, (3,) (eq. 94).
        tau_c_cmd: commanded torque about the CoM [N·m], world axes, (3,) (eq. 95).
        q_ref: reference configuration (pinocchio layout) for the posture task;
            its base orientation is the base-orientation reference.
        v_ref: reference velocity (default zero).
        contact_motion: {frame: (v_des, a_des)} for contacts that stand on a moving
            support (the roller board): the contact frame's desired velocity and
            acceleration (world-aligned, at the frame origin; 6 = [linear, angular]
            for a surface contact, 3 for a point). The contact row becomes
            ``J a + J̇ v = a_des − k_c (J v − v_des)`` (board-relative contact).
            Frames not listed keep still in the world (v_des = a_des = 0).
        frame_tasks: soft acceleration tasks of frames that are not contacts
            (the swing foot), see :class:`FrameTask`.
    """

    f_cmd: np.ndarray
    tau_c_cmd: np.ndarray
    q_ref: np.ndarray
    v_ref: np.ndarray | None = None
    contact_motion: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None
    frame_tasks: tuple[FrameTask, ...] = ()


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
        held_ticks: on a failed tick, how many failed ticks in a row the last
            optimal solution has been held (decaying) for; 0 when the tick solved
            or nothing was held (gravity-compensation fallback).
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
    held_ticks: int = 0

    @property
    def ok(self) -> bool:
        """True when daqp reports an optimal solution."""
        return self.status == 1


class WholeBodyController:
    """The inverse-dynamics QP. One instance per robot; ``step`` once per tick."""

    def __init__(self, robot: RobotModel, gains: WbcGains | None = None) -> None:
        self.robot = robot
        self.gains = gains or WbcGains()
        self.model = robot.model
        self.data = robot.model.createData()
        n = robot.nv - 6
        self.tau_max = np.array(self.model.effortLimit[6:], dtype=float)
        # joint position limits (unlimited joints: ±1e6 rad, never near)
        self.q_min = np.clip(np.array(self.model.lowerPositionLimit[7:], dtype=float), -1e6, 1e6)
        self.q_max = np.clip(np.array(self.model.upperPositionLimit[7:], dtype=float), -1e6, 1e6)
        if self.tau_max.shape != (n,):
            raise WbcInputError("effort limits missing from the model")
        self._zero_nv = np.zeros(robot.nv)
        self._lower = np.tril(np.ones((robot.nv, robot.nv), dtype=bool), -1)
        self._row_cache: dict = {}
        self._layouts: dict[tuple[int, ...], _QpLayout] = {}
        self.com = np.zeros(3)
        self.com_velocity = np.zeros(3)
        self.momentum = np.zeros(6)
        self.hold = FailureHold(self.gains.hold_decay, self.gains.hold_max_ticks)

    def update(self, q: np.ndarray, v: np.ndarray) -> None:
        """Compute the dynamics terms of this tick (call before :meth:`solve`).

        After it, :attr:`com`, :attr:`com_velocity`, :attr:`momentum` and
        :meth:`frame_pose` describe the measured state.
        """
        model, data = self.model, self.data
        # M, nle, J, com, vcom, Ag, hg; also the joint velocities and the drift
        # accelerations data.a at zero joint acceleration (what forwardKinematics(q, v, 0)
        # gives, bit for bit), used by the frames' classical accelerations J̇ v
        pin.computeAllTerms(model, data, q, v)
        self._M = np.where(self._lower, data.M.T, data.M)  # pinocchio fills the upper triangle
        self._h = data.nle.copy()
        self.com = data.com[0].copy()
        self.com_velocity = data.vcom[0].copy()
        self.momentum = data.hg.vector.copy()
        pin.updateFramePlacements(model, data)
        self._q, self._v = q, v

    def frame_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(p_world_frame, R_world_frame) at the last :meth:`update`."""
        oMf = self.data.oMf[self.robot.frame_id(name)]
        return oMf.translation.copy(), oMf.rotation.copy()

    def frame_velocity(self, name: str) -> np.ndarray:
        """Spatial velocity (6,) [linear, angular] of a frame, world-aligned, at the last update."""
        fid = self.robot.frame_id(name)
        return pin.getFrameVelocity(
            self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED
        ).vector.copy()

    def _joint_limit_rows(self, q: np.ndarray, v: np.ndarray):
        """Joints near a position limit and their acceleration bounds (lo, hi) [rad/s²]."""
        g = self.gains
        T = g.joint_limit_horizon_s
        if T is None:
            return [], [], []
        qj, vj = q[7:], v[6:]
        k = 2.0 / (T * T)
        hi = k * (self.q_max - g.joint_limit_margin_rad - qj - vj * T)
        lo = k * (self.q_min + g.joint_limit_margin_rad - qj - vj * T)
        cap = g.joint_limit_active_acc
        rows = np.nonzero((hi < cap) | (lo > -cap))[0]
        # a bound beyond the other one (already past a limit): keep the row feasible
        lo_r = np.minimum(lo[rows], hi[rows])
        return list(rows), list(lo_r), list(np.maximum(hi[rows], lo_r))

    def _rows(self, c: ContactTask, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = (id(c.contact), c.kinds)
        hit = self._row_cache.get(key)
        if hit is None or hit[0] is not c.contact:
            A_l, b = contact_inequalities(c.contact, c.kinds)
            hit = (c.contact, A_l, b)
            self._row_cache[key] = hit
        _, A_l, b = hit
        if not c.in_frame:
            return A_l, b
        if c.dim == 3:
            return A_l @ R.T, b
        return np.hstack([A_l[:, :3] @ R.T, A_l[:, 3:] @ R.T]), b

    def step(
        self,
        q: np.ndarray,
        v: np.ndarray,
        command: WbcCommand,
        contacts: Sequence[ContactTask],
        strategies: Strategies = Strategies(),
    ) -> WbcResult:
        """:meth:`update` then :meth:`solve`."""
        self.update(q, v)
        return self.solve(command, contacts, strategies)

    def solve(
        self,
        command: WbcCommand,
        contacts: Sequence[ContactTask],
        strategies: Strategies = Strategies(),
    ) -> WbcResult:
        """Solve one tick at the state of the last :meth:`update`.

        Hot path of the 1 kHz loop: the problem's structure (sizes, constant rows,
        selection matrices) is built once per contact list (:class:`_QpLayout`) and
        only the state-dependent entries are written per tick, in place. Same
        arithmetic as :meth:`solve_reference`, which spells the problem out.

        Args:
            command: commanded CoM force / torque and posture reference.
            contacts: active contacts (at least one).
            strategies: hip / height switches.

        Returns:
            The result; on a solver failure ``status`` != 1 and the last optimal
            solution is held, decaying (:meth:`_failed`; never raises for that).
        """
        t0 = time.perf_counter()
        g = self.gains
        model, data = self.model, self.data
        q, v = self._q, self._v
        nv = model.nv
        if not contacts:
            raise WbcInputError("at least one contact is required")
        f_cmd = np.asarray(command.f_cmd, float).reshape(3)
        tau_c_cmd = np.asarray(command.tau_c_cmd, float).reshape(3)
        M, h, com = self._M, self._h, self.com
        lay = self._layout(contacts)
        nx, n_eq, nj = lay.nx, lay.n_eq, nv - 6
        A, bu, bl, H, f_lin, Jc, bias, S_t = (
            lay.A,
            lay.bu,
            lay.bl,
            lay.H,
            lay.f,
            lay.Jc,
            lay.bias,
            lay.S_t,
        )
        kd = g.kd_contact
        motions = command.contact_motion
        LWA = pin.LOCAL_WORLD_ALIGNED
        for c, fid, d, offs, rows, A_l, A_l3, A_l6 in lay.items:
            J = pin.getFrameJacobian(model, data, fid, LWA)
            acc = pin.getFrameClassicalAcceleration(model, data, fid, LWA)
            Jc[offs : offs + d] = J[:d]
            bias[offs : offs + d] = acc.vector[:d] + kd * (J[:d] @ v)
            motion = None if motions is None else motions.get(c.frame)
            if motion is not None:  # the support moves: track its velocity/acceleration
                v_des, a_des = motion
                bias[offs : offs + d] -= (
                    np.asarray(a_des, float)[:d] + kd * np.asarray(v_des, float)[:d]
                )
            oMf = data.oMf[fid]
            r = com - oMf.translation
            # f × r = −[r]× f  (eq. 59)
            S_t[:, offs : offs + 3] = ((0.0, r[2], -r[1]), (-r[2], 0.0, r[0]), (r[1], -r[0], 0.0))
            if c.in_frame:  # rotate the contact's local rows into the world
                R = oMf.rotation
                if d == 3:
                    A[rows, nv + offs : nv + offs + 3] = A_l @ R.T
                else:
                    A[rows, nv + offs : nv + offs + 3] = A_l3 @ R.T
                    A[rows, nv + offs + 3 : nv + offs + 6] = A_l6 @ R.T

        # ---- cost ½ Σ_j w_j ‖A_j x − r_j‖² (same terms as solve_reference)
        ws = slice(nv, nx)
        w_tau = g.w_torque * (1.0 if strategies.hip else g.strict_factor)
        P_f, W_fc = lay.force_block(g, strategies.height)
        H[ws, ws] = P_f + w_tau * (S_t.T @ S_t) + lay.D_wrench
        f_lin[ws] = -(lay.S_f.T @ (W_fc * f_cmd)) - w_tau * (S_t.T @ tau_c_cmd)
        v_ref = self._zero_nv if command.v_ref is None else command.v_ref
        dq = pin.difference(model, command.q_ref, q)  # q ⊖ q_ref
        a_ref = -g.kp_joint * dq[6:] - g.kd_joint * (v[6:] - v_ref[6:])
        a_base_ref = -g.kp_base * dq[3:6] - g.kd_base * (v[3:6] - v_ref[3:6])
        H[:nv, :nv] = lay.H_acc
        f_lin[:3] = 0.0
        f_lin[3:6] = -g.w_base * a_base_ref
        f_lin[6:nv] = -g.w_posture * a_ref
        if command.frame_tasks:
            active = {c.frame for c in contacts}
            for ft in command.frame_tasks:
                if ft.frame in active:
                    raise WbcInputError(f"frame task {ft.frame!r}: the frame is also a contact")
                fid = self.robot.frame_id(ft.frame)
                J = pin.getFrameJacobian(model, data, fid, LWA)
                jdv = pin.getFrameClassicalAcceleration(model, data, fid, LWA)
                W = np.broadcast_to(np.asarray(ft.weight, float), (6,))
                H[:nv, :nv] += J.T @ (W[:, None] * J)
                f_lin[:nv] += J.T @ (W * (jdv.vector - np.asarray(ft.a_des, float).reshape(6)))

        # ---- constraints: dynamics + contact equalities, torque limits (contact rows above)
        A[:6, :nv] = M[:6]
        A[:6, nv:] = -Jc[:, :6].T
        bu[:6] = -h[:6]
        A[6:n_eq, :nv] = Jc
        bu[6:n_eq] = -bias
        bl[:n_eq] = bu[:n_eq]
        A[n_eq : n_eq + nj, :nv] = M[6:]
        A[n_eq : n_eq + nj, nv:] = -Jc[:, 6:].T
        bu[n_eq : n_eq + nj] = self.tau_max - h[6:]
        bl[n_eq : n_eq + nj] = -self.tau_max - h[6:]
        jl_rows, jl_lo, jl_hi = self._joint_limit_rows(q, v)
        if jl_rows:  # joints near a position limit: their rows after the contact rows
            n0, k = A.shape[0], len(jl_rows)
            A_j = np.zeros((n0 + k, nx))
            A_j[:n0] = A
            A_j[n0 + np.arange(k), 6 + np.asarray(jl_rows)] = 1.0
            bu_j, bl_j = np.r_[bu, jl_hi], np.r_[bl, jl_lo]
            sense_j = np.r_[lay.sense, np.zeros(k, dtype=np.int32)]
        else:
            A_j, bu_j, bl_j, sense_j = A, bu, bl, lay.sense
        t1 = time.perf_counter()
        x, _, status, _ = daqp.solve(H, f_lin, A_j, bu_j, bl_j, sense_j)
        if status != 1 and jl_rows:
            # the joint-limit rows are best effort (see solve_reference): again without them
            x, _, status, _ = daqp.solve(H, f_lin, A, bu, bl, lay.sense)
        t2 = time.perf_counter()

        if status != 1:
            return self._failed(int(status), h, contacts, lay.dims, t2 - t1, t1 - t0, com)
        a, w = x[:nv], x[nv:]
        tau = M[6:] @ a + h[6:] - Jc[:, 6:].T @ w
        wrenches = {c.frame: w[offs : offs + d].copy() for c, _f, d, offs, *_ in lay.items}
        res = WbcResult(
            np.minimum(np.maximum(tau, -self.tau_max), self.tau_max),  # = np.clip
            a,
            wrenches,
            lay.S_f @ w,
            S_t @ w,
            int(status),
            t2 - t1,
            t1 - t0,
            com,
        )
        self.hold.remember(res.tau, a, wrenches, res.f_realized, res.tau_c_realized, h[6:])
        return res

    def _failed(
        self,
        status: int,
        h: np.ndarray,
        contacts: Sequence[ContactTask],
        dims: Sequence[int],
        solve_s: float,
        build_s: float,
        com: np.ndarray,
    ) -> WbcResult:
        """A failed tick: the last solution held (:mod:`ecmp_viz.wbc.hold`), else gravity
        compensation with zero contact forces. ``status`` stays daqp's flag (!= 1)."""
        frames = tuple(c.frame for c in contacts)
        held = self.hold.hold(frames, h[6:], self.tau_max)
        if self.hold.streak == 1:
            _log.info(
                "whole-body QP failed (daqp exit flag %d): %s",
                status,
                "holding the last solution" if held else "gravity compensation",
            )
        if held is not None:
            return WbcResult(
                held.tau,
                held.a,
                held.wrenches,
                held.f_realized,
                held.tau_c_realized,
                status,
                solve_s,
                build_s,
                com,
                held.ticks,
            )
        zero = {c.frame: np.zeros(d) for c, d in zip(contacts, dims, strict=True)}
        return WbcResult(
            np.clip(h[6:], -self.tau_max, self.tau_max),
            np.zeros(self.model.nv),
            zero,
            np.zeros(3),
            np.zeros(3),
            status,
            solve_s,
            build_s,
            com,
        )

    def _layout(self, contacts: Sequence[ContactTask]) -> _QpLayout:
        """The cached :class:`_QpLayout` of this contact list (built on first use)."""
        key = tuple(map(id, contacts))
        lay = self._layouts.get(key)
        if lay is None or any(a is not b for a, b in zip(lay.contacts, contacts, strict=True)):
            if len(self._layouts) >= _MAX_LAYOUTS:
                self._layouts.pop(next(iter(self._layouts)))
            lay = _QpLayout(self, tuple(contacts))
            self._layouts[key] = lay
        return lay

    def solve_reference(
        self,
        command: WbcCommand,
        contacts: Sequence[ContactTask],
        strategies: Strategies = Strategies(),
    ) -> WbcResult:
        """:meth:`solve` written out plainly (every matrix built from scratch).

        The readable reference of the hot path: :meth:`solve` must give the same
        result (a test compares them); use it to check a change to either.

        Args:
            command: commanded CoM force / torque and posture reference.
            contacts: active contacts (at least one).
            strategies: hip / height switches.

        Returns:
            The result; on a solver failure ``status`` != 1 and the last optimal
            solution is held, decaying (:meth:`_failed`; never raises for that).
        """
        t0 = time.perf_counter()
        g = self.gains
        model, data = self.model, self.data
        q, v = self._q, self._v
        nv = model.nv
        nj = nv - 6
        if not contacts:
            raise WbcInputError("at least one contact is required")
        f_cmd = np.asarray(command.f_cmd, float).reshape(3)
        tau_c_cmd = np.asarray(command.tau_c_cmd, float).reshape(3)
        M, h, com = self._M, self._h, self.com

        dims = [c.dim for c in contacts]
        nw = int(sum(dims))
        reg = np.concatenate([np.full(c.dim, c.regularization) for c in contacts])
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
            motion = None if command.contact_motion is None else command.contact_motion.get(c.frame)
            if motion is not None:  # the support moves: track its velocity/acceleration
                v_des, a_des = motion
                bias[offs : offs + d] -= (
                    np.asarray(a_des, float)[:d] + g.kd_contact * np.asarray(v_des, float)[:d]
                )
            x_i = data.oMf[fid].translation
            r = com - x_i
            S_f[0, offs], S_f[1, offs + 1], S_f[2, offs + 2] = 1.0, 1.0, 1.0
            # f × r = −[r]× f  (eq. 59)
            S_t[:, offs : offs + 3] = ((0.0, r[2], -r[1]), (-r[2], 0.0, r[0]), (r[1], -r[0], 0.0))
            if d == 6:
                S_t[0, offs + 3], S_t[1, offs + 4], S_t[2, offs + 5] = 1.0, 1.0, 1.0
            A_i, b_i = self._rows(c, data.oMf[fid].rotation)
            ineq_A.append((slice(nv + offs, nv + offs + d), A_i))
            ineq_b.append(b_i)
            offs += d

        # ---- cost ½ Σ_j w_j ‖A_j x − r_j‖², written out block by block
        ws = slice(nv, nx)
        w_tau = g.w_torque * (1.0 if strategies.hip else g.strict_factor)
        w_fz = g.w_force_z * (1.0 if strategies.height else g.strict_factor)
        W_f = np.array([g.w_force_xy, g.w_force_xy, w_fz])
        H = np.zeros((nx, nx))
        f_lin = np.zeros(nx)
        # 1-2. CoM force (eq. 94, 99) and torque about the CoM (eq. 59, 95)
        H[ws, ws] = (S_f.T * W_f) @ S_f + w_tau * (S_t.T @ S_t) + g.w_wrench * np.diag(reg)
        f_lin[ws] = -(S_f.T @ (W_f * f_cmd)) - w_tau * (S_t.T @ tau_c_cmd)
        # 3. posture: joints and base angular acceleration (eq. 102)
        v_ref = self._zero_nv if command.v_ref is None else command.v_ref
        dq = pin.difference(model, command.q_ref, q)  # q ⊖ q_ref
        a_ref = -g.kp_joint * dq[6:] - g.kd_joint * (v[6:] - v_ref[6:])
        a_base_ref = -g.kp_base * dq[3:6] - g.kd_base * (v[3:6] - v_ref[3:6])
        diag = np.full(nv, g.w_acc)
        diag[3:6] += g.w_base
        diag[6:] += g.w_posture
        H[np.arange(nv), np.arange(nv)] = diag
        f_lin[3:6] = -g.w_base * a_base_ref
        f_lin[6:nv] = -g.w_posture * a_ref
        # frame tasks (swing foot): ½ ‖W (J a + J̇ v − a_des)‖²
        active = {c.frame for c in contacts}
        for ft in command.frame_tasks:
            if ft.frame in active:
                raise WbcInputError(f"frame task {ft.frame!r}: the frame is also a contact")
            fid = self.robot.frame_id(ft.frame)
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            jdv = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            W = np.broadcast_to(np.asarray(ft.weight, float), (6,))
            H[:nv, :nv] += J.T @ (W[:, None] * J)
            f_lin[:nv] += J.T @ (W * (jdv.vector - np.asarray(ft.a_des, float).reshape(6)))

        # ---- constraints: dynamics + contact equalities, torque limits, contact rows
        n_in = int(sum(b.shape[0] for b in ineq_b))
        jl_rows, jl_lo, jl_hi = self._joint_limit_rows(q, v)
        n_eq = 6 + nw
        A = np.zeros((n_eq + nj + n_in + len(jl_rows), nx))
        bu = np.empty(A.shape[0])
        bl = np.empty(A.shape[0])
        A[:6, :nv] = M[:6]
        A[:6, nv:] = -Jc[:, :6].T
        bu[:6] = -h[:6]
        A[6:n_eq, :nv] = Jc
        bu[6:n_eq] = -bias
        bl[:n_eq] = bu[:n_eq]
        A[n_eq : n_eq + nj, :nv] = M[6:]
        A[n_eq : n_eq + nj, nv:] = -Jc[:, 6:].T
        bu[n_eq : n_eq + nj] = self.tau_max - h[6:]
        bl[n_eq : n_eq + nj] = -self.tau_max - h[6:]
        r0 = n_eq + nj
        for blk, b_i in zip(ineq_A, ineq_b, strict=True):
            A[r0 : r0 + blk[1].shape[0], blk[0]] = blk[1]
            bu[r0 : r0 + b_i.shape[0]] = b_i
            r0 += b_i.shape[0]
        bl[n_eq + nj :] = -1e30
        for j, lo_j, hi_j in zip(jl_rows, jl_lo, jl_hi, strict=True):
            A[r0, 6 + j] = 1.0
            bl[r0], bu[r0] = lo_j, hi_j
            r0 += 1
        sense = np.zeros(A.shape[0], dtype=np.int32)
        sense[:n_eq] = 5
        t1 = time.perf_counter()
        x, _, status, _ = daqp.solve(H, f_lin, A, bu, bl, sense)
        if status != 1 and jl_rows:
            # the joint-limit rows are best effort: dynamics and contacts come first (a
            # stance ankle at its limit cannot be braked); solve again without them
            n_keep = A.shape[0] - len(jl_rows)
            x, _, status, _ = daqp.solve(
                H, f_lin, A[:n_keep], bu[:n_keep], bl[:n_keep], sense[:n_keep]
            )
        t2 = time.perf_counter()

        if status != 1:
            return self._failed(int(status), h, contacts, dims, t2 - t1, t1 - t0, com)
        a, w = x[:nv], x[nv:]
        tau = M[6:] @ a + h[6:] - Jc[:, 6:].T @ w
        wrenches, offs = {}, 0
        for c, d in zip(contacts, dims, strict=True):
            wrenches[c.frame] = w[offs : offs + d].copy()
            offs += d
        res = WbcResult(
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
        self.hold.remember(res.tau, a, wrenches, res.f_realized, res.tau_c_realized, h[6:])
        return res


#: Contact lists whose QP layout a controller keeps (walking uses three).
_MAX_LAYOUTS = 8


class _QpLayout:
    """Structure of the whole-body QP for one contact list (private to the controller).

    Preallocated H, f, A, bounds and sense with everything that does not change
    between ticks already in place (zeros, the contact rows of world-fixed
    contacts and all contact right-hand sides, the equality senses, the force
    selection S_f and the wrench regularisation); :meth:`WholeBodyController.solve`
    overwrites the rest every tick. daqp does not write to its inputs.
    """

    def __init__(self, wbc: WholeBodyController, contacts: tuple[ContactTask, ...]) -> None:
        g = wbc.gains
        nv = wbc.model.nv
        nj = nv - 6
        self.contacts = contacts
        self.dims = [c.dim for c in contacts]
        self.nw = nw = int(sum(self.dims))
        self.nx = nx = nv + nw
        self.n_eq = n_eq = 6 + nw
        reg = np.concatenate([np.full(c.dim, c.regularization) for c in contacts])
        self.D_wrench = g.w_wrench * np.diag(reg)
        self.S_f = np.zeros((3, nw))
        self.S_t = np.zeros((3, nw))
        self.Jc = np.zeros((nw, nv))
        self.bias = np.zeros(nw)
        rows_b = []
        self.items = []
        offs, r0 = 0, n_eq + nj
        blocks = []
        for c, d in zip(contacts, self.dims, strict=True):
            A_l, b_i = contact_inequalities(c.contact, c.kinds)
            rows = slice(r0, r0 + b_i.shape[0])
            fid = wbc.robot.frame_id(c.frame)
            self.items.append((c, fid, d, offs, rows, A_l, A_l[:, :3], A_l[:, 3:]))
            blocks.append((rows, slice(nv + offs, nv + offs + d), A_l))
            rows_b.append(b_i)
            self.S_f[0, offs], self.S_f[1, offs + 1], self.S_f[2, offs + 2] = 1.0, 1.0, 1.0
            if d == 6:
                self.S_t[0, offs + 3], self.S_t[1, offs + 4], self.S_t[2, offs + 5] = 1.0, 1.0, 1.0
            offs += d
            r0 += b_i.shape[0]
        n_rows = r0
        self.A = np.zeros((n_rows, nx))
        for rows, cols, A_l in blocks:  # world-fixed contacts keep these rows
            self.A[rows, cols] = A_l
        self.bu = np.empty(n_rows)
        self.bl = np.empty(n_rows)
        self.bu[n_eq + nj :] = np.concatenate(rows_b)
        self.bl[n_eq + nj :] = -1e30
        self.sense = np.zeros(n_rows, dtype=np.int32)
        self.sense[:n_eq] = 5
        self.H = np.zeros((nx, nx))
        self.f = np.zeros(nx)
        diag = np.full(nv, g.w_acc)
        diag[3:6] += g.w_base
        diag[6:] += g.w_posture
        self.H_acc = np.diag(diag)
        self._force: dict[bool, tuple[np.ndarray, np.ndarray]] = {}

    def force_block(self, g: WbcGains, height: bool) -> tuple[np.ndarray, np.ndarray]:
        """(S_fᵀ W_f S_f, W_f) of the CoM force task for the height switch."""
        hit = self._force.get(height)
        if hit is None:
            w_fz = g.w_force_z * (1.0 if height else g.strict_factor)
            W_f = np.array([g.w_force_xy, g.w_force_xy, w_fz])
            hit = ((self.S_f.T * W_f) @ self.S_f, W_f)
            self._force[height] = hit
        return hit


def check_result(result: WbcResult) -> WbcResult:
    """Raise :class:`SolverError` unless the QP solved (for callers that must not go on)."""
    if not result.ok:
        raise SolverError(f"whole-body QP failed with daqp exit flag {result.status}")
    return result
