"""The report's plots, drawn with matplotlib and inlined as SVG (no scripts, no network).

matplotlib gives real axes — time ticks in seconds, the quantity and its unit
on the y axis, a legend laid out beside the axes (constrained layout keeps it
whole) — where the earlier hand-written SVG showed only the min and max.
Strings from logs (phase names, titles) are drawn as SVG text, which
matplotlib XML-escapes; math parsing is off so a ``$`` in a log string stays
a ``$``. Colours: the paper's (:mod:`ecmp_viz.colors`), phases as the viewer's.
"""

from __future__ import annotations

import io
import re
from collections.abc import Mapping, Sequence
from typing import Any

import matplotlib
import numpy as np
from matplotlib.backends.backend_svg import FigureCanvasSVG
from matplotlib.figure import Figure

from ecmp_viz import colors

#: Colour of each set and point (hex), as in the viewer and the paper.
COLORS = {k: colors.hex_color(v) for k, v in colors.SET_COLORS.items()} | {
    "dcm": colors.hex_color(colors.DCM),
    "com": colors.hex_color(colors.COM),
    "ecmp": colors.hex_color(colors.ECMP),
    "ecmp_real": colors.hex_color(colors.ECMP_REAL),
    "dcm_line": colors.hex_color(colors.CONVERGENCE),
}
#: Phase colours: the viewer's (:data:`ecmp_viz.colors.PHASE_COLORS`).
PHASE_COLORS = {k: colors.hex_color(v) for k, v in colors.PHASE_COLORS.items()}
_UNKNOWN_PHASE = colors.hex_color(colors.GREY)
_LINE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#17becf"]
_RC: Any = {  # matplotlib rcParams (typed by key literals in its stubs)
    "svg.fonttype": "none",
    "text.parse_math": False,
    "font.size": 8,
}
_METADATA = re.compile(r"<metadata>.*?</metadata>\s*", re.S)


def svg_of(fig: Figure, salt: str) -> str:
    """The figure as one inline ``<svg>`` element (no XML header, no metadata block).

    The constrained layout is computed once with the SVG writer's text metrics and the
    figure then drawn once: ``savefig`` alone would add a blank draw of the whole figure
    before the real one (for its layout engine), the same SVG for ~40 % more time.
    """
    buf = io.StringIO()
    # no automatic layout from the rc either: set_layout_engine(None) then means none
    rc: Any = {"figure.autolayout": False, "figure.constrained_layout.use": False}
    with matplotlib.rc_context({**_RC, "svg.hashsalt": salt, **rc}):
        FigureCanvasSVG(fig)  # the layout measures the text as the SVG writer will
        engine = fig.get_layout_engine()
        if engine is not None:
            engine.execute(fig)
            fig.set_layout_engine(None)  # laid out: savefig draws once
        fig.savefig(buf, format="svg", metadata={"Date": None})
    text = buf.getvalue()
    text = text[text.index("<svg") :]
    return _METADATA.sub("", text)


def _figure(w: float, h: float) -> Figure:
    with matplotlib.rc_context(_RC):
        return Figure(figsize=(w, h), layout="constrained")


def downsample(t: np.ndarray, y: np.ndarray, n: int = 1500) -> tuple[np.ndarray, np.ndarray]:
    """At most n samples, evenly picked (the plots do not need every 1 kHz tick)."""
    if len(t) <= n:
        return t, y
    idx = np.linspace(0, len(t) - 1, n).astype(int)
    return t[idx], y[idx]


def line_figure(
    title: str,
    t: np.ndarray,
    series: Mapping[str, np.ndarray | None],
    unit: str,
    styles: Mapping[str, Mapping[str, object]] | None = None,
) -> Figure | None:
    """The figure of :func:`line_plot` (None when there is nothing to draw)."""
    ys = {k: np.asarray(v, float) for k, v in series.items() if v is not None and len(v)}
    if not len(t) or not any(np.isfinite(y).any() for y in ys.values()):
        return None
    with matplotlib.rc_context(_RC):
        fig = _figure(7.6, 2.5)
        ax = fig.add_subplot(1, 1, 1)
        for i, (name, y) in enumerate(ys.items()):
            tt, yy = downsample(np.asarray(t, float), y)
            kw: dict[str, object] = {"color": _LINE[i % len(_LINE)], "lw": 1.1}
            kw.update((styles or {}).get(name, {}))
            ax.plot(tt, yy, label=name, **kw)  # type: ignore[arg-type]
        ax.set_title(title, fontsize=9, loc="left")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"[{unit}]")
        ax.set_xlim(float(t[0]), float(t[-1]) if t[-1] > t[0] else float(t[0]) + 1.0)
        ax.grid(True, lw=0.3, alpha=0.5)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    return fig


def line_plot(
    title: str,
    t: np.ndarray,
    series: Mapping[str, np.ndarray | None],
    unit: str,
    styles: Mapping[str, Mapping[str, object]] | None = None,
) -> str:
    """An SVG line plot of several series over time t [s], with time ticks and a legend.

    ``styles``: per series name, matplotlib line keywords (colour, ``ls``).
    """
    fig = line_figure(title, t, series, unit, styles)
    if fig is None:
        import html

        return f"<p><b>{html.escape(title)}</b>: no data</p>"
    return svg_of(fig, title)


