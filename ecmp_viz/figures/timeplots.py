"""Time plots of a log (figs. 21-25, 28-30, 33, 36): DCM quantities, V̇, τ_c, forces.

Realised quantities are drawn dotted, commanded ones solid, as in the paper;
pushes are shaded orange, double support (walking) grey.
"""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ecmp_viz.figures import common as cm
from ecmp_viz.figures.data import LogSeries

AXES = ("x", "y", "z")


def _push(ax: Axes, s: LogSeries) -> None:
    on = np.linalg.norm(s.push, axis=1) > 0
    cm.shade(ax, s.t_s, on, color=cm.PUSH, alpha=0.15, label="push")


def double_support(s: LogSeries) -> np.ndarray:
    """(N,) bool: both feet loaded (no swing foot logged)."""
    return np.array([f == "" for f in s.swing_foot])


def dcm_quantities(
    s: LogSeries, comps: tuple[int, ...] = (0, 1), ds: bool = False, e_desired: bool = False
) -> Figure:
    """e_nom, e_ankle, e_cmd, ξ^d, ξ and x per horizontal component (figs. 21, 33).

    ``e_desired``: also the desired eCMP e^d in the first plot (fig. 33).
    """
    fig = cm.new_figure(8.0, 2.6 * len(comps) + 0.6)
    for n, a in enumerate(comps):
        ax = fig.add_subplot(len(comps), 1, n + 1)
        if ds:
            cm.shade(ax, s.t_s, double_support(s), label="double support")
        _push(ax, s)
        t = s.t_s
        ax.plot(t, s.e_nom_xy[:, a], color=cm.SERIES["nom"], lw=1.0, label="e_nom (eq. 63)")
        ax.plot(t, s.e_ankle_xy[:, a], color=cm.SERIES["ankle"], lw=1.0, label="e_ankle (eq. 64)")
        ax.plot(t, s.e_cmd_xy[:, a], color=cm.ECMP, lw=1.4, label="e_cmd (eq. 74)")
        ax.plot(t, s.dcm_desired[:, a], "--", color="#000000", lw=1.0, label="ξ^d desired DCM")
        ax.plot(t, s.dcm[:, a], color=cm.DCM, lw=1.4, label="ξ measured DCM")
        ax.plot(t, s.com[:, a], color=cm.COM, lw=1.0, label="x CoM")
        if e_desired and n == 0:
            ax.plot(t, s.ecmp_desired[:, a], ":", color="#000000", lw=1.0, label="e^d desired eCMP")
        cm.time_axes(ax, f"{AXES[a]} [m]")
        if n == 0:
            cm.legend(ax, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def vdot(s: LogSeries, ds: bool = False) -> Figure:
    """The four V̇ of eqs. (67)-(68) and the commanded one (figs. 22, 36)."""
    fig = cm.new_figure(8.0, 3.4)
    ax = fig.add_subplot(1, 1, 1)
    if ds:
        cm.shade(ax, s.t_s, double_support(s), label="double support")
    _push(ax, s)
    for k, lab in (("nom", "V̇_nom"), ("ankle", "V̇_ankle"), ("hhv", "V̇_hhv"), ("cmd", "V̇_cmd")):
        ax.plot(
            s.t_s,
            s.vdot[k],
            ls="--" if k == "cmd" else "-",
            color=cm.SERIES.get(k, cm.ECMP),
            lw=1.2,
            label=lab,
        )
    hhv = s.vdot["ankle"] > s.vdot["hhv"]
    cm.shade(ax, s.t_s, hhv, color=cm.ECMP, alpha=0.08, label="V̇_ankle > V̇_hhv")
    cm.time_axes(ax, "V̇ [m²/s]")
    cm.legend(ax, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def torque_momentum(s: LogSeries, comps: tuple[int, ...] = (0, 1)) -> Figure:
    """τ_c commanded (solid) and realised (dotted), and the angular momentum (figs. 23, 30)."""
    fig = cm.new_figure(8.0, 5.2)
    ax1, ax2 = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2)
    for a, col in zip(comps, ("#1f77b4", "#d62728", "#2ca02c")):
        ax1.plot(s.t_s, s.tau_c_cmd[:, a], color=col, lw=1.3, label=f"τ_c,{AXES[a]} commanded")
        ax1.plot(
            s.t_s,
            s.tau_c_real[:, a],
            ":",
            color=col,
            lw=1.3,
            label=f"τ_c,{AXES[a]} realised (dL/dt)",
        )
        ax2.plot(s.t_s, s.l_c[:, a], color=col, lw=1.3, label=f"L_{AXES[a]}")
    for ax, lab in ((ax1, "τ_c [N·m]"), (ax2, "L [N·m·s]")):
        _push(ax, s)
        cm.time_axes(ax, lab)
        cm.legend(ax, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def vertical(s: LogSeries) -> Figure:
    """Vertical DCM quantities: e_z commanded and realised, ξ_z, x_z (figs. 24, 28)."""
    fig = cm.new_figure(8.0, 4.6)
    top, bot = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2, sharex=None)
    for ax in (top, bot):
        _push(ax, s)
    top.plot(s.t_s, s.dcm[:, 2], color=cm.DCM, lw=1.3, label="ξ_z measured DCM")
    top.plot(s.t_s, s.dcm_desired[:, 2], "--", color="#000000", lw=1.0, label="ξ^d_z desired DCM")
    top.plot(s.t_s, s.com[:, 2], color=cm.COM, lw=1.0, label="x_z CoM")
    if np.isfinite(s.e_z_law).any():  # logs since schema 1.2: eq. 22's e_z, then the realisable
        bot.plot(s.t_s, s.e_z_law, "-.", color=cm.ECMP, lw=1.0, label="e_z of the law (eq. 22)")
        bot.plot(s.t_s, s.e_z_cmd, color=cm.ECMP, lw=1.4, label="e_z commanded (realisable)")
    else:
        bot.plot(s.t_s, s.e_z_cmd, color=cm.ECMP, lw=1.4, label="e_z commanded")
    bot.plot(
        s.t_s,
        s.e_real[:, 2],
        ":",
        color=cm.ECMP_REAL,
        lw=1.3,
        label="e_z realised (measured wrenches, eq. 58)",
    )
    bot.plot(s.t_s, s.ecmp_desired[:, 2], "--", color="#000000", lw=0.8, label="e^d_z desired")
    cm.time_axes(top, "z [m]")
    cm.time_axes(bot, "e_z [m]")
    cm.legend(top, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    cm.legend(bot, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def forces(s: LogSeries) -> Figure:
    """CoM forces of e_nom, e_ankle, e_cmd (eq. 94) and the realised one (figs. 25, 29)."""
    fig = cm.new_figure(8.0, 7.0)
    for a in range(3):
        ax = fig.add_subplot(3, 1, a + 1)
        _push(ax, s)
        ax.plot(s.t_s, s.f_nom[:, a], color=cm.SERIES["nom"], lw=1.0, label="f_nom")
        if a < 2:
            ax.plot(s.t_s, s.f_ankle[:, a], color=cm.SERIES["ankle"], lw=1.0, label="f_ankle")
        ax.plot(s.t_s, s.f_cmd[:, a], color=cm.ECMP, lw=1.4, label="f_cmd")
        ax.plot(
            s.t_s,
            s.f_real[:, a],
            ":",
            color=cm.ECMP_REAL,
            lw=1.3,
            label="f realised (Σ measured contact forces)",
        )
        cm.time_axes(ax, f"f_{AXES[a]} [N]")
        if a == 0:
            cm.legend(ax, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig
