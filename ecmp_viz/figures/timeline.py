"""The phase timeline ①–④ of experiments #1 and #4 (paper figs. 21–22, sec. 6.2, 6.5).

The paper marks four instants of a push recovery (sec. 6.2, figs. 21–22):

- ① the nominal eCMP (eq. 63) reaches the ankle set's boundary: e_nom ≠ e_ankle;
- ② the ankle eCMP no longer gives the convergence rate V̇_hhv: V̇_ankle > V̇_hhv
  (eqs. 67, 68), and the hip/height offset of eq. (72) starts (eq. 74);
- ③ the ankle eCMP suffices again: V̇_ankle ≤ V̇_hhv;
- ④ the nominal and ankle eCMP coincide again.

:func:`log_marks` reads them from a log's eCMPs and V̇ by these definitions;
:func:`phase_marks` from the logged strategy phases (the runs of
:func:`ecmp_viz.analysis.summary.phase_intervals`, the summary's ``phases``) — the
two must agree. :func:`lip_marks` predicts them from the physics alone: the
horizontal DCM dynamics of the SUPPLEMENT, ``Δξ̇ = (Δξ − Δe)/b + b f/m`` (f the
push), along one axis, under the law of eqs. (63)–(74) with an ankle set that is
an interval ``|Δe| ≤ edge`` and a whole-body controller that realises e_cmd
exactly. ``EXP1_NARRATIVE`` / ``EXP4_NARRATIVE`` are the paper's times, each
with the sentence it comes from.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ecmp_viz.analysis.summary import phase_intervals
from ecmp_viz.control.recovery import clip_into_polygon
from ecmp_viz.errors import EcmpVizError
from ecmp_viz.figures.data import LogSeries
from ecmp_viz.geometry.sets import compute_sets

#: The four instants, in order.
MARKS = ("①", "②", "③", "④")


class TimelineError(EcmpVizError, ValueError):
    """Series of different lengths, or a bad model parameter (names the field)."""


@dataclass(frozen=True)
class PaperMark:
    """One time of the paper's narrative.

    Attributes:
        label: what is timed ("①" … "④", or another event).
        t_s: the time [s].
        relation: "≈" (at about t_s), "≤" (by t_s), "≥" (not before t_s).
        quote: the paper's sentence the time comes from.
        where: section / figure of the sentence.
    """

    label: str
    t_s: float
    relation: str
    quote: str
    where: str

    def deviation(self, t_s: float | None) -> float | None:
        """Our time minus the paper's [s]; 0 where a bound (≤, ≥) holds; None if no t_s."""
        if t_s is None:
            return None
        d = t_s - self.t_s
        if self.relation == "≤":
            return max(0.0, d)
        if self.relation == "≥":
            return min(0.0, d)
        return d


_S62 = "sec. 6.2"
EXP1_NARRATIVE: tuple[PaperMark, ...] = (
    PaperMark(
        "①",
        0.7,
        "≈",
        "The second snapshot at t = 0.7 s shows the DCM approaching the edge of the feasible "
        "ankle eCMP set. The nominal, ankle, and commanded eCMP coincide until the nominal "
        "eCMP reaches the boundary of the feasible ankle set, as shown at ① in Figure 21.",
        _S62,
    ),
    PaperMark(
        "②",
        0.8,
        "≤",
        "The corresponding snapshots (t = 0.8 s, t = 0.9 s, and t = 1.0 s) show that the "
        "modulated eCMP set no longer coincides with the ankle eCMP set.",
        f"{_S62}, from ② until ③",
    ),
    PaperMark(
        "③",
        1.0,
        "≈",
        "The corresponding snapshots (t = 0.8 s, t = 0.9 s, and t = 1.0 s) show that the "
        "modulated eCMP set no longer coincides with the ankle eCMP set. (1.0 s is the "
        "period's last snapshot; the text bounds ③ only to 1.0 s ≤ ③ < ④ ≤ 1.7 s.)",
        f"{_S62}, from ② until ③",
    ),
    PaperMark(
        "④",
        1.7,
        "≤",
        "Once the nominal eCMP and ankle eCMP coincide again (at ④), the push has been "
        "sufficiently recovered, allowing the posture task to become active. The accumulated "
        "angular momentum then begins to be reduced, causing an opposite shift and scaling "
        "of the eCMP set, as observed in Figure 20 at t = 1.7 s.",
        _S62,
    ),
)

