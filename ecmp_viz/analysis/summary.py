"""Log-level answers from per-frame results: pushes, recovery, phases, time outside sets.

Inputs are plain arrays over all frames (the cheap per-tick series) and the
per-frame :class:`~ecmp_viz.analysis.frame_analysis.FrameAnalysis` results of
the frames whose sets were computed (every frame, or a decimated subset).
Times are integer nanoseconds until the edge; the summary speaks seconds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ecmp_viz.analysis.ankle_section import section_summary
from ecmp_viz.analysis.autopsy import fall_time
from ecmp_viz.analysis.frame_analysis import FrameAnalysis
from ecmp_viz.analysis.robust import EXTREME_WINDOW_S, infer_phases, windowed_extreme
from ecmp_viz.control.dcm import force_from_acceleration
from ecmp_viz.geometry import polygon as poly
from ecmp_viz.geometry.constraints import KINDS
from ecmp_viz.spatial import GRAVITY_MPS2

#: DCM error under which the robot counts as recovered [m] (issue 4: 1 cm).
RECOVERED_DCM_M = 0.01
#: Horizontal external force above which the momentum balance reports a push [N].
PUSH_FORCE_N = 30.0
#: A push shorter than this is noise [s].
PUSH_MIN_S = 0.02
#: An estimated push this short that starts within IMPACT_WINDOW_S of a touchdown is
#: the impact of that foot (force and finite-differenced momentum disagree), not a push [s].
IMPACT_MAX_S = 0.06
IMPACT_WINDOW_S = 0.03
#: An estimated push's impulse must be at least this fraction of ∫|f| dt (it keeps its
#: direction; impact chatter does not).
PUSH_COHERENCE = 0.7
#: Without contact forces: a foot moving slower than this is planted [m/s].
PLANTED_SPEED_MPS = 0.1
#: Without contact forces: contacts coplanar within this height are one flat support [m].
FLAT_SUPPORT_M = 0.02
#: (The fall rule is :func:`ecmp_viz.analysis.autopsy.fall_verdict`, given
#: :func:`fall_support`.)


@dataclass
class Series:
    """Per-tick series of a log (N frames); NaN where a value is unknown.

    Attributes:
        t_ns: (N,) int64 times.
        com: (N, 3) CoM [m]; com_vel (N, 3) [m/s].
        dcm_error: (N,) |Δξ_xy| [m] (NaN without a desired DCM).
        e_z: (N,) realised vertical eCMP [m]; tau_c (N, 3) realised τ_c [N·m].
        e_z_cmd, tau_c_cmd: (N,) / (N, 3) the controller's commanded e_z [m] and τ_c
            [N·m], or None when no controller is logged.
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
    support: SupportSeries | None = None
    base_quat: np.ndarray | None = None
    dcm_error_reference: str = "desired"
    e_z_cmd: np.ndarray | None = None
    tau_c_cmd: np.ndarray | None = None

    @property
    def t_s(self) -> np.ndarray:
        return (self.t_ns - self.t_ns[0]) * 1e-9 if len(self.t_ns) else np.zeros(0)


def fall_support(s: Series) -> dict[str, Any]:
    """The fall rule's support inputs of a series (keywords of
    :func:`ecmp_viz.analysis.autopsy.fall_verdict`; empty without measured wrenches)."""
    if s.contact_force is None or not len(s.t_ns):
        return {}
    return {"support_fz_N": s.contact_force[:, 2], "mass_kg": s.mass, "com_vz": s.com_vel[:, 2]}


