"""Log-level answers from per-frame results: pushes, recovery, phases, time outside sets.

Inputs are plain arrays over all frames (the cheap per-tick series) and the
per-frame :class:`~ecmp_viz.analysis.frame_analysis.FrameAnalysis` results of
the frames whose sets were computed (every frame, or a decimated subset).
Times are integer nanoseconds until the edge; the summary speaks seconds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ecmp_viz.analysis.autopsy import fall_time
from ecmp_viz.analysis.frame_analysis import FrameAnalysis
from ecmp_viz.analysis.robust import EXTREME_WINDOW_S, infer_phases, windowed_extreme
from ecmp_viz.geometry.constraints import KINDS

#: DCM error under which the robot counts as recovered [m] (issue 4: 1 cm).
RECOVERED_DCM_M = 0.01
#: Horizontal external force above which the momentum balance reports a push [N].
PUSH_FORCE_N = 30.0
#: A push shorter than this is noise [s].
PUSH_MIN_S = 0.02
#: (The fall rule is :func:`ecmp_viz.analysis.autopsy.fall_time`.)


@dataclass
class Series:
    """Per-tick series of a log (N frames); NaN where a value is unknown.

    Attributes:
        t_ns: (N,) int64 times.
        com: (N, 3) CoM [m]; com_vel (N, 3) [m/s].
        dcm_error: (N,) |Δξ_xy| [m] (NaN without a desired DCM).
        e_z: (N,) realised vertical eCMP [m]; tau_c (N, 3) realised τ_c [N·m].
        push_force: (N, 3) logged external force [N], or None when not logged.
        contact_force: (N, 3) Σ measured contact forces [N], or None.
        phase: (N,) controller phase strings, or None.
        vdot: name -> (N,) V̇ series (logged), possibly empty.
        ecmp: name -> (N, 2) eCMP series (e_cmd, e_nom, e_ankle, e_real).
        base_quat: (N, 4) base orientation, w x y z (the fall rule's trunk tilt), or None.
        dcm_error_reference: "desired" (|ξ − ξ^d|) or "support_centre_t0" (without a
            desired DCM: |(ξ − c) − (ξ − c)(t0)|, c the mean of the active contacts'
            positions, t0 the median of the first 0.1 s), see loaders/SCHEMA.md.
    """

    t_ns: np.ndarray
    com: np.ndarray
    com_vel: np.ndarray
    dcm_error: np.ndarray
    e_z: np.ndarray
    tau_c: np.ndarray
    mass: float
    push_force: np.ndarray | None = None
    contact_force: np.ndarray | None = None
    phase: list[str] | None = None
    vdot: dict[str, np.ndarray] = field(default_factory=dict)
    ecmp: dict[str, np.ndarray] = field(default_factory=dict)
    b: float = 0.3
    base_quat: np.ndarray | None = None
    dcm_error_reference: str = "desired"

    @property
    def t_s(self) -> np.ndarray:
        return (self.t_ns - self.t_ns[0]) * 1e-9 if len(self.t_ns) else np.zeros(0)


@dataclass(frozen=True)
class PushEvent:
    t_start_s: float
    t_end_s: float
    peak_N: float
    impulse_Ns: float
    direction_deg: float
    source: str  # "logged" or "estimated"

    def to_json(self) -> dict[str, object]:
        return {
            "t_start_s": self.t_start_s,
            "t_end_s": self.t_end_s,
            "peak_N": self.peak_N,
            "impulse_Ns": self.impulse_Ns,
            "direction_deg": self.direction_deg,
            "source": self.source,
        }


def _intervals(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index runs where mask is True."""
    if not len(mask):
        return []
    m = np.concatenate([[False], mask, [False]]).astype(int)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def external_force(s: Series) -> tuple[np.ndarray | None, str]:
    """The push force: logged, else m ẍ − Σ f_contacts − m g (momentum balance, eq. 10)."""
    if s.push_force is not None:
        return s.push_force, "logged"
    if s.contact_force is None or len(s.t_ns) < 3:
        return None, "none"
    t = s.t_s
    acc = np.gradient(s.com_vel, t, axis=0)
    g = np.array([0.0, 0.0, -9.81])
    return s.mass * acc - s.contact_force - s.mass * g, "estimated"


def push_events(s: Series) -> list[PushEvent]:
    """Intervals where the horizontal external force exceeds PUSH_FORCE_N (logged: 1 N)."""
    f, source = external_force(s)
    if f is None:
        return []
    t = s.t_s
    thresh = 1.0 if source == "logged" else PUSH_FORCE_N
    fxy = np.linalg.norm(np.nan_to_num(f[:, :2]), axis=1)
    out = []
    for i0, i1 in _intervals(fxy > thresh):
        if t[i1 - 1] - t[i0] < PUSH_MIN_S and source == "estimated":
            continue
        seg = slice(i0, i1)
        imp = np.trapezoid(f[seg, :2], t[seg], axis=0) if i1 - i0 > 1 else f[i0, :2] * 1e-3
        k = i0 + int(np.argmax(fxy[seg]))
        out.append(
            PushEvent(
                t_start_s=float(t[i0]),
                t_end_s=float(t[i1 - 1]),
                peak_N=float(fxy[k]),
                impulse_Ns=float(np.linalg.norm(imp)),
                direction_deg=float(np.degrees(np.arctan2(imp[1], imp[0]))),
                source=source,
            )
        )
    return out


def recovery_time(s: Series, after_s: float) -> float | None:
    """Seconds after ``after_s`` until the DCM error stays below RECOVERED_DCM_M."""
    t, err = s.t_s, s.dcm_error
    ok = ~(err >= RECOVERED_DCM_M)  # NaN counts as unknown -> not a failure
    idx = np.flatnonzero(t >= after_s)
    if not len(idx) or np.all(np.isnan(err[idx])):
        return None
    bad = idx[~ok[idx]]
    if not len(bad):
        return 0.0
    last_bad = bad[-1]
    if last_bad == len(t) - 1:
        return None
    return float(t[last_bad + 1] - after_s)


def phase_intervals(t_s: np.ndarray, phases: Sequence[str]) -> list[dict[str, object]]:
    """Runs of equal phase as {phase, t_start, t_end} [s]."""
    out: list[dict[str, object]] = []
    for i, p in enumerate(phases):
        if out and out[-1]["phase"] == p:
            out[-1]["t_end"] = float(t_s[i])
        else:
            out.append({"phase": p, "t_start": float(t_s[i]), "t_end": float(t_s[i])})
    return out


def inferred_phases(s: Series, results: Sequence[FrameAnalysis]) -> tuple[np.ndarray, list[str]]:
    """(times [s], phases) of the analysed frames, inferred with hysteresis (robust.py)."""
    ts = np.array([(r.t_ns - s.t_ns[0]) * 1e-9 for r in results]) if len(s.t_ns) else np.zeros(0)
    nan = float("nan")
    tau = np.array(
        [nan if r.tau_real is None else float(np.linalg.norm(r.tau_real)) for r in results]
    )
    ez = np.array([nan if r.e_real is None else float(r.e_real[2]) for r in results])
    dist = np.array(
        [nan if r.feasible_distance is None else float(r.feasible_distance) for r in results]
    )
    has = np.array([r.phase != "flight" for r in results], bool)
    new = np.array([r.phase == "step_adjusting" for r in results], bool)
    return ts, infer_phases(ts, tau, ez, dist, has, new)


def summarize(
    s: Series,
    results: Sequence[FrameAnalysis],
    frame_dt_s: float,
    warnings: Sequence[str] = (),
    skipped_frames: int = 0,
) -> dict[str, object]:
    """The summary.json of DESIGN.md contract 1 (``ecmp-viz analyze``).

    Args:
        s: per-tick series of all frames.
        results: per-frame analyses (possibly of a decimated subset).
        frame_dt_s: the time each analysed frame stands for [s].
        warnings: messages to pass on (truncation, NaN frames, ...).
        skipped_frames: frames left out (NaN).
    """
    t = s.t_s
    t_fall = fall_time(t, s.com[:, 2], s.base_quat)[0] if len(s.com) else None
    fell = t_fall is not None
    before = t <= t_fall if t_fall is not None else np.ones(len(t), bool)  # extremes before a fall
    pushes = push_events(s)
    last_push_end = max((p.t_end_s for p in pushes), default=0.0)
    err = s.dcm_error
    limiting = {k: 0.0 for k in KINDS}
    outside = 0.0
    for r in results:
        if r.limiting is not None and r.limiting_distance is not None and r.limiting_distance > 0:
            limiting[r.limiting] += frame_dt_s
        if r.in_feasible is False:
            outside += frame_dt_s
    if s.phase is not None:
        phases = phase_intervals(t, s.phase)
    else:
        phases = phase_intervals(*inferred_phases(s, results))

    def nanmax(a: np.ndarray) -> float | None:
        return None if not len(a) or np.all(np.isnan(a)) else float(np.nanmax(a))

    def nanmin(a: np.ndarray) -> float | None:
        return None if not len(a) or np.all(np.isnan(a)) else float(np.nanmin(a))

    tau_norm = np.linalg.norm(s.tau_c, axis=1) if len(s.tau_c) else np.zeros(0)

    final_err = None
    if len(err) and not np.all(np.isnan(err)):
        final_err = float(err[~np.isnan(err)][-1])
    return {
        "frames": int(len(s.t_ns)),
        "analysed_frames": int(len(results)),
        "skipped_frames": int(skipped_frames),
        "duration_s": float(t[-1]) if len(t) else 0.0,
        "fell": fell,
        "max_dcm_error_m": nanmax(err),
        "final_dcm_error_m": final_err,
        "min_e_z_m": windowed_extreme(t[before], s.e_z[before], "min"),
        "max_tau_c_Nm": windowed_extreme(t[before], tau_norm[before], "max"),
        "min_e_z_raw_m": nanmin(s.e_z),
        "max_tau_c_raw_Nm": nanmax(tau_norm),
        "extreme_window_s": EXTREME_WINDOW_S,
        "dcm_error_reference": s.dcm_error_reference,
        "time_outside_feasible_s": outside,
        "limiting_constraint": limiting,
        "phases": phases,
        "pushes": [p.to_json() for p in pushes],
        "recovery_time_s": recovery_time(s, last_push_end) if pushes else None,
        "warnings": list(warnings),
    }
