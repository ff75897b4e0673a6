"""Step strategy: touchdown adjustment from the DCM error (paper sec. 5.2, eqs. 75–78).

Horizontal components only. In error space eq. (19) reads (eq. 75)
``Δξ = C_ξ,1 Δe_1 + C_ξ,2 Δe_2`` (all other waypoints and ξ_k fixed), with
e_1 the current waypoint (stance foot, ankle strategy) and e_2 the next one
(the touchdown). Per axis:

* the shift of e_1 that would cancel the error by the end of the step is
  ``Δe_1 = Δξ / C_ξ,1`` (eq. 76);
* if the ankle eCMP already provides it (same sign, ``|Δe_1| ≤ |Δe_ankle|``)
  nothing moves; otherwise ``Δe_1 = Δe_ankle`` and
  ``Δe_2 = (Δξ − C_ξ,1 Δe_ankle) / C_ξ,2`` (eq. 77);
* the touchdown shift is clipped, ``Δp_T = min(Δp_max, max(Δp_min, Δe_2))``
  (eq. 78), the bounds coming from :class:`StepLimits` (leg reach, swing
  speed, no crossing into the stance foot); clipping is saturation.
  Optionally (``reach_disc``) the clipped touchdown is also kept inside a
  disc, the leg's horizontal reach around the swing hip, the box's per-axis
  bounds not knowing that a step both far back and far out is out of reach.

The DCM reference is then recomputed from the moved waypoint
(:meth:`~ecmp_viz.control.planner.DcmReference.with_waypoint`, a row
update). The step-in-place trigger while standing (sec. 5.2.2) is
:func:`step_in_place_triggered`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ecmp_viz.control.planner import DcmReference
from ecmp_viz.errors import EcmpVizError

FloatArray = NDArray[np.float64]
StepPhase = Literal["none", "step_adjusting", "step_saturated"]


class StepError(EcmpVizError, ValueError):
    """Bad input to the step strategy (limits, no next waypoint, gains)."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(f"{field!r}: {message}")


