"""Top-down snapshots of a logged frame's sets (figs. 14, 15, 17, 20, 27, 32, 38).

The sets come from :func:`ecmp_viz.analysis.frame_analysis.analyze_frame` (the
ankle set at the e_z, τ_c the law used, :meth:`LogSeries.law_section`; the modulated
feasible set at the realised ones; the recovering set), the convergence line from
:func:`ecmp_viz.geometry.sets.dcm_halfplane` (eq. 57).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes

from ecmp_viz.analysis.frame_analysis import FrameAnalysis, analyze_frame
from ecmp_viz.figures import common as cm
from ecmp_viz.figures.data import LogSeries
from ecmp_viz.geometry.contacts import SurfaceContact
from ecmp_viz.geometry.sets import dcm_halfplane


def frame_sets(s: LogSeries, i: int) -> FrameAnalysis:
    """The analysis of frame i (sets, realised eCMP) without the autopsy parts; the
    ankle set at the law's (e_z, τ_c) when the log has them (the inputs carry them:
    ``ControllerInfo.ankle_section``, as :meth:`LogSeries.law_section`)."""
    return analyze_frame(s.inputs[i], autopsy=False)


def cop_points(s: LogSeries, i: int) -> list[np.ndarray]:
    """Each loaded surface contact's CoP [m] from its measured wrench. Implements eq. (24)."""
    inp = s.inputs[i]
    out = []
    for c, w in zip(inp.frame.contacts, inp.wrenches):
        if not isinstance(c, SurfaceContact) or w is None:
            continue
        R = c.R_world_contact
        f, tau = R.T @ np.asarray(w[:3], float), R.T @ np.asarray(w[3:6], float)
        if f[2] <= 1.0:
            continue
        p_local = np.array([-tau[1] / f[2], tau[0] / f[2], 0.0])
        out.append(c.position + R @ p_local)
    return out


def draw_feet(ax: Axes, s: LogSeries, i: int) -> list[np.ndarray]:
    """The contacts of frame i (surface soles dark grey, point contacts as crosses)."""
    out = []
    for c in s.inputs[i].frame.contacts:
        if isinstance(c, SurfaceContact):
            p = cm.closed(c.corners_world[:, :2])
            ax.fill(p[:, 0], p[:, 1], color=cm.CONTACT, alpha=0.6, lw=0.5, ec=cm.CONTACT_EDGE)
            out.append(p)
        else:
            ax.plot(c.position[0], c.position[1], "x", color=cm.CONTACT_EDGE, ms=8, mew=2)
            out.append(c.position[None, :2])
    return out


def snapshot(
    ax: Axes,
    s: LogSeries,
    i: int,
    *,
    legend: bool = False,
    r: FrameAnalysis | None = None,
    view: Sequence[np.ndarray | None] | None = None,
) -> FrameAnalysis:
    """Draw frame i's sets and points in the paper's colours; returns its analysis."""
    r = frame_sets(s, i) if r is None else r
    feet = draw_feet(ax, s, i)
    if r.recovering is not None and len(r.recovering) >= 3:
        cm.draw_set(ax, r.recovering, "recovering", fill=True, label="recovering set")
    cm.draw_set(ax, r.ankle, "ankle", dashed=True, label="ankle set (the law's e_z, τ_c)")
    cm.draw_set(ax, r.feasible, "feasible", lw=2.0, label="modulated set (realised e_z, τ_c)")
    hp = dcm_halfplane(s.inputs[i].frame)
    if hp is not None:
        cm.draw_line(ax, hp.point, hp.normal, "V̇ = 0 (eq. 57)", half=3.0)
    for j, p in enumerate(cop_points(s, i)):
        ax.plot(p[0], p[1], "o", color="#000000", ms=3.5, label="CoP per foot" if j == 0 else None)
    e_d = s.ecmp_desired[i]
    cm.draw_point(ax, s.com[i], cm.COM, "CoM x")
    cm.draw_point(ax, s.dcm[i], cm.DCM, "DCM ξ")
    cm.draw_point(ax, s.dcm_desired[i], cm.DCM, "desired DCM ξ^d / eCMP e^d", desired=True)
    cm.draw_point(ax, e_d, cm.ECMP, None, desired=True)
    cm.draw_point(ax, s.e_cmd_xy[i], cm.ECMP, "commanded eCMP e_cmd")
    if np.linalg.norm(s.e_cmd_xy[i] - e_d[:2]) > 1e-6:
        d = s.e_cmd_xy[i] - e_d[:2]
        far = e_d[:2] + 3.0 * d
        ax.plot([e_d[0], far[0]], [e_d[1], far[1]], "--", color=cm.ECMP, lw=0.8)
    pts: list[np.ndarray | None] = [
        r.feasible,
        r.ankle,
        s.dcm[i : i + 1],
        s.com[i : i + 1],
        s.e_cmd_xy[i : i + 1],
        *feet,
    ]
    cm.frame_view(ax, view if view is not None else pts, min_half=0.15)
    ax.set_title(f"t = {s.t_s[i]:.2f} s · {s.phase[i]}", fontsize=8)
    ax.tick_params(labelsize=7)
    if legend:
        cm.legend(ax, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    return r


#: The instants of the paper's top-down snapshots [s]: fig. 20 (exp. #1, sec. 6.2: "the
#: first snapshot at t = 0.5 s", 0.7 s, "the corresponding snapshots (t = 0.8 s, t = 0.9 s,
#: and t = 1.0 s)", 1.7 s) and fig. 38 (exp. #4, sec. 6.5: 0.6, 0.7, 1.0, 1.2, 1.7, 2.2,
#: 3.5 s).
PAPER_SNAPSHOTS_S = {
    20: (0.5, 0.7, 0.8, 0.9, 1.0, 1.7),
    38: (0.6, 0.7, 1.0, 1.2, 1.7, 2.2, 3.5),
}


def instants_at(s: LogSeries, times_s: Sequence[float], steady: int = 0) -> list[int]:
    """The frames nearest to ``times_s`` [s] that the log spans (within half a frame).

    ``steady`` > 0: of the frames within ``steady`` of each, the one whose realised τ_c
    is nearest the commanded (MuJoCo's contact solver gives one-tick impulses of tens of
    N·m, ~1 % of the ticks; a 100 Hz frame that samples one draws the modulated set,
    which is at the realised τ_c, centimetres off its neighbours').
    """
    half = 0.5 * float(np.median(np.diff(s.t_s))) if len(s) > 1 else 0.0
    end = float(s.t_s[-1]) + half if len(s) else -1.0
    out = []
    for t in times_s:
        if not float(s.t_s[0]) - half <= t <= end:
            continue
        i = s.index_at(t)
        near = range(max(i - steady, 0), min(i + steady, len(s) - 1) + 1)
        gap = [float(np.linalg.norm(s.tau_c_real[k] - s.tau_c_cmd[k])) for k in near]
        out.append(i if not steady or np.isnan(gap).all() else near[int(np.nanargmin(gap))])
    return out
