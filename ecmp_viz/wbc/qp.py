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
With hip/height on but one of them off (``ankle,hip`` / ``ankle,height``), the
switched-off task is raised above the horizontal one, so the QP sacrifices the
commanded horizontal force instead of generating angular momentum (height
change). The ankle-only variants (both off) keep the weights as they are: the
paper's ankle variant only sets Δe_hhv of eq. (70) to zero (sec. 6.1), and the
recovery law commands a CoM wrench the contacts can realise (control/balance_law.py;
weights: :func:`ecmp_viz.wbc.problem.task_weights`).

Modules: :mod:`~ecmp_viz.wbc.tasks` (contacts, frame tasks, command, gains),
:mod:`~ecmp_viz.wbc.strategies` (the switches), :mod:`~ecmp_viz.wbc.problem`
(the QP as data, the reference assembly), :mod:`~ecmp_viz.wbc.builder` (the
hot, in-place assembly); here the controller: dynamics update, build → solve,
and the one solve path (daqp, joint-limit retry, failure hold, residuals).

w_i is contact i's wrench at its frame origin, world-aligned axes ([f, τ] for a
surface contact, f for a point contact), the convention of
:func:`ecmp_viz.geometry.constraints.contact_inequalities`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import daqp
import numpy as np
import pinocchio as pin

from ecmp_viz.errors import SolverError
from ecmp_viz.model.robot import RobotModel
from ecmp_viz.wbc.builder import ProblemCache
from ecmp_viz.wbc.hold import FailureHold
from ecmp_viz.wbc.problem import QpProblem, build_reference, joint_limit_bounds
from ecmp_viz.wbc.strategies import ALL_BALANCE, Strategies
from ecmp_viz.wbc.tasks import (
    ContactTask,
    FrameTask,
    WbcCommand,
    WbcGains,
    WbcInputError,
)

__all__ = [
    "ContactTask",
    "FrameTask",
    "QpProblem",
    "Strategies",
    "WbcCommand",
    "WbcGains",
    "WbcInputError",
    "WbcResult",
    "WholeBodyController",
    "check_result",
]

_log = logging.getLogger(__name__)
_max, _min = np.maximum.reduce, np.minimum.reduce


