"""report.html of ``ecmp-viz analyze``: plots as inline SVG, no scripts, no network.

Plots (matplotlib, :mod:`ecmp_viz.analysis.report_plots`): eCMP components, the
four V̇, CoM force, τ_c and e_z (commanded and realised, labelled apart), the
DCM error, the phase timeline, and top-down snapshots of the sets at key
instants with the DCM and the V̇ = 0 line (like the paper's figs. 20-22), in the
paper's colours (SUPPLEMENT.md) and the viewer's phase colours.
"""

from __future__ import annotations

import html
import json
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ecmp_viz.analysis.ankle_section import describe
from ecmp_viz.analysis.frame_analysis import FrameAnalysis
from ecmp_viz.analysis.report_autopsy import autopsy_section
from ecmp_viz.analysis.report_plots import (  # noqa: F401 - COLORS, PHASE_COLORS re-exported
    COLORS,
    PHASE_COLORS,
    line_plot,
    phase_timeline,
)
from ecmp_viz.analysis.report_plots import sets_snapshot as _snapshot_svg
from ecmp_viz.analysis.summary import Series


def sets_snapshot(r: FrameAnalysis, title: str, com_xy: np.ndarray | None) -> str:
    """Top-down view of one frame's sets (figs. 20-22 style) with the DCM and V̇ = 0 line."""
    polys: dict[str, np.ndarray | None] = {**r.per_kind, "feasible": r.feasible}
    polys["ankle"], polys["recovering"] = r.ankle, r.recovering
    points = {
        "com": None if com_xy is None else np.asarray(com_xy, float)[:2],
        "dcm": None if r.xi is None else np.asarray(r.xi, float)[:2],
        "e_real": None if r.e_real is None else r.e_real[:2],
        "probe": r.probe,
    }
    hp = r.dcm_line
    line = None if hp is None else (hp.point, hp.normal)
    lim = f" — limiting: {r.limiting_info.label}" if r.limiting else ""
    return _snapshot_svg(polys, points, line, title + lim)


def summary_table(summary: Mapping[str, Any]) -> str:
    """The key numbers as an HTML table (the full JSON follows, collapsed)."""

    def fmt(v: object) -> str:
        if v is None:
            return "—"
        if isinstance(v, bool):
            return "yes" if v else "no"
        if isinstance(v, float):
            return f"{v:.4g}"
        return html.escape(str(v))

    rows = [
        (
            "frames (analysed)",
            f"{fmt(summary.get('frames'))} ({fmt(summary.get('analysed_frames'))})",
        ),
        ("duration [s]", fmt(summary.get("duration_s"))),
        ("fell", fmt(summary.get("fell"))),
        (
            "max / final DCM error [m]",
            f"{fmt(summary.get('max_dcm_error_m'))} / {fmt(summary.get('final_dcm_error_m'))}",
        ),
        ("recovery time after the last push [s]", fmt(summary.get("recovery_time_s"))),
        (
            "min e_z [m] · max |τ_c| [N·m]",
            f"{fmt(summary.get('min_e_z_m'))} · {fmt(summary.get('max_tau_c_Nm'))}",
        ),
        ("time outside the feasible set [s]", fmt(summary.get("time_outside_feasible_s"))),
        ("ankle set's section (e_z, τ_c)", html.escape(describe(summary.get("ankle_section")))),
    ]
    lim = summary.get("limiting_constraint") or {}
    rows.append(
        (
            "limiting constraint [s]",
            ", ".join(
                f"{html.escape(str(k))} {v:.2f}"
                for k, v in lim.items()
                if v  # type: ignore[union-attr]
            )
            or "none excluded the nominal eCMP",
        )
    )
    for p in summary.get("pushes", []) or []:  # type: ignore[union-attr]
        rows.append(
            (
                "push",
                f"{p['t_start_s']:.2f}–{p['t_end_s']:.2f} s, peak {p['peak_N']:.1f} N, "
                f"{p['impulse_Ns']:.1f} N·s at {p['direction_deg']:.0f}° "
                f"({html.escape(str(p['source']))})",
            )
        )
    for w in summary.get("warnings", []) or []:  # type: ignore[union-attr]
        rows.append(("warning", html.escape(str(w))))
    body = "".join(
        f"<tr><th style='text-align:left;padding-right:12px'>{k}</th><td>{v}</td></tr>"
        for k, v in rows
    )
    return (
        f"<table>{body}</table><details><summary>summary.json</summary><pre>"
        + html.escape(json.dumps(summary, indent=1))
        + "</pre></details>"
    )


