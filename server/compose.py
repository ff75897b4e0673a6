"""The side panel of an exported picture or video frame: legend and plots, drawn with matplotlib.

The browser renders the 3D view (``client.get_render``); :class:`Overlay`
draws the rest of what the viewer shows beside it: a header line (name, time,
frame, phase), the legend rows with the viewer's colours and the playback's
plots (the same series as the uPlot plots) with a vertical cursor at the
frame's time. The static part is drawn once; each frame only restores it and
draws the cursor and the header (matplotlib's blitting), so a frame costs a
few milliseconds. :func:`compose` puts the view and the panel side by side
with even dimensions (what H.264 in yuv420p needs).

No viser here (tests run it without a browser). Strings from files (log
names, phases, captions) are drawn with ``parse_math=False``: a ``$`` in a
name is text, never mathtext.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle
from matplotlib.text import Text

RGB = tuple[int, int, int]
#: Background of the panel (and of transparent pixels of a PNG render).
WHITE: RGB = (255, 255, 255)
_DPI = 100.0


@dataclass(frozen=True)
class LegendRow:
    """One legend row: its label, its colours and how the swatch is drawn.

    Attributes:
        label: the layer's name.
        colors: one or more RGB colours (several: one dot each, e.g. CoM · DCM · eCMP).
        style: "line", "dash", "fill" or "dot".
    """

    label: str
    colors: tuple[RGB, ...]
    style: str = "line"


@dataclass(frozen=True)
class PlotSpec:
    """One plot: its title and its lines (series key, label, colour)."""

    title: str
    lines: tuple[tuple[str, str, RGB], ...]


def _rgb01(c: RGB) -> tuple[float, float, float]:
    return (c[0] / 255.0, c[1] / 255.0, c[2] / 255.0)


def even(n: int) -> int:
    """``n`` rounded down to an even number (at least 2)."""
    return max(2, int(n) - int(n) % 2)


class Overlay:
    """The panel beside the 3D view: header, legend rows, plots with a cursor, or a text.

    Args:
        width, height: panel size [px].
        rows: the legend rows (top of the panel).
        series: ``"t"`` [s] and the plotted series by key (NaN: not drawn).
        specs: the plots (none: no plots, e.g. a lesson).
        text: a paragraph under the legend (e.g. a lesson's caption; plain text).

    Attributes:
        swatch_boxes: legend label -> (x0, y0, x1, y1) pixel box of its swatch in the
            panel (image rows from the top), for checks of the drawn colours.
    """

    def __init__(
        self,
        width: int,
        height: int,
        rows: Sequence[LegendRow],
        series: Mapping[str, np.ndarray] | None = None,
        specs: Sequence[PlotSpec] = (),
        text: str = "",
    ) -> None:
        if width < 16 or height < 16:
            raise ValueError(f"panel too small: {width}x{height} px")
        self.width, self.height = int(width), int(height)
        self.fig = Figure(figsize=(self.width / _DPI, self.height / _DPI), dpi=_DPI)
        self.fig.patch.set_facecolor(_rgb01(WHITE))
        self.canvas = FigureCanvasAgg(self.fig)
        px = 1.0 / self.height  # one pixel in figure fractions (vertical)
        fs = max(6.0, min(9.0, self.height / 70.0))  # font size [pt]
        row_h = fs * 1.9 * px  # figure fraction per legend row
        # the header: two lines (the name; time, frame, phase)
        header_px = 2 * (fs + 1) * 1.3 * _DPI / 72.0 + 14
        y = 1.0 - (header_px + 0.5 * fs * _DPI / 72.0) * px  # first row's centre
        # many rows in a short panel: each plot keeps at least 70 px (30 px of axes)
        avail = y - 26 * px
        legend_max = max(0.3 * avail, avail - len(specs) * 70 * px) if specs else avail
        room = legend_max / max(len(rows), 1)
        row_fs = fs
        if row_h > room:
            row_h, row_fs = room, max(4.0, room / (1.9 * px))
        self.header: Text = self.fig.text(
            8 / self.width,
            1.0 - 8 * px,
            "",
            va="top",
            ha="left",
            fontsize=fs + 1,
            fontweight="bold",
            parse_math=False,
            animated=True,
        )
        self._chars = max(8, int(self.width / (0.62 * (fs + 1) * _DPI / 72.0)))
        self.swatch_boxes: dict[str, tuple[int, int, int, int]] = {}
        sw_w, sw_h = 22, max(4, int(row_fs * 1.1))
        for row in rows:
            self._swatch(row, 8, y, sw_w, sw_h)
            self.fig.text(
                (8 + sw_w + 8) / self.width,
                y,
                row.label,
                va="center",
                ha="left",
                fontsize=row_fs,
                parse_math=False,
            )
            y -= row_h
        if text:
            self.fig.text(
                8 / self.width,
                y - row_h * 0.3,
                textwrap.fill(text, max(10, int((self.width - 16) / (0.6 * fs * _DPI / 72.0)))),
                va="top",
                ha="left",
                fontsize=fs,
                parse_math=False,
            )
        self.axes = []
        self.cursors: list[Line2D] = []
        if specs and series is not None:
            t = np.asarray(series["t"], dtype=float)
            top = y - row_h * 0.5
            n = len(specs)
            slot = (top - 26 * px) / n
            if slot - 40 * px < 16 * px:  # axes under 16 px: no plots
                specs = ()
            for k, spec in enumerate(specs):
                bottom = top - (k + 1) * slot + 22 * px
                ax = self.fig.add_axes(
                    (52 / self.width, bottom, 1.0 - 64 / self.width, slot - 40 * px)
                )
                for key, label, c in spec.lines:
                    ax.plot(
                        t,
                        np.asarray(series[key], dtype=float),
                        color=_rgb01(c),
                        lw=1.2,
                        label=label,
                    )
                ax.set_title(spec.title, fontsize=fs, loc="left", pad=2, parse_math=False)
                ax.tick_params(labelsize=fs - 1, length=2, pad=1)
                ax.set_xlim(float(t[0]), float(t[-1]) if t[-1] > t[0] else float(t[0]) + 1e-3)
                ax.margins(y=0.08)
                if len(spec.lines) > 1:
                    ax.legend(
                        fontsize=fs - 1.5,
                        loc="upper right",
                        frameon=False,
                        ncol=len(spec.lines),
                        handlelength=1.2,
                    )
                if k == n - 1:
                    ax.set_xlabel("t [s]", fontsize=fs - 1, labelpad=1)
                ax.grid(alpha=0.25, lw=0.5)
                cur = ax.axvline(float(t[0]), color="black", lw=1.2, animated=True)
                self.axes.append(ax)
                self.cursors.append(cur)
        self.canvas.draw()
        self._background = self.canvas.copy_from_bbox(self.fig.bbox)

    def _swatch(self, row: LegendRow, x: int, y: float, w: int, h: int) -> None:
        """Draw a row's swatch at pixel x, figure-fraction y (its centre), w x h px."""
        fw, fh = self.width, self.height
        x0, y0 = x / fw, y - 0.5 * h / fh
        if row.style == "dot":
            n = len(row.colors)
            for j, dot in enumerate(row.colors):
                cx = x + (j + 0.5) * w / n
                r = min(h, w / n) * 0.5
                self.fig.patches.append(
                    Rectangle(
                        ((cx - r) / fw, y - r / fh),
                        2 * r / fw,
                        2 * r / fh,
                        facecolor=_rgb01(dot),
                        edgecolor="none",
                        transform=self.fig.transFigure,
                    )
                )
            box_c = x + 0.5 * w / n
            r = int(min(h, w / n) * 0.5)
            top = int(round((1.0 - y) * fh))
            self.swatch_boxes[row.label] = (int(box_c) - r, top - r, int(box_c) + r, top + r)
            return
        c = _rgb01(row.colors[0])
        if row.style == "dash":
            for j in range(3):
                self.fig.patches.append(
                    Rectangle(
                        (x0 + j * (w / 3) / fw, y0),
                        (w / 3 - 3) / fw,
                        h / fh,
                        facecolor=c,
                        edgecolor="none",
                        transform=self.fig.transFigure,
                    )
                )
            x1 = x + int(w / 3 - 3)
        else:  # line, fill: a solid block (the viewer's lines are drawn thick)
            alpha = 0.55 if row.style == "fill" else 1.0
            self.fig.patches.append(
                Rectangle(
                    (x0, y0),
                    w / fw,
                    h / fh,
                    facecolor=c,
                    alpha=alpha,
                    edgecolor=c,
                    lw=1.0,
                    transform=self.fig.transFigure,
                )
            )
            x1 = x + w
        top = int(round((1.0 - y) * fh - 0.5 * h))
        self.swatch_boxes[row.label] = (x, top, x1, top + h)

    def cursor_x(self, k: int, t: float) -> float:
        """Pixel column (from the left) of time ``t`` in plot ``k``."""
        x, _ = self.axes[k].transData.transform((t, 0.0))
        return float(x)

    def render(self, t: float | None = None, header: str = "") -> np.ndarray:
        """The panel as an (H, W, 3) uint8 image with the cursor at ``t`` (None: no cursor).

        ``header``: up to two lines (``\\n``); longer lines are cut with "…".
        """
        self.canvas.restore_region(self._background)
        self.header.set_text("\n".join(_cut(line, self._chars) for line in header.split("\n")[:2]))
        self.fig.draw_artist(self.header)
        if t is not None:
            for ax, cur in zip(self.axes, self.cursors):
                lo, hi = ax.get_xlim()
                if lo <= t <= hi:
                    cur.set_xdata([t, t])
                    ax.draw_artist(cur)
        buf = np.asarray(self.canvas.buffer_rgba())
        return np.ascontiguousarray(buf[..., :3])


def _cut(line: str, n: int) -> str:
    return line if len(line) <= n else line[: n - 1] + "…"


def flatten(image: np.ndarray, background: RGB = WHITE) -> np.ndarray:
    """An (H, W, 3|4) uint8 render as RGB (alpha composited on ``background``)."""
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] not in (3, 4):
        raise ValueError(f"expected an (H, W, 3|4) image, got shape {img.shape}")
    if img.shape[2] == 3:
        return np.ascontiguousarray(img, dtype=np.uint8)
    a = img[..., 3:4].astype(np.float32) / 255.0
    rgb = img[..., :3].astype(np.float32) * a + np.array(background, np.float32) * (1.0 - a)
    return np.clip(np.rint(rgb), 0, 255).astype(np.uint8)


def panel_width(view_height: int) -> int:
    """Width of the side panel for a view of this height [px] (even)."""
    return even(max(300, int(round(view_height * 0.72))))


def compose(view: np.ndarray, panel: np.ndarray) -> np.ndarray:
    """The view (H, W, 3|4) and the panel (H, Wp, 3) side by side, cropped to even sizes."""
    v = flatten(view)
    if panel.shape[0] != v.shape[0]:
        raise ValueError(f"panel height {panel.shape[0]} != view height {v.shape[0]}")
    out = np.concatenate([v, np.asarray(panel, dtype=np.uint8)[..., :3]], axis=1)
    h, w = even(out.shape[0]), even(out.shape[1])
    return np.ascontiguousarray(out[:h, :w])