_S65 = "sec. 6.5"
EXP4_NARRATIVE: tuple[PaperMark, ...] = (
    PaperMark(
        "②",
        0.6,
        "≤",
        "the robot generates angular momentum using its free left arm and waist to modulate "
        "the feasible eCMP, ensuring convergence of the DCM error. This is illustrated in the "
        "snapshots at t = 0.6 s and t = 0.7 s.",
        _S65,
    ),
    PaperMark(
        "③",
        0.7,
        "≥",
        "This is illustrated in the snapshots at t = 0.6 s and t = 0.7 s.",
        _S65,
    ),
    PaperMark(
        "③",
        1.0,
        "≤",
        "After the DCM returned to the feasible ankle set, the torque about the CoM is reduced "
        "to zero, as shown in the snapshots at t = 1.0 s and t = 1.2 s.",
        _S65,
    ),
)

#: Exp. #1's instant of the posture task's opposite shift [s] (sec. 6.2, quoted at ④ above).
EXP1_OPPOSITE_TAU_S = 1.7
#: Exp. #4's "opposite τ_c" instant [s]: "This requires applying torque about the CoM in
#: the opposite sign to the previous one, causing the feasible eCMP set to shift in the
#: opposite direction, as seen at t = 1.7 s." (sec. 6.5)
EXP4_OPPOSITE_TAU_S = 1.7


def _first(t: np.ndarray, cond: np.ndarray, after: float) -> float | None:
    idx = np.flatnonzero(cond & (t >= after))
    return float(t[idx[0]]) if len(idx) else None


def log_marks(
    t_s: np.ndarray,
    e_nom_xy: np.ndarray,
    e_ankle_xy: np.ndarray,
    vdot_ankle: np.ndarray,
    vdot_hhv: np.ndarray,
    tol_m: float = 1e-6,
) -> dict[str, float | None]:
    """①–④ [s] from the logged eCMPs and V̇ by the paper's definitions (sec. 6.2).

    ① first |e_nom − e_ankle| > tol_m; ② the next V̇_ankle > V̇_hhv (eqs. 67–68);
    ③ the next V̇_ankle ≤ V̇_hhv; ④ the next |e_nom − e_ankle| ≤ tol_m. None: not reached.
    """
    t = np.asarray(t_s, float)
    gap = np.linalg.norm(np.asarray(e_nom_xy, float) - np.asarray(e_ankle_xy, float), axis=1)
    va, vh = np.asarray(vdot_ankle, float), np.asarray(vdot_hhv, float)
    if not (len(t) == len(gap) == len(va) == len(vh)):
        raise TimelineError(
            f"series lengths differ: t {len(t)}, e_nom/e_ankle {len(gap)}, V̇ {len(va)}/{len(vh)}"
        )
    out: dict[str, float | None] = dict.fromkeys(MARKS)
    after = -math.inf
    for label, cond in zip(MARKS, (gap > tol_m, va > vh, va <= vh, gap <= tol_m)):
        hit = _first(t, cond, after)
        if hit is None:
            break
        out[label] = after = hit
    return out


def phase_marks(t_s: np.ndarray, phases: Sequence[str]) -> dict[str, float | None]:
    """①–④ [s] from the logged strategy phases (eq. 74's cases).

    ① the first frame not ``nominal``; ② the first ``hip_height``; ③ the end of that
    ``hip_height`` run; ④ the first ``nominal`` frame after ③.
    """
    if len(t_s) != len(phases):
        raise TimelineError(f"series lengths differ: t {len(t_s)}, phases {len(phases)}")
    runs = phase_intervals(np.asarray(t_s, float), phases)
    starts = [float(r["t_start"]) for r in runs]  # type: ignore[arg-type]
    names = [str(r["phase"]) for r in runs]
    out: dict[str, float | None] = dict.fromkeys(MARKS)
    k = next((i for i, p in enumerate(names) if p != "nominal"), None)
    if k is None:
        return out
    out["①"] = starts[k]
    h = next((i for i in range(k, len(names)) if names[i] == "hip_height"), None)
    if h is None or h + 1 >= len(names):
        return out
    out["②"], out["③"] = starts[h], starts[h + 1]
    n = next((i for i in range(h + 1, len(names)) if names[i] == "nominal"), None)
    out["④"] = starts[n] if n is not None else None
    return out


