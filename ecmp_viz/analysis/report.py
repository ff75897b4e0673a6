"""report.html of ``ecmp-viz analyze``: plots as inline SVG, no scripts, no network.

Plots: eCMP components, the four V̇, CoM force, τ_c, e_z, the phase timeline,
and top-down snapshots of the sets at key instants (like the paper's figs.
20-22), in the paper's colours (SUPPLEMENT.md).
"""

from __future__ import annotations

import html
import json
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ecmp_viz.analysis.frame_analysis import FrameAnalysis
from ecmp_viz.analysis.summary import Series

#: The paper's colours (SUPPLEMENT.md).
COLORS = {
    "cop": "#1f4fd8",
    "friction": "#d62728",
    "torsion_upper": "#ff8c00",
    "torsion_lower": "#d400d4",
    "feasible": "#000000",
    "ankle": "#888888",
    "recovering": "#7b2fbf",
    "dcm": "#d62728",
    "com": "#1f4fd8",
    "ecmp": "#7b2fbf",
    "dcm_line": "#2ca02c",
}
PHASE_COLORS = {
    "nominal": "#cfe8cf",
    "ankle_saturated": "#ffe08a",
    "hip_height": "#f4a3a3",
    "step_adjusting": "#a9c8f5",
    "step_saturated": "#6f97d8",
    "flight": "#bbbbbb",
}
_LINE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"]
W, H, PAD = 720, 180, 42


def _downsample(t: np.ndarray, y: np.ndarray, n: int = 1500) -> tuple[np.ndarray, np.ndarray]:
    if len(t) <= n:
        return t, y
    idx = np.linspace(0, len(t) - 1, n).astype(int)
    return t[idx], y[idx]


def line_plot(title: str, t: np.ndarray, series: Mapping[str, np.ndarray], unit: str) -> str:
    """An SVG line plot of several series over time [s]."""
    ys = [np.asarray(v, float) for v in series.values() if v is not None and len(v)]
    finite = np.concatenate([y[np.isfinite(y)] for y in ys]) if ys else np.zeros(0)
    if not len(t) or not len(finite):
        return f"<p><b>{html.escape(title)}</b>: no data</p>"
    lo, hi = float(finite.min()), float(finite.max())
    if hi - lo < 1e-12:
        lo, hi = lo - 1.0, hi + 1.0
    t0, t1 = float(t[0]), float(t[-1]) if t[-1] > t[0] else float(t[0]) + 1.0
    sx = lambda v: PAD + (v - t0) / (t1 - t0) * (W - 2 * PAD)  # noqa: E731
    sy = lambda v: H - PAD / 2 - (v - lo) / (hi - lo) * (H - PAD)  # noqa: E731
    parts = [
        f'<svg width="{W}" height="{H}" xmlns="http://www.w3.org/2000/svg">',
        f'<rect x="{PAD}" y="{PAD / 2}" width="{W - 2 * PAD}" height="{H - PAD}" '
        'fill="none" stroke="#ccc"/>',
        f'<text x="{PAD}" y="14" font-size="12">{html.escape(title)} [{unit}]</text>',
        f'<text x="2" y="{sy(hi) + 4:.1f}" font-size="10">{hi:.3g}</text>',
        f'<text x="2" y="{sy(lo):.1f}" font-size="10">{lo:.3g}</text>',
        f'<text x="{W - PAD}" y="{H - 2}" font-size="10">{t1:.2f} s</text>',
    ]
    for i, (name, y) in enumerate(series.items()):
        if y is None or not len(y):
            continue
        tt, yy = _downsample(t, np.asarray(y, float))
        ok = np.isfinite(yy)
        pts = " ".join(f"{sx(a):.1f},{sy(b):.1f}" for a, b in zip(tt[ok], yy[ok]))
        c = _LINE[i % len(_LINE)]
        parts.append(f'<polyline fill="none" stroke="{c}" stroke-width="1.3" points="{pts}"/>')
        parts.append(
            f'<text x="{W - PAD + 4}" y="{PAD / 2 + 12 * (i + 1)}" font-size="10" '
            f'fill="{c}">{html.escape(name)}</text>'
        )
    parts.append("</svg>")
    return "".join(parts)


def phase_timeline(phases: Sequence[Mapping[str, object]], duration_s: float) -> str:
    """The strategy phases as a coloured bar."""
    if not phases or duration_s <= 0:
        return "<p>phases: none</p>"
    parts = [f'<svg width="{W}" height="46" xmlns="http://www.w3.org/2000/svg">']
    for p in phases:
        x0 = PAD + float(p["t_start"]) / duration_s * (W - 2 * PAD)  # type: ignore[arg-type]
        x1 = PAD + float(p["t_end"]) / duration_s * (W - 2 * PAD)  # type: ignore[arg-type]
        c = PHASE_COLORS.get(str(p["phase"]), "#eee")
        parts.append(
            f'<rect x="{x0:.1f}" y="4" width="{max(x1 - x0, 1):.1f}" height="20" '
            f'fill="{c}"><title>{html.escape(str(p["phase"]))}</title></rect>'
        )
    for i, (name, c) in enumerate(PHASE_COLORS.items()):
        parts.append(
            f'<rect x="{PAD + 118 * i}" y="30" width="10" height="10" fill="{c}"/>'
            f'<text x="{PAD + 118 * i + 13}" y="39" font-size="10">{name}</text>'
        )
    parts.append("</svg>")
    return "".join(parts)