@dataclass(frozen=True, slots=True)
class WbcResult:
    """One tick's solution, with what it realises and how well it solved.

    Attributes:
        tau: joint torques [N·m] (pinocchio joint order).
        a: generalised accelerations (pinocchio convention).
        wrenches: {frame: w_i} contact wrenches (world axes, at the frame).
        f_realized: Σ f_i [N] (the CoM force the QP delivers).
        tau_c_realized: Σ (f_i × (x − x_i) + τ_i) [N·m].
        status: daqp exit flag (1 = optimal).
        solve_time_s: wall time of the daqp call(s) [s].
        build_time_s: wall time of the problem assembly [s].
        com: CoM used [m].
        held_ticks: on a failed tick, how many failed ticks in a row the last
            optimal solution has been held (decaying) for; 0 when the tick solved
            or nothing was held (gravity-compensation fallback).
        primal_residual: max violation of the QP's rows by the solution
            (equalities |A x − b|, inequalities max(0, A x − b_u, b_l − A x));
            NaN on a failed tick.
        dual_residual: ‖H x + f + Aᵀ λ‖_∞ with daqp's multipliers λ (stationarity);
            NaN on a failed tick.
        limits_dropped: the joint-limit rows made the QP infeasible and the tick
            was solved without them.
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
    primal_residual: float = float("nan")
    dual_residual: float = float("nan")
    limits_dropped: bool = False

    @property
    def ok(self) -> bool:
        """True when daqp reports an optimal solution."""
        return self.status == 1


class WholeBodyController:
    """The inverse-dynamics QP. One instance per robot; ``step`` once per tick.

    Per tick: :meth:`update` (dynamics at the measured state), then :meth:`solve`
    (= :meth:`build`, the cached problem filled in place, then
    :meth:`solve_problem`). :meth:`solve_reference` builds the same problem from
    scratch (:func:`~ecmp_viz.wbc.problem.build_reference`) and goes through the
    same :meth:`solve_problem`.
    """

    def __init__(self, robot: RobotModel, gains: WbcGains | None = None) -> None:
        self.robot = robot
        self.gains = gains or WbcGains()
        self.model = robot.model
        self.data = robot.model.createData()
        n = robot.nv - 6
        self.tau_max = np.array(self.model.effortLimit[6:], dtype=float)
        self._neg_tau_max = -self.tau_max
        # joint position limits (unlimited joints: ±1e6 rad, never near)
        self.q_min = np.clip(np.array(self.model.lowerPositionLimit[7:], dtype=float), -1e6, 1e6)
        self.q_max = np.clip(np.array(self.model.upperPositionLimit[7:], dtype=float), -1e6, 1e6)
        if self.tau_max.shape != (n,):
            raise WbcInputError("effort limits missing from the model")
        self._lower = np.tril(np.ones((robot.nv, robot.nv), dtype=bool), -1)
        self._problems = ProblemCache(_MAX_LAYOUTS)
        self._M = np.zeros((robot.nv, robot.nv))
        self._h = np.zeros(robot.nv)
        self._q = self._v = np.zeros(robot.nv)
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
        M = data.M  # pinocchio fills the upper triangle: mirror it (in place, no temporaries)
        np.copyto(self._M, M)
        np.copyto(self._M, M.T, where=self._lower)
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

    def _joint_limit_rows(
        self, q: np.ndarray, v: np.ndarray
    ) -> tuple[list[int], list[float], list[float]]:
        """Joints near a position limit and their acceleration bounds (lo, hi) [rad/s²]."""
        return joint_limit_bounds(self.gains, self.q_min, self.q_max, q, v)

    def step(
        self,
        q: np.ndarray,
        v: np.ndarray,
        command: WbcCommand,
        contacts: Sequence[ContactTask],
        strategies: Strategies = ALL_BALANCE,
    ) -> WbcResult:
        """:meth:`update` then :meth:`solve`."""
        self.update(q, v)
        return self.solve(command, contacts, strategies)

    # ------------------------------------------------------------------ build
    def build(
        self,
        command: WbcCommand,
        contacts: Sequence[ContactTask],
        strategies: Strategies = ALL_BALANCE,
    ) -> QpProblem:
        """This tick's QP at the last :meth:`update`, filled in place (hot path).

        The returned arrays belong to the controller's cache: valid until the next
        build for the same contact list.

        Raises:
            WbcInputError: no contact, or a frame task on a contact frame.
        """
        return self._problems.get(self, contacts).fill(self, command, strategies)

    def build_reference(
        self,
        command: WbcCommand,
        contacts: Sequence[ContactTask],
        strategies: Strategies = ALL_BALANCE,
    ) -> QpProblem:
        """The same QP assembled from scratch, plainly (:func:`build_reference`)."""
        return build_reference(self, command, contacts, strategies)

    # ------------------------------------------------------------------ solve
    def solve(
        self,
        command: WbcCommand,
        contacts: Sequence[ContactTask],
        strategies: Strategies = ALL_BALANCE,
    ) -> WbcResult:
        """Solve one tick at the state of the last :meth:`update`: :meth:`build`, then
        :meth:`solve_problem`.

        Args:
            command: commanded CoM force / torque and posture reference.
            contacts: active contacts (at least one).
            strategies: hip / height switches.

        Returns:
            The result; on a solver failure ``status`` != 1 and the last optimal
            solution is held, decaying (never raises for that).
        """
        t0 = time.perf_counter()
        prob = self._problems.get(self, contacts).fill(self, command, strategies)
        return self.solve_problem(prob, time.perf_counter() - t0)

    def solve_reference(
        self,
        command: WbcCommand,
        contacts: Sequence[ContactTask],
        strategies: Strategies = ALL_BALANCE,
    ) -> WbcResult:
        """:meth:`solve` with the problem from :meth:`build_reference` (every matrix new).

        The solver call, the joint-limit retry and the failure hold are the ones of
        :meth:`solve` (:meth:`solve_problem`): what differs is only the assembly, which
        a test also compares matrix by matrix.
        """
        t0 = time.perf_counter()
        prob = build_reference(self, command, contacts, strategies)
        return self.solve_problem(prob, time.perf_counter() - t0)

    def solve_problem(self, prob: QpProblem, build_time_s: float = 0.0) -> WbcResult:
        """Solve a built QP with daqp and turn its solution into torques.

        The one solve path: joint-limit rows are best effort (dynamics and contacts
        come first: a stance ankle at its limit cannot be braked), so a problem
        that fails with them is solved again without them; a tick that still fails
        holds the last optimal solution (:mod:`ecmp_viz.wbc.hold`). The result
        reports the primal and dual residuals of the solution.
        """
        t1 = time.perf_counter()
        used = prob
        x, _, status, info = daqp.solve(prob.H, prob.f, prob.A, prob.bu, prob.bl, prob.sense)
        dropped = False
        if status != 1 and prob.n_limit:
            used = prob.without_limits()
            x, _, status, info = daqp.solve(used.H, used.f, used.A, used.bu, used.bl, used.sense)
            dropped = True
        t2 = time.perf_counter()
        h_q = prob.h_q
        if status != 1:
            return self._failed(int(status), prob, t2 - t1, build_time_s)
        nv = prob.nv
        a, w = x[:nv], x[nv:]
        tau = prob.M_q.dot(a) + h_q - prob.Jc[:, 6:].T @ w  # .dot: the gemv of @, cheaper
        wrenches = {}
        offs = 0
        for frame, d in zip(prob.frames, prob.dims, strict=True):
            wrenches[frame] = w[offs : offs + d]  # views of x: daqp returns a new array
            offs += d
        # residuals: rows (equalities: |Ax − b|; inequalities: the violation), stationarity
        Ax = used.A.dot(x)
        # np.maximum.reduce: ndarray.max without its Python wrapper (the same reduction)
        primal = max(0.0, float(_max(Ax - used.bu)), float(_max(used.bl - Ax)))
        g = used.H.dot(x)
        g += used.f
        g += used.A.T.dot(info["lam"])
        dual = max(float(_max(g)), -float(_min(g)))
        res = WbcResult(
            tau=np.minimum(np.maximum(tau, self._neg_tau_max), self.tau_max),  # = np.clip
            a=a,
            wrenches=wrenches,
            f_realized=prob.S_f.dot(w),
            tau_c_realized=prob.S_t.dot(w),
            status=int(status),
            solve_time_s=t2 - t1,
            build_time_s=build_time_s,
            com=self.com,
            primal_residual=primal,
            dual_residual=dual,
            limits_dropped=dropped,
        )
        self.hold.remember(res.tau, a, wrenches, res.f_realized, res.tau_c_realized, h_q)
        return res

    def _failed(self, status: int, prob: QpProblem, solve_s: float, build_s: float) -> WbcResult:
        """A failed tick: the last solution held (:mod:`ecmp_viz.wbc.hold`), else gravity
        compensation with zero contact forces. ``status`` stays daqp's flag (!= 1)."""
        h_q = prob.h_q
        held = self.hold.hold(prob.frames, h_q, self.tau_max)
        if self.hold.streak == 1:
            _log.info(
                "whole-body QP failed (daqp exit flag %d): %s",
                status,
                "holding the last solution" if held else "gravity compensation",
            )
        if held is not None:
            return WbcResult(
                tau=held.tau,
                a=held.a,
                wrenches=held.wrenches,
                f_realized=held.f_realized,
                tau_c_realized=held.tau_c_realized,
                status=status,
                solve_time_s=solve_s,
                build_time_s=build_s,
                com=self.com,
                held_ticks=held.ticks,
                limits_dropped=prob.n_limit > 0,
            )
        return WbcResult(
            tau=np.clip(h_q, -self.tau_max, self.tau_max),
            a=np.zeros(self.model.nv),
            wrenches={fr: np.zeros(d) for fr, d in zip(prob.frames, prob.dims, strict=True)},
            f_realized=np.zeros(3),
            tau_c_realized=np.zeros(3),
            status=status,
            solve_time_s=solve_s,
            build_time_s=build_s,
            com=self.com,
            limits_dropped=prob.n_limit > 0,
        )


#: Contact lists whose QP a controller keeps (walking uses three).
_MAX_LAYOUTS = 8


def check_result(result: WbcResult) -> WbcResult:
    """Raise :class:`SolverError` unless the QP solved (for callers that must not go on)."""
    if not result.ok:
        raise SolverError(f"whole-body QP failed with daqp exit flag {result.status}")
    return result
