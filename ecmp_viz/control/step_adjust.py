"""The step strategy online: eqs. (75)–(78) on the nominal plan, every single-support tick.

:meth:`StepAdjuster.adjust` runs :func:`ecmp_viz.control.step.adjust_step` on the
*nominal* reference with Δe_ankle (eq. 66, :meth:`StepAdjuster.delta_e_ankle`),
the clipped touchdown p_T, the DCM reference with e_2 moved (what the law
tracks) and the swing trajectory retargeted to p_T. Besides eq. (78)'s box,
p_T stays where the retargeted swing quintic keeps its peak speed and
acceleration within ``WalkConfig.swing_peak_speed_mps`` / ``swing_max_acc_mps2``
(:meth:`~ecmp_viz.control.swing.SwingTrajectory.reachable_xy`): a late retarget of
a fast foot otherwise asked for >100 m/s², saturated the hip and slammed the sole
down sliding (issue 5); optionally within the leg's reach (:meth:`reach_disc`).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from ecmp_viz.control.gait import GaitPhase, WalkConfig, other
from ecmp_viz.control.planner import DcmReference
from ecmp_viz.control.state import BalanceOutput, Estimate
from ecmp_viz.control.step import StepAdjustment, StepLimits, adjust_step, with_touchdown
from ecmp_viz.model.toro import ANKLE_HEIGHT, SHANK, SOLE_OFFSET_X, THIGH
from ecmp_viz.spatial import norm
from ecmp_viz.wbc.qp import WholeBodyController

if TYPE_CHECKING:
    from ecmp_viz.control.scheduler import WalkState

#: Touchdown shifts below this are reported as phase "none" (they still apply) [m].
STEP_DEADBAND_M = 1e-3
# (The touchdown target is frozen when the swing's horizontal motion ends,
# SwingTrajectory.t_xy_end_s, 0.1 s before touchdown: the foot then descends
# without moving sideways and cannot land sliding.)
#: Largest CoM travel the reach limit extrapolates to the touchdown [m].
REACH_MAX_TRAVEL_M = 0.3
#: Smallest reach radius (the hip already too high for the leg) [m].
REACH_MIN_RADIUS_M = 0.05


def _with_speed(lim: StepLimits, v: float) -> StepLimits:
    """``replace(lim, max_swing_speed_mps=v)`` for a finite v ≥ 0 (every single-support
    tick: without re-running the validation of the other, validated, fields)."""
    if not (math.isfinite(v) and v >= 0.0):
        return replace(lim, max_swing_speed_mps=v)  # raises StepError
    out = object.__new__(StepLimits)
    out.__dict__.update(lim.__dict__)
    object.__setattr__(out, "max_swing_speed_mps", float(v))
    return out


class StepAdjuster:
    """Eqs. (75)–(78) for the walking state (see the module docstring)."""

    def __init__(self, walk: WalkConfig, wbc: WholeBodyController, b: float, ground_z: float):
        self.walk, self.wbc, self.b, self.ground_z = walk, wbc, b, ground_z
        self._hip_joint: dict[str, int] = {}  # side -> pinocchio joint id of its hip pitch

    @staticmethod
    def delta_e_ankle(
        last: BalanceOutput | None,
        direction: np.ndarray | None,
        ecmp_desired: np.ndarray,
        dxi: np.ndarray | None = None,
    ) -> np.ndarray:
        """Δe_ankle of eqs. (66), (77): the boundary point of the feasible ankle set
        along the nominal DCM error Δξ, minus e^d.

        The boundary comes from the last tick's extra ankle-QP solve along
        ``direction`` (the balance law's ``e_ankle_boundary_xy``); its distance is
        applied along the *current* Δξ so that, per axis, Δe_ankle has the sign of Δξ
        (a noisy, flipping Δξ near zero cannot read as "the ankle pushes the wrong
        way"). Without it (first tick): e_ankle − e^d of the last tick.
        """
        if last is None:
            return np.zeros(2)
        e_b = last.e_ankle_boundary_xy
        a = direction
        if e_b is None or a is None or dxi is None or norm(a) < 1e-9:
            e = last.e_ankle_xy
            return np.asarray(e, float) - ecmp_desired[:2]
        a = np.asarray(a, float) / norm(a)
        reach = max(float((np.asarray(e_b, float) - ecmp_desired[:2]) @ a), 0.0)
        n = norm(dxi)
        return np.zeros(2) if n < 1e-12 else reach * np.asarray(dxi, float) / n

    def adjust(
        self,
        st: WalkState,
        est: Estimate,
        t: float,
        ph: GaitPhase,
        last: BalanceOutput | None,
        direction: np.ndarray | None,
        ecmp_desired: np.ndarray,
    ) -> tuple[DcmReference, StepAdjustment]:
        """Eqs. (75)–(78) on the nominal plan; retargets the swing to the clipped p_T.

        Once the swing's horizontal motion has ended the foot no longer follows a new
        target: the last adjustment is kept (its touchdown and reference).

        Returns:
            the DCM reference the law tracks, and the adjustment (also in ``st``).
        """
        if st.swing is None or st.nominal is None:
            raise RuntimeError("step adjustment outside single support")
        sw, nominal = st.swing.trajectory, st.nominal
        if t >= sw.t_xy_end_s and st.frozen is not None:
            st.adjustment = st.frozen
            i2 = st.swing.step + 1
            p = np.array(nominal.plan.waypoints_m[i2])
            if not st.triggered:
                p[:2] = sw.target_m[:2]
                return nominal.with_waypoint(i2, p), st.frozen
            shift = sw.target_m[:2] - p[:2]
            return with_touchdown(nominal, i2, shift, self._followers(nominal, i2)), st.frozen
        stance_xy = est.soles[f"{ph.stance}_sole"][0][:2]
        swing_xy = sw.sample(t)[0][:2]
        side = 1 if st.swing.side == "left" else -1
        dxi = (est.centroidal.dcm - nominal.dcm(t))[:2]
        de_ankle = self.delta_e_ankle(last, direction, ecmp_desired, dxi)
        # eq. (78)'s swing-speed bound over the time the foot can still move sideways
        lim = self.walk.limits
        t_left = sw.t1_s - t
        if t_left > 1e-9:
            v = lim.max_swing_speed_mps * max(0.0, sw.t_xy_end_s - t) / t_left
            lim = _with_speed(lim, v)
        disc = self.reach_disc(st, est, t)
        box = None
        w = self.walk
        if w.swing_peak_speed_mps is not None and w.swing_max_acc_mps2 is not None:
            box = sw.reachable_xy(t, w.swing_peak_speed_mps, w.swing_max_acc_mps2)
        i2 = st.swing.step + 1
        adj = adjust_step(
            nominal,
            t,
            est.centroidal.dcm,
            de_ankle,
            stance_xy,
            side,
            lim,
            swing_xy,
            reach_disc=disc,
            swing_box_xy=box,
            followers=self._followers(nominal, i2) if st.triggered else None,
        )
        shift = float(np.max(np.abs(adj.delta_touchdown_xy)))
        if not any(adj.saturated) and shift < STEP_DEADBAND_M:
            adj = replace(adj, phase="none")  # a sub-millimetre retarget is not a step adjustment
        st.adjustment = st.frozen = adj
        st.delta_e_ankle = de_ankle
        if norm(adj.touchdown_xy - sw.target_m[:2]) > 1e-5:
            st.swing = replace(st.swing, trajectory=sw.retarget(t, adj.touchdown_xy))
        return adj.reference, adj

    @staticmethod
    def _followers(nominal: DcmReference, i2: int) -> dict[int, float]:
        """Waypoints that move with touchdown waypoint ``i2`` (triggered step in place):
        the rest point between the feet, recentred at touchdown."""
        k = nominal.plan.num_waypoints
        return {k - 1: 0.5} if i2 == k - 2 else {}

    def reach_disc(self, st: WalkState, est: Estimate, t: float) -> tuple[np.ndarray, float] | None:
        """Where the swing sole can land with the knee bent ≥ ``touchdown_knee_rad``.

        A horizontal disc around the swing hip *at touchdown*: the hip now plus the
        CoM travel of the LIP (ẍ = (x − e)/b², e the stance sole centre) until the
        planned touchdown; radius √(d² − h²) with d the hip–ankle distance at that
        knee angle and h the hip height above the ankle of a flat foot (the current
        hip height). Centred on the sole (the sole centre is ahead of the ankle).
        Without it a step far back stretched the knee into its limit: the leg slammed
        down and the foot slid (issue 5).
        """
        w = self.walk
        if w.touchdown_knee_rad is None or st.swing is None:
            return None
        jid = self._hip_joint.get(st.swing.side)
        if jid is None:  # pinocchio's name lookup, once per side
            jid = self._hip_joint[st.swing.side] = self.wbc.robot.model.getJointId(
                f"{st.swing.side}_hip_pitch"
            )
        hip = self.wbc.data.oMi[jid].translation
        tau = max(0.0, st.swing.trajectory.t1_s - t)
        c = est.centroidal
        x0, v0 = c.com[:2], c.com_vel[:2]
        # the CoP stays on the stance foot (the hip strategy's eCMP is short-lived)
        e = est.soles[f"{other(st.swing.side)}_sole"][0][:2]
        ch, sh = np.cosh(tau / self.b), np.sinh(tau / self.b)
        travel = (x0 - e) * (ch - 1.0) + self.b * v0 * sh
        n = float(np.linalg.norm(travel))
        if n > REACH_MAX_TRAVEL_M:
            travel *= REACH_MAX_TRAVEL_M / n
        k = float(w.touchdown_knee_rad)
        d2 = THIGH**2 + SHANK**2 + 2.0 * THIGH * SHANK * np.cos(k)
        h = float(hip[2]) - self.ground_z - ANKLE_HEIGHT
        r = float(np.sqrt(max(d2 - h * h, 0.0)))
        centre = hip[:2] + travel + np.array([SOLE_OFFSET_X, 0.0])
        return centre, max(r, REACH_MIN_RADIUS_M)
