"""Walking and stepping under the recovery law: gait, contact switching, step strategy.

:class:`WalkingSimulation` runs the same tick as :class:`~ecmp_viz.sim.runner.Simulation`
(estimator → recovery law eqs. 63–74 → whole-body QP → MuJoCo) and adds, per tick,
before the balance law:

1. the gait phase from the footstep plan's DCM reference (eq. 19,
   :mod:`ecmp_viz.control.gait`): double support = both soles are contacts;
   single support = the stance sole is the only contact and the swing sole a
   :class:`~ecmp_viz.wbc.qp.FrameTask` tracking a :class:`~ecmp_viz.control.swing.SwingTrajectory`.
   Lift-off at the start of single support; touchdown when the measured normal
   force on the swing sole exceeds :data:`TOUCHDOWN_FORCE_N` (from 0.15 s
   before the planned time), at the latest 0.15 s after it. The recovery law's
   ankle QP is rebuilt on the new contact set at every switch
   (:meth:`ecmp_viz.control.recovery.RecoveryLaw.with_contacts`);
2. with the step strategy on, in single support: eqs. (75)–(78)
   (:func:`ecmp_viz.control.step.adjust_step`) on the *nominal* reference with the
   last tick's Δe_ankle (eq. 66), the clipped touchdown p_T, the DCM reference with
   e_2 moved (what the law tracks) and the swing trajectory retargeted to p_T. Besides
   eq. (78)'s box, p_T stays where the retargeted swing quintic keeps its peak speed
   and acceleration within ``WalkConfig.swing_peak_speed_mps`` / ``swing_max_acc_mps2``
   (:meth:`~ecmp_viz.control.swing.SwingTrajectory.reachable_xy`): a late retarget of a
   fast foot otherwise asked for >100 m/s², saturated the hip and slammed the sole
   down sliding (issue 5); optionally within the leg's reach (:meth:`reach_disc`);
3. at touchdown the landed sole becomes the footstep and every later footstep
   moves by the same offset (walking resumes around the new foothold);
4. while standing (mode "stand", or once a plan has ended) the step-in-place
   trigger of sec. 5.2.2, ``V̇_ankle > V̇_step = −k_step Δξ·Δξ``, starts a
   two-footstep plan (weight transfer, one step in place, back to double support):
   the foot on the side of the DCM error swings, unless the other is not under the
   CoM or the DCM is already over the swing foot (no step then); a short
   anticipatory shift of the eCMP towards the swing foot reduces the ξ^d jump of the
   weight transfer; during the swing the rest point between the feet moves with the
   adjusted touchdown (eq. 75 with it, as :meth:`_touchdown` recentres it); no new
   step until the previous one has come to rest and settled.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

from ecmp_viz.control.planner import DcmReference
from ecmp_viz.control.step import (
    StepAdjustment,
    adjust_step,
    step_in_place_triggered,
    with_touchdown,
)
from ecmp_viz.model.toro import ANKLE_HEIGHT, SHANK, SOLE_OFFSET_X, THIGH
from ecmp_viz.control.gait import (
    SIDES,
    Footstep,
    GaitPhase,
    footsteps,
    other,
    phase_at,
    reference_for,
)
from ecmp_viz.sim.runner import ScenarioConfig, Simulation
from ecmp_viz.control.swing import SwingTrajectory
from ecmp_viz.wbc.balance import BalanceOutput
from ecmp_viz.wbc.qp import ContactTask, FrameTask, WbcCommand

#: Measured normal force on the swing sole that counts as touchdown [N].
TOUCHDOWN_FORCE_N = 30.0
#: Touchdown is detected from this long before the planned time [s] ...
TOUCHDOWN_EARLY_S = 0.15
#: ... and forced this long after it [s].
TOUCHDOWN_LATE_S = 0.15
#: Touchdown shifts below this are reported as phase "none" (they still apply) [m].
STEP_DEADBAND_M = 1e-3
# (The touchdown target is frozen when the swing's horizontal motion ends,
# SwingTrajectory.t_xy_end_s, 0.1 s before touchdown: the foot then descends
# without moving sideways and cannot land sliding.)

#: |Δξ| below which the step-in-place trigger stays off [m].
TRIGGER_MIN_ERROR_M = 0.01
#: A triggered step in place waits this long after the previous one's plan came to
#: rest (its final hold began) before another may start [s]: the robot settles on
#: its new stance first instead of lifting a foot during the weight transfer.
TRIGGER_SETTLE_S = 0.3
#: The stance foot of a triggered step in place must lie within this horizontal
#: distance of the CoM [m] (the other foot is tried; else no step is triggered).
TRIGGER_STANCE_MAX_M = 0.15
#: A step in place first moves the DCM onto the stance foot. It is only triggered when
#: the measured DCM lies at least this far inside the swing foot's centre, towards the
#: stance foot, along the feet axis [m]: a DCM already over (or beyond) the swing foot,
#: e.g. after a sideways push, cannot be shifted onto the other foot; lifting it
#: anyway made a 550 N sideways push that hip/height alone recover fatal.
TRIGGER_SHIFT_MARGIN_M = 0.03
#: Anticipatory weight shift of a triggered step in place: the eCMP first moves this
#: fraction of the way to the swing foot (along the feet axis) and stays there for
#: the time that makes ξ^d continuous at the trigger, at most TRIGGER_APA_MAX_S (0 s:
#: none). The full ~0.13 s came too late for a 550 N frontal push (it fell, as with
#: 0.15 s; 0.1 s survived with 2.3 cm landing slip, 0.05 s with 6 mm); 0.05 s still
#: shrinks the ~6 cm lateral ξ^d jump that sent 350–400 N pushes into wide steps.
TRIGGER_APA_FRACTION = 1.0
TRIGGER_APA_MAX_S = 0.05
#: Largest CoM travel the reach limit extrapolates to the touchdown [m].
REACH_MAX_TRAVEL_M = 0.3
#: Smallest reach radius (the hip already too high for the leg) [m].
REACH_MIN_RADIUS_M = 0.05


@dataclass
class WalkState:
    """The walking controller's state (plain data: copyable for snapshots).

    Attributes:
        steps: the footsteps (positions updated at touchdowns).
        nominal: DCM reference of the plan (None: standing without a plan).
        in_contact: which soles are contacts.
        swing: current swing trajectory (None in double support).
        swing_side, swing_step: the swinging foot and the footstep it lands on.
        lifted_step: stance footstep whose swing has started (no second lift-off).
        touchdowns: (time, side, landed xy, planned xy) of each touchdown.
        adjustment: this tick's step-strategy result (None when not adjusting).
        frozen: the last computed adjustment of this swing (kept near touchdown).
        delta_e_ankle: the Δe_ankle the last adjustment used (eq. 77).
        triggers: times at which a step in place was triggered.
        triggered: the plan is a triggered step in place (sec. 5.2.2): its rest point
            between the feet moves with the adjusted touchdown (eq. 75's followers).
    """

    steps: list[Footstep]
    nominal: DcmReference | None
    in_contact: dict[str, bool] = field(default_factory=lambda: {s: True for s in SIDES})
    swing: SwingTrajectory | None = None
    swing_side: str | None = None
    swing_step: int | None = None
    lifted_step: int | None = None
    touchdowns: list[tuple[float, str, tuple[float, float], tuple[float, float]]] = field(
        default_factory=list
    )
    adjustment: StepAdjustment | None = None
    frozen: StepAdjustment | None = None
    delta_e_ankle: np.ndarray = field(default_factory=lambda: np.zeros(2))
    triggers: list[float] = field(default_factory=list)
    triggered: bool = False


class WalkingSimulation(Simulation):
    """A scenario with ``config.walk`` set: see the module docstring."""

    def __init__(self, config: ScenarioConfig, balance=None, gains=None) -> None:  # noqa: ANN001
        if config.walk is None:
            raise ValueError("WalkingSimulation needs a scenario with a walk config")
        super().__init__(config, balance, gains)
        self.walk = config.walk
        self.feet0 = {s: self.sole_init[f"{s}_sole"][0].copy() for s in SIDES}
        for s in SIDES:
            self.feet0[s][2] = self.ground_z
        if self.walk.mode == "stand":
            self.state = WalkState([], None)
        else:
            steps = footsteps(self.walk, self.feet0)
            w = self.walk
            ref = reference_for(
                steps, self.feet0, self.delta_z, w.t_ss_s, w.t_ds_s, w.t_hold_s, w.t_final_s
            )
            self.state = WalkState(steps, ref)
        self._task_of = {c.frame: c for c in self.contact_tasks}
        self._info = self._walk_info()

    def _feet_now(self) -> dict[str, np.ndarray]:
        return {s: self._sole_xyz(s) for s in SIDES}

    def _sole_xyz(self, side: str) -> np.ndarray:
        p = self.wbc.frame_pose(f"{side}_sole")[0].copy()
        p[2] = self.ground_z
        return p

    # ------------------------------------------------------------ snapshots
    def snapshot(self) -> dict:
        """The physics and controller state, to resume from with :meth:`restore`."""
        d = self.d
        return {
            "time": d.time,
            "qpos": d.qpos.copy(),
            "qvel": d.qvel.copy(),
            "act": d.act.copy(),
            "qacc_warmstart": d.qacc_warmstart.copy(),
            "ctrl": d.ctrl.copy(),
            "state": copy.deepcopy(self.state),
            "desired": (self.dcm_desired.copy(), self.ecmp_desired.copy()),
            "last_balance": self.last_balance,
            "last_reading": self.last_reading,
        }

    def restore(self, snap: dict) -> None:
        """Resume from a :meth:`snapshot` of a simulation of the same scenario."""
        import mujoco

        d = self.d
        d.time = snap["time"]
        d.qpos[:], d.qvel[:], d.act[:] = snap["qpos"], snap["qvel"], snap["act"]
        d.qacc_warmstart[:], d.ctrl[:] = snap["qacc_warmstart"], snap["ctrl"]
        mujoco.mj_forward(self.m, d)
        self.state = copy.deepcopy(snap["state"])
        self.dcm_desired, self.ecmp_desired = (a.copy() for a in snap["desired"])
        self.last_balance, self.last_reading = snap["last_balance"], snap["last_reading"]

    # ------------------------------------------------------------ the tick
    def contacts(self, est: dict) -> list[ContactTask]:
        """Contact tasks of the soles in contact (contact switching)."""
        st = self.state
        return [c for c in self.contact_tasks if st.in_contact[c.frame.split("_")[0]]]

    def world_contacts(self, est: dict) -> list:
        """The active soles in the world (the recovery law rebuilds on a change)."""
        return [c.world_contact(*est["soles"][c.frame]) for c in self.contacts(est)]

    def _before_balance(self, est: dict, t: float) -> None:
        st, w = self.state, self.walk
        st.adjustment = None
        ph = phase_at(st.nominal, st.steps, t) if st.nominal is not None else None
        if st.swing is None and (ph is None or self._plan_done(ph)):
            if w.mode == "stand" or ph is not None:
                self._maybe_trigger(est, t)
                ph = phase_at(st.nominal, st.steps, t) if st.nominal is not None else None
        if ph is None:
            self._info = est["walk"] = self._walk_info()
            return
        if ph.kind == "single" and st.swing is None and st.lifted_step != ph.step:
            self._lift_off(est, t, ph)
        ref = st.nominal
        direction = None
        if st.swing is not None:
            if self._touched_down(t):
                self._touchdown(est, t)
                ref = st.nominal
            elif self.config.strategies.step and ph.kind == "single":
                ref = self._adjust(est, t, ph)
                direction = st.adjustment.delta_dcm_xy
        self._set_boundary_direction(direction)
        self.dcm_desired = ref.dcm(t)
        self.ecmp_desired = ref.ecmp(t)
        self._info = est["walk"] = self._walk_info()

    def _plan_done(self, ph: GaitPhase) -> bool:
        return ph.kind == "hold" and ph.segment == len(self.state.nominal.plan.segments) - 1

    def _delta_e_ankle(self, dxi: np.ndarray | None = None) -> np.ndarray:
        """Δe_ankle of eqs. (66), (77): the boundary point of the feasible ankle set
        along the nominal DCM error Δξ, minus e^d.

        The boundary comes from the last tick's extra ankle-QP solve
        (:class:`~ecmp_viz.control.balance_law.RecoveryBalance` ``boundary_direction_xy``);
        its distance is applied along the *current* Δξ so that, per axis, Δe_ankle has
        the sign of Δξ (a noisy, flipping Δξ near zero cannot read as "the ankle pushes
        the wrong way"). Without it (first tick): e_ankle − e^d of the last tick.
        """
        bal = self.last_balance
        if bal is None:
            return np.zeros(2)
        e_b = bal.internals.get("e_ankle_boundary_xy")
        a = getattr(self.balance, "boundary_direction_xy", None)
        if e_b is None or a is None or dxi is None or float(np.linalg.norm(a)) < 1e-9:
            e = bal.internals.get("e_ankle_xy", bal.e_cmd[:2])
            return np.asarray(e, float) - self.ecmp_desired[:2]
        a = np.asarray(a, float) / float(np.linalg.norm(a))
        reach = max(float((np.asarray(e_b, float) - self.ecmp_desired[:2]) @ a), 0.0)
        n = float(np.linalg.norm(dxi))
        return np.zeros(2) if n < 1e-12 else reach * np.asarray(dxi, float) / n

    def _set_boundary_direction(self, direction_xy: np.ndarray | None) -> None:
        if hasattr(self.balance, "boundary_direction_xy"):
            self.balance.boundary_direction_xy = direction_xy

    def _maybe_trigger(self, est: dict, t: float) -> None:
        """Sec. 5.2.2: a step in place when V̇_ankle > −k_step Δξ·Δξ (step strategy on)."""
        w, bal = self.walk, self.last_balance
        if not self.config.strategies.step or bal is None or "vdot" not in bal.internals:
            return
        dxi = (est["dcm"] - self.dcm_desired)[:2]
        if float(np.linalg.norm(dxi)) < TRIGGER_MIN_ERROR_M:
            return
        st = self.state
        if st.triggered and st.nominal is not None:
            # no new step until the last one's plan has come to rest and settled
            t_rest = float(st.nominal.segment_start_times_s[-2])
            if t < t_rest + TRIGGER_SETTLE_S:
                return
        if not step_in_place_triggered(dxi, bal.internals["vdot"][1], w.k_step_per_s):
            return
        feet = self._feet_now()
        swing = "left" if dxi[1] >= 0.0 else "right"
        com = np.asarray(est["com"], float)[:2]

        def far(side: str) -> bool:
            return float(np.linalg.norm(feet[side][:2] - com)) > TRIGGER_STANCE_MAX_M

        if far(other(swing)):
            if far(swing):
                return  # neither foot is under the CoM: a step would not help
            swing = other(swing)
        stance = other(swing)
        axis = (feet[stance] - feet[swing])[:2]
        n = float(np.linalg.norm(axis))
        xi = np.asarray(est["dcm"], float)[:2]
        if n > 1e-6 and float((xi - feet[swing][:2]) @ axis) / n < TRIGGER_SHIFT_MARGIN_M:
            return  # the DCM cannot be shifted onto the stance foot (see the constant)
        steps = [Footstep(stance, feet[stance]), Footstep(swing, feet[swing])]
        st.steps = steps
        st.lifted_step = None
        st.nominal = self._step_in_place_reference(steps, feet, t)
        st.triggered = True
        st.triggers.append(float(t))

    def _step_in_place_reference(
        self, steps: list[Footstep], feet: dict[str, np.ndarray], t: float
    ) -> DcmReference:
        """The triggered step in place's DCM reference, continuous with ξ^d at ``t``.

        A plan that starts its weight transfer at once puts ξ^d(t) near the stance
        foot (the DCM must be there when the swing begins): a lateral reference jump of
        ~6 cm that the step strategy then reads as a DCM error and answers with a wide
        outward step. Instead the eCMP first moves towards the swing foot (the
        anticipatory weight shift) for the time T_apa that makes ξ^d(t) equal the
        previous ξ^d along the feet axis (bisection; 1 ms, the old plan, when no jump).
        """
        w = self.walk
        stance, swing = steps[0].position, steps[1].position
        u = np.zeros(3)
        u[:2] = (stance - swing)[:2]
        n = float(np.linalg.norm(u))
        e_now = self.ecmp_desired.copy()
        prev = self.dcm_desired.copy()

        def build(t_hold: float, e0: np.ndarray) -> DcmReference:
            return reference_for(
                steps, feet, self.delta_z, w.trigger_t_ss_s, w.trigger_t_ds_s,
                t_hold, w.t_final_s, t, initial_ecmp=e0,
            )  # fmt: skip

        ref = build(1e-3, e_now)
        if n < 1e-6:
            return ref
        u /= n

        def jump(r: DcmReference) -> float:
            return float((r.dcm(t) - prev) @ u)

        if jump(ref) < 1e-3 or TRIGGER_APA_MAX_S <= 1e-3:
            return ref
        e0 = e_now + TRIGGER_APA_FRACTION * float((swing - e_now) @ u) * u
        lo, hi = 1e-3, TRIGGER_APA_MAX_S
        if jump(build(hi, e0)) > 0.0:
            return build(hi, e0)
        for _ in range(20):
            mid = 0.5 * (lo + hi)
            if jump(build(mid, e0)) > 0.0:
                lo = mid
            else:
                hi = mid
        return build(hi, e0)

    def _lift_off(self, est: dict, t: float, ph: GaitPhase) -> None:
        st = self.state
        side = other(ph.stance)
        start = est["soles"][f"{side}_sole"][0]
        target = st.steps[ph.step + 1].position
        st.swing = SwingTrajectory.plan(t, ph.t_end_s, start, target, self.walk.swing_height_m)
        st.in_contact[side] = False
        st.swing_side, st.swing_step, st.lifted_step = side, ph.step + 1, ph.step

    def _touched_down(self, t: float) -> bool:
        sw = self.state.swing
        if t >= sw.t1_s + TOUCHDOWN_LATE_S:
            return True
        if t < sw.t1_s - TOUCHDOWN_EARLY_S or self.last_reading is None:
            return False
        f = self.last_reading.wrenches[f"{self.state.swing_side}_sole"]
        return float(f[2]) > TOUCHDOWN_FORCE_N

    def _touchdown(self, est: dict, t: float) -> None:
        """Contact on; the landed sole is the footstep, later footsteps move with it."""
        st = self.state
        side, i = st.swing_side, st.swing_step
        landed = est["soles"][f"{side}_sole"][0]
        planned = st.steps[i].position
        offset = np.array([landed[0] - planned[0], landed[1] - planned[1], 0.0])
        for j in range(i, len(st.steps)):
            st.steps[j] = Footstep(st.steps[j].side, st.steps[j].position + offset)
        plan = st.nominal.plan
        wps = np.array(plan.waypoints_m)
        wps[i + 1 : -1] += offset  # waypoint 0 is the initial midpoint, i + 1 footstep i
        wps[-1] = 0.5 * (wps[-2] + wps[-3])  # the final midpoint of the last two footsteps
        final = wps[-1] + np.array([0.0, 0.0, plan.segments[-1].delta_z_m])  # rest (eq. 19)
        st.nominal = DcmReference.from_plan(replace(plan, waypoints_m=wps, final_dcm_m=final))
        st.touchdowns.append((float(t), side, tuple(landed[:2]), tuple(planned[:2])))
        st.in_contact[side] = True
        st.swing = st.swing_side = st.swing_step = st.frozen = None

    def _adjust(self, est: dict, t: float, ph: GaitPhase) -> DcmReference:
        """Eqs. (75)–(78) on the nominal plan; retargets the swing to the clipped p_T.

        Once the swing's horizontal motion has ended the foot no longer follows a new
        target: the last adjustment is kept (its touchdown and reference).
        """
        st = self.state
        if t >= st.swing.t_xy_end_s and st.frozen is not None:
            st.adjustment = st.frozen
            i2 = st.swing_step + 1
            p = np.array(st.nominal.plan.waypoints_m[i2])
            if not st.triggered:
                p[:2] = st.swing.target_m[:2]
                return st.nominal.with_waypoint(i2, p)
            shift = st.swing.target_m[:2] - p[:2]
            return with_touchdown(st.nominal, i2, shift, self._followers(i2))
        stance_xy = est["soles"][f"{ph.stance}_sole"][0][:2]
        swing_xy = st.swing.sample(t)[0][:2]
        side = 1 if st.swing_side == "left" else -1
        dxi = (est["dcm"] - st.nominal.dcm(t))[:2]
        de_ankle = self._delta_e_ankle(dxi)
        # eq. (78)'s swing-speed bound over the time the foot can still move sideways
        lim = self.walk.limits
        t_left = st.swing.t1_s - t
        if t_left > 1e-9:
            v = lim.max_swing_speed_mps * max(0.0, st.swing.t_xy_end_s - t) / t_left
            lim = replace(lim, max_swing_speed_mps=v)
        disc = self.reach_disc(est, t)
        box = None
        w = self.walk
        if w.swing_peak_speed_mps is not None and w.swing_max_acc_mps2 is not None:
            box = st.swing.reachable_xy(t, w.swing_peak_speed_mps, w.swing_max_acc_mps2)
        adj = adjust_step(
            st.nominal,
            t,
            est["dcm"],
            de_ankle,
            stance_xy,
            side,
            lim,
            swing_xy,
            reach_disc=disc,
            swing_box_xy=box,
            followers=self._followers(st.swing_step + 1) if st.triggered else None,
        )
        shift = float(np.max(np.abs(adj.delta_touchdown_xy)))
        if not any(adj.saturated) and shift < STEP_DEADBAND_M:
            adj = replace(adj, phase="none")  # a sub-millimetre retarget is not a step adjustment
        st.adjustment = st.frozen = adj
        st.delta_e_ankle = de_ankle
        if float(np.linalg.norm(adj.touchdown_xy - st.swing.target_m[:2])) > 1e-5:
            st.swing = st.swing.retarget(t, adj.touchdown_xy)
        return adj.reference

    def _followers(self, i2: int) -> dict[int, float]:
        """Waypoints that move with touchdown waypoint ``i2`` (triggered step in place):
        the rest point between the feet, recentred at touchdown (:meth:`_touchdown`)."""
        k = self.state.nominal.plan.num_waypoints
        return {k - 1: 0.5} if i2 == k - 2 else {}

    def reach_disc(self, est: dict, t: float) -> tuple[np.ndarray, float] | None:
        """Where the swing sole can land with the knee bent ≥ ``touchdown_knee_rad``.

        A horizontal disc around the swing hip *at touchdown*: the hip now plus the
        CoM travel of the LIP (ẍ = (x − e)/b², e the stance sole centre) until the
        planned touchdown; radius √(d² − h²) with d the hip–ankle distance at that
        knee angle and h the hip height above the ankle of a flat foot (the current
        hip height). Centred on the sole (the sole centre is ahead of the ankle).
        Without it a step far back stretched the knee into its limit: the leg slammed
        down and the foot slid (issue 5).
        """
        st, w = self.state, self.walk
        if w.touchdown_knee_rad is None or st.swing is None:
            return None
        jid = self.robot.model.getJointId(f"{st.swing_side}_hip_pitch")
        hip = self.wbc.data.oMi[jid].translation
        tau = max(0.0, st.swing.t1_s - t)
        x0, v0 = est["com"][:2], est["com_vel"][:2]
        # the CoP stays on the stance foot (the hip strategy's eCMP is short-lived)
        e = est["soles"][f"{other(st.swing_side)}_sole"][0][:2]
        c, s = np.cosh(tau / self.b), np.sinh(tau / self.b)
        travel = (x0 - e) * (c - 1.0) + self.b * v0 * s
        n = float(np.linalg.norm(travel))
        if n > REACH_MAX_TRAVEL_M:
            travel *= REACH_MAX_TRAVEL_M / n
        k = float(w.touchdown_knee_rad)
        d2 = THIGH**2 + SHANK**2 + 2.0 * THIGH * SHANK * np.cos(k)
        h = float(hip[2]) - self.ground_z - ANKLE_HEIGHT
        r = float(np.sqrt(max(d2 - h * h, 0.0)))
        centre = hip[:2] + travel + np.array([SOLE_OFFSET_X, 0.0])
        return centre, max(r, REACH_MIN_RADIUS_M)

    def _wbc_command(self, bal: BalanceOutput, motion: dict | None, est: dict) -> WbcCommand:
        """Adds the swing-foot task: PD on the swing trajectory, sole kept level."""
        st, w = self.state, self.walk
        if st.swing is None:
            return super()._wbc_command(bal, motion, est)
        frame = f"{st.swing_side}_sole"
        p_ref, v_ref, a_ref = st.swing.sample(self.d.time)
        p, R = est["soles"][frame]
        vel = self.wbc.frame_velocity(frame)
        a_lin = a_ref + w.swing_kp * (p_ref - p) + w.swing_kd * (v_ref - vel[:3])
        a_ang = -w.swing_kp * pin.log3(R) - w.swing_kd * vel[3:]
        task = FrameTask(frame, np.r_[a_lin, a_ang], w.swing_weight)
        return WbcCommand(
            bal.f_cmd, bal.tau_c_cmd, self.q_ref, contact_motion=motion, frame_tasks=(task,)
        )

    def estimate(self, q: np.ndarray, v: np.ndarray) -> dict:
        est = super().estimate(q, v)
        est["walk"] = self._info
        return est

    def _walk_info(self) -> dict:
        st = self.state
        adj = st.adjustment
        z2 = np.zeros(2)
        info = {
            "in_contact": (int(st.in_contact["left"]), int(st.in_contact["right"])),
            "swing_ref": np.zeros(3) if st.swing is None else st.swing.sample(self.d.time)[0],
            "touchdown_xy": z2 if st.swing is None else st.swing.target_m[:2].copy(),
            "swing_t_remaining_s": 0.0
            if st.swing is None
            else max(0.0, st.swing.t1_s - float(self.d.time)),
            "step_phase": "none" if adj is None else adj.phase,
            "delta_e1_xy": z2 if adj is None else adj.delta_e1_xy,
            "delta_e2_xy": z2 if adj is None else adj.delta_e2_xy,
            "delta_pt_xy": z2 if adj is None else adj.delta_touchdown_xy,
            "delta_e_ankle_xy": z2 if adj is None else st.delta_e_ankle,
            # eq. (76) before the per-axis clamp to Δe_ankle (fig. 34)
            "delta_e1_required_xy": z2 if adj is None else adj.delta_dcm_xy / adj.c1,
        }
        return info

    def _meta(self, push, timing):  # noqa: ANN001, ANN202
        meta = super()._meta(push, timing)
        w, st = self.walk, self.state
        meta["walk"] = {
            "mode": w.mode,
            "t_ss_s": w.t_ss_s,
            "t_ds_s": w.t_ds_s,
            "step_length_m": w.step_length_m,
            "touchdowns": [
                {"t_s": t, "side": s, "landed_xy": list(a), "planned_xy": list(b)}
                for t, s, a, b in st.touchdowns
            ],
            "triggers_s": list(st.triggers),
        }
        return meta


def simulation_for(config: ScenarioConfig, **kw) -> Simulation:  # noqa: ANN003
    """:class:`WalkingSimulation` when the scenario walks or steps, else :class:`Simulation`."""
    if config.walk is not None:
        return WalkingSimulation(config, **kw)
    return Simulation(config, **kw)
