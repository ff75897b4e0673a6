"""Scenario runner: physics + estimator + balance law + whole-body QP, one record per tick.

Per 1 ms tick (nothing here locks to the wall clock):

1. estimator: (q, v) from MuJoCo, CoM, CoM velocity, DCM ξ = x + b ẋ (eq. 12),
   centroidal angular momentum, sole poses from the model (pinocchio);
2. balance law: by default the paper's push-recovery law (eqs. 63–74,
   :class:`ecmp_viz.control.balance_law.RecoveryBalance`) → e_cmd, e_z_cmd,
   τ_c_cmd (eqs. 95–97 simplified), f_cmd (eq. 94); ``balance_law="standin"``
   selects the constant-gain DCM law of eq. (22) (:class:`DcmBalance`);
3. whole-body QP (:class:`ecmp_viz.wbc.qp.WholeBodyController`) → torques;
4. MuJoCo step, measured contact wrenches, one row of the record.

A diverged simulation (after a step: a non-finite state, a speed above
:data:`DIVERGED_SPEED`, or MuJoCo's own "unstable, reset" warning) ends the
run before that tick is recorded: the record holds the ticks before it and
:attr:`Simulation.diverged` says when and why (None for a sound run).

The record is a dict of numpy arrays with a leading axis of ticks (see
:data:`ecmp_viz.sim.record.RECORD_FIELDS`) plus ``meta`` and
``touched_bodies``; :mod:`ecmp_viz.pipeline.sim_log` turns it into an MCAP log.

Plugging in another law: pass ``balance=fn`` to :class:`Simulation`,
``fn(sim, est) -> BalanceOutput``. ``est`` holds ``com``, ``com_vel``, ``dcm``
(with ``sim.b``), ``l_c``, ``soles`` {frame: (p, R)}, ``R_base``,
``omega_world``; ``sim.world_contacts(est)`` gives the contacts in the world,
``sim.dcm_desired`` / ``sim.ecmp_desired`` / ``sim.R_base_ref`` the reference,
``sim.config.strategies`` the switches.

On the roller board the reference (ξ^d, e^d) moves with the board and the
feet are held still relative to it (``WbcCommand.contact_motion``). A
velocity-driven board (``WorldConfig.board_drive == "velocity"``) follows
v_ref = (1/m_robot) ∫ f_push dt through :func:`ecmp_viz.sim.world.drive_board`;
its reference acceleration f_push/m_robot is fed forward to the feet's contact
rows, and the logged push is f_push at the board's CoM (the force that would
carry the robot along rigidly, not the servo's force).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

from ecmp_viz.control.step import StepLimits
from ecmp_viz.errors import EcmpVizError
from ecmp_viz.geometry.contacts import PointContact, SurfaceContact
from ecmp_viz.model.ik import FrameTarget, stance_ik
from ecmp_viz.model.robot import RobotModel
from ecmp_viz.spatial import GRAVITY_MPS2
from ecmp_viz.model.toro import FOOT_LENGTH_M, FOOT_WIDTH_M
from ecmp_viz.control.balance_law import RecoveryBalance, RecoveryBalanceGains
from ecmp_viz.sim.bridge import ContactMeter, ContactReading, StateMap
from ecmp_viz.control.gait import WalkConfig
from ecmp_viz.sim.record import RECORD_FIELDS, SOLES, LastTickRecorder, Recorder
from ecmp_viz.sim.world import (
    BAR_CONTACT_POINT,
    Push,
    WorldConfig,
    apply_push,
    board_velocity,
    build_world,
    drive_board,
    sole_targets,
)
from ecmp_viz.wbc.balance import BalanceOutput, DcmBalance
from ecmp_viz.wbc.qp import ContactTask, Strategies, WbcCommand, WbcGains, WholeBodyController

__all__ = ["RECORD_FIELDS", "SCENARIOS", "ScenarioConfig", "Simulation", "scenario"]
#: Hand contact normal on the bar: from the bar to the robot (−x), so that a
#: positive normal force is the hand pushing on the bar (≤ 35 N), a negative one
#: pulling (≥ −5 N) (paper exp. #4).
HAND_NORMAL = np.array([-1.0, 0.0, 0.0])
BALANCE_LAWS = ("recovery", "standin")
#: Static foot penetration with the SIM-NOTES contact settings (~0.02 mm) [m].
INITIAL_PENETRATION_M = 2e-5


class ScenarioNotFoundError(EcmpVizError, KeyError):
    """Unknown scenario name; lists the valid ones."""

    def __init__(self, name: str) -> None:
        super().__init__(f"unknown scenario {name!r}; valid: {', '.join(sorted(SCENARIOS))}")

    def __str__(self) -> str:
        return str(self.args[0])


class ScenarioConfigError(EcmpVizError, ValueError):
    """A scenario field (duration, balance law, ...) is out of range."""


#: |generalised velocity| above which a run counts as diverged [m/s, rad/s]
#: (a falling robot stays under 50; MuJoCo blows up far beyond).
DIVERGED_SPEED = 1e3


@dataclass(frozen=True)
class Divergence:
    """Why and when a run was stopped as numerically diverged.

    Attributes:
        t_s: simulated time of the step that diverged [s].
        tick: its tick index (the record holds ticks 0 .. tick - 1).
        reason: what was seen, in words.
    """

    t_s: float
    tick: int
    reason: str


def divergence_reason(d: mujoco.MjData, bad_acc_before: int) -> str | None:
    """Why the state after a step is unusable, or None when it is sound."""
    if d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number != bad_acc_before:
        return "MuJoCo found NaN/inf/huge accelerations and reset the state"
    qpos, qvel = d.qpos, d.qvel
    if not (np.isfinite(qpos).all() and np.isfinite(qvel).all()):
        return "the state is NaN or infinite"
    vmax = float(np.abs(qvel).max())
    if vmax > DIVERGED_SPEED:
        return f"a velocity reached {vmax:.3g} (> {DIVERGED_SPEED:g})"
    return None


@dataclass(frozen=True)
class ScenarioConfig:
    """A simulation scenario.

    Attributes:
        name: scenario name (CLI NAME).
        world: the world.
        push: the default push (None: none).
        duration_s: simulated time [s].
        strategies: hip / height switches of the whole-body QP.
        mu: friction coefficient the controller assumes for the feet.
        cop_half_x, cop_half_y: CoP box the controller allows [m] (paper
            exp. #2: ±0.05 m in x).
        hand_contact: use the right hand on the bar (experiment #4).
        balance_law: "recovery" (the paper's law, eqs. 63–74) or "standin" (eq. 22).
        k_nom, k_hhv: k_ξ,nom and k_ξ,hhv of the recovery law [1/s] (paper: 4, 1).
        k_dcm: DCM gain of the stand-in balance law [1/s].
        walk: walking / stepping parameters (None: the robot stands;
            :class:`ecmp_viz.sim.walking.WalkingSimulation` runs scenarios with it).
        wbc_gains: the whole-body QP's gains (None: :class:`WbcGains` defaults);
            a ``gains`` argument of :class:`Simulation` takes precedence.
    """

    name: str
    world: WorldConfig = field(default_factory=WorldConfig)
    push: Push | None = None
    duration_s: float = 3.0
    strategies: Strategies = field(default_factory=Strategies)
    mu: float = 0.4
    cop_half_x: float = 0.9 * FOOT_LENGTH_M / 2
    cop_half_y: float = 0.9 * FOOT_WIDTH_M / 2
    hand_contact: bool = False
    balance_law: str = "recovery"
    k_nom: float = 4.0
    k_hhv: float = 1.0
    k_dcm: float = 4.0
    walk: WalkConfig | None = None
    wbc_gains: WbcGains | None = None

    def __post_init__(self) -> None:
        if self.balance_law not in BALANCE_LAWS:
            raise ScenarioConfigError(
                f"field 'balance_law': {self.balance_law!r} not in {BALANCE_LAWS}"
            )
        if not (self.duration_s > 0 and np.isfinite(self.duration_s)):
            raise ScenarioConfigError(f"--duration: must be > 0 s, got {self.duration_s!r}")


SCENARIOS: dict[str, ScenarioConfig] = {
    "stand": ScenarioConfig("stand", duration_s=5.0),
    "balance-push": ScenarioConfig(
        "balance-push", WorldConfig(wedge_deg=12.0), Push(102.7, 180.0, 0.5, 0.6), 4.0
    ),
    # exp. #2: the board is accelerated in −x under the robot (a guided, velocity-driven
    # board: v_board = ∫ f dt / m_robot, i.e. a push of 290 N, 0.1 s, 18.5 N·s on the robot
    # in +x in the board's frame) and keeps its 0.23 m/s. With the controller's μ = 0.09
    # the feet carry at most ~50 N at f_z = m g: the translational friction set limits,
    # and only height variation (lower e_z, more f_z) grows it. Measured (3.5 s runs):
    # all strategies recover 270–305 N and fall at 310 N; ankle,hip recovers up to 275 N
    # and falls from 280 N; ankle falls from 230 N: the requirement holds for 280–305 N.
    # The paper's 29.5 N·s is beyond this model under μ = 0.09.
    "roller-board": ScenarioConfig(
        "roller-board",
        WorldConfig(roller_board=True, board_mass_kg=40.0, board_drive="velocity"),
        Push(290.0, 180.0, 0.1, 0.5, body="roller_board"),
        3.5,
        mu=0.09,
        cop_half_x=0.05,
        # joint limits in the QP: the height strategy straightens the knees; hitting
        # MuJoCo's limit kicks the feet off the friction bound
        wbc_gains=WbcGains(joint_limit_horizon_s=0.1),
    ),
    # exp. #4: the paper's 34.7 N·s (82.6 N over 0.66 s) is recovered by the feet and the
    # hand alone here; a shorter, harder push of 35.9 N·s needs the hip strategy
    "multi-contact": ScenarioConfig(
        "multi-contact",
        WorldConfig(bar=True),
        Push(188.0, 180.0, 0.3, 0.3),
        3.0,
        hand_contact=True,
    ),
    # Simulation #1's gait: walking in place, T_SS 0.7 s, T_DS 0.2 s, k_hhv 0.1 (walking)
    "walk-in-place": ScenarioConfig(
        "walk-in-place",
        duration_s=6.0,
        strategies=Strategies(step=True),
        k_hhv=0.1,
        walk=WalkConfig("in_place", n_steps=6),
    ),
    # exp. #3: walking forward (step 0.15 m, T_SS 0.9 s, T_DS 0.3 s), pushed from the front
    # with the paper's 100 N peak / 32.3 N·s during the swing of the right foot (footstep 3,
    # left stance, 0.2 s into it); with touchdown shifts limited to 0.2 m from the stance
    # foot and 0.6 m/s of swing, the phases run step_adjusting -> step_saturated ->
    # hip_height as in the paper's fig. 34
    "walk-push": ScenarioConfig(
        "walk-push",
        push=Push(100.0, 180.0, 0.507, 4.9),
        duration_s=8.0,
        strategies=Strategies(step=True),
        k_hhv=0.1,
        walk=WalkConfig(
            "straight",
            n_steps=8,
            step_length_m=0.15,
            t_ss_s=0.9,
            t_ds_s=0.3,
            limits=StepLimits(reach_x_m=0.2, max_swing_speed_mps=0.6),
        ),
    ),
    # sec. 5.2.2: standing, a push the ankle cannot absorb triggers a step in place
    "stand-step": ScenarioConfig(
        "stand-step",
        push=Push(550.0, 180.0, 0.1, 0.5),
        duration_s=4.0,
        strategies=Strategies(step=True),
        walk=WalkConfig("stand", n_steps=0),
    ),
}


def scenario(name: str, **overrides) -> ScenarioConfig:
    """A named scenario with fields overridden (e.g. ``push=...``, ``duration_s=...``)."""
    if name not in SCENARIOS:
        raise ScenarioNotFoundError(name)
    return replace(SCENARIOS[name], **overrides)


class Simulation:
    """One scenario instance: build world and controllers, then :meth:`run`.

    A custom balance law may be given as ``balance(sim, est) -> BalanceOutput``
    (``est`` is the dict of :meth:`estimate`); default: the recovery law
    (``config.balance_law == "recovery"``) or :class:`DcmBalance` ("standin").
    """

    def __init__(
        self,
        config: ScenarioConfig,
        balance: Callable[[Simulation, dict], BalanceOutput] | None = None,
        gains: WbcGains | None = None,
    ) -> None:
        self.config = config
        self.robot = RobotModel.toro()
        self.m = build_world(config.world)
        self.d = mujoco.MjData(self.m)
        self.smap = StateMap(self.m, self.robot)
        sites = {"left_sole": "left_foot", "right_sole": "right_foot"}
        if config.world.bar:
            sites["right_hand"] = "right_hand_link"
        self.meter = ContactMeter(self.m, sites)
        self.wbc = WholeBodyController(self.robot, gains or config.wbc_gains)
        self.dcm_law = DcmBalance(k_dcm=config.k_dcm)
        if balance is None and config.balance_law == "recovery":
            balance = RecoveryBalance(
                RecoveryBalanceGains(k_nom_per_s=config.k_nom, k_hhv_per_s=config.k_hhv),
                hhv_enabled=config.strategies.hhv,
            )
        self.balance = balance
        self.R_base_ref = np.eye(3)
        self._board = self.m.body("roller_board").id if config.world.roller_board else None
        self._board_driven = self._board is not None and config.world.board_drive == "velocity"
        #: velocity-driven board: reference velocity and acceleration of this tick [m/s, m/s²]
        self.board_v_ref = np.zeros(3)
        self.board_a_ref = np.zeros(3)
        self.last_reading: ContactReading | None = None
        self.diverged: Divergence | None = None
        self.last_balance: BalanceOutput | None = None
        self._init_state()
        self._make_contacts()

    # --------------------------------------------------------------- setup
    def _init_state(self) -> None:
        cfg, robot = self.config, self.robot
        q0 = robot.standing_configuration()
        targets = [
            FrameTarget(f"{side}_sole", p, R) for side, (p, R) in sole_targets(cfg.world).items()
        ]
        ground = np.mean([t.position[2] for t in targets])
        if cfg.hand_contact:
            targets.append(FrameTarget("right_hand", BAR_CONTACT_POINT.copy()))
            q0 = robot.configuration(
                q0[:3],
                None,
                {
                    **dict(zip(robot.joint_names, q0[7:], strict=True)),
                    "right_shoulder_pitch": -1.2,
                    "right_shoulder_roll": -0.6,
                    "right_elbow": -0.6,
                },
            )
        com_xy = np.mean([t.position[:2] for t in targets[:2]], axis=0)
        q = stance_ik(
            robot, q0, targets, com_xy=com_xy, base_height=q0[2] + ground, base_rotation=np.eye(3)
        )
        self.q_ref = q.copy()
        self.ground_z = float(ground)
        q_sim = q.copy()
        q_sim[2] -= INITIAL_PENETRATION_M  # start at the contacts' static penetration
        self.smap.to_mujoco(q_sim, np.zeros(robot.nv), self.d)
        if cfg.hand_contact:
            self.d.eq_active[self.m.equality("right_hand_grasp").id] = 1
        mujoco.mj_forward(self.m, self.d)
        self.com_desired = robot.com(q)
        self.delta_z = float(self.com_desired[2] - self.ground_z)
        self.b = float(np.sqrt(self.delta_z / GRAVITY_MPS2))
        self.sole_init = {s: robot.frame_pose(q, s) for s in SOLES}
        self.dcm_desired = self.com_desired.copy()
        self.ecmp_desired = self.com_desired - np.array([0.0, 0.0, self.delta_z])
        self.support_init = self._support_pose()

    def _support_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(p, R) of what the feet stand on: the board's frame, or the world."""
        if self._board is None:
            return np.zeros(3), np.eye(3)
        d = self.d
        return d.xpos[self._board].copy(), d.xmat[self._board].reshape(3, 3).copy()

    def _support_motion(self, est: dict) -> dict | None:
        """Board-relative contacts: desired sole velocity/acceleration = the board's.

        Also moves the rest reference with the board: standing still on the board
        is moving with it, so e^d = x^d_0 + Δp_board,xy − Δz ẑ and
        ξ^d = x^d_0 + Δp_board,xy + b v_board,xy (eq. 12 for a CoM at rest on the
        board; ξ − ξ^d is then the DCM error in the board's frame).
        """
        if self._board is None:
            return None
        p_b, R_b = est["support"]
        vel = board_velocity(self.m, self.d)
        v_b, w_b = vel[:3], vel[3:]
        # acceleration feed-forward only for a velocity-driven board (its reference
        # acceleration); a free board's acceleration depends on the feet's own forces,
        # feeding it back makes an algebraic loop: friction carries the feet instead
        a_ff = np.r_[self.board_a_ref, 0.0, 0.0, 0.0] if self._board_driven else np.zeros(6)
        out = {}
        for s in SOLES:
            r = est["soles"][s][0] - p_b
            out[s] = (np.r_[v_b + np.cross(w_b, r), w_b], a_ff)
        shift = p_b - self.support_init[0]
        rest = self.com_desired + np.array([shift[0], shift[1], 0.0])
        self.dcm_desired = rest + self.b * np.array([v_b[0], v_b[1], 0.0])
        self.ecmp_desired = rest - np.array([0.0, 0.0, self.delta_z])
        return out

    # --------------------------------------------------------------- tick
    def _make_contacts(self) -> None:
        cfg = self.config
        self.contact_tasks = []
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
            self.contact_tasks.append(ContactTask(s, c))
        if cfg.hand_contact:
            hand = PointContact(
                "right_hand", BAR_CONTACT_POINT, HAND_NORMAL, -5.0, 35.0, None, 35.0
            )
            self.contact_tasks.append(
                ContactTask("right_hand", hand, in_frame=False, regularization=1e3)
            )

    def estimate(self, q: np.ndarray, v: np.ndarray) -> dict:
        """Model-based state estimate: CoM, CoM velocity, DCM, angular momentum, sole poses.

        Runs the whole-body controller's dynamics update (shared, computed once).
        """
        wbc = self.wbc
        wbc.update(q, v)
        com, vcom = wbc.com, wbc.com_velocity
        soles = {s: wbc.frame_pose(s) for s in SOLES}
        R_base = wbc.data.oMi[1].rotation.copy()
        est = {
            "com": com,
            "com_vel": vcom,
            "dcm": com + self.b * vcom,
            "l_c": wbc.momentum[3:],
            "soles": soles,
            "R_base": R_base,
            "omega_world": R_base @ v[3:6],
            "support": self._support_pose(),
        }
        if self.config.hand_contact:
            est["right_hand"] = wbc.frame_pose("right_hand")[0]
        return est

    def contacts(self, est: dict) -> list[ContactTask]:
        """Contact tasks (frame-attached feet, world-fixed hand on the bar)."""
        return self.contact_tasks

    def world_contacts(self, est: dict) -> list:
        """The active contacts placed in the world (for the recovery law's ankle QP)."""
        out = []
        for c in self.contact_tasks:
            p, R = est["soles"].get(c.frame, (None, None))
            out.append(c.world_contact(p, R) if c.in_frame else c.contact)
        return out

    def _command(self, est: dict) -> BalanceOutput:
        if self.balance is not None:
            return self.balance(self, est)
        out = self.dcm_law.command(
            est["com"],
            est["dcm"],
            self.dcm_desired,
            self.ecmp_desired,
            self.b,
            self.robot.mass,
            est["R_base"],
            est["omega_world"],
            self.R_base_ref,
            est["l_c"],
        )
        dxi = (est["dcm"] - self.dcm_desired)[:2]
        de = (out.e_cmd - self.ecmp_desired)[:2]
        k = self.config.k_dcm
        vd = (
            -k * dxi @ dxi,
            (dxi @ dxi - dxi @ de) / self.b,
            np.nan,
            (dxi @ dxi - dxi @ de) / self.b,
        )
        out.internals.update(vdot=vd, e_ankle_xy=out.e_cmd[:2])
        return out

    def _before_balance(self, est: dict, t: float) -> None:
        """Hook after the estimate, before the balance law (walking: gait, references)."""

    def _wbc_command(self, bal: BalanceOutput, motion: dict | None, est: dict) -> WbcCommand:
        """The whole-body QP's command of this tick (walking adds the swing-foot task)."""
        return WbcCommand(bal.f_cmd, bal.tau_c_cmd, self.q_ref, contact_motion=motion)

    def run(
        self,
        duration_s: float | None = None,
        tick_hook=None,  # noqa: ANN001
        stop=None,  # noqa: ANN001
        record: str = "full",
    ) -> dict:
        """Simulate and return the per-tick record (dict of arrays + ``meta``).

        Args:
            duration_s: simulated time [s] (default: the scenario's), from the
                current simulation time.
            tick_hook: optional ``fn(recorder, k)`` called after each tick's row is
                written (e.g. a live log writer); its time is in ``timing_s["log"]``.
            stop: optional ``fn(recorder, k) -> bool``; True ends the run after
                tick k (the record then holds k + 1 ticks), e.g. once the robot fell.
            record: "full" (a row per tick) or "last" (only the last tick, and every
                tick's push: :class:`~ecmp_viz.sim.record.LastTickRecorder`, for a live
                session that shows the state but does not record it; no hooks).
        """
        cfg, m, d, robot = self.config, self.m, self.d, self.robot
        n = int(round((cfg.duration_s if duration_s is None else duration_s) / m.opt.timestep))
        if record == "full":
            rec: Recorder | LastTickRecorder = Recorder(n, robot)
        elif record == "last" and tick_hook is None and stop is None:
            rec = LastTickRecorder(n, robot)
        else:
            raise ValueError(f"record: 'full', or 'last' without hooks; got {record!r}")
        push = cfg.push
        board_push = push if push is not None and push.body == "roller_board" else None
        push_site = m.site("pelvis_push").id
        timing = np.zeros((n, 5))  # estimate, balance, wbc, physics, record (+log)
        bad_acc = d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
        for k in range(n):
            t = d.time
            t0 = time.perf_counter()
            if self._board_driven:
                f_board = board_push.force(t) if board_push is not None else np.zeros(3)
                self.board_a_ref = f_board / robot.mass
            q, v = self.smap.to_pinocchio(d)
            est = self.estimate(q, v)
            motion = self._support_motion(est)
            self._before_balance(est, t)
            contacts = self.contacts(est)
            t1 = time.perf_counter()
            bal = self._command(est)
            t2 = time.perf_counter()
            res = self.wbc.solve(self._wbc_command(bal, motion, est), contacts, cfg.strategies)
            self.smap.set_torques(res.tau, d)
            if self._board_driven:
                # clears the applied forces; a board push is the drive's, not a force
                f_push = apply_push(m, d, None if board_push is not None else push, t)
                if board_push is not None:
                    f_push = f_board
                # the servo tracks v_ref at the end of this step
                self.board_v_ref = self.board_v_ref + self.board_a_ref * m.opt.timestep
                drive_board(m, d, self.board_v_ref, self.board_a_ref)
            else:
                f_push = apply_push(m, d, push, t)
            if board_push is not None:
                p_push = d.xipos[self._board].copy()
            else:
                p_push = d.site_xpos[push_site].copy()
            t3 = time.perf_counter()
            mujoco.mj_step(m, d)
            t4 = time.perf_counter()
            why = divergence_reason(d, bad_acc)
            if why is not None:  # this tick's readings are garbage: keep ticks 0 .. k-1
                self.diverged = Divergence(float(t), k, why)
                rec.truncate(k)
                timing = timing[:k]
                break
            reading = self.meter.read(d)
            self.last_reading = reading
            self.last_balance = bal
            rec.put(k, t, q, v, est, bal, res, (f_push, p_push), reading, self)
            if tick_hook is not None:
                tick_hook(rec, k)
            timing[k] = (t1 - t0, t2 - t1, t3 - t2, t4 - t3, time.perf_counter() - t4)
            if stop is not None and stop(rec, k):
                rec.truncate(k + 1)
                timing = timing[: k + 1]
                break
        out = rec.finish(push_on_robot=push is None or push.body != "roller_board")
        out["meta"] = self._meta(push, timing)
        return out

    def _meta(self, push: Push | None, timing: np.ndarray) -> dict:
        cfg, robot = self.config, self.robot
        return {
            "scenario": cfg.name,
            "joint_names": list(robot.joint_names),
            "strategies": {
                "hip": cfg.strategies.hip,
                "height": cfg.strategies.height,
                "step": cfg.strategies.step,
            },
            "balance_law": "custom"
            if self.balance is not None and not isinstance(self.balance, RecoveryBalance)
            else cfg.balance_law,
            "gains": {"k_nom": cfg.k_nom, "k_hhv": cfg.k_hhv}
            if cfg.balance_law == "recovery"
            else {"k_nom": cfg.k_dcm},
            "push": None
            if push is None
            else {
                "peak_N": push.peak_N,
                "direction_deg": push.direction_deg,
                "duration_s": push.duration_s,
                "start_s": push.start_s,
                "impulse_Ns": push.impulse_Ns,
                "body": push.body,
                "profile": push.profile,
            },
            "mass_kg": robot.mass,
            "b_s": self.b,
            "delta_z_m": self.delta_z,
            "timestep_s": self.m.opt.timestep,
            "mu": cfg.mu,
            "cop_half_x_m": cfg.cop_half_x,
            "cop_half_y_m": cfg.cop_half_y,
            "hand_contact": cfg.hand_contact,
            "roller_board": cfg.world.roller_board,
            "board_drive": cfg.world.board_drive if cfg.world.roller_board else None,
            "sole_init": {s: (p.tolist(), R.tolist()) for s, (p, R) in self.sole_init.items()},
            "timing_s": {
                "estimate": timing[:, 0],
                "balance": timing[:, 1],
                "wbc": timing[:, 2],
                "physics": timing[:, 3],
                "record": timing[:, 4],
            },
        }
