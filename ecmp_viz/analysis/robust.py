"""Robust log-level figures: windowed extremes and inferred phases with hysteresis.

A single tick of an impact or a finite difference is not what a researcher
means by "the lowest e_z": extremes in summary.json are of **moving means**
over EXTREME_WINDOW_S (20 ms, and at least 3 samples so that a decimated
100 Hz log is still averaged), centred, NaN-aware.

Inferred phases (logs without a controller channel, per frame in
:func:`ecmp_viz.analysis.frame_analysis._infer_phase`) flicker with sensor
noise; over the log they are recomputed from the same signals after the 20 ms
mean, with **hysteresis** (hip_height entered at |τ_c| > 5 N·m or e_z < −2 cm,
left only below 3 N·m and above −1 cm; ankle_saturated entered within 5 mm of
the feasible boundary, left beyond 10 mm) and a **minimum duration**
MIN_PHASE_S (50 ms): a shorter run is absorbed by the run before it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

EXTREME_WINDOW_S = 0.02
MIN_WINDOW_SAMPLES = 3
MIN_PHASE_S = 0.05
HIP_ENTER_NM, HIP_EXIT_NM = 5.0, 3.0
HEIGHT_ENTER_M, HEIGHT_EXIT_M = -0.02, -0.01
SAT_ENTER_M, SAT_EXIT_M = 0.005, 0.010


def window_samples(t_s: np.ndarray, window_s: float = EXTREME_WINDOW_S) -> int:
    """Samples of a centred window of ``window_s`` (at least MIN_WINDOW_SAMPLES)."""
    t = np.asarray(t_s, float)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else window_s
    return max(MIN_WINDOW_SAMPLES, int(round(window_s / dt)) if dt > 0 else 1)


def moving_mean(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving mean over n samples (shrinking at the ends), NaN-aware."""
    x = np.asarray(x, float)
    if n <= 1 or len(x) == 0:
        return x.copy()
    ok = np.isfinite(x)
    cs = np.concatenate([[0.0], np.cumsum(np.where(ok, x, 0.0))])
    cn = np.concatenate([[0], np.cumsum(ok)])
    i = np.arange(len(x))
    lo = np.clip(i - (n - 1) // 2, 0, len(x))
    hi = np.clip(i + n // 2 + 1, 0, len(x))
    cnt = cn[hi] - cn[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, (cs[hi] - cs[lo]) / cnt, np.nan)


def windowed_extreme(t_s: np.ndarray, x: np.ndarray, kind: str) -> float | None:
    """min or max (``kind``) of the moving mean of x over EXTREME_WINDOW_S; None if all NaN."""
    if not len(x):
        return None
    m = moving_mean(x, window_samples(t_s))
    if np.all(np.isnan(m)):
        return None
    return float(np.nanmin(m) if kind == "min" else np.nanmax(m))


def infer_phases(
    t_s: np.ndarray,
    tau_norm: np.ndarray,
    e_z: np.ndarray,
    boundary_dist: np.ndarray,
    has_contacts: np.ndarray,
    new_contact: np.ndarray,
) -> list[str]:
    """Phases of the analysed frames by the module's hysteresis and duration rules.

    Args:
        t_s: (M,) frame times [s]; tau_norm: |τ_c| [N·m]; e_z: realised e_z [m];
        boundary_dist: signed distance of the realised eCMP to the feasible set [m]
            (NaN unknown); has_contacts, new_contact: bool per frame.
    """
    n = window_samples(t_s)
    tau = moving_mean(tau_norm, n)
    ez = moving_mean(e_z, n)
    dist = moving_mean(boundary_dist, n)
    out: list[str] = []
    hip = sat = False
    for k in range(len(t_s)):
        if not has_contacts[k]:
            out.append("flight")
            hip = sat = False
            continue
        if new_contact[k]:
            out.append("step_adjusting")
            continue
        tk, ek, dk = tau[k], ez[k], dist[k]
        if hip:
            hip = not ((np.isnan(tk) or tk < HIP_EXIT_NM) and (np.isnan(ek) or ek > HEIGHT_EXIT_M))
        else:
            hip = bool(tk > HIP_ENTER_NM) or bool(ek < HEIGHT_ENTER_M)
        if sat:
            sat = not (np.isnan(dk) or dk < -SAT_EXIT_M)
        else:
            sat = bool(dk > -SAT_ENTER_M)
        out.append("hip_height" if hip else "ankle_saturated" if sat else "nominal")
    return merge_short_runs(t_s, out)


def merge_short_runs(
    t_s: np.ndarray, phases: Sequence[str], min_s: float = MIN_PHASE_S
) -> list[str]:
    """Runs shorter than ``min_s`` take the phase of the run before (the first: after)."""
    ph = list(phases)
    if not ph:
        return ph
    t = np.asarray(t_s, float)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    changed = True
    while changed:
        changed = False
        starts = [0] + [i for i in range(1, len(ph)) if ph[i] != ph[i - 1]]
        ends = starts[1:] + [len(ph)]
        if len(starts) == 1:
            break
        for a, b in zip(starts, ends):
            if t[b - 1] - t[a] + dt < min_s - 1e-9 and ph[a] != "flight":
                fill = ph[a - 1] if a > 0 else ph[b] if b < len(ph) else ph[a]
                if fill != ph[a]:
                    ph[a:b] = [fill] * (b - a)
                    changed = True
                    break
    return ph
