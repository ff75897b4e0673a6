"""Figs. 11, 17, 32-36: experiment #3 (walking, pushed in single support) and the step strategy.

From the walk-push log (the bundled demo, or a new run that carries the step
strategy's Δe_1 of eq. 76, which the demo log predates).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from ecmp_viz import colors
from ecmp_viz.figures import common as cm
from ecmp_viz.figures import timeplots as tp
from ecmp_viz.figures.data import LogSeries
from ecmp_viz.figures.snapshots import frame_sets, snapshot
from ecmp_viz.geometry.contacts import SurfaceContact

EXP3 = (
    "Differs: our TORO-like model simulated in MuJoCo under our whole-body controller and "
    "step strategy; push 100 N for 0.51 s in single support (32.3 N·s); axes not reversed"
)


def _phase_idx(s: LogSeries, name: str) -> np.ndarray:
    return np.flatnonzero(np.array(s.phase) == name)


def _foot_size(s: LogSeries) -> tuple[float, float]:
    for inp in s.inputs:
        for c in inp.frame.contacts:
            if isinstance(c, SurfaceContact):
                return float(c.half_length_x), float(c.half_length_y)
    return 0.095, 0.0475


def _touchdowns(ax, s: LogSeries, i: int) -> None:  # noqa: ANN001
    hx, hy = _foot_size(s)
    for xy, ls, lab in (
        (s.planned_xy[i], "--", "planned touchdown"),
        (s.touchdown_xy[i], "-", "adjusted touchdown"),
    ):
        if not np.all(np.isfinite(xy)):
            continue
        p = cm.closed(cm.rect(np.r_[xy, 0.0], np.eye(3), hx, hy))
        ax.plot(p[:, 0], p[:, 1], ls=ls, color=cm.CONTACT_EDGE, lw=1.0, label=lab)


def instants(s: LogSeries) -> list[int]:
    """Before the push, step adjusting, step saturated, hip/height, after."""
    w = s.push_window
    out = [s.index_at((w[0] if w else 1.0) - 0.3)]
    for name in ("step_adjusting", "step_saturated", "hip_height"):
        hit = _phase_idx(s, name)
        if len(hit):
            out.append(int(hit[len(hit) // 3]))
    out.append(s.index_at(s.t_s[out[-1]] + 0.8))
    return sorted(dict.fromkeys(out))


def fig32(s: LogSeries) -> tuple[Figure, str]:
    """Fig. 32: top-down sets while walking, with planned and adjusted touchdowns."""
    idx = instants(s)
    fig = cm.new_figure(3.0 * len(idx) + 2.6, 3.6)
    res = [frame_sets(s, i) for i in idx]
    for k, (i, r) in enumerate(zip(idx, res)):
        ax = fig.add_subplot(1, len(idx), k + 1)
        _touchdowns(ax, s, i)
        view = [
            r.feasible,
            r.ankle,
            s.dcm[i : i + 1],
            s.planned_xy[i : i + 1],
            s.touchdown_xy[i : i + 1],
        ]
        snapshot(ax, s, i, r=r, view=view, legend=k == len(idx) - 1)
    return fig, (
        "Reproduces fig. 32: experiment #3's ankle (grey dashed) and modulated (black) sets, "
        "feet in contact (dark grey), planned (dashed) and adjusted touchdown of the swing "
        "foot (the paper draws the swing foot's current position instead), V̇ = 0 (green), "
        f"recovering set (purple), the commanded eCMP's ray (purple dashed). {EXP3}."
    )


def fig33(s: LogSeries) -> tuple[Figure, str]:
    """Fig. 33: DCM quantities in x over the whole walk (top) and around the push (bottom)."""
    fig = tp.dcm_quantities(s, comps=(0, 0), ds=True, e_desired=True)
    top, zoom = fig.axes[:2]
    w = s.push_window
    t0, t1 = ((w[0] - 0.2), (w[0] + 1.4)) if w else (float(s.t_s[0]), float(s.t_s[-1]))
    m = (s.t_s >= t0) & (s.t_s <= t1)
    vals = np.concatenate([s.dcm[m, 0], s.com[m, 0], s.dcm_desired[m, 0], s.e_cmd_xy[m, 0]])
    lo, hi = float(np.nanmin(vals)), float(np.nanmax(vals))
    pad = 0.05 * (hi - lo + 1e-6)
    zoom.set_xlim(t0, t1)
    zoom.set_ylim(lo - pad, hi + pad)
    top.add_patch(
        Rectangle((t0, lo - pad), t1 - t0, hi - lo + 2 * pad, fill=False, ec="#000000", lw=1.0)
    )
    return fig, (
        "Reproduces fig. 33: experiment #3's DCM quantities in x, double support shaded grey, "
        "the push orange; the lower plot zooms on the black rectangle and, as in the paper, "
        f"omits the desired eCMP. {EXP3}."
    )


def fig36(s: LogSeries) -> tuple[Figure, str]:
    return tp.vdot(s, ds=True), (
        "Reproduces fig. 36: experiment #3's V̇ with the DCM reference the step strategy "
        f"updated. {EXP3}."
    )


def fig35(s: LogSeries) -> tuple[Figure, str]:
    """Fig. 35: planned and adjusted touchdown (x) and the swing foot's trajectory."""
    fig = cm.new_figure(8.0, 3.4)
    ax = fig.add_subplot(1, 1, 1)
    cm.shade(ax, s.t_s, tp.double_support(s), label="double support")
    for name, col in (("right_foot", "#1f77b4"), ("left_foot", "#ff7f0e")):
        key = next((k for k in s.foot_pos if k.startswith(name.split("_")[0])), None)
        if key is not None:
            ax.plot(s.t_s, s.foot_pos[key][:, 0], color=col, lw=1.2, label=f"{key} x")
    ax.plot(
        s.t_s,
        s.planned_xy[:, 0],
        "--",
        color=cm.CONTACT_EDGE,
        lw=1.2,
        label="planned touchdown p_T (x)",
    )
    ax.plot(
        s.t_s,
        s.touchdown_xy[:, 0],
        color=cm.colors_adjusted,
        lw=1.4,
        label="adjusted touchdown p_T (x)",
    )
    cm.time_axes(ax, "x [m]")
    cm.legend(ax, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig, (
        "Reproduces fig. 35 for both feet: the touchdown target planned (dashed) and moved by "
        f"the step strategy (blue), and each foot's x. {EXP3}."
    )


def fig34(s: LogSeries) -> tuple[Figure, str]:
    """Fig. 34: Δe_1 (eq. 76), Δe_ankle (eq. 66) and Δe_cmd in error space, x."""
    if not np.isfinite(s.delta_e1_required_xy).any():
        raise ValueError(
            f"{s.name}: the log carries no Δe_1 (written before schema 1.1's step keys)"
        )
    w = s.push_window
    lo = (w[0] - 0.3) if w else 0.0
    m = (s.t_s >= lo) & (s.t_s <= lo + 2.2)
    t = s.t_s[m]
    e_d = s.ecmp_desired[m, :2]
    fig = cm.new_figure(8.0, 3.6)
    ax = fig.add_subplot(1, 1, 1)
    cm.shade(ax, t, tp.double_support(s)[m], label="double support")
    for name in ("step_adjusting", "step_saturated", "hip_height"):  # the viewer's colours
        col = colors.hex_color(colors.PHASE_COLORS[name])
        cm.shade(ax, t, np.array(s.phase)[m] == name, color=col, alpha=0.25, label=name)
    ax.plot(
        t, s.delta_e1_required_xy[m, 0], color="#000000", lw=1.4, label="Δe_1 required (eq. 76)"
    )
    ax.plot(
        t,
        s.delta_e_ankle_step_xy[m, 0],
        color=cm.SERIES["ankle"],
        lw=1.4,
        label="Δe_ankle (step strategy, eq. 77)",
    )
    ax.plot(
        t,
        s.e_ankle_xy[m, 0] - e_d[:, 0],
        ":",
        color=cm.SERIES["ankle"],
        lw=1.2,
        label="e_ankle − e^d (eq. 66, law)",
    )
    ax.plot(t, s.e_cmd_xy[m, 0] - e_d[:, 0], "--", color=cm.ECMP, lw=1.4, label="Δe_cmd")
    cm.time_axes(ax, "Δe_x [m]")
    lim = np.nanpercentile(np.abs(s.delta_e1_required_xy[m, 0]), 98) * 1.3 + 0.02
    ax.set_ylim(-lim, lim)
    cm.legend(ax, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig, (
        "Reproduces fig. 34 (x component, over time rather than the paper's error space): "
        "the required waypoint shift Δe_1 = Δξ / C_ξ,1 (eq. 76), the feasible ankle shift "
        f"Δe_ankle and the commanded Δe_cmd, phases shaded. From a new run. {EXP3}."
    )


def fig17(s: LogSeries) -> tuple[Figure, str]:
    """Fig. 17: the ankle set changing during single support, the step strategy's state."""
    adj = _phase_idx(s, "step_adjusting")
    i = int(adj[len(adj) // 2]) if len(adj) else s.index_at(s.t_s[-1] / 2)
    fig = cm.new_figure(7.5, 4.6)
    ax = fig.add_subplot(1, 1, 1)
    lo = i
    while lo > 0 and s.swing_foot[lo - 1] == s.swing_foot[i]:
        lo -= 1
    views = []
    for j in range(lo, i, max(1, (i - lo) // 6)):
        rj = frame_sets(s, j)
        cm.draw_set(ax, rj.ankle, "feasible", lw=0.8, alpha=0.25)
        views.append(rj.ankle)
    r = frame_sets(s, i)
    _touchdowns(ax, s, i)
    snapshot(
        ax,
        s,
        i,
        r=r,
        view=[
            r.ankle,
            s.dcm[i : i + 1],
            s.planned_xy[i : i + 1],
            s.touchdown_xy[i : i + 1],
            *views,
        ],
        legend=True,
    )
    ax.plot([], [], color="#000000", alpha=0.25, label="ankle set earlier in this step")
    cm.legend(ax, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    return fig, (
        "Reproduces fig. 17 with a frame of experiment #3 while the step strategy adjusts: "
        "the ankle set earlier in the same single-support phase (light), now (dashed grey), "
        "the DCM and eCMP quantities and the planned/adjusted touchdown. The hip and height "
        f"strategies are not switched off here, unlike the paper's illustration. {EXP3}."
    )


def fig11(s: LogSeries) -> tuple[Figure, str]:
    """Fig. 11: the convergence set before and after the step strategy's reference update."""
    adj = _phase_idx(s, "step_adjusting")
    if not len(adj):
        raise ValueError(f"{s.name}: no step_adjusting phase")
    a = int(adj[0])
    later = [
        k
        for k in range(a, min(a + 60, len(s)))
        if (r := frame_sets(s, k)).recovering is not None and len(r.recovering) >= 3
    ]
    b = later[0] if later else min(a + 10, len(s) - 1)
    fig = cm.new_figure(9.5, 4.2)
    views = [s.dcm[[a, b]], s.dcm_desired[[a, b]]]
    for k, i in enumerate((a, b)):
        ax = fig.add_subplot(1, 2, k + 1)
        r = frame_sets(s, i)
        snapshot(ax, s, i, r=r, view=views + [r.feasible, r.ankle], legend=k == 1)
        if k == 1:
            cm.draw_point(
                ax, s.dcm_desired[a], "#ff69b4", "ξ^d at the first instant", desired=False
            )
    return fig, (
        "Approximates fig. 11 with two frames of experiment #3: the first step_adjusting "
        "frame and the first later one with a non-empty recovering set (the reference has "
        "been updated in between; the pink dot is the earlier desired DCM). The paper "
        f"compares one state before/after a single reference update. {EXP3}."
    )