@dataclass(frozen=True)
class StepLimits:
    """Simplified kinematic limits of the touchdown (eq. 78), world axes.

    Attributes:
        reach_x_m: |p_T,x − p_stance,x| ≤ reach_x (leg length, forward/back) [m].
        reach_y_m: lateral distance from the stance foot ≤ reach_y [m].
        min_lateral_m: self-collision margin: the touchdown stays at least this
            far on the swing side of the stance foot, σ (p_T,y − p_stance,y) ≥ it [m].
        max_swing_speed_mps: |p_T − p_swing| ≤ v_max · t_remaining per axis [m/s].
    """

    reach_x_m: float = 0.45
    reach_y_m: float = 0.45
    min_lateral_m: float = 0.12
    max_swing_speed_mps: float = 1.5

    def __post_init__(self) -> None:
        for name in ("reach_x_m", "reach_y_m", "min_lateral_m", "max_swing_speed_mps"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v < 0.0:
                raise StepError(name, f"must be finite and >= 0, got {v!r}")
            object.__setattr__(self, name, v)
        if self.min_lateral_m > self.reach_y_m:
            raise StepError("min_lateral_m", "must not exceed reach_y_m")


@dataclass(frozen=True)
class StepAdjustment:
    """Result of the step strategy at one tick.

    Attributes:
        delta_dcm_xy: Δξ w.r.t. the nominal reference [m].
        c1, c2: C_ξ,1 and C_ξ,2 at this time.
        current_waypoint, next_waypoint: indices of e_1 and e_2.
        delta_e1_xy: the e_1 shift eq. (75) assumes (Δe_1 of eq. 76, or Δe_ankle).
        delta_e2_xy: required touchdown shift Δe_2 (eq. 77), before clipping.
        delta_touchdown_xy: Δp_T after clipping (eq. 78).
        touchdown_xy: the adjusted touchdown p_T [m].
        bounds_xy: (2, 2) [[Δp_min_x, Δp_max_x], [Δp_min_y, Δp_max_y]] of eq. (78).
        saturated: per axis, whether clipping changed Δe_2.
        phase: "none", "step_adjusting" or "step_saturated".
        residual_dcm_error_xy: Δξ − C_ξ,1 Δe_1 − C_ξ,2 Δp_T, what the new
            reference leaves uncompensated (0 unless saturated).
        reference: the DCM reference recomputed with e_2 moved by Δp_T (what
            the DCM controller tracks).
    """

    delta_dcm_xy: FloatArray
    c1: float
    c2: float
    current_waypoint: int
    next_waypoint: int
    delta_e1_xy: FloatArray
    delta_e2_xy: FloatArray
    delta_touchdown_xy: FloatArray
    touchdown_xy: FloatArray
    bounds_xy: FloatArray
    saturated: tuple[bool, bool]
    phase: StepPhase
    residual_dcm_error_xy: FloatArray
    reference: DcmReference

    def reference_with_ankle_shift(self) -> DcmReference:
        """The reference with e_1 shifted by Δe_1 as well (the model of eq. 75)."""
        ref = self.reference
        e1 = np.array(ref.plan.waypoints_m[self.current_waypoint])
        e1[:2] += self.delta_e1_xy
        return ref.with_waypoint(self.current_waypoint, e1)


def required_shifts(
    delta_dcm_xy: ArrayLike, delta_e_ankle_xy: ArrayLike, c1: float, c2: float
) -> tuple[FloatArray, FloatArray]:
    """(Δe_1, Δe_2) per axis. Implements eqs. (76), (77).

    Raises:
        StepError: C_ξ,1 or C_ξ,2 not in (0, 1].
    """
    if not 0.0 < c1 <= 1.0:
        raise StepError("c1", f"C_xi,1 must be in (0, 1], got {c1}")
    if not 0.0 < c2 <= 1.0:
        raise StepError("c2", f"C_xi,2 must be in (0, 1], got {c2} (no next waypoint?)")
    dxi = np.asarray(delta_dcm_xy, float)[:2]
    de_a = np.asarray(delta_e_ankle_xy, float)[:2]
    de1 = dxi / c1  # eq. (76)
    de2 = np.zeros(2)
    for a in range(2):
        ankle_enough = de1[a] * de_a[a] >= 0.0 and abs(de1[a]) <= abs(de_a[a])
        if not ankle_enough:
            de1[a] = de_a[a]
            de2[a] = (dxi[a] - c1 * de_a[a]) / c2  # eq. (77)
    return de1, de2


def touchdown_bounds(
    touchdown_nominal_xy: ArrayLike,
    stance_xy: ArrayLike,
    swing_side: int,
    limits: StepLimits,
    swing_foot_xy: ArrayLike | None = None,
    time_remaining_s: float | None = None,
) -> FloatArray:
    """[[lo_x, hi_x], [lo_y, hi_y]] bounds on the touchdown shift Δp_T. Implements eq. (78).

    Reach and the self-collision margin form a box around the stance foot;
    the swing-speed box around the current swing foot is intersected with it
    and, where the two do not overlap, the reach/collision box wins (the
    point of it nearest the speed box).

    Args:
        touchdown_nominal_xy: planned touchdown p_T [m].
        stance_xy: stance foot position [m].
        swing_side: +1 if the swing foot lands on the +y side of the stance
            foot (left foot swinging), −1 otherwise.
        limits: the limits.
        swing_foot_xy: current swing-foot position [m] (None: no speed limit).
        time_remaining_s: time to touchdown [s] (None: no speed limit).
    """
    if swing_side not in (1, -1):
        raise StepError("swing_side", f"must be +1 or -1, got {swing_side!r}")
    p_nom = np.asarray(touchdown_nominal_xy, float)[:2]
    # Python floats for the per-axis scalars (the same IEEE operations as numpy scalars)
    st0, st1 = np.asarray(stance_xy, float)[:2].tolist()
    y_a = st1 + swing_side * limits.min_lateral_m
    y_b = st1 + swing_side * limits.reach_y_m
    rows = [[st0 - limits.reach_x_m, st0 + limits.reach_x_m], [min(y_a, y_b), max(y_a, y_b)]]
    if swing_foot_xy is not None and time_remaining_s is not None:
        sw = np.asarray(swing_foot_xy, float)[:2].tolist()
        r = limits.max_swing_speed_mps * max(float(time_remaining_s), 0.0)
        for a in range(2):
            b0, b1 = rows[a]
            lo, hi = max(b0, sw[a] - r), min(b1, sw[a] + r)
            if lo <= hi:
                rows[a] = [lo, hi]
            else:
                v = float(np.clip(sw[a], b0, b1))
                rows[a] = [v, v]
    return np.array(rows) - p_nom[:, None]


def adjust_step(
    reference: DcmReference,
    t_s: float,
    dcm_m: ArrayLike,
    delta_e_ankle_xy: ArrayLike,
    stance_xy: ArrayLike,
    swing_side: int,
    limits: StepLimits | None = None,
    swing_foot_xy: ArrayLike | None = None,
    reach_disc: tuple[ArrayLike, float] | None = None,
    swing_box_xy: ArrayLike | None = None,
    followers: dict[int, float] | None = None,
) -> StepAdjustment:
    """The step strategy of eqs. (75)–(78) at time ``t_s``.

    Args:
        reference: the *nominal* DCM reference (unadjusted plan).
        t_s: current time [s].
        dcm_m: measured DCM ξ [m].
        delta_e_ankle_xy: Δe_ankle = e_ankle − e^d of the law this tick (eq. 66).
        stance_xy: stance foot position [m].
        swing_side: +1 if the touchdown lies on the +y side of the stance foot.
        limits: kinematic limits (defaults of :class:`StepLimits`).
        swing_foot_xy: current swing-foot position, for the swing-speed limit.
        reach_disc: (centre xy, radius) [m]: the touchdown must also lie in this
            disc (the leg's reach around the swing hip); a clipped touchdown
            outside it moves radially onto it, then back into the box.
        swing_box_xy: [[lo_x, hi_x], [lo_y, hi_y]] touchdowns the swing foot can
            still reach (world, e.g. under its speed and acceleration limits); it is
            intersected with the bounds and, where they do not overlap, wins (the
            foot cannot land elsewhere).
        followers: waypoint index → fraction: waypoints that the plan moves with the
            touchdown (by fraction · Δp_T), e.g. the rest point between the feet
            after a step in place (sec. 5.2.2), which the touchdown handling
            recentres on the landed foot. Eq. (75)'s C_ξ,2 then includes their
            coefficients (and ξ_k's, when it is the last waypoint's rest VRP), so
            eq. (77) does not ask the touchdown alone for what the moved rest point
            also provides. None (walking): only e_2 moves.

    Returns:
        The :class:`StepAdjustment` (its ``reference`` has e_2 moved by Δp_T).

    Raises:
        StepError: there is no next waypoint at ``t_s``.
    """
    limits = limits or StepLimits()
    c1, c2, i1, i2 = reference.step_coefficients(t_s)
    if i2 is None:
        raise StepError("t_s", f"no next waypoint after t = {t_s} s")
    follow = _followers(reference, i2, followers)
    if follow:
        row = reference.coefficients(t_s)
        k = reference.plan.num_waypoints
        for j, f in follow.items():
            c2 += f * float(row[j]) + (f * float(row[k]) if j == k - 1 else 0.0)
        c2 = min(c2, 1.0)
    dxi = np.asarray(dcm_m, float)[:2] - reference.dcm(t_s)[:2]
    de1, de2 = required_shifts(dxi, delta_e_ankle_xy, c1, c2)
    t_touch = _touchdown_time(reference, t_s, i2)
    p_nom = np.asarray(reference.plan.waypoints_m[i2], float)
    bounds = touchdown_bounds(
        p_nom[:2],
        stance_xy,
        swing_side,
        limits,
        swing_foot_xy,
        t_touch - float(t_s) if swing_foot_xy is not None else None,
    )
    if swing_box_xy is not None:
        sb = np.asarray(swing_box_xy, float).reshape(2, 2) - p_nom[:2, None]
        for a in range(2):
            lo, hi = max(bounds[a, 0], sb[a, 0]), min(bounds[a, 1], sb[a, 1])
            if lo <= hi:
                bounds[a] = (lo, hi)
            else:
                v = sb[a, 0] if sb[a, 0] > bounds[a, 1] else sb[a, 1]
                bounds[a] = (v, v)
    dpt = np.minimum(bounds[:, 1], np.maximum(bounds[:, 0], de2))  # eq. (78)
    if reach_disc is not None:
        dpt = _into_disc(dpt, p_nom[:2], bounds, reach_disc)
    sat = tuple(bool(abs(dpt[a] - de2[a]) > 1e-12) for a in range(2))
    if any(sat):
        phase: StepPhase = "step_saturated"
    elif np.any(de2 != 0.0):
        phase = "step_adjusting"
    else:
        phase = "none"
    new_p = p_nom.copy()
    new_p[:2] += dpt
    new_ref = with_touchdown(reference, i2, dpt, followers)
    return StepAdjustment(
        delta_dcm_xy=dxi,
        c1=c1,
        c2=c2,
        current_waypoint=i1,
        next_waypoint=i2,
        delta_e1_xy=de1,
        delta_e2_xy=de2,
        delta_touchdown_xy=dpt,
        touchdown_xy=new_p[:2],
        bounds_xy=bounds,
        saturated=(sat[0], sat[1]),
        phase=phase,
        residual_dcm_error_xy=dxi - c1 * de1 - c2 * dpt,
        reference=new_ref,
    )


def with_touchdown(
    reference: DcmReference,
    i2: int,
    shift_xy: ArrayLike,
    followers: dict[int, float] | None = None,
) -> DcmReference:
    """``reference`` with touchdown waypoint ``i2`` moved by ``shift_xy`` (height kept).

    ``followers`` (see :func:`adjust_step`) move by their fraction of the shift; a
    follower that is the last waypoint (the rest VRP) carries the final DCM along.
    """
    shift = np.asarray(shift_xy, float)[:2]
    follow = _followers(reference, i2, followers)
    if not follow:
        p = np.array(reference.plan.waypoints_m[i2], float)
        p[:2] += shift
        return reference.with_waypoint(i2, p)
    wps = np.array(reference.plan.waypoints_m, float)
    final = np.array(reference.plan.final_dcm_m, float)
    wps[i2, :2] += shift
    for j, f in follow.items():
        wps[j, :2] += f * shift
        if j == len(wps) - 1:
            final[:2] += f * shift
    return reference.with_waypoints(wps, final)


def _followers(
    reference: DcmReference, i2: int, followers: dict[int, float] | None
) -> dict[int, float]:
    """The valid followers of e_2 (not e_2 itself, inside the plan, fraction > 0)."""
    if not followers:
        return {}
    k = reference.plan.num_waypoints
    out = {}
    for j, f in followers.items():
        j, f = int(j), float(f)
        if j != i2 and 0 <= j < k and f > 0.0:
            out[j] = f
    return out


def _into_disc(
    dpt: FloatArray, p_nom_xy: FloatArray, bounds: FloatArray, disc: tuple[ArrayLike, float]
) -> FloatArray:
    """Δp_T moved into the reach disc (radially) and back into the box, alternately.

    A few alternations land in (or within a millimetre of) the intersection when
    it is not empty; when it is, the box wins (the reach/collision bounds).
    """
    c = np.asarray(disc[0], float)[:2]
    r = max(float(disc[1]), 0.0)
    p = p_nom_xy + dpt
    for _ in range(4):
        d = p - c
        n = float(np.linalg.norm(d))
        if n <= r + 1e-9:
            break
        p = c + d * (r / n)
        p = np.minimum(p_nom_xy + bounds[:, 1], np.maximum(p_nom_xy + bounds[:, 0], p))
    return p - p_nom_xy


def _touchdown_time(reference: DcmReference, t_s: float, i2: int) -> float:
    """Start of the first later transfer segment that ends on waypoint ``i2`` [s]."""
    j = int(reference.segment_index(t_s))
    for jj in range(j + 1, len(reference.plan.segments)):
        if reference.plan.segments[jj].end_waypoint == i2:
            return float(reference.segment_start_times_s[jj])
    return reference.t_end_s


def step_in_place_triggered(
    delta_dcm_xy: ArrayLike,
    vdot_ankle: float,
    k_step_per_s: float,
    k_hhv_per_s: float | None = None,
    small_error_m: float = 1e-9,
) -> bool:
    """Section 5.2.2: start a step in place when ``V̇_ankle > V̇_step = −k_step Δξ·Δξ``.

    Args:
        delta_dcm_xy: Δξ [m].
        vdot_ankle: V̇_ankle of eq. (67) [m²/s].
        k_step_per_s: k_ξ,step > 0 [1/s].
        k_hhv_per_s: if given, k_step must exceed it (the step triggers before
            the hip/height strategies).
        small_error_m: no trigger below this |Δξ|.

    Raises:
        StepError: k_step ≤ 0 or k_step ≤ k_hhv.
    """
    if not (math.isfinite(k_step_per_s) and k_step_per_s > 0.0):
        raise StepError("k_step", f"must be > 0, got {k_step_per_s!r}")
    if k_hhv_per_s is not None and k_step_per_s <= k_hhv_per_s:
        raise StepError("k_step", f"must exceed k_hhv = {k_hhv_per_s} (sec. 5.2.2)")
    d = np.asarray(delta_dcm_xy, float)[:2]
    dd = float(d @ d)
    if math.sqrt(dd) <= small_error_m:
        return False
    return float(vdot_ankle) > -k_step_per_s * dd
