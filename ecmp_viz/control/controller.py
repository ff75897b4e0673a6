"""The paper's controller as one object, free of any simulator: ``step(state, t)``.

Per tick (:meth:`Controller.step`, Algorithm 1 of the paper around it):

1. estimator: from (q, v) the CoM, CoM velocity, DCM ξ = x + b ẋ (eq. 12), the
   centroidal angular momentum and the sole poses (pinocchio, the whole-body
   QP's dynamics update, computed once);
2. references: the rest point, moved with a roller board under the feet
   (:meth:`Controller._support_motion`), or the gait scheduler's plan (eq. 19,
   with the step strategy's eqs. 75–78 and the trigger of sec. 5.2.2);
3. balance law (:class:`~ecmp_viz.control.law.BalanceLaw`): e_cmd, f_cmd
   (eq. 94), τ_c_cmd (eq. 95) on the active contacts in the world;
4. whole-body QP (:class:`~ecmp_viz.wbc.qp.WholeBodyController`) → joint torques.

The input is a :class:`~ecmp_viz.control.state.RobotMeasurement`, the output a
:class:`~ecmp_viz.control.state.JointCommand` and the tick's
:class:`~ecmp_viz.control.state.TickRecord`. Nothing here imports a simulator:
``ecmp_viz.sim`` bridges MuJoCo to these types; a test replays logged states.
"""

from __future__ import annotations

import time
from collections.abc import Mapping

import numpy as np

from ecmp_viz.control.dcm import dcm
from ecmp_viz.control.law import BalanceLaw, law_for
from ecmp_viz.control.scheduler import GaitScheduler
from ecmp_viz.control.setup import ControllerConfig, StandingSetup
from ecmp_viz.control.state import (
    SOLES,
    BalanceOutput,
    CentroidalState,
    Estimate,
    JointCommand,
    Pose,
    Reference,
    RobotMeasurement,
    SupportState,
    TickRecord,
    frozen_map,
)
from ecmp_viz.errors import EcmpVizError
from ecmp_viz.geometry.contacts import Contact, PointContact, SurfaceContact
from ecmp_viz.model.robot import RobotModel
from ecmp_viz.model.toro import FOOT_LENGTH_M, FOOT_WIDTH_M
from ecmp_viz.wbc.qp import ContactTask, WbcCommand, WholeBodyController

#: Hand contact normal on the bar: from the bar to the robot (−x), so that a
#: positive normal force is the hand pushing on the bar (≤ 35 N), a negative one
#: pulling (≥ −5 N) (paper exp. #4).
HAND_NORMAL = np.array([-1.0, 0.0, 0.0])


_ZERO3 = np.zeros(3)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of two 3-vectors (the same products and differences, in Python floats)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