def series_sections(series: Series) -> list[str]:
    """The report's plots of the per-tick series (eCMP, V̇, CoM force, τ_c, e_z, |Δξ|):
    they need no analysed frame (``analyze_log`` renders them while its workers run)."""
    t = series.t_s
    k = series.mass / series.b**2
    ecmp = {f"{n} x": v[:, 0] for n, v in series.ecmp.items()}
    ecmp.update({f"{n} y": v[:, 1] for n, v in series.ecmp.items()})
    force = {}
    if "e_cmd" in series.ecmp:
        force = {
            "f_cmd x": k * (series.com[:, 0] - series.ecmp["e_cmd"][:, 0]),
            "f_cmd y": k * (series.com[:, 1] - series.ecmp["e_cmd"][:, 1]),
        }
    if series.contact_force is not None:
        force.update({"f x": series.contact_force[:, 0], "f y": series.contact_force[:, 1]})
    tau: dict[str, np.ndarray | None] = {}
    tau_style: dict[str, dict[str, object]] = {}
    for a, (ax, col) in enumerate(zip("xyz", ("#1f77b4", "#d62728", "#2ca02c"))):
        if series.tau_c_cmd is not None:
            tau[f"τ_c {ax} commanded"] = series.tau_c_cmd[:, a]
            tau_style[f"τ_c {ax} commanded"] = {"color": col}
        tau[f"τ_c {ax} realised (measured)"] = series.tau_c[:, a]
        tau_style[f"τ_c {ax} realised (measured)"] = {"color": col, "ls": ":"}
    e_z: dict[str, np.ndarray | None] = {}
    if series.e_z_cmd is not None:
        e_z["e_z commanded (controller)"] = series.e_z_cmd
    e_z["e_z realised (measured wrenches, eq. 58)"] = series.e_z
    e_z_style: dict[str, dict[str, object]] = {
        "e_z commanded (controller)": {"color": COLORS["ecmp"], "lw": 1.5},
        "e_z realised (measured wrenches, eq. 58)": {"color": COLORS["ecmp_real"], "ls": ":"},
    }
    return [
        "<h2>eCMP</h2>" + line_plot("eCMP components", t, ecmp, "m"),
        "<h2>Lyapunov rates V̇</h2>" + line_plot("V̇ (eqs. 67-68)", t, series.vdot, "m²/s"),
        "<h2>CoM force</h2>" + line_plot("horizontal CoM force", t, force, "N"),
        "<h2>Torque about the CoM</h2>"
        + line_plot("τ_c: commanded (solid), realised (dotted)", t, tau, "N·m", tau_style),
        "<h2>Vertical eCMP</h2>" + line_plot("e_z", t, e_z, "m", e_z_style),
        "<h2>DCM error</h2>" + line_plot("|Δξ|", t, {"|Δξ|": series.dcm_error}, "m"),
    ]


def render_report(
    summary: Mapping[str, Any],
    series: Series,
    snapshots: Sequence[tuple[str, FrameAnalysis, np.ndarray | None]],
    source: str,
    capture: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    series_html: Sequence[str] | None = None,
) -> str:
    """The whole report as one self-contained HTML page.

    ``capture``: (t [s], ankle, modulated capture margins [m]) of the analysed frames.
    ``series_html``: :func:`series_sections` of ``series`` if already rendered.
    """
    body = [
        f"<h1>ecmp-viz analysis</h1><p>{html.escape(source)}</p>",
        "<h2>Summary</h2>" + summary_table(summary),
        autopsy_section(summary, capture) if "autopsy" in summary else "",
        "<h2>Strategy phases</h2>"
        + phase_timeline(summary.get("phases", []), float(summary.get("duration_s", 0.0))),  # type: ignore[arg-type]
        *(series_sections(series) if series_html is None else series_html),
        "<h2>Sets at key instants</h2><div style='display:flex;flex-wrap:wrap;gap:8px'>"
        + "".join(sets_snapshot(r, title, com) for title, r, com in snapshots)
        + "</div>",
        "<p style='font-size:11px'>Colours as in the paper: CoP blue, translational friction "
        "red, rotational friction upper orange / lower magenta, feasible black (ankle set "
        "dashed grey), recovering purple, V̇ = 0 line green; CoM blue dot, DCM red dot, "
        "realised eCMP dark purple dot, probe (nominal) eCMP black circle. Phases in the "
        "viewer's colours.</p>",
    ]
    return (
        "<!doctype html><html><head><meta charset='utf-8'><title>ecmp-viz report</title>"
        "<style>body{font-family:sans-serif;margin:20px;max-width:1000px}"
        "svg{max-width:100%;height:auto}</style></head><body>" + "".join(body) + "</body></html>"
    )