def reentries(t_s: np.ndarray, phases: Sequence[str], after_s: float) -> list[dict[str, object]]:
    """The phase runs other than ``nominal`` that start after ``after_s`` (e.g. after ④)."""
    runs = phase_intervals(np.asarray(t_s, float), phases)
    return [r for r in runs if r["phase"] != "nominal" and float(r["t_start"]) > after_s]  # type: ignore[arg-type]


def opposite_torque_window(
    t_s: np.ndarray,
    tau_c: np.ndarray,
    hip: np.ndarray,
    after_s: float,
    min_Nm: float = 5.0,
    smooth_s: float = 0.05,
    min_duration_s: float = 0.1,
) -> tuple[float, float] | None:
    """(start, end) [s] of the first run after ``after_s``, at least ``min_duration_s``
    long, where the realised τ_c opposes the hip phase's: along the axis of the hip
    frames' largest mean |τ_c|, the ``smooth_s`` running mean below −``min_Nm`` times
    the hip mean's sign (the posture task taking the angular momentum back, sec. 6.2
    after ④ and sec. 6.5). None: no hip frame, or no such run.
    """
    t = np.asarray(t_s, float)
    tau = np.asarray(tau_c, float).reshape(len(t), -1)
    h = np.asarray(hip, bool)
    if len(h) != len(t):
        raise TimelineError(f"series lengths differ: t {len(t)}, hip {len(h)}, τ_c {len(tau)}")
    if not h.any():
        return None
    mean = tau[h].mean(axis=0)
    ax = int(np.argmax(np.abs(mean)))
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    n = max(1, int(round(smooth_s / dt)))
    sm = np.convolve(tau[:, ax], np.ones(n) / n, mode="same")
    opp = (sm * math.copysign(1.0, mean[ax]) < -min_Nm) & (t >= after_s)
    idx = np.flatnonzero(opp)
    if not len(idx):
        return None
    cuts = np.flatnonzero(np.diff(idx) > 1)
    for run in np.split(idx, cuts + 1):
        if t[run[-1]] - t[run[0]] >= min_duration_s:
            return float(t[run[0]]), float(t[run[-1]])
    return None


def window_deviation(window: tuple[float, float] | None, t_s: float) -> float | None:
    """Signed distance [s] of ``t_s`` to ``window`` (0 inside): window start − t_s if
    t_s is before it, window end − t_s if after it; None without a window."""
    if window is None:
        return None
    a, b = window
    return a - t_s if t_s < a else b - t_s if t_s > b else 0.0


def lip_marks(
    push_N: Callable[[float], float],
    *,
    b_s: float,
    mass_kg: float,
    edge_m: float,
    k_nom_per_s: float = 4.0,
    k_hhv_per_s: float = 1.0,
    t_end_s: float = 3.0,
    dt_s: float = 1e-4,
) -> tuple[dict[str, float | None], dict[str, float]]:
    """①–④ [s] of the reduced model, and Δξ [m] at each mark.

    One horizontal axis, the push f(t) = ``push_N(t)`` [N] along +Δξ:
    Δξ̇ = (Δξ − Δe)/b + b f/m (SUPPLEMENT, with the push on the CoM), Δe the eq. (74)
    command: Δe_nom = (1 + b k_nom) Δξ (eq. 63) when |Δe_nom| ≤ edge; else the ankle
    eCMP Δe_ankle = ±edge (eq. 65 on an interval) while V̇_ankle = (Δξ² − Δξ Δe_ankle)/b
    ≤ V̇_hhv = −k_hhv Δξ² (eqs. 67, 68); else Δe_ankle + Δe_hhv = (1 + b k_hhv) Δξ
    (eq. 72), realised exactly. Forward Euler at ``dt_s``.
    """
    for name, v in (("b_s", b_s), ("mass_kg", mass_kg), ("edge_m", edge_m), ("dt_s", dt_s)):
        if not (math.isfinite(v) and v > 0):
            raise TimelineError(f"{name!r}: must be finite and > 0, got {v!r}")
    marks: dict[str, float | None] = dict.fromkeys(MARKS)
    at: dict[str, float] = {}
    xi, phase, t = 0.0, "nominal", 0.0
    order = {("nominal", "ankle"): "①", ("ankle", "hip"): "②", ("hip", "ankle"): "③"}
    for k in range(int(round(t_end_s / dt_s))):
        t = k * dt_s
        de = (1.0 + b_s * k_nom_per_s) * xi
        if abs(de) <= edge_m:
            now = "nominal"
        else:
            de_a = math.copysign(edge_m, de)
            now = "ankle" if (xi * xi - xi * de_a) / b_s <= -k_hhv_per_s * xi * xi else "hip"
            de = de_a if now == "ankle" else (1.0 + b_s * k_hhv_per_s) * xi
        label = order.get((phase, now))
        if now == "nominal" and phase != "nominal" and marks["③"] is not None:
            label = "④"
        if label is not None and marks[label] is None:
            marks[label], at[label] = t, abs(xi)
        phase = now
        xi += dt_s * ((xi - de) / b_s + b_s * push_N(t) / mass_kg)
    return marks, at


