"""The playback timeline's keyboard, seek and zoom, as Foxglove and Rerun do them.

Keys (sent by the page script, :mod:`server.bridge`): Space play/pause,
←/→ one frame, Shift+←/→ ten, Home/End first/last frame. A click or drag on
a plot or on the phase bar seeks to the time under the pointer; the wheel
zooms the time window about the pointer (plots and phase bar together);
a double click shows the whole sequence again.

The page reports pointer positions as fractions of the plot's (or bar's)
width, and the server maps them through the window it set itself
(:class:`TimeWindow`): every plot's x scale is pinned to that window, so
the fraction means the same time in the page and here. The "now" cursor of
the plots is an element the page script draws over each plot from
:func:`cursor_state_html` (the time and the window as data attributes):
a vertical line, not a data series, so it never changes a y scale.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Protocol

from server.html import esc

if TYPE_CHECKING:
    from server.bridge import ClientBridge

#: Zoom factor of one wheel notch (the window shrinks to 1/ZOOM_STEP in).
ZOOM_STEP = 1.25
#: Narrowest window, as a fraction of the whole sequence.
MIN_FRACTION = 1e-3
#: Key names the page sends → (command, frames) (see :func:`key_command`).
KEYS: dict[str, tuple[str, int]] = {
    "space": ("toggle", 0),
    "left": ("step", -1),
    "right": ("step", 1),
    "shift+left": ("step", -10),
    "shift+right": ("step", 10),
    "home": ("first", 0),
    "end": ("last", 0),
}


def key_command(key: str) -> tuple[str, int]:
    """(command, frames) of a key name of :data:`KEYS`.

    Raises:
        KeyError: an unknown key name (the bridge logs and drops it).
    """
    k = key.strip().lower()
    if k not in KEYS:
        raise KeyError(f"unknown key {key!r}; valid: {', '.join(KEYS)}")
    return KEYS[k]


def parse_fraction(arg: str) -> float:
    """A pointer position in [0, 1] of its element's width (clamped).

    Raises:
        ValueError: not a finite number.
    """
    f = float(arg)
    if not math.isfinite(f):
        raise ValueError(f"pointer fraction {arg!r} is not finite")
    return min(max(f, 0.0), 1.0)


def parse_time(arg: str) -> float:
    """A time [s] sent by the page (an event's start in the events rows).

    Raises:
        ValueError: not a finite number.
    """
    t = float(arg)
    if not math.isfinite(t):
        raise ValueError(f"seek time {arg!r} is not finite")
    return t


@dataclass(frozen=True)
class TimeWindow:
    """The shown part [a, b] of a sequence's time span [t0, t1] [s].

    Attributes:
        t0: first frame time [s].
        t1: last frame time [s] (> t0 for zooming; equal for one frame).
        a: left edge of the window [s].
        b: right edge of the window [s].
    """

    t0: float
    t1: float
    a: float
    b: float

    @classmethod
    def full(cls, t0: float, t1: float) -> TimeWindow:
        """The whole span."""
        if not (math.isfinite(t0) and math.isfinite(t1)) or t1 < t0:
            raise ValueError(f"bad time span [{t0}, {t1}]")
        return cls(t0, t1, t0, t1)

    @property
    def zoomed(self) -> bool:
        """Whether the window is narrower than the span."""
        return self.a > self.t0 or self.b < self.t1

    def time_at(self, f: float) -> float:
        """The time at fraction ``f`` of the window [s]."""
        return self.a + f * (self.b - self.a)

    def fraction_of(self, t: float) -> float:
        """Where time ``t`` lies in the window (0 left edge, 1 right edge; may be outside)."""
        w = self.b - self.a
        return 0.5 if w <= 0 else (t - self.a) / w

    def zoom(self, f: float, factor: float) -> TimeWindow:
        """Scale the width by ``1/factor`` about the time at fraction ``f`` (kept in the span)."""
        span = self.t1 - self.t0
        if span <= 0 or not math.isfinite(factor) or factor <= 0:
            return self
        pivot = self.time_at(f)
        w = min(max((self.b - self.a) / factor, span * MIN_FRACTION), span)
        a = pivot - f * w
        a = min(max(a, self.t0), self.t1 - w)
        return replace(self, a=a, b=a + w)

    def centred_on(self, t: float) -> TimeWindow:
        """The same width, moved (as little as needed) so that ``t`` is inside."""
        if self.a <= t <= self.b:
            return self
        w = self.b - self.a
        a = min(max(t - 0.5 * w, self.t0), self.t1 - w)
        return replace(self, a=a, b=a + w)

    def reset(self) -> TimeWindow:
        """The whole span again."""
        return replace(self, a=self.t0, b=self.t1)


def parse_zoom(arg: str) -> tuple[str, float]:
    """``"reset"`` or ``"<fraction>:in|out"`` → (kind, fraction).

    Raises:
        ValueError: anything else.
    """
    if arg == "reset":
        return "reset", 0.5
    f, _, d = arg.partition(":")
    if d not in ("in", "out"):
        raise ValueError(f"zoom {arg!r}: expected '<fraction>:in', '<fraction>:out' or 'reset'")
    return d, parse_fraction(f)


def cursor_state_html(t: float, window: TimeWindow) -> str:
    """The hidden element from which the page script draws the plots' "now" line."""
    return (
        f'<div data-ecmp-now="{t:.6f}" data-ecmp-win="{window.a:.6f} {window.b:.6f}" '
        f'style="display:none">{esc(f"{t:.3f}")}</div>'
    )


class _Timeline(Protocol):
    def key(self, name: str) -> None: ...
    def seek_fraction(self, arg: str) -> None: ...
    def seek_time(self, arg: str) -> None: ...
    def zoom(self, arg: str) -> None: ...


def install_timeline_commands(
    bridge: ClientBridge, panel_of: Callable[[int], _Timeline | None]
) -> None:
    """Route the page's ``key`` / ``seek`` / ``seekt`` / ``zoom`` commands to the tab's playback.

    Args:
        bridge: the server's :class:`~server.bridge.ClientBridge`.
        panel_of: the playback panel of a client id (None: no playback, the command is
            dropped; the explorer has no timeline).
    """

    def route(method: str) -> Callable[[int, str], None]:
        def run(cid: int, arg: str) -> None:
            panel = panel_of(cid)
            if panel is not None:
                getattr(panel, method)(arg)

        return run

    bridge.on("key", route("key"))
    bridge.on("seek", route("seek_fraction"))
    bridge.on("seekt", route("seek_time"))
    bridge.on("zoom", route("zoom"))