@dataclass(frozen=True)
class SupportSeries:
    """Per-tick contact geometry for push detection (N ticks, k contacts).

    Attributes:
        active: (N, k) contact active.
        position: (N, k, 3) contact position [m], world.
        normal_z: (N, k) z component of the contact normal.
        corners_xy: (N, k, 4, 2) sole corners [m], world xy (a point contact: its
            position four times).
    """

    active: np.ndarray
    position: np.ndarray
    normal_z: np.ndarray
    corners_xy: np.ndarray

    @staticmethod
    def row(contacts: Sequence[Any]) -> np.ndarray:
        """One tick as a compact (k, 13) array: active, position (3), normal z, corners (8).

        ``contacts`` are ``loaders.frames.ContactState``-like objects (``active``,
        ``position_m``, ``R_world_contact``, ``half_length_x_m``, ``half_length_y_m``).
        """
        out = np.zeros((len(contacts), 13))
        signs = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], float)
        for j, c in enumerate(contacts):
            p = np.asarray(c.position_m, dtype=np.float64)
            R = np.asarray(c.R_world_contact, dtype=np.float64)
            hx = getattr(c, "half_length_x_m", None)
            hy = getattr(c, "half_length_y_m", None)
            corners = p[:2] + (signs * [hx, hy]) @ R[:2, :2].T if hx and hy else np.tile(p[:2], 4)
            out[j] = [float(bool(c.active)), *p, R[2, 2], *np.ravel(corners)]
        return out

    @classmethod
    def from_rows(cls, rows: Sequence[np.ndarray]) -> SupportSeries | None:
        """From :meth:`row` of each tick; None when ticks have different contact counts."""
        if not rows or len({r.shape for r in rows}) != 1:
            return None
        a = np.stack(rows)
        n, k = a.shape[:2]
        return cls(a[..., 0] > 0.5, a[..., 1:4], a[..., 4], a[..., 5:13].reshape(n, k, 4, 2))

    @classmethod
    def from_contacts(cls, per_tick: Sequence[Sequence[Any]]) -> SupportSeries | None:
        """From each tick's contact states (see :meth:`row`)."""
        return cls.from_rows([cls.row(cs) for cs in per_tick])

    def touchdowns(self) -> np.ndarray:
        """(N,) True at ticks where some contact becomes active."""
        td = np.zeros(len(self.active), bool)
        td[1:] = np.any(self.active[1:] & ~self.active[:-1], axis=1)
        return td


@dataclass(frozen=True)
class PushEvent:
    t_start_s: float
    t_end_s: float
    peak_N: float
    impulse_Ns: float
    direction_deg: float
    source: str  # "logged", "estimated" (momentum balance) or "zmp_bound" (lower bound)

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
    """The push force: logged, else from the momentum balance (eq. 10), else a lower bound.

    With measured contact forces: f = m ẍ − Σ f_contacts − m g ("estimated").
    Without them, a push is detectable only where the contacts cannot explain
    the motion: :func:`zmp_push_bound` ("zmp_bound"). None when neither applies.
    """
    if s.push_force is not None:
        return s.push_force, "logged"
    if len(s.t_ns) < 3:
        return None, "none"
    t = s.t_s
    acc = np.gradient(s.com_vel, t, axis=0)
    if s.contact_force is None:
        if s.support is None:
            return None, "none"
        return zmp_push_bound(s, acc), "zmp_bound"
    return force_from_acceleration(acc, s.mass) - s.contact_force, "estimated"


def _nearest_in_hull(p: np.ndarray, hull: np.ndarray) -> np.ndarray:
    if len(hull) == 1:
        return hull[0]
    if len(hull) >= 3 and poly.contains(hull, p):
        return p
    best, best_d = hull[0], np.inf
    for a, b in zip(hull, np.roll(hull, -1, axis=0)):
        ab = b - a
        u = 0.0 if not ab @ ab else float(np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0))
        q = a + u * ab
        d = float(np.linalg.norm(p - q))
        if d < best_d:
            best, best_d = q, d
    return best


def zmp_push_bound(s: Series, acc: np.ndarray) -> np.ndarray:
    """Smallest horizontal force at the CoM that explains the motion, without contact forces.

    On flat ground at height h the contact forces alone put the ZMP at
    p = x − (z − h) ẍ_xy / (g + z̈) + (−τ_y, τ_x) / (m (g + z̈)) (τ = L̇, the
    momentum balance eqs. 9–10 about the CoM). It must lie in the convex hull of
    the active soles; if it does not, an external force F at the CoM shifts it by
    (z − h) F / (m (g + z̈)), so F ≥ m (g + z̈) (q − p) / (z − h) with q the nearest
    hull point. Evaluated only where every active contact is planted (slower
    than PLANTED_SPEED_MPS), level (normal within 25° of up) and coplanar within
    FLAT_SUPPORT_M; zero elsewhere. A push the ankles could have balanced
    (ZMP still inside) is not detectable this way.

    Returns:
        (N, 3) lower bound of the horizontal push force [N] (z = 0).
    """
    sup = s.support
    assert sup is not None
    n = len(s.t_ns)
    out = np.zeros((n, 3))
    speed = np.linalg.norm(np.gradient(sup.position, s.t_s, axis=0), axis=2)
    gz = GRAVITY_MPS2 + acc[:, 2]
    for i in range(n):
        act = sup.active[i]
        if not act.any() or gz[i] <= 0.1 * GRAVITY_MPS2:
            continue
        if np.any(speed[i, act] > PLANTED_SPEED_MPS) or np.any(sup.normal_z[i, act] < 0.9):
            continue
        z = sup.position[i, act, 2]
        if np.ptp(z) > FLAT_SUPPORT_M:
            continue
        height = s.com[i, 2] - float(z.mean())
        if not np.isfinite(height) or height <= 0.05:
            continue
        tau = s.tau_c[i]
        p = (
            s.com[i, :2]
            - height * acc[i, :2] / gz[i]
            + np.array([-tau[1], tau[0]]) / (s.mass * gz[i])
        )
        if not np.all(np.isfinite(p)):
            continue
        hull = poly.convex_hull(sup.corners_xy[i, act].reshape(-1, 2))
        q = _nearest_in_hull(p, hull)
        out[i, :2] = s.mass * gz[i] * (q - p) / height
    return out