def sampled_push(t_s: np.ndarray, force_N: np.ndarray) -> Callable[[float], float]:
    """|f(t)| [N] linearly interpolated from a log's samples (0 outside them)."""
    t = np.asarray(t_s, float)
    f = np.asarray(force_N, float)
    if len(t) != len(f):
        raise TimelineError(f"series lengths differ: t {len(t)}, push {len(f)}")

    def push(x: float) -> float:
        return float(np.interp(x, t, f, left=0.0, right=0.0))

    return push


@dataclass(frozen=True)
class Timeline:
    """①–④ of one log three ways, and the reduced model's inputs.

    Attributes:
        log: :func:`log_marks` (eCMPs and V̇, the paper's definitions).
        phases: :func:`phase_marks` (the logged strategy phases).
        lip: :func:`lip_marks` driven by the logged push.
        edge_m: the ankle set's extent from e^d along the push at rest (τ_c = 0,
            e_z = 0) [m], the reduced model's interval.
        later: phase runs other than nominal after ④ (or after ③ without ④).
        opposite: :func:`opposite_torque_window` of the realised τ_c after ③.
    """

    log: dict[str, float | None]
    phases: dict[str, float | None]
    lip: dict[str, float | None]
    edge_m: float
    later: list[dict[str, object]]
    opposite: tuple[float, float] | None


def ankle_edge(s: LogSeries, i: int = 0) -> float:
    """Extent [m] of frame i's feasible set at e_z = 0, τ_c = 0 from e^d along the push."""
    w = s.push_window
    if w is None:
        raise TimelineError(f"{s.name}: the log has no push")
    k = int(np.argmax(np.linalg.norm(s.push, axis=1)))
    d = s.push[k, :2] / np.linalg.norm(s.push[k, :2])
    fr = s.inputs[i].frame.replace(e_z=0.0, tau_c=np.zeros(3))
    pg = compute_sets(fr).polygons["feasible"]
    if pg is None or len(pg) < 3:
        raise TimelineError(f"{s.name}: frame {i}: the feasible set at rest is empty")
    e_d = s.ecmp_desired[i, :2]
    return float(np.linalg.norm(clip_into_polygon(e_d + d, pg, e_d) - e_d))


def timeline(s: LogSeries) -> Timeline:
    """①–④ of a logged push recovery (log, phases, reduced model)."""
    log = log_marks(s.t_s, s.e_nom_xy, s.e_ankle_xy, s.vdot["ankle"], s.vdot["hhv"])
    ph = phase_marks(s.t_s, s.phase)
    edge = ankle_edge(s)
    lip, _ = lip_marks(
        sampled_push(s.t_s, np.linalg.norm(s.push, axis=1)),
        b_s=s.b,
        mass_kg=s.mass,
        edge_m=edge,
        k_nom_per_s=s.gains.get("k_nom", 4.0),
        k_hhv_per_s=s.gains.get("k_hhv", 1.0),
        t_end_s=float(s.t_s[-1]),
    )
    end = ph["④"] if ph["④"] is not None else ph["③"]
    later = reentries(s.t_s, s.phase, end) if end is not None else []
    hip = np.array([p == "hip_height" for p in s.phase])
    opp = None
    if ph["③"] is not None:
        opp = opposite_torque_window(s.t_s, s.tau_c_real, hip, ph["③"])
    return Timeline(log, ph, lip, edge, later, opp)