class Controller:
    """Estimator → gait scheduler → balance law → whole-body QP (module docstring).

    Args:
        robot: the robot model.
        config: the controller's settings.
        setup: the standing posture and its reference.
        law: the balance law (default: :func:`~ecmp_viz.control.law.law_for` of
            ``config.balance_law``).

    Attributes:
        dcm_desired, ecmp_desired: ξ^d, e^d of the last tick [m].
        last_balance: the last tick's balance output (None before the first tick).
        timing_s: wall time of the last tick's estimate, balance law, QP [s].
    """

    def __init__(
        self,
        robot: RobotModel,
        config: ControllerConfig,
        setup: StandingSetup,
        law: BalanceLaw | None = None,
    ) -> None:
        self.robot, self.config, self.setup = robot, config, setup
        self.wbc = WholeBodyController(robot, config.wbc_gains)
        self.law: BalanceLaw = law or self.default_law()
        self.R_base_ref = np.eye(3)
        self.q_ref = setup.q_ref
        self.b = setup.b
        self.dcm_desired = setup.dcm_rest
        self.ecmp_desired = setup.ecmp_rest
        self.support_init: tuple[np.ndarray, np.ndarray] | None = None
        self.last_balance: BalanceOutput | None = None
        self.timing_s = (0.0, 0.0, 0.0)
        self.make_contacts()
        self.gait: GaitScheduler | None = None
        if config.walk is not None:
            feet0 = {s: setup.sole_init[f"{s}_sole"][0].copy() for s in ("left", "right")}
            for p in feet0.values():
                p[2] = setup.ground_z
            self.gait = GaitScheduler(
                config.walk, self.wbc, feet0, setup.delta_z, setup.b, setup.ground_z
            )

    def default_law(self) -> BalanceLaw:
        """The law ``config.balance_law`` names, with the configured gains (and the
        whole-body QP's strategy switches and gains, for the recovery law's realisation
        QP)."""
        c = self.config
        return law_for(
            c.balance_law,
            c.k_nom,
            c.k_hhv,
            c.k_dcm,
            hhv=c.strategies.hhv,
            strategies=c.strategies,
            wbc_gains=self.wbc.gains,
        )

    # ------------------------------------------------------------ contacts
    def make_contacts(self) -> None:
        """(Re)build the contact tasks from the config (μ, CoP box, the hand on the bar)."""
        cfg = self.config
        tasks = []
        for s in SOLES:
            c = SurfaceContact(
                s,
                np.zeros(3),
                np.eye(3),
                FOOT_LENGTH_M / 2,
                FOOT_WIDTH_M / 2,
                cfg.mu,
                cop_bounds=(-cfg.cop_half_x, cfg.cop_half_x, -cfg.cop_half_y, cfg.cop_half_y),
            )
            tasks.append(ContactTask(s, c))
        if cfg.hand_contact:
            p = np.asarray(cfg.hand_point, float)
            hand = PointContact("right_hand", p, HAND_NORMAL, -5.0, 35.0, None, 35.0)
            tasks.append(ContactTask("right_hand", hand, in_frame=False, regularization=1e3))
        self.contact_tasks = tasks

    def active_tasks(self) -> list[ContactTask]:
        """The contact tasks of this tick (a swinging sole is not a contact)."""
        if self.gait is None:
            return self.contact_tasks
        on = self.gait.state.in_contact
        return [c for c in self.contact_tasks if on[c.frame.split("_")[0]]]

    def world_contacts(
        self, soles: Mapping[str, Pose], active: list[ContactTask] | None = None
    ) -> list[Contact]:
        """The contacts placed in the world for sole poses {frame: (p, R)}."""
        out: list[Contact] = []
        for c in self.contact_tasks if active is None else active:
            out.append(c.world_contact(*soles[c.frame]) if c.in_frame else c.contact)
        return out

    # ------------------------------------------------------------ settings
    def set_config(self, config: ControllerConfig, contacts: bool, new_law: bool) -> None:
        """Replace the settings; ``contacts``: rebuild the contact tasks (μ, CoP box);
        ``new_law``: a fresh default law (its ankle QP rebuilt on the next tick, no
        step direction).

        Raises:
            EcmpVizError: the contacts refuse the new settings (nothing changed).
        """
        old = self.config
        self.config = config
        if contacts:
            try:
                self.make_contacts()  # assigns the tasks only once all are built
            except EcmpVizError:  # the contacts refused it: back to the old settings
                self.config = old
                raise
        if new_law:
            self.law = self.default_law()
            if self.gait is not None:
                self.gait.direction = None

    # ------------------------------------------------------------ the tick
    def estimate(self, m: RobotMeasurement) -> Estimate:
        """Model-based state estimate (runs the whole-body QP's dynamics update)."""
        wbc = self.wbc
        wbc.update(m.q, m.v)
        com, vcom = wbc.com, wbc.com_velocity
        soles = {s: wbc.frame_pose(s) for s in SOLES}
        R_base = wbc.data.oMi[1].rotation.copy()
        hand = wbc.frame_pose("right_hand")[0] if self.config.hand_contact else None
        return Estimate(
            CentroidalState(com, vcom, dcm(com, vcom, self.b), wbc.momentum[3:]),  # eq. (12)
            frozen_map(soles),
            R_base,
            R_base @ m.v[3:6],
            (m.support.position, m.support.rotation),
            hand,
        )

    def _support_motion(self, est: Estimate, sup: SupportState) -> dict | None:
        """Board-relative contacts: desired sole velocity/acceleration = the board's.

        Also moves the rest reference with the board: standing still on the board
        is moving with it, so e^d = x^d_0 + Δp_board,xy − Δz ẑ and
        ξ^d = x^d_0 + Δp_board,xy + b v_board,xy (eq. 12 for a CoM at rest on the
        board; ξ − ξ^d is then the DCM error in the board's frame).
        """
        if not sup.moving:
            return None
        if self.support_init is None:
            raise ValueError("a moving support needs support_init (its pose at t = 0)")
        p_b = sup.position
        v_b, w_b = sup.twist[:3], sup.twist[3:]
        # acceleration feed-forward only for a velocity-driven board (its reference
        # acceleration); a free board's acceleration depends on the feet's own forces,
        # feeding it back makes an algebraic loop: friction carries the feet instead
        # np.concatenate / scalar r × w: the values of np.r_ / np.cross, without their overhead
        a_ff = (
            np.concatenate((np.asarray(sup.acc_ff, float), _ZERO3)) if sup.driven else np.zeros(6)
        )
        out = {}
        for s in SOLES:
            r = est.soles[s][0] - p_b
            out[s] = (np.concatenate((v_b + _cross(w_b, r), w_b)), a_ff)
        shift = p_b - self.support_init[0]
        rest = self.setup.com_desired + np.array([shift[0], shift[1], 0.0])
        self.dcm_desired = rest + self.b * np.array([v_b[0], v_b[1], 0.0])
        self.ecmp_desired = rest - np.array([0.0, 0.0, self.setup.delta_z])
        return out

    def step(self, m: RobotMeasurement, t: float) -> tuple[JointCommand, TickRecord]:
        """One control tick at time ``t`` [s] (module docstring)."""
        t0 = time.perf_counter()
        est = self.estimate(m)
        motion = self._support_motion(est, m.support)
        cfg, law = self.config, self.law
        gait = None
        if self.gait is not None:
            gait, desired = self.gait.tick(
                est,
                t,
                m.wrenches,
                (self.dcm_desired, self.ecmp_desired),
                self.last_balance,
                cfg.strategies.step,
                law.reports_boundary,
            )
            if desired is not None:
                self.dcm_desired, self.ecmp_desired = desired
        tasks = self.active_tasks()
        t1 = time.perf_counter()
        ref = Reference(
            self.dcm_desired, self.ecmp_desired, self.R_base_ref, self.b, self.robot.mass
        )
        direction = None
        if self.gait is not None and law.reports_boundary:
            direction = self.gait.direction
        bal = law(est, ref, self.world_contacts(est.soles, tasks), direction)
        t2 = time.perf_counter()
        swing = None if self.gait is None else self.gait.swing_task(est, t)
        cmd = WbcCommand(
            bal.f_cmd,
            bal.tau_c_cmd,
            self.q_ref,
            contact_motion=motion,
            frame_tasks=() if swing is None else (swing,),
        )
        res = self.wbc.solve(cmd, tasks, cfg.strategies)
        self.last_balance = bal
        self.timing_s = (t1 - t0, t2 - t1, time.perf_counter() - t2)
        rec = TickRecord(float(t), m, est, ref, bal, gait, res)
        return JointCommand(res.tau), rec