def _moving_average(f: np.ndarray, t: np.ndarray, width_s: float) -> np.ndarray:
    """Centred moving average over ``width_s``: the mean external force over that window
    is its impulse / width, where differentiation noise and contact chatter cancel."""
    if len(t) < 3:
        return f
    n = max(1, int(round(width_s / float(np.median(np.diff(t))))))
    if n <= 1:
        return f
    kernel = np.ones(n) / n
    pad = np.pad(f, ((n // 2, n - 1 - n // 2), (0, 0)), mode="edge")
    return np.stack([np.convolve(pad[:, j], kernel, mode="valid") for j in range(f.shape[1])], 1)


def push_events(s: Series) -> list[PushEvent]:
    """Intervals where the horizontal external force exceeds PUSH_FORCE_N (logged: 1 N).

    Estimated forces (momentum balance, or the ZMP lower bound without
    contact forces) are averaged over PUSH_MIN_S first (the window's impulse,
    where differentiation noise cancels). Then runs shorter than PUSH_MIN_S
    are noise; runs shorter than IMPACT_MAX_S that start within
    IMPACT_WINDOW_S of a touchdown are the impact of the landing foot, and so
    are runs whose direction swings (impulse < PUSH_COHERENCE ∫|f| dt): not pushes.
    """
    f, source = external_force(s)
    if f is None:
        return []
    t = s.t_s
    thresh = 1.0 if source == "logged" else PUSH_FORCE_N
    f = np.nan_to_num(f)
    raw_xy = np.linalg.norm(f[:, :2], axis=1)
    if source != "logged":
        f = _moving_average(f, t, PUSH_MIN_S)
    fxy = np.linalg.norm(f[:, :2], axis=1)
    td_t = t[s.support.touchdowns()] if s.support is not None else np.zeros(0)
    out = []
    for i0, i1 in _intervals(fxy > thresh):
        dur = t[i1 - 1] - t[i0]
        if source != "logged":
            if dur < PUSH_MIN_S:
                continue
            near_td = np.any((td_t >= t[i0] - IMPACT_WINDOW_S) & (td_t <= t[i1 - 1]))
            if near_td and dur < IMPACT_MAX_S:
                continue
        seg = slice(i0, i1)
        imp = np.trapezoid(f[seg, :2], t[seg], axis=0) if i1 - i0 > 1 else f[i0, :2] * 1e-3
        if source != "logged" and i1 - i0 > 1:
            # a push keeps its direction; contact chatter at impacts swings back and forth
            if np.linalg.norm(imp) < PUSH_COHERENCE * np.trapezoid(fxy[seg], t[seg]):
                continue
        k = i0 + int(np.argmax(fxy[seg]))
        over = i0 + np.flatnonzero(raw_xy[seg] > thresh)  # the edges of the unaveraged force
        j0, j1 = (int(over[0]), int(over[-1])) if len(over) else (i0, i1 - 1)
        out.append(
            PushEvent(
                t_start_s=float(t[j0]),
                t_end_s=float(t[j1]),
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
    t_fall = fall_time(t, s.com[:, 2], s.base_quat, **fall_support(s))[0] if len(s.com) else None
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
        "ankle_section": section_summary([r.ankle_section_source for r in results]),
    }
