"""DCM reference trajectory from eCMP waypoints, in closed form (paper eq. 19).

An eCMP trajectory is a chain of :class:`Segment` s; on each one the eCMP
moves linearly from one waypoint to another (constant when both are the same
waypoint) and Δz (hence b) is constant. The VRP is ``v = e + Δz ẑ`` (eq. 18).
Going backward from the final DCM ξ_k, on a segment of duration T with
``v(τ) = v_0 + s τ``, ``s = (v_1 − v_0)/T``, the DCM dynamics (eq. 13) give
(SUPPLEMENT, "DCM reference from eCMP waypoints")::

    ξ(τ) = v(τ) + b s + (ξ(T) − v_1 − b s) · exp((τ − T)/b)

Every ξ(t) is therefore linear in the waypoints and ξ_k: the coefficient row
``C_ξ(t)`` of eq. (19), ``ξ^d(t) = C_ξ(t) · [e_1, …, e_k, ξ_k] + o(t) ẑ``.
For a constant Δz the offset ``o(t)`` equals ``Δz (1 − C_ξ,k+1(t))`` (the
paper writes it as ``+ (0, 0, Δz)``, exact when ξ_k is taken relative to
the VRP); it only touches z, so the horizontal step strategy never sees it.

The coefficients depend only on the timings and b, never on the waypoint
positions, so moving a waypoint (the step strategy, eqs. 75–78) is a row
update: :meth:`DcmReference.with_waypoint` reuses the coefficient tables.

Piecewise-constant Δz (Mesesan et al. 2023), documented choice: the DCM is
kept continuous across a change of b (the backward recursion above simply
changes b at the boundary); the CoM, integrated forward from
``ẋ = −(x − ξ)/b`` (eq. 15) in closed form per segment, is continuous too,
while its velocity jumps by ``(ξ − x)(1/b⁺ − 1/b⁻)`` at such a boundary.

The CoM on a segment, given x at its start (same notation)::

    x(τ) = v(τ) + ½ D e^{(τ−T)/b} + (x(0) − v_0 − ½ D e^{−T/b}) e^{−τ/b},
    D = ξ(T) − v_1 − b s.

Outside ``[t_start, t_end]`` the reference is held at its end values (the
DCM and eCMP constant, the CoM converging to ξ_k with time constant b).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ecmp_viz.errors import EcmpVizError
from ecmp_viz.spatial import GRAVITY_MPS2

FloatArray = NDArray[np.float64]
SegmentKind = Literal["single", "double", "hold"]


class PlanError(EcmpVizError, ValueError):
    """A DCM plan (waypoints, segments, timings) is malformed.

    Attributes:
        field: name of the offending field, e.g. ``segments[3].duration_s``.
    """

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(f"{field!r}: {message}")


def _frozen(a: ArrayLike, shape_tail: tuple[int, ...], name: str) -> FloatArray:
    arr = np.array(a, dtype=float)
    if arr.shape[arr.ndim - len(shape_tail) :] != shape_tail or not np.all(np.isfinite(arr)):
        raise PlanError(name, f"must be finite with shape (..., {shape_tail}), got {arr.shape}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Segment:
    """One piece of the eCMP trajectory.

    Attributes:
        duration_s: T > 0 [s].
        start_waypoint: index of the waypoint the eCMP starts on.
        end_waypoint: index of the waypoint it ends on (== start: constant).
        delta_z_m: Δz > 0 on this segment [m], b = sqrt(Δz/g).
        kind: "single" (single support, constant eCMP), "double" (transfer
            between feet) or "hold" (standing still); informational.
    """

    duration_s: float
    start_waypoint: int
    end_waypoint: int
    delta_z_m: float
    kind: SegmentKind = "single"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration_s) and self.duration_s > 0.0):
            raise PlanError("duration_s", f"must be finite and > 0, got {self.duration_s!r}")
        if not (math.isfinite(self.delta_z_m) and self.delta_z_m > 0.0):
            raise PlanError("delta_z_m", f"must be finite and > 0, got {self.delta_z_m!r}")
        if self.kind not in ("single", "double", "hold"):
            raise PlanError("kind", f"must be single|double|hold, got {self.kind!r}")

    @property
    def b_s(self) -> float:
        """DCM time constant on the segment [s]."""
        return math.sqrt(self.delta_z_m / GRAVITY_MPS2)


@dataclass(frozen=True)
class DcmPlan:
    """eCMP waypoints, the segments that interpolate them, and the final DCM.

    Attributes:
        waypoints_m: (k, 3) eCMP waypoints e_1 … e_k, world [m].
        segments: consecutive segments; each starts where the previous ended.
        final_dcm_m: ξ_k (3,) [m]; defaults to the last VRP
            ``e_last + Δz_last ẑ`` (the robot comes to rest).
        t_start_s: time at which the first segment begins [s].
        names: optional label per waypoint (e.g. "step3").
    """

    waypoints_m: FloatArray
    segments: tuple[Segment, ...]
    final_dcm_m: FloatArray | None = None
    t_start_s: float = 0.0
    names: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        wp = _frozen(self.waypoints_m, (3,), "waypoints_m")
        if wp.ndim != 2 or wp.shape[0] < 1:
            raise PlanError("waypoints_m", f"must have shape (k, 3), got {wp.shape}")
        object.__setattr__(self, "waypoints_m", wp)
        segs = tuple(self.segments)
        if not segs:
            raise PlanError("segments", "must hold at least one segment")
        k = wp.shape[0]
        for j, s in enumerate(segs):
            if not isinstance(s, Segment):
                raise PlanError(f"segments[{j}]", "must be a Segment")
            for name in ("start_waypoint", "end_waypoint"):
                idx = getattr(s, name)
                if not 0 <= idx < k:
                    raise PlanError(f"segments[{j}].{name}", f"index {idx} outside 0..{k - 1}")
            if j > 0 and s.start_waypoint != segs[j - 1].end_waypoint:
                raise PlanError(
                    f"segments[{j}].start_waypoint",
                    f"must equal segments[{j - 1}].end_waypoint = {segs[j - 1].end_waypoint}",
                )
        object.__setattr__(self, "segments", segs)
        if self.final_dcm_m is None:
            last = segs[-1]
            final = wp[last.end_waypoint] + np.array([0.0, 0.0, last.delta_z_m])
        else:
            final = self.final_dcm_m
        final = _frozen(final, (3,), "final_dcm_m")
        if final.shape != (3,):
            raise PlanError("final_dcm_m", f"must have shape (3,), got {final.shape}")
        object.__setattr__(self, "final_dcm_m", final)
        if not math.isfinite(self.t_start_s):
            raise PlanError("t_start_s", "must be finite")
        if self.names is not None and len(self.names) != k:
            raise PlanError("names", f"must hold {k} names, got {len(self.names)}")

    @property
    def num_waypoints(self) -> int:
        """k, the number of eCMP waypoints."""
        return int(self.waypoints_m.shape[0])


@dataclass(frozen=True)
class _Tables:
    """Timing-only coefficient tables (independent of the waypoint positions)."""

    t_bounds: FloatArray  # (n+1,) segment boundary times
    c_end: FloatArray  # (n, k+2) coefficient rows of ξ at each segment end
    v0: FloatArray  # (n, k+2) VRP at segment start
    v1: FloatArray  # (n, k+2) VRP at segment end
    b: FloatArray  # (n,)
    dz: FloatArray  # (n,)
    duration: FloatArray  # (n,)
    t_list: list  # t_bounds as Python floats (bisect)
    s0: NDArray[np.intp]  # (n,) start waypoint of each segment
    s1: NDArray[np.intp]  # (n,) end waypoint of each segment
    #: the last scalar time's coefficient row (t, row): a tick asks for the same t on
    #: the nominal and the adjusted plan (which share these tables) several times
    last_row: list = field(default_factory=lambda: [None, None])
    #: segment index → (e_1, e_2) waypoint indices (:meth:`DcmReference.current_and_next_waypoint`)
    next_waypoint: dict = field(default_factory=dict)


def _build_tables(plan: DcmPlan) -> _Tables:
    k = plan.num_waypoints
    n = len(plan.segments)
    ncol = k + 2  # e_1..e_k, ξ_k, ẑ (the Δz offset)
    durations = np.array([s.duration_s for s in plan.segments])
    t_bounds = plan.t_start_s + np.concatenate([[0.0], np.cumsum(durations)])
    b = np.array([s.b_s for s in plan.segments])
    dz = np.array([s.delta_z_m for s in plan.segments])
    v0 = np.zeros((n, ncol))
    v1 = np.zeros((n, ncol))
    for j, s in enumerate(plan.segments):
        v0[j, s.start_waypoint] = 1.0
        v1[j, s.end_waypoint] = 1.0
        v0[j, k + 1] = s.delta_z_m
        v1[j, k + 1] = s.delta_z_m
    c_end = np.zeros((n, ncol))
    nxt = np.zeros(ncol)
    nxt[k] = 1.0  # ξ at the very end is ξ_k
    for j in range(n - 1, -1, -1):
        c_end[j] = nxt
        T, bj = durations[j], b[j]
        slope = (v1[j] - v0[j]) / T
        nxt = v0[j] + bj * slope + (nxt - v1[j] - bj * slope) * math.exp(-T / bj)
    s0 = np.array([s.start_waypoint for s in plan.segments], dtype=np.intp)
    s1 = np.array([s.end_waypoint for s in plan.segments], dtype=np.intp)
    for a in (t_bounds, c_end, v0, v1, b, dz, durations, s0, s1):
        a.setflags(write=False)
    return _Tables(t_bounds, c_end, v0, v1, b, dz, durations, t_bounds.tolist(), s0, s1)


@dataclass(frozen=True)
class DcmReference:
    """Closed-form DCM / eCMP / CoM reference of a :class:`DcmPlan` (eq. 19).

    Build it with :meth:`from_plan`; query it at scalar or array times.
    """

    plan: DcmPlan
    _tables: _Tables = field(repr=False, compare=False)
    _w_aug: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        final = self.plan.final_dcm_m
        assert final is not None  # DcmPlan.__post_init__ fills it
        w = np.vstack([self.plan.waypoints_m, final, [0.0, 0.0, 1.0]])
        w.setflags(write=False)
        object.__setattr__(self, "_w_aug", w)

    @classmethod
    def _trusted(cls, plan: DcmPlan, tables: _Tables, w_aug: FloatArray) -> DcmReference:
        """A reference from validated parts (``w_aug`` = [waypoints; ξ_k; ẑ] of ``plan``)."""
        ref = object.__new__(cls)
        w_aug.setflags(write=False)
        object.__setattr__(ref, "plan", plan)
        object.__setattr__(ref, "_tables", tables)
        object.__setattr__(ref, "_w_aug", w_aug)
        return ref

    @classmethod
    def from_plan(cls, plan: DcmPlan) -> DcmReference:
        """Compute the coefficient tables of ``plan`` (O(segments · k))."""
        return cls(plan, _build_tables(plan))

    # -- replanning ---------------------------------------------------------
    def with_waypoint(self, index: int, position_m: ArrayLike) -> DcmReference:
        """The same plan with waypoint ``index`` moved; reuses the coefficient tables.

        Raises:
            PlanError: bad index or position.
        """
        k = self.plan.num_waypoints
        if not 0 <= index < k:
            raise PlanError("index", f"{index} outside 0..{k - 1}")
        p = _frozen(position_m, (3,), "position_m")
        wp = np.array(self.plan.waypoints_m)
        wp[index] = p
        wp.setflags(write=False)
        # the plan with one finite waypoint moved: the other fields were validated when
        # this plan was made (``replace`` would check every segment again, every tick)
        plan = object.__new__(DcmPlan)
        plan.__dict__.update(self.plan.__dict__)
        object.__setattr__(plan, "waypoints_m", wp)
        w = np.array(self._w_aug)
        w[index] = p
        return DcmReference._trusted(plan, self._tables, w)

    def with_waypoints(
        self, waypoints_m: ArrayLike, final_dcm_m: ArrayLike | None = None
    ) -> DcmReference:
        """The same timings with all waypoints replaced (shape (k, 3)); ξ_k too if given."""
        wp = _frozen(waypoints_m, (3,), "waypoints_m")
        if wp.shape != self.plan.waypoints_m.shape:
            raise PlanError("waypoints_m", f"must have shape {self.plan.waypoints_m.shape}")
        plan = replace(self.plan, waypoints_m=wp)
        if final_dcm_m is not None:
            plan = replace(plan, final_dcm_m=np.asarray(final_dcm_m, float))
        return DcmReference(plan, self._tables)

    # -- timing -------------------------------------------------------------
    @property
    def t_start_s(self) -> float:
        return float(self._tables.t_bounds[0])

    @property
    def t_end_s(self) -> float:
        return float(self._tables.t_bounds[-1])

    @property
    def segment_start_times_s(self) -> FloatArray:
        """(n+1,) boundary times of the segments [s]."""
        return self._tables.t_bounds

    def segment_index(self, t_s: ArrayLike) -> NDArray[np.intp]:
        """Index of the segment active at ``t_s`` (clamped to the plan)."""
        if type(t_s) is float:  # bisect on the boundary list: searchsorted's index
            n = len(self.plan.segments)
            k = bisect.bisect_right(self._tables.t_list, t_s) - 1
            return np.intp(min(max(k, 0), n - 1))  # type: ignore[return-value]
        t = np.asarray(t_s, float)
        j = np.searchsorted(self._tables.t_bounds, t, side="right") - 1
        # = np.clip(j, 0, n - 1); np.clip of integers looks up np.iinfo on every call
        return np.minimum(np.maximum(j, 0), len(self.plan.segments) - 1)

    def _local(self, t_s: ArrayLike) -> tuple[NDArray[np.intp], FloatArray]:
        if type(t_s) is float:  # numpy scalars: the same values as the 0-d arrays below
            tl = self._tables.t_list
            t = min(max(t_s, tl[0]), tl[-1])  # NaN stays NaN, as with np.maximum/minimum
            j = self.segment_index(t)
            return j, np.float64(t - tl[int(j)])  # type: ignore[return-value]
        # = np.clip (same values, NaN included), without its per-call overhead
        t = np.minimum(np.maximum(np.asarray(t_s, float), self.t_start_s), self.t_end_s)
        j = self.segment_index(t)
        return j, t - self._tables.t_bounds[j]

    # -- coefficient rows (eq. 19) -----------------------------------------
    def coefficients_augmented(self, t_s: ArrayLike) -> FloatArray:
        """Rows (…, k+2) over [e_1..e_k, ξ_k, ẑ]; ξ^d = row @ [W; ξ_k; ẑ].

        A scalar float time's row is cached on the (shared, timing-only) tables and
        returned read-only: the same numbers as computing it again.
        """
        tb = self._tables
        if type(t_s) is float:
            last = tb.last_row
            if last[0] == t_s:
                return last[1]  # type: ignore[no-any-return]
            row = self._coefficients_augmented(t_s)
            row.setflags(write=False)
            last[0], last[1] = t_s, row
            return row
        return self._coefficients_augmented(t_s)

    def _coefficients_augmented(self, t_s: ArrayLike) -> FloatArray:
        tb = self._tables
        j, tau = self._local(t_s)
        b = tb.b[j][..., None]
        T = tb.duration[j][..., None]
        v0, v1, c_end = tb.v0[j], tb.v1[j], tb.c_end[j]
        slope = (v1 - v0) / T
        tau = tau[..., None]
        return v0 + slope * (tau + b) + (c_end - v1 - b * slope) * np.exp((tau - T) / b)

    def coefficients(self, t_s: ArrayLike) -> FloatArray:
        """C_ξ(t) of eq. (19): (…, k+1) over [e_1, …, e_k, ξ_k]."""
        return self.coefficients_augmented(t_s)[..., :-1]

    def z_offset_m(self, t_s: ArrayLike) -> FloatArray:
        """o(t) [m]: ξ^d_z = C_ξ(t)·[e..., ξ_k]_z + o(t)."""
        return self.coefficients_augmented(t_s)[..., -1]

    # -- values -------------------------------------------------------------
    def dcm(self, t_s: ArrayLike) -> FloatArray:
        """Reference DCM ξ^d(t) (…, 3) [m]. Implements eq. (19)."""
        return self.coefficients_augmented(t_s) @ self._w_aug

    def ecmp(self, t_s: ArrayLike) -> FloatArray:
        """Desired eCMP e^d(t) (…, 3) [m], linear on each segment."""
        tb = self._tables
        j, tau = self._local(t_s)
        # a scalar time: a numpy scalar fraction (the same division; no 1-element array)
        frac = tau / tb.duration[j] if j.ndim == 0 else (tau / tb.duration[j])[..., None]
        wp = self.plan.waypoints_m
        s0, s1 = tb.s0[j], tb.s1[j]
        return wp[s0] + frac * (wp[s1] - wp[s0])

    def b_s(self, t_s: ArrayLike) -> FloatArray:
        """DCM time constant b(t) [s] (piecewise constant)."""
        return self._tables.b[self.segment_index(t_s)]

    def delta_z_m(self, t_s: ArrayLike) -> FloatArray:
        """Δz(t) [m] (piecewise constant)."""
        return self._tables.dz[self.segment_index(t_s)]

    def vrp(self, t_s: ArrayLike) -> FloatArray:
        """Desired VRP v^d = e^d + Δz ẑ (eq. 18)."""
        v = self.ecmp(t_s).copy()
        v[..., 2] += self.delta_z_m(t_s)
        return v

    def dcm_velocity(self, t_s: ArrayLike) -> FloatArray:
        """ξ̇^d(t) = (ξ^d − v^d)/b (eq. 13), the analytic derivative of :meth:`dcm`."""
        return (self.dcm(t_s) - self.vrp(t_s)) / self.b_s(t_s)[..., None]

    def com_at_boundaries(self, com0_m: ArrayLike) -> FloatArray:
        """CoM reference (n+1, 3) at the segment boundaries, forward from ``com0_m``."""
        tb = self._tables
        w = self._w_aug
        x = np.array(com0_m, float)
        if x.shape != (3,):
            raise PlanError("com0_m", f"must have shape (3,), got {x.shape}")
        out = [x.copy()]
        for j in range(len(self.plan.segments)):
            x = self._com_in_segment(j, x, tb.duration[j], w)
            out.append(x)
        return np.array(out)

    def _com_in_segment(self, j: int, x0: FloatArray, tau: ArrayLike, w: FloatArray) -> FloatArray:
        tb = self._tables
        T, b = tb.duration[j], tb.b[j]
        v0, v1, xi_end = tb.v0[j] @ w, tb.v1[j] @ w, tb.c_end[j] @ w
        s = (v1 - v0) / T
        d = xi_end - v1 - b * s
        tau = np.asarray(tau, float)[..., None]
        return (
            v0
            + s * tau
            + 0.5 * d * np.exp((tau - T) / b)
            + (x0 - v0 - 0.5 * d * math.exp(-T / b)) * np.exp(-tau / b)
        )

    def com(self, t_s: ArrayLike, com0_m: ArrayLike | None = None) -> FloatArray:
        """CoM reference x^d(t) (…, 3), integrated forward from eq. (15) in closed form.

        Args:
            t_s: query time(s) [s].
            com0_m: CoM at ``t_start_s``; defaults to ξ^d(t_start) (at rest
                when the plan starts with a long hold).
        """
        x0 = self.dcm(self.t_start_s) if com0_m is None else np.asarray(com0_m, float)
        xb = self.com_at_boundaries(x0)
        t = np.asarray(t_s, float)
        j, tau = self._local(t)
        flat_j, flat_tau, flat_t = j.ravel(), tau.ravel(), t.ravel()
        out = np.empty((flat_j.size, 3))
        for i, (jj, tt, traw) in enumerate(zip(flat_j, flat_tau, flat_t, strict=True)):
            out[i] = self._com_in_segment(int(jj), xb[jj], tt, self._w_aug)
            if traw > self.t_end_s:  # converge to the final DCM, time constant b_last
                b_last = self._tables.b[-1]
                xi_k = self.plan.final_dcm_m
                out[i] = xi_k + (out[i] - xi_k) * math.exp(-(traw - self.t_end_s) / b_last)
        return out.reshape(t.shape + (3,))

    # -- step-strategy helpers ---------------------------------------------
    def current_and_next_waypoint(self, t_s: float) -> tuple[int, int | None]:
        """Waypoint indices (e_1, e_2) of eq. (75) at time ``t_s``.

        e_1 is the waypoint the active segment ends on (the stance foot in
        single support, the foot receiving the weight in double support);
        e_2 is the next different waypoint later in the plan (the next
        touchdown), or None when there is none.
        """
        j = int(self.segment_index(t_s))
        hit = self._tables.next_waypoint.get(j)  # depends on the segments only
        if hit is not None:
            return hit
        cur = self.plan.segments[j].end_waypoint
        out: tuple[int, int | None] = (cur, None)
        for s in self.plan.segments[j + 1 :]:
            if s.end_waypoint != cur:
                out = (cur, s.end_waypoint)
                break
        self._tables.next_waypoint[j] = out
        return out

    def step_coefficients(self, t_s: float) -> tuple[float, float, int, int | None]:
        """(C_ξ,1, C_ξ,2, index of e_1, index of e_2) at ``t_s``. Implements eq. (75).

        C_ξ,2 is 0.0 when there is no next waypoint.
        """
        i1, i2 = self.current_and_next_waypoint(t_s)
        row = self.coefficients(t_s)
        return float(row[i1]), (float(row[i2]) if i2 is not None else 0.0), i1, i2


def plan_from_footsteps(
    footsteps_m: ArrayLike,
    t_ss_s: float,
    t_ds_s: float,
    delta_z_m: float | Sequence[float],
    initial_ecmp_m: ArrayLike | None = None,
    final_ecmp_m: ArrayLike | None = None,
    t_initial_s: float | None = None,
    t_final_hold_s: float = 1.0,
    t_start_s: float = 0.0,
) -> DcmPlan:
    """eCMP waypoints and segments for a footstep sequence.

    The eCMP is constant on the stance foot in single support (``t_ss_s``)
    and moves linearly to the next foot in double support (``t_ds_s``).
    Segments, in order: (optional) transfer from ``initial_ecmp_m`` to
    footstep 0 in ``t_initial_s`` (default ``t_ds_s``); then for every
    footstep i: single support on it, transfer to footstep i+1; after the
    last footstep a transfer to ``final_ecmp_m`` (default: midpoint of the
    last two footsteps) and a hold of ``t_final_hold_s``. The final DCM is
    the last VRP.

    Args:
        footsteps_m: (n, 3) stance-foot positions in order [m]; footstep i
            is the stance foot of the i-th single support, footstep i+1 the
            touchdown of the leg swinging during it.
        t_ss_s: single-support duration [s].
        t_ds_s: double-support duration [s].
        delta_z_m: Δz [m], one value or one per footstep (piecewise constant;
            the initial/final segments use the first/last value).
        initial_ecmp_m: eCMP at the start (e.g. midpoint of the feet).
        final_ecmp_m: eCMP at the end.
        t_initial_s: duration of the initial transfer [s].
        t_final_hold_s: duration of the final hold [s].
        t_start_s: plan start time [s].

    Returns:
        A :class:`DcmPlan` with waypoint names "initial", "step0", …, "final".
    """
    steps = np.array(footsteps_m, float)
    if steps.ndim != 2 or steps.shape[1] != 3 or steps.shape[0] < 1:
        raise PlanError("footsteps_m", f"must have shape (n, 3), got {steps.shape}")
    n = steps.shape[0]
    dz = np.broadcast_to(np.asarray(delta_z_m, float), (n,)) if np.ndim(delta_z_m) == 0 else None
    if dz is None:
        dz = np.asarray(delta_z_m, float)
        if dz.shape != (n,):
            raise PlanError("delta_z_m", f"must be a scalar or have shape ({n},), got {dz.shape}")
    waypoints: list[FloatArray] = []
    names: list[str] = []
    segs: list[Segment] = []
    if initial_ecmp_m is not None:
        waypoints.append(np.asarray(initial_ecmp_m, float))
        names.append("initial")
        t0 = t_ds_s if t_initial_s is None else t_initial_s
        segs.append(Segment(float(t0), 0, 1, float(dz[0]), "double"))
    off = len(waypoints)
    for i in range(n):
        waypoints.append(steps[i])
        names.append(f"step{i}")
    if final_ecmp_m is None:
        final_ecmp_m = steps[-1] if n == 1 else 0.5 * (steps[-1] + steps[-2])
    waypoints.append(np.asarray(final_ecmp_m, float))
    names.append("final")
    for i in range(n):
        segs.append(Segment(float(t_ss_s), off + i, off + i, float(dz[i]), "single"))
        dz_next = float(dz[min(i + 1, n - 1)])
        segs.append(Segment(float(t_ds_s), off + i, off + i + 1, dz_next, "double"))
    segs.append(Segment(float(t_final_hold_s), off + n, off + n, float(dz[-1]), "hold"))
    return DcmPlan(np.array(waypoints), tuple(segs), None, t_start_s, tuple(names))
