"""The gait scheduler: gait phase, contact switching, swing foot, step strategy, step trigger.

Per tick, before the balance law (:meth:`GaitScheduler.tick`):

1. the gait phase from the footstep plan's DCM reference (eq. 19,
   :mod:`ecmp_viz.control.gait`): double support = both soles are contacts;
   single support = the stance sole is the only contact and the swing sole a
   :class:`~ecmp_viz.wbc.qp.FrameTask` tracking a :class:`~ecmp_viz.control.swing.SwingTrajectory`.
   Lift-off at the start of single support; touchdown when the measured normal
   force on the swing sole exceeds :data:`TOUCHDOWN_FORCE_N` (from 0.15 s
   before the planned time), at the latest 0.15 s after it;
2. with the step strategy on, in single support (and until a late touchdown): eqs. (75)–(78)
   (:mod:`ecmp_viz.control.step_adjust`) retarget the touchdown and move e_2 of
   the DCM reference (what the law tracks);
3. at touchdown the landed sole becomes the footstep and every later footstep
   moves by the same offset (walking resumes around the new foothold);
4. while standing (mode "stand", or once a plan has ended) the step-in-place
   trigger of sec. 5.2.2 (:mod:`ecmp_viz.control.step_trigger`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

from ecmp_viz.control.gait import (
    SIDES,
    Footstep,
    GaitPhase,
    WalkConfig,
    footsteps,
    other,
    phase_at,
    reference_for,
)
from ecmp_viz.control.planner import DcmReference
from ecmp_viz.control.state import BalanceOutput, Estimate, GaitTick
from ecmp_viz.control.step import StepAdjustment
from ecmp_viz.control.step_adjust import StepAdjuster
from ecmp_viz.control.step_trigger import TRIGGER_SETTLE_S, step_in_place_reference, triggered_steps
from ecmp_viz.control.swing import SwingTrajectory
from ecmp_viz.wbc.qp import FrameTask, WholeBodyController

#: Measured normal force on the swing sole that counts as touchdown [N].
TOUCHDOWN_FORCE_N = 30.0
#: Touchdown is detected from this long before the planned time [s] ...
TOUCHDOWN_EARLY_S = 0.15
#: ... and forced this long after it [s].
TOUCHDOWN_LATE_S = 0.15


@dataclass(frozen=True)
class Swing:
    """The foot in the air: its trajectory, which foot, the footstep it lands on."""

    trajectory: SwingTrajectory
    side: str
    step: int


def _plan(st: WalkState) -> DcmReference:
    """The walking state's plan (only called while there is one)."""
    if st.nominal is None:
        raise RuntimeError("gait state: no plan")
    return st.nominal