def sets_snapshot(r: FrameAnalysis, title: str, com_xy: np.ndarray | None, size: int = 260) -> str:
    """Top-down view of one frame's sets (figs. 20-22 style)."""
    polys = {**r.per_kind, "feasible": r.feasible}
    if r.ankle is not None:
        polys["ankle"] = r.ankle
    pts = [p for p in polys.values() if p is not None and len(p)]
    extra = [
        x for x in (r.probe, None if r.e_real is None else r.e_real[:2], com_xy) if x is not None
    ]
    allp = np.vstack(pts + [np.atleast_2d(x) for x in extra]) if pts or extra else np.zeros((1, 2))
    # Clip unbounded sets' ±10 m boxes out of the view: frame the feasible set and points.
    core = [r.feasible] if len(r.feasible) else pts
    focus = np.vstack(core + [np.atleast_2d(x) for x in extra]) if core else allp
    c = focus.mean(axis=0)
    half = max(float(np.abs(focus - c).max()) * 1.4, 0.05)
    s = lambda p: (
        (p[0] - c[0]) / half * size / 2 + size / 2,
        size / 2 - (p[1] - c[1]) / half * size / 2,
    )  # noqa: E731
    out = [
        f'<svg width="{size}" height="{size + 16}" xmlns="http://www.w3.org/2000/svg">',
        f'<rect width="{size}" height="{size}" fill="#fafafa" stroke="#ddd"/>',
    ]
    if r.recovering is not None and len(r.recovering) >= 3:
        ps = " ".join("{:.1f},{:.1f}".format(*s(p)) for p in r.recovering)
        out.append(f'<polygon points="{ps}" fill="{COLORS["recovering"]}" fill-opacity="0.35"/>')
    for k, p in polys.items():
        if p is None or len(p) < 2:
            continue
        ps = " ".join("{:.1f},{:.1f}".format(*s(q)) for q in p)
        dash = ' stroke-dasharray="4,3"' if k == "ankle" else ""
        width = 2.2 if k == "feasible" else 1.2
        out.append(
            f'<polygon points="{ps}" fill="none" stroke="{COLORS[k]}" '
            f'stroke-width="{width}"{dash}/>'
        )
    for x, col in (
        (com_xy, COLORS["com"]),
        (None if r.e_real is None else r.e_real[:2], COLORS["ecmp"]),
    ):
        if x is not None:
            X, Y = s(x)
            out.append(f'<circle cx="{X:.1f}" cy="{Y:.1f}" r="3.5" fill="{col}"/>')
    if r.probe is not None:
        X, Y = s(r.probe)
        out.append(f'<circle cx="{X:.1f}" cy="{Y:.1f}" r="5" fill="none" stroke="#000"/>')
    lim = f" — limiting: {r.limiting_info.label}" if r.limiting else ""
    out.append(
        f'<text x="2" y="{size + 12}" font-size="11">{html.escape(title + lim)}</text></svg>'
    )
    return "".join(out)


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
        ("frames (analysed)", f"{summary.get('frames')} ({summary.get('analysed_frames')})"),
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
    ]
    lim = summary.get("limiting_constraint") or {}
    rows.append(
        (
            "limiting constraint [s]",
            ", ".join(
                f"{k} {v:.2f}"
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
                f"{p['impulse_Ns']:.1f} N·s at {p['direction_deg']:.0f}° ({p['source']})",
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


def render_report(
    summary: Mapping[str, Any],
    series: Series,
    snapshots: Sequence[tuple[str, FrameAnalysis, np.ndarray | None]],
    source: str,
    capture: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> str:
    """The whole report as one self-contained HTML page.

    ``capture``: (t [s], ankle, modulated capture margins [m]) of the analysed frames.
    """
    from ecmp_viz.analysis.report_autopsy import autopsy_section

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
    tau = {"τ_c x": series.tau_c[:, 0], "τ_c y": series.tau_c[:, 1], "τ_c z": series.tau_c[:, 2]}
    body = [
        f"<h1>ecmp-viz analysis</h1><p>{html.escape(source)}</p>",
        "<h2>Summary</h2>" + summary_table(summary),
        autopsy_section(summary, capture) if "autopsy" in summary else "",
        "<h2>Strategy phases</h2>"
        + phase_timeline(summary.get("phases", []), float(summary.get("duration_s", 0.0))),  # type: ignore[arg-type]
        "<h2>eCMP</h2>" + line_plot("eCMP components", t, ecmp, "m"),
        "<h2>Lyapunov rates V̇</h2>" + line_plot("V̇ (eqs. 67-68)", t, series.vdot, "m²/s"),
        "<h2>CoM force</h2>" + line_plot("horizontal CoM force", t, force, "N"),
        "<h2>Torque about the CoM</h2>" + line_plot("τ_c", t, tau, "N·m"),
        "<h2>Vertical eCMP</h2>" + line_plot("e_z", t, {"e_z": series.e_z}, "m"),
        "<h2>DCM error</h2>" + line_plot("|Δξ|", t, {"|Δξ|": series.dcm_error}, "m"),
        "<h2>Sets at key instants</h2><div style='display:flex;flex-wrap:wrap;gap:8px'>"
        + "".join(sets_snapshot(r, title, com) for title, r, com in snapshots)
        + "</div>",
        "<p style='font-size:11px'>Colours as in the paper: CoP blue, translational friction "
        "red, rotational friction upper orange / lower magenta, feasible black (ankle set "
        "dashed grey), recovering purple; CoM blue dot, realised eCMP purple dot, "
        "probe (nominal) eCMP black circle.</p>",
    ]
    return (
        "<!doctype html><html><head><meta charset='utf-8'><title>ecmp-viz report</title>"
        "<style>body{font-family:sans-serif;margin:20px;max-width:900px}</style></head><body>"
        + "".join(body)
        + "</body></html>"
    )
