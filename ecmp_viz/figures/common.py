"""Shared pieces of the figures: the paper's colours, saving PNG + SVG, drawing sets.

Figures are :class:`matplotlib.figure.Figure` objects (no pyplot, no global
state); :func:`save` writes each as a PNG and an SVG with a fixed hash salt and
no date, so the same inputs give the same files.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ecmp_viz import colors

#: The paper's colours as matplotlib hex strings (SUPPLEMENT.md, :mod:`ecmp_viz.colors`).
HEX = {k: colors.hex_color(v) for k, v in colors.SET_COLORS.items()}
COM = colors.hex_color(colors.COM)
DCM = colors.hex_color(colors.DCM)
ECMP = colors.hex_color(colors.ECMP)
ECMP_REAL = colors.hex_color(colors.ECMP_REAL)
GREEN = colors.hex_color(colors.CONVERGENCE)
GREY = colors.hex_color(colors.GREY)
CONTACT = colors.hex_color(colors.CONTACT_FILL)
CONTACT_EDGE = colors.hex_color(colors.CONTACT_EDGE)
PUSH = colors.hex_color(colors.PUSH)
colors_adjusted = colors.hex_color(colors.TOUCHDOWN_ADJUSTED)
#: Line colours of the time plots: nominal, ankle, commanded, realised, desired, measured.
SERIES = {
    "nom": "#2ca02c",
    "ankle": GREY,
    "cmd": ECMP,
    "real": ECMP_REAL,
    "desired": "#000000",
    "dcm": DCM,
    "com": COM,
    "hhv": "#ff7f0e",
}
DPI = 110


@dataclass(frozen=True)
class FigureResult:
    """One written figure.

    Attributes:
        number: the paper's figure number it reproduces.
        key: the file stem (``fig09``).
        caption: what it shows, which paper figure, and what differs.
        files: the written file names (PNG, SVG), relative to the output folder.
        seconds: wall time spent on it [s].
    """

    number: int
    key: str
    caption: str
    files: tuple[str, ...]
    seconds: float


@dataclass(frozen=True)
class Skipped:
    """A figure that was not made, and why."""

    number: int
    reason: str


def new_figure(w: float, h: float) -> Figure:
    """A figure of w × h inches with constrained layout (legends and labels are kept in)."""
    return Figure(figsize=(w, h), layout="constrained")


def save(fig: Figure, out: Path, key: str) -> tuple[str, ...]:
    """Write ``key.png`` and ``key.svg`` into out; returns their names."""
    with matplotlib.rc_context({"svg.hashsalt": "ecmp-viz", "svg.fonttype": "none"}):
        fig.savefig(out / f"{key}.png", dpi=DPI)
        fig.savefig(out / f"{key}.svg", metadata={"Date": None})
    return (f"{key}.png", f"{key}.svg")


def timed(number: int, key: str, make: Callable[[], tuple[Figure, str]], out: Path) -> FigureResult:
    """Make one figure (``make() -> (figure, caption)``), save it, time it."""
    t0 = time.perf_counter()
    fig, caption = make()
    files = save(fig, out, key)
    return FigureResult(number, key, caption, files, time.perf_counter() - t0)


def closed(p: np.ndarray) -> np.ndarray:
    """The polygon's vertices with the first repeated at the end (for drawing)."""
    p = np.asarray(p, float)
    return np.vstack([p, p[:1]]) if len(p) else p


def draw_set(
    ax: Axes,
    polygon: np.ndarray | None,
    kind: str,
    *,
    label: str | None = None,
    dashed: bool = False,
    fill: bool = False,
    lw: float = 1.4,
    alpha: float = 1.0,
    color: str | None = None,
) -> None:
    """Draw one horizontal set in its paper colour (CCW (K, 2) vertices)."""
    if polygon is None or len(polygon) < 2:
        return
    c = color or HEX.get(kind, "#000000")
    p = closed(polygon)
    if fill:
        ax.fill(p[:, 0], p[:, 1], color=c, alpha=0.35 * alpha, lw=0, label=label)
        label = None
    ax.plot(p[:, 0], p[:, 1], color=c, lw=lw, ls="--" if dashed else "-", alpha=alpha, label=label)


def draw_point(
    ax: Axes,
    xy: Sequence[float] | np.ndarray | None,
    color: str,
    label: str | None,
    desired: bool = False,
    size: float = 5.0,
) -> None:
    """A point; desired values circled in black (the paper's convention)."""
    if xy is None or not np.all(np.isfinite(np.asarray(xy, float)[:2])):
        return
    x, y = float(xy[0]), float(xy[1])
    if desired:
        ax.plot(x, y, "o", ms=size + 4, mfc="none", mec="#000000", mew=1.2, label=label)
    else:
        ax.plot(x, y, "o", ms=size, color=color, label=label)


def draw_line(
    ax: Axes,
    point: np.ndarray,
    normal: np.ndarray,
    label: str | None,
    color: str = GREEN,
    half: float = 1.0,
) -> None:
    """The line through point with the given normal (the V̇ = 0 boundary, eq. 57)."""
    d = np.array([-normal[1], normal[0]])
    p0, p1 = point - half * d, point + half * d
    ax.plot([p0[0], p1[0]], [p0[1], p1[1]], color=color, lw=1.6, label=label)


def rect(center: np.ndarray, R: np.ndarray, hx: float, hy: float) -> np.ndarray:
    """(4, 2) corners of a contact rectangle, world xy."""
    c = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    pts = center[None, :] + c[:, :1] * R[:, 0][None, :] + c[:, 1:] * R[:, 1][None, :]
    return pts[:, :2]


def frame_view(
    ax: Axes, pts: Iterable[np.ndarray | None], margin: float = 0.04, min_half: float = 0.08
) -> None:
    """Equal axes around the given points (unbounded sets' ±10 m boxes left out)."""
    ps = [np.atleast_2d(np.asarray(p, float))[:, :2] for p in pts if p is not None and len(p)]
    ps = [p[np.all(np.isfinite(p), axis=1)] for p in ps]
    ps = [p for p in ps if len(p)]
    if not ps:
        return
    a = np.vstack(ps)
    lo, hi = a.min(axis=0), a.max(axis=0)
    c = (lo + hi) / 2
    half = max(float((hi - lo).max()) / 2 + margin, min_half)
    ax.set_xlim(c[0] - half, c[0] + half)
    ax.set_ylim(c[1] - half, c[1] + half)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, lw=0.3, alpha=0.5)


def time_axes(ax: Axes, ylabel: str) -> None:
    """Label a time plot: t [s] ticks, the quantity with its unit, a light grid."""
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.grid(True, lw=0.3, alpha=0.5)


def shade(
    ax: Axes,
    t: np.ndarray,
    mask: np.ndarray,
    color: str = "#bbbbbb",
    alpha: float = 0.3,
    label: str | None = None,
) -> None:
    """Shade the time intervals where mask holds (pushes, double support)."""
    m = np.asarray(mask, bool)
    if not m.any():
        return
    edges = np.flatnonzero(np.diff(np.r_[0, m.astype(int), 0]))
    for i, (a, b) in enumerate(zip(edges[::2], edges[1::2])):
        ax.axvspan(
            t[a],
            t[min(b, len(t)) - 1],
            color=color,
            alpha=alpha,
            lw=0,
            label=label if i == 0 else None,
        )


def legend(ax: Axes, **kw: Any) -> None:
    """A legend outside the data (below the axes), so no entry is cut or hides a line."""
    h, lab = ax.get_legend_handles_labels()
    if h:
        ax.legend(h, lab, fontsize=7, frameon=False, **kw)
