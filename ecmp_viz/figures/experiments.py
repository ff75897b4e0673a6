"""Figs. 14, 15, 20-25, 27-30, 38: experiments #1, #2 and #4 from the bundled demo logs.

Each function takes the log's :class:`~ecmp_viz.figures.data.LogSeries` and
returns (figure, caption). Sets: :mod:`ecmp_viz.figures.snapshots`.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ecmp_viz.figures import common as cm
from ecmp_viz.figures import timeplots as tp
from ecmp_viz.figures.data import LogSeries
from ecmp_viz.figures.snapshots import (
    PAPER_SNAPSHOTS_S,
    draw_feet,
    frame_sets,
    instants_at,
    snapshot,
)
from ecmp_viz.geometry.constraints import KINDS
from ecmp_viz.geometry.sets import compute_sets

SIM = "our TORO-like model simulated in MuJoCo under our whole-body controller"
EXP1 = (
    f"Differs: {SIM}; experiment #1's push is the paper's 102.7 N peak and 33.4 N·s as a "
    "0.511 s half-sine peaking at t = 0.58 s"
)
EXP2 = (
    f"Differs: {SIM}; the board is driven 290 N for 0.1 s (18.5 N·s, the paper: 221.5 N, "
    "29.5 N·s); axes not reversed"
)
EXP4 = (
    f"Differs: {SIM}; hand at (0.3, −0.4, 1.1) m (the paper: (0.3, −0.6, 1.1) m, beyond "
    "the model's reach); push 192 N for 0.3 s (36.7 N·s, the paper: 34.7 N·s); axes not reversed"
)


def _snapshots(s: LogSeries, idx: list[int], cols: int | None = None) -> Figure:
    cols = cols or len(idx)
    rows = -(-len(idx) // cols)
    fig = cm.new_figure(3.0 * cols + 2.6, 3.1 * rows + 0.3)
    axes = [fig.add_subplot(rows, cols, k + 1) for k in range(len(idx))]
    res = [frame_sets(s, i) for i in idx]
    pts = []
    for i, r in zip(idx, res):
        pts += [r.feasible, r.ankle, s.dcm[i : i + 1], s.com[i : i + 1]]
    pts += [np.vstack([c.position[None, :2] for c in s.inputs[i].frame.contacts]) for i in idx]
    for k, (ax, i, r) in enumerate(zip(axes, idx, res)):
        snapshot(ax, s, i, r=r, view=pts, legend=k == len(idx) - 1)
    return fig


def fig14(s: LogSeries) -> tuple[Figure, str]:
    """Fig. 14: the ankle set shifted and scaled by the law's τ_c (and e_z)."""
    sections = [s.law_section(k) for k in range(len(s))]
    i = int(np.argmax([np.linalg.norm(tau) for _, tau, _ in sections]))
    e_z, tau, from_law = sections[i]
    what = "the law's" if from_law else "commanded"
    fr = s.inputs[i].frame
    cmd = compute_sets(fr.replace(e_z=e_z, tau_c=tau)).polygons
    rest = compute_sets(fr.replace(e_z=0.0, tau_c=np.zeros(3))).polygons
    fig = cm.new_figure(6.5, 4.6)
    ax = fig.add_subplot(1, 1, 1)
    feet = draw_feet(ax, s, i)
    cm.draw_set(ax, rest["feasible"], "ankle", dashed=True, label="ankle set, τ_c = 0, e_z = 0")
    cm.draw_set(ax, cmd["feasible"], "feasible", lw=2.0, label=f"ankle set, {what} τ_c, e_z")
    cm.frame_view(ax, [cmd["feasible"], rest["feasible"], *feet])
    sub = "law" if from_law else "cmd"
    ax.set_title(
        f"t = {s.t_s[i]:.2f} s: τ_c,{sub} = ({tau[0]:.0f}, {tau[1]:.0f}, {tau[2]:.0f}) N·m, "
        f"e_z,{sub} = {e_z:.3f} m",
        fontsize=8,
    )
    cm.legend(ax, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    return fig, (
        f"Reproduces fig. 14 with experiment #1's frame of largest τ_c the law used: the ankle "
        f"set under {what} τ_c and e_z (black; the law's: what its ankle QP saw, before the "
        "realisation QP) against the one at τ_c = 0, e_z = 0 "
        f"(dashed grey). {EXP1}."
    )


def fig15(s: LogSeries) -> tuple[Figure, str]:
    """Fig. 15: the activation of the strategies, four instants of experiment #1."""
    ph = np.array(s.phase)
    w = s.push_window
    t0 = 0.2 if w is None else w[0]
    i1 = s.index_at(t0)
    picks = [i1]
    for name in ("ankle_saturated", "hip_height"):
        hit = np.flatnonzero(ph == name)
        if len(hit):
            picks.append(int(hit[0]))
    picks.append(int(np.nanargmax(np.linalg.norm(s.dcm_error_xy, axis=1))))
    picks = sorted(dict.fromkeys(picks))
    return _snapshots(s, picks), (
        "Reproduces fig. 15 with four instants of experiment #1: nominal (e_cmd = e_nom), "
        "the first ankle-saturated frame (e_cmd = e_ankle on the ankle set's boundary), "
        "the first hip/height frame (V̇_ankle = V̇_hhv) and the largest DCM error "
        f"(e_cmd = e_ankle + Δe_hhv, along the purple dashed ray). {EXP1}."
    )


def fig20(s: LogSeries) -> tuple[Figure, str]:
    """Fig. 20: top-down sets of experiment #1 at key instants."""
    times = PAPER_SNAPSHOTS_S[20]
    return _snapshots(s, instants_at(s, times, steady=1), cols=3), (
        "Reproduces fig. 20 at the paper's instants "
        f"(t = {', '.join(f'{t:g}' for t in times)} s ± 10 ms, the frame whose realised τ_c "
        "is nearest the commanded; our ①–④ are within 0.2 s of the paper's, "
        "benchmarks/phase_timeline.py): experiment #1's ankle set (dashed grey, "
        "at the e_z, τ_c the law's ankle QP saw), "
        "modulated set (black, realised), recovering set (purple), V̇ = 0 line (green), "
        "CoP per foot (black), CoM (blue), DCM (red), commanded eCMP (purple), desired "
        f"values circled. {EXP1}."
    )


def fig21(s: LogSeries) -> tuple[Figure, str]:
    return tp.dcm_quantities(s), f"Reproduces fig. 21: experiment #1's DCM quantities. {EXP1}."


def fig22(s: LogSeries) -> tuple[Figure, str]:
    return tp.vdot(s), (
        f"Reproduces fig. 22: experiment #1's V̇ (eqs. 67-68); shaded where V̇_ankle > V̇_hhv. {EXP1}."
    )


def fig23(s: LogSeries) -> tuple[Figure, str]:
    return tp.torque_momentum(s), (
        "Reproduces fig. 23: experiment #1's τ_c (commanded solid, realised dotted) and the "
        f"centroidal angular momentum in x and y. {EXP1}."
    )


def fig24(s: LogSeries) -> tuple[Figure, str]:
    return tp.vertical(s), (
        "Reproduces fig. 24: experiment #1's vertical DCM quantities; the realised e_z "
        f"(dotted) is computed from the measured contact wrenches. {EXP1}."
    )


def fig25(s: LogSeries) -> tuple[Figure, str]:
    return tp.forces(s), (
        "Reproduces fig. 25: experiment #1's CoM forces of e_nom, e_ankle, e_cmd (eq. 94) and "
        f"the realised one. {EXP1}."
    )


def fig27(s: LogSeries) -> tuple[Figure, str]:
    """Fig. 27: per-constraint ankle (light) and modulated (dark) sets, undisturbed/disturbed."""
    idx = [s.index_at(0.2), int(np.nanargmax(np.linalg.norm(s.dcm_error_xy, axis=1)))]
    fig = cm.new_figure(12.0, 6.2)
    for row, i in enumerate(idx):
        fr = s.inputs[i].frame
        r = frame_sets(s, i)
        e_real = r.e_real if r.e_real is not None else np.r_[s.com[i, :2], 0.0]
        tau = r.tau_real if r.tau_real is not None else s.tau_c_real[i]
        e_z_law, tau_law, _ = s.law_section(i)
        ankle_sets = compute_sets(fr.replace(e_z=e_z_law, tau_c=tau_law))
        mod_sets = compute_sets(fr.replace(e_z=float(e_real[2]), tau_c=tau))
        ankle, mod = ankle_sets.polygons, mod_sets.polygons
        for j, k in enumerate(KINDS):
            ax = fig.add_subplot(2, 4, 4 * row + j + 1)
            feet = draw_feet(ax, s, i)
            cm.draw_set(ax, ankle[k], k, alpha=0.35, label="ankle set (the law's e_z, τ_c)")
            cm.draw_set(ax, mod[k], k, lw=2.0, label="modulated (realised)")
            cm.draw_point(ax, s.dcm[i], cm.DCM, "DCM ξ")
            unb = mod_sets.unbounded.get(k, False)
            bounded = [] if unb else [mod[k], ankle[k]]
            cm.frame_view(ax, [*feet, s.dcm[i : i + 1], *bounded], min_half=0.25)
            ax.tick_params(labelsize=7)
            ax.set_title(f"{k}{' (unbounded)' if unb else ''} · t = {s.t_s[i]:.2f} s", fontsize=8)
            if row == 0 and j == 3:
                cm.legend(ax, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    return fig, (
        "Reproduces fig. 27: experiment #2 (roller board, μ = 0.09, CoP x ±0.05 m), each "
        "constraint's set at the law's (light: what its ankle QP saw) and realised (dark) "
        "e_z, τ_c, undisturbed "
        "(top) and at the largest DCM error (bottom). Each rotational-friction limit alone "
        "leaves our double-support set unbounded (marked, nothing drawn in the view), where "
        f"the paper draws bounded sets. {EXP2}."
    )


def fig28(s: LogSeries) -> tuple[Figure, str]:
    return tp.vertical(s), (
        "Reproduces fig. 28: experiment #2's vertical DCM quantities, e_z commanded (solid) "
        f"and realised (dotted). {EXP2}; our e_z reaches about −0.2 m, the paper's −0.46 m."
    )


def fig29(s: LogSeries) -> tuple[Figure, str]:
    return tp.forces(s), f"Reproduces fig. 29: experiment #2's CoM forces. {EXP2}."


def fig30(s: LogSeries) -> tuple[Figure, str]:
    return tp.torque_momentum(s, comps=(1,)), (
        "Reproduces fig. 30: experiment #2's τ_c,y (commanded solid, realised dotted) and "
        f"L_y. {EXP2}."
    )


def fig38(s: LogSeries) -> tuple[Figure, str]:
    idx = instants_at(s, PAPER_SNAPSHOTS_S[38], steady=1)
    shown = [f"{s.t_s[i]:.1f}" for i in idx]
    left = [f"{t:g}" for t in PAPER_SNAPSHOTS_S[38][len(idx) :]]
    past = f"; the paper's {', '.join(left)} s past our run" if left else ""
    return _snapshots(s, idx, cols=3), (
        f"Reproduces fig. 38 at the paper's instants (t = {', '.join(shown)} s{past}; each "
        "± 10 ms, the frame whose realised τ_c is nearest the commanded): "
        "experiment #4 (right hand on a bar, a point contact with a "
        "force-closure grasp, push ≤ 35 N, pull ≤ 5 N; the cross marks it): ankle (dashed "
        f"grey), modulated (black) and recovering (purple) sets. {EXP4}."
    )
