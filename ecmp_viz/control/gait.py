"""Footstep plans and their DCM reference (eq. 19) for the walking scenarios.

A plan is a list of footsteps (side, sole position); footstep 0 is the first
stance foot, footstep i+1 the touchdown of the leg that swings while footstep
i carries the robot. The eCMP waypoints are the sole centres (the eCMP sits on
the stance foot in single support and moves linearly to the next foot in
double support); segments (:class:`ecmp_viz.control.planner.Segment`):

    hold(mid, T_hold) · DS(mid → f_0) · [SS(f_i) · DS(f_i → f_i+1)] for i < n−1
    · DS(f_n−1 → final mid) · hold(final mid, T_final)

where "mid" is the midpoint of the feet at the start and "final mid" the
midpoint of the last two footsteps; the final DCM is the last VRP (rest). The
long initial hold makes ξ^d(t_start) the standing DCM (to exp(−T_hold/b)).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ecmp_viz.control.planner import DcmPlan, DcmReference, Segment
from ecmp_viz.control.step import StepLimits
from ecmp_viz.errors import EcmpVizError

SIDES = ("left", "right")
GAIT_MODES = ("straight", "in_place", "stand")


class GaitError(EcmpVizError, ValueError):
    """A walking parameter is out of range."""


@dataclass(frozen=True)
class WalkConfig:
    """Walking / stepping parameters of a scenario.

    Attributes:
        mode: "straight" (walk forward), "in_place" (step on the spot) or
            "stand" (stand; a step in place is triggered by sec. 5.2.2).
        n_steps: number of footsteps after the first stance foot.
        step_length_m: forward step length (straight walking; paper #3: 0.15 m).
        t_ss_s, t_ds_s: single / double support durations [s].
        t_hold_s: standing time before the first weight transfer [s].
        t_final_s: hold after the last step [s].
        first_stance: side of footstep 0 (the first stance foot).
        swing_height_m: apex clearance of the swing foot [m].
        limits: kinematic limits of the touchdown adjustment (eq. 78).
        k_step_per_s: k_ξ,step of the step-in-place trigger (sec. 5.2.2).
        trigger_t_ds_s, trigger_t_ss_s: timing of a triggered step in place [s]
            (0.5 s of single support, with the anticipatory weight shift before it,
            stepped too late for a 550 N standing push).
        swing_kp, swing_kd: swing-foot PD [1/s², 1/s].
        swing_weight: WBC weight of the swing-foot task.
        touchdown_knee_rad: if set, the adjusted touchdown stays within the reach
            of the swing leg with the knee bent at least this much at touchdown
            (:meth:`ecmp_viz.control.step_adjust.StepAdjuster.reach_disc`); None (the
            default): no reach limit but the box of ``limits``. Off by default: with
            0.4 rad it keeps far backward steps off the knee limit (walk-in-place
            pushed at 150°: recovers 35 N·s with ankle+step, 32 N·s without it) but
            its hip prediction (hip + LIP CoM travel) misses the pelvis moving forward
            under the hip strategy, and it shortens stand-step's step so much that a
            second step is needed.
        swing_peak_speed_mps, swing_max_acc_mps2: a touchdown adjustment retargets
            the swing only within what its new quintic reaches under these peak
            horizontal speed / acceleration limits
            (:meth:`ecmp_viz.control.swing.SwingTrajectory.reachable_xy`); None: no limit
            but the average-speed bound of ``limits``.
    """

    mode: str = "in_place"
    n_steps: int = 8
    step_length_m: float = 0.0
    t_ss_s: float = 0.7
    t_ds_s: float = 0.2
    t_hold_s: float = 0.8
    t_final_s: float = 1.0
    first_stance: str = "right"
    swing_height_m: float = 0.06
    limits: StepLimits = field(default_factory=StepLimits)
    k_step_per_s: float = 2.0
    trigger_t_ds_s: float = 0.1
    trigger_t_ss_s: float = 0.4
    swing_kp: float = 400.0
    swing_kd: float = 40.0
    swing_weight: float = 3.0
    touchdown_knee_rad: float | None = None
    swing_peak_speed_mps: float | None = 3.0
    swing_max_acc_mps2: float | None = 40.0

    def __post_init__(self) -> None:
        if self.mode not in GAIT_MODES:
            raise GaitError(f"field 'mode': {self.mode!r} not in {GAIT_MODES}")
        if self.first_stance not in SIDES:
            raise GaitError(f"field 'first_stance': {self.first_stance!r} not in {SIDES}")
        for name in ("t_ss_s", "t_ds_s", "t_hold_s", "t_final_s", "trigger_t_ds_s"):
            v = float(getattr(self, name))
            if not (np.isfinite(v) and v > 0.0):
                raise GaitError(f"field {name!r}: must be > 0, got {v!r}")
        if self.mode != "stand" and self.n_steps < 1:
            raise GaitError("field 'n_steps': must be >= 1 for walking")

    @property
    def step_period_s(self) -> float:
        """T_SS + T_DS [s]."""
        return self.t_ss_s + self.t_ds_s

    def swing_start_s(self, index: int) -> float:
        """Start of the single support on footstep ``index`` (its swing) [s]."""
        return self.t_hold_s + self.t_ds_s + index * self.step_period_s


def other(side: str) -> str:
    """The other foot."""
    return "right" if side == "left" else "left"


@dataclass(frozen=True)
class Footstep:
    """A planned foothold: which foot, where its sole centre goes (3,) [m]."""

    side: str
    position: np.ndarray


def footsteps(cfg: WalkConfig, feet: dict[str, np.ndarray]) -> list[Footstep]:
    """Footsteps 0..n of a straight walk or walking in place from the feet's positions.

    Straight walking advances each touchdown by ``step_length_m`` past the
    other foot (stride 2×step); the last footstep closes the feet (no advance).
    """
    side = cfg.first_stance
    pos = {s: np.array(feet[s], float) for s in SIDES}
    out = [Footstep(side, pos[side].copy())]
    x_front = max(pos["left"][0], pos["right"][0])
    for i in range(1, cfg.n_steps + 1):
        side = other(side)
        p = pos[side].copy()
        if cfg.mode == "straight":
            x_front += cfg.step_length_m if i < cfg.n_steps else 0.0
            p[0] = x_front
        out.append(Footstep(side, p))
    return out


def reference_for(
    steps: list[Footstep],
    feet: dict[str, np.ndarray],
    delta_z_m: float,
    t_ss_s: float,
    t_ds_s: float,
    t_hold_s: float,
    t_final_s: float,
    t_start_s: float = 0.0,
    initial_ecmp: np.ndarray | None = None,
) -> DcmReference:
    """The DCM reference (eq. 19) of footsteps from a stance on ``feet`` (see module doc)."""
    if len(steps) < 2:
        raise GaitError("a plan needs at least two footsteps")
    mid = 0.5 * (feet["left"] + feet["right"]) if initial_ecmp is None else initial_ecmp
    wps = [np.asarray(mid, float)] + [s.position for s in steps]
    wps.append(0.5 * (steps[-1].position + steps[-2].position))
    k = len(wps)
    dz = float(delta_z_m)
    segs = [Segment(t_hold_s, 0, 0, dz, "hold"), Segment(t_ds_s, 0, 1, dz, "double")]
    for i in range(1, len(steps)):
        segs.append(Segment(t_ss_s, i, i, dz, "single"))
        segs.append(Segment(t_ds_s, i, i + 1, dz, "double"))
    segs.append(Segment(t_ds_s, len(steps), k - 1, dz, "double"))
    segs.append(Segment(t_final_s, k - 1, k - 1, dz, "hold"))
    names = ("initial", *(f"step{i}" for i in range(len(steps))), "final")
    return DcmReference.from_plan(DcmPlan(np.array(wps), tuple(segs), None, t_start_s, names))


@dataclass(frozen=True)
class GaitPhase:
    """What the feet do at one time.

    Attributes:
        kind: "hold", "double" or "single".
        segment: index of the plan segment.
        t_start_s, t_end_s: the segment's times [s].
        stance: side of the stance foot in single support (else None).
        step: footstep index of the stance foot in single support (else None).
    """

    kind: str
    segment: int
    t_start_s: float
    t_end_s: float
    stance: str | None = None
    step: int | None = None


def phase_at(ref: DcmReference, steps: list[Footstep], t_s: float) -> GaitPhase:
    """The gait phase of plan ``ref`` (built by :func:`reference_for`) at ``t_s``."""
    j = int(ref.segment_index(t_s))
    seg = ref.plan.segments[j]
    tb = ref.segment_start_times_s
    t0, t1 = float(tb[j]), float(tb[j + 1])
    if t_s > ref.t_end_s:
        return GaitPhase("hold", j, t0, np.inf)
    if seg.kind == "single":
        i = seg.start_waypoint - 1  # waypoint 0 is the initial midpoint
        return GaitPhase("single", j, t0, t1, steps[i].side, i)
    return GaitPhase(seg.kind, j, t0, t1)