def phase_timeline(phases: Sequence[Mapping[str, object]], duration_s: float) -> str:
    """The strategy phases as coloured bars on a time axis, with a legend of the phases."""
    if not phases or duration_s <= 0:
        return "<p>phases: none</p>"
    with matplotlib.rc_context(_RC):
        fig = _figure(7.6, 1.3)
        ax = fig.add_subplot(1, 1, 1)
        seen: set[str] = set()
        for p in phases:
            name = str(p["phase"])
            t0, t1 = float(p["t_start"]), float(p["t_end"])  # type: ignore[arg-type]
            ax.broken_barh(
                [(t0, max(t1 - t0, duration_s * 1e-3))],
                (0, 1),
                color=PHASE_COLORS.get(name, _UNKNOWN_PHASE),
                label=None if name in seen else name,
            )
            seen.add(name)
        ax.set_xlim(0.0, duration_s)
        ax.set_ylim(0, 1)
        ax.set_yticks([])
        ax.set_xlabel("t [s]")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.1), fontsize=7, frameon=False)
        return svg_of(fig, "phases")


def _closed(p: np.ndarray) -> np.ndarray:
    return np.vstack([p, p[:1]])


def sets_snapshot(
    polygons: Mapping[str, np.ndarray | None],
    points: Mapping[str, np.ndarray | None],
    line: tuple[np.ndarray, np.ndarray] | None,
    title: str,
) -> str:
    """Top-down view of one frame's sets (figs. 20-22 style), everything clipped to the axes.

    Args:
        polygons: "cop", "friction", "torsion_upper", "torsion_lower", "ankle",
            "feasible", "recovering" → (K, 2) CCW vertices [m] (missing/None: not drawn).
        points: "com", "dcm", "e_real", "probe" → (2,) [m] (None: not drawn).
        line: (point, normal) of the V̇ = 0 boundary (eq. 57), or None.
        title: the panel's title (escaped by matplotlib's SVG writer).
    """
    with matplotlib.rc_context(_RC):
        fig = _figure(4.4, 3.6)
        ax = fig.add_subplot(1, 1, 1)
        rec = polygons.get("recovering")
        if rec is not None and len(rec) >= 3:
            ax.fill(
                rec[:, 0],
                rec[:, 1],
                color=COLORS["recovering"],
                alpha=0.35,
                lw=0,
                label="recovering",
            )
        for k in ("cop", "friction", "torsion_upper", "torsion_lower", "ankle", "feasible"):
            p = polygons.get(k)
            if p is None or len(p) < 2:
                continue
            q = _closed(np.asarray(p, float))
            ax.plot(
                q[:, 0],
                q[:, 1],
                color=COLORS[k],
                lw=2.0 if k == "feasible" else 1.0,
                ls="--" if k == "ankle" else "-",
                label=colors.SET_LABELS.get(k, k),
            )
        style = {
            "com": (COLORS["com"], "o", "CoM"),
            "dcm": (COLORS["dcm"], "o", "DCM ξ"),
            "e_real": (COLORS["ecmp_real"], "o", "realised eCMP"),
            "probe": ("#000000", "o", "nominal eCMP (probe)"),
        }
        focus = [
            np.asarray(p, float)
            for k, p in polygons.items()
            if k in ("feasible", "ankle", "recovering") and p is not None and len(p)
        ]
        for k, (c, m, lab) in style.items():
            x = points.get(k)
            if x is None or not np.all(np.isfinite(x)):
                continue
            if k == "probe":
                ax.plot(x[0], x[1], m, ms=8, mfc="none", mec=c, label=lab)
            else:
                ax.plot(x[0], x[1], m, ms=5, color=c, label=lab)
            focus.append(np.atleast_2d(np.asarray(x, float)[:2]))
        pts = np.vstack(focus) if focus else np.zeros((1, 2))
        c0 = (pts.min(axis=0) + pts.max(axis=0)) / 2
        half = max(float((pts.max(axis=0) - pts.min(axis=0)).max()) * 0.65, 0.06)
        if line is not None:
            p0, n = np.asarray(line[0], float), np.asarray(line[1], float)
            d = np.array([-n[1], n[0]]) * 4 * half
            ax.plot(
                [p0[0] - d[0], p0[0] + d[0]],
                [p0[1] - d[1], p0[1] + d[1]],
                color=COLORS["dcm_line"],
                lw=1.4,
                label="V̇ = 0 (eq. 57)",
            )
        ax.set_xlim(c0[0] - half, c0[0] + half)
        ax.set_ylim(c0[1] - half, c0[1] + half)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(True, lw=0.3, alpha=0.5)
        ax.set_title(title, fontsize=8, loc="left")
        ax.legend(
            loc="upper left", bbox_to_anchor=(0.0, -0.18), fontsize=6.5, frameon=False, ncol=2
        )
        return svg_of(fig, title)