@dataclass
class WalkState:
    """The walking controller's state (plain data: copyable for snapshots).

    Attributes:
        steps: the footsteps (positions updated at touchdowns).
        nominal: DCM reference of the plan (None: standing without a plan).
        in_contact: which soles are contacts.
        swing: the foot in the air (None in double support).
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
    swing: Swing | None = None
    lifted_step: int | None = None
    touchdowns: list[tuple[float, str, tuple[float, float], tuple[float, float]]] = field(
        default_factory=list
    )
    adjustment: StepAdjustment | None = None
    frozen: StepAdjustment | None = None
    delta_e_ankle: np.ndarray = field(default_factory=lambda: np.zeros(2))
    triggers: list[float] = field(default_factory=list)
    triggered: bool = False


class GaitScheduler:
    """Gait, swing and step strategy of a walking / stepping controller (module doc).

    Args:
        walk: the walking parameters.
        wbc: the whole-body controller (its kinematics after this tick's update).
        feet0: the sole centres at ground height {side: (3,)} [m].
        delta_z, b, ground_z: Δz [m], the DCM time constant [s], the ground height [m].

    Attributes:
        state: the walking state.
        direction: the step strategy's Δξ direction handed to the balance law
            (the feasible-set boundary along it gives Δe_ankle, eqs. 66, 77).
    """

    def __init__(
        self,
        walk: WalkConfig,
        wbc: WholeBodyController,
        feet0: dict[str, np.ndarray],
        delta_z: float,
        b: float,
        ground_z: float,
    ) -> None:
        self.walk, self.wbc, self.delta_z, self.ground_z = walk, wbc, delta_z, ground_z
        if walk.mode == "stand":
            self.state = WalkState([], None)
        else:
            steps = footsteps(walk, feet0)
            w = walk
            ref = reference_for(
                steps, feet0, delta_z, w.t_ss_s, w.t_ds_s, w.t_hold_s, w.t_final_s
            )  # fmt: skip
            self.state = WalkState(steps, ref)
        self.direction: np.ndarray | None = None
        self.adjuster = StepAdjuster(walk, wbc, b, ground_z)
        self._dcm_d = self._ecmp_d = np.zeros(3)

    def _feet_now(self) -> dict[str, np.ndarray]:
        out = {}
        for s in SIDES:
            p = self.wbc.frame_pose(f"{s}_sole")[0].copy()
            p[2] = self.ground_z
            out[s] = p
        return out

    def tick(
        self,
        est: Estimate,
        t: float,
        wrenches: Mapping[str, np.ndarray] | None,
        desired: tuple[np.ndarray, np.ndarray],
        last: BalanceOutput | None,
        step_on: bool,
        law_boundary: bool,
    ) -> tuple[GaitTick, tuple[np.ndarray, np.ndarray] | None]:
        """This tick's gait output and the new (ξ^d, e^d) (None: unchanged).

        Args:
            est: this tick's estimate.
            t: time [s].
            wrenches: the last step's measured wrenches (touchdown detection).
            desired: (ξ^d, e^d) before this tick.
            last: the last tick's balance output (V̇_ankle, e_ankle, its boundary point).
            step_on: the step strategy is enabled.
            law_boundary: the balance law reports the feasible-set boundary point.
        """
        st, w = self.state, self.walk
        self._dcm_d, self._ecmp_d = desired
        st.adjustment = None
        ph = phase_at(st.nominal, st.steps, t) if st.nominal is not None else None
        if st.swing is None and (ph is None or self._plan_done(ph)):
            if w.mode == "stand" or ph is not None:
                if step_on:
                    self._maybe_trigger(est, t, last)
                ph = phase_at(st.nominal, st.steps, t) if st.nominal is not None else None
        if ph is None:
            return self.info(t), None
        if ph.kind == "single" and st.swing is None and st.lifted_step != ph.step:
            self._lift_off(est, t, ph)
        ref = st.nominal
        direction = None
        if st.swing is not None:
            if self._touched_down(st.swing, t, wrenches):
                self._touchdown(st.swing, est, t)
                ref = st.nominal
            elif step_on and (ph.kind == "single" or st.frozen is not None):
                # past the planned touchdown the foot may still be in the air (touchdown
                # is detected by force, up to TOUCHDOWN_LATE_S late): the law keeps the
                # adjusted reference (the frozen one) until it lands; falling back to the
                # nominal plan here made ξ^d jump back to the unadjusted footstep's plan
                # (0.3–0.5 m after a large step) for those ticks.
                a = self.direction if law_boundary else None
                ref, adj = self.adjuster.adjust(st, est, t, ph, last, a, self._ecmp_d)
                direction = adj.delta_dcm_xy
        self.direction = direction
        plan = ref if ref is not None else _plan(st)
        return self.info(t), (plan.dcm(t), plan.ecmp(t))

    def _plan_done(self, ph: GaitPhase) -> bool:
        return ph.kind == "hold" and ph.segment == len(_plan(self.state).plan.segments) - 1

    def _maybe_trigger(self, est: Estimate, t: float, last: BalanceOutput | None) -> None:
        """Sec. 5.2.2: a step in place when V̇_ankle > −k_step Δξ·Δξ (step strategy on)."""
        st = self.state
        settling = False
        if st.triggered and st.nominal is not None:
            # no new step until the last one's plan has come to rest and settled
            t_rest = float(st.nominal.segment_start_times_s[-2])
            settling = t < t_rest + TRIGGER_SETTLE_S
        steps = triggered_steps(self.walk, est, self._dcm_d, last, self._feet_now, settling)
        if steps is None:
            return
        feet = {s.side: s.position for s in steps}
        st.steps = steps
        st.lifted_step = None
        st.nominal = step_in_place_reference(
            self.walk, steps, feet, t, self.delta_z, self._dcm_d, self._ecmp_d
        )
        st.triggered = True
        st.triggers.append(float(t))

    def _lift_off(self, est: Estimate, t: float, ph: GaitPhase) -> None:
        st = self.state
        if ph.stance is None or ph.step is None:
            raise RuntimeError("gait phase: single support without a stance foot")
        side = other(ph.stance)
        start = est.soles[f"{side}_sole"][0]
        target = st.steps[ph.step + 1].position
        traj = SwingTrajectory.plan(t, ph.t_end_s, start, target, self.walk.swing_height_m)
        st.swing = Swing(traj, side, ph.step + 1)
        st.in_contact[side] = False
        st.lifted_step = ph.step

    @staticmethod
    def _touched_down(sw: Swing, t: float, wrenches: Mapping[str, np.ndarray] | None) -> bool:
        t1 = sw.trajectory.t1_s
        if t >= t1 + TOUCHDOWN_LATE_S:
            return True
        if t < t1 - TOUCHDOWN_EARLY_S or wrenches is None:
            return False
        f = wrenches[f"{sw.side}_sole"]
        return float(f[2]) > TOUCHDOWN_FORCE_N

    def _touchdown(self, sw: Swing, est: Estimate, t: float) -> None:
        """Contact on; the landed sole is the footstep, later footsteps move with it."""
        st = self.state
        side, i = sw.side, sw.step
        landed = est.soles[f"{side}_sole"][0]
        planned = st.steps[i].position
        offset = np.array([landed[0] - planned[0], landed[1] - planned[1], 0.0])
        for j in range(i, len(st.steps)):
            st.steps[j] = Footstep(st.steps[j].side, st.steps[j].position + offset)
        plan = _plan(st).plan
        wps = np.array(plan.waypoints_m)
        wps[i + 1 : -1] += offset  # waypoint 0 is the initial midpoint, i + 1 footstep i
        wps[-1] = 0.5 * (wps[-2] + wps[-3])  # the final midpoint of the last two footsteps
        final = wps[-1] + np.array([0.0, 0.0, plan.segments[-1].delta_z_m])  # rest (eq. 19)
        st.nominal = DcmReference.from_plan(replace(plan, waypoints_m=wps, final_dcm_m=final))
        st.touchdowns.append((float(t), side, tuple(landed[:2]), tuple(planned[:2])))
        st.in_contact[side] = True
        st.swing = st.frozen = None

    def swing_task(self, est: Estimate, t: float) -> FrameTask | None:
        """The swing-foot task: PD on the swing trajectory, sole kept level (None: no swing)."""
        st, w = self.state, self.walk
        if st.swing is None:
            return None
        frame = f"{st.swing.side}_sole"
        p_ref, v_ref, a_ref = st.swing.trajectory.sample(t)
        p, R = est.soles[frame]
        vel = self.wbc.frame_velocity(frame)
        a_lin = a_ref + w.swing_kp * (p_ref - p) + w.swing_kd * (v_ref - vel[:3])
        a_ang = -w.swing_kp * pin.log3(R) - w.swing_kd * vel[3:]
        # np.concatenate: np.r_'s result without its index-trick overhead (~5 µs a tick)
        return FrameTask(frame, np.concatenate((a_lin, a_ang)), w.swing_weight)

    def info(self, t: float) -> GaitTick:
        """The gait output of time ``t`` from the current state."""
        st = self.state
        adj = st.adjustment
        z2 = np.zeros(2)
        sw = None if st.swing is None else st.swing.trajectory
        return GaitTick(
            in_contact=(int(st.in_contact["left"]), int(st.in_contact["right"])),
            swing_ref=np.zeros(3) if sw is None else sw.sample(t)[0],
            touchdown_xy=z2 if sw is None else sw.target_m[:2].copy(),
            swing_t_remaining_s=0.0 if sw is None else max(0.0, sw.t1_s - float(t)),
            step_phase="none" if adj is None else adj.phase,
            delta_e1_xy=z2 if adj is None else adj.delta_e1_xy,
            delta_e2_xy=z2 if adj is None else adj.delta_e2_xy,
            delta_pt_xy=z2 if adj is None else adj.delta_touchdown_xy,
            delta_e_ankle_xy=z2 if adj is None else st.delta_e_ankle,
            # eq. (76) before the per-axis clamp to Δe_ankle (fig. 34)
            delta_e1_required_xy=z2 if adj is None else adj.delta_dcm_xy / adj.c1,
        )

    def meta(self) -> dict[str, object]:
        """The touchdowns and triggers of the run so far (JSON-ready, for the log's meta)."""
        w, st = self.walk, self.state
        return {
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
