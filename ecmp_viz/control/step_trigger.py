"""The step-in-place trigger of sec. 5.2.2 and the plan of the step it starts.

While standing (or once a plan has ended), with the step strategy on, a step
in place starts when ``V̇_ankle > V̇_step = −k_step Δξ·Δξ``
(:func:`ecmp_viz.control.step.step_in_place_triggered`): a two-footstep plan
(weight transfer, one step in place, back to double support). The foot on
the side of the DCM error swings, unless the other is not under the CoM or
the DCM is already over the swing foot (no step then). A short anticipatory
shift of the eCMP towards the swing foot keeps ξ^d continuous at the trigger
(:func:`step_in_place_reference`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ecmp_viz.control.gait import Footstep, WalkConfig, other, reference_for
from ecmp_viz.control.planner import DcmReference
from ecmp_viz.control.state import BalanceOutput, Estimate
from ecmp_viz.control.step import step_in_place_triggered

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


def triggered_steps(
    walk: WalkConfig,
    est: Estimate,
    dcm_desired: np.ndarray,
    last: BalanceOutput | None,
    feet_now: Callable[[], dict[str, np.ndarray]],
    settling: bool,
) -> list[Footstep] | None:
    """The footsteps (stance, swing) of a step in place triggered now, or None.

    Args:
        walk: the trigger's gain ``k_step_per_s``.
        est: this tick's estimate (DCM, CoM).
        dcm_desired: ξ^d before this tick's update [m].
        last: the last tick's balance output (its V̇_ankle, eq. 67).
        feet_now: gives the sole centres at ground height {side: (3,)} [m].
        settling: a previous triggered step has not settled yet (no trigger).
    """
    if last is None:
        return None
    c = est.centroidal
    dxi = (c.dcm - dcm_desired)[:2]
    if float(np.linalg.norm(dxi)) < TRIGGER_MIN_ERROR_M or settling:
        return None
    if not step_in_place_triggered(dxi, last.vdot[1], walk.k_step_per_s):
        return None
    feet = feet_now()
    swing = "left" if dxi[1] >= 0.0 else "right"
    com = np.asarray(c.com, float)[:2]

    def far(side: str) -> bool:
        return float(np.linalg.norm(feet[side][:2] - com)) > TRIGGER_STANCE_MAX_M

    if far(other(swing)):
        if far(swing):
            return None  # neither foot is under the CoM: a step would not help
        swing = other(swing)
    stance = other(swing)
    axis = (feet[stance] - feet[swing])[:2]
    n = float(np.linalg.norm(axis))
    xi = np.asarray(c.dcm, float)[:2]
    if n > 1e-6 and float((xi - feet[swing][:2]) @ axis) / n < TRIGGER_SHIFT_MARGIN_M:
        return None  # the DCM cannot be shifted onto the stance foot (see the constant)
    return [Footstep(stance, feet[stance]), Footstep(swing, feet[swing])]


def step_in_place_reference(
    walk: WalkConfig,
    steps: list[Footstep],
    feet: dict[str, np.ndarray],
    t: float,
    delta_z: float,
    dcm_prev: np.ndarray,
    ecmp_now: np.ndarray,
) -> DcmReference:
    """The triggered step in place's DCM reference (eq. 19), continuous with ξ^d at ``t``.

    A plan that starts its weight transfer at once puts ξ^d(t) near the stance
    foot (the DCM must be there when the swing begins): a lateral reference jump of
    ~6 cm that the step strategy then reads as a DCM error and answers with a wide
    outward step. Instead the eCMP first moves towards the swing foot (the
    anticipatory weight shift) for the time T_apa that makes ξ^d(t) equal the
    previous ξ^d along the feet axis (bisection; 1 ms, the old plan, when no jump).
    """
    w = walk
    stance, swing = steps[0].position, steps[1].position
    u = np.zeros(3)
    u[:2] = (stance - swing)[:2]
    n = float(np.linalg.norm(u))
    e_now = ecmp_now.copy()
    prev = dcm_prev.copy()

    def build(t_hold: float, e0: np.ndarray) -> DcmReference:
        return reference_for(
            steps, feet, delta_z, w.trigger_t_ss_s, w.trigger_t_ds_s,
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
