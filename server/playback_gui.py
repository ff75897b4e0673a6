"""Playback controls, phase timeline, uPlot plots and CoM/DCM/eCMP traces.

:class:`PlaybackSession` binds a frame sequence to a :class:`~server.playback.Clock`
and a :class:`~server.playback.SetsCache`; :class:`PlaybackPanel` is its GUI
(play/pause, speed 0.1×–2×, scrubber with the frame time, step, loop, phase
timeline, plots) and :class:`TraceView` draws the trajectories once per
sequence. A driver thread ticks the clock while playing and asks the app to
redraw (the app's render worker drops frames it cannot keep up with).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import viser
from viser import uplot

from ecmp_viz.analysis.events import Event
from server import colors
from server.autopsy_data import cause_of
from server.autopsy_view import events_html, unusable_markdown, verdict_markdown
from server.html import esc
from server.md import md_text
from server.playback import SPEED_RANGE, Clock, PlaybackFrame, SetsCache, phase_segments
from server.timeline import (
    ZOOM_STEP,
    TimeWindow,
    cursor_state_html,
    key_command,
    parse_fraction,
    parse_time,
    parse_zoom,
)
from server.whatif import nominal_ecmp

if TYPE_CHECKING:
    from server.log_robot import LogRobot
    from server.sources import LoadedLog

#: Colours of the phase timeline (unknown phases are grey); shared with the report.
PHASE_COLORS: dict[str, colors.RGB] = colors.PHASE_COLORS
_TICK_HZ = 60.0
_PLOT_HZ = 4.0
#: Rate of the plots' "now" line while playing (a few bytes per update).
_CURSOR_HZ = 30.0


@dataclass
class PlaybackSession:
    """A loaded sequence with its clock and sets cache.

    Attributes:
        log: the log it was read from (None: a sweep).
        events: per-contact tilting/sliding/twisting/lifting events (the analysis
            summary's, or the library's on the played frames).
        cause: (constraint, contact, t_s) of the autopsy's cause, or None.
    """

    name: str
    frames: Sequence[PlaybackFrame]
    clock: Clock
    cache: SetsCache
    log: LoadedLog | None = None
    events: list[Event] = field(default_factory=list)
    cause: tuple[str, str, float] | None = None

    @classmethod
    def create(
        cls,
        name: str,
        frames: Sequence[PlaybackFrame],
        log: LoadedLog | None = None,
        cache: SetsCache | None = None,
    ) -> PlaybackSession:
        """A session on ``frames``; ``cache``: the sets cache of the same frames (another
        tab's), else a new one. A lazy sequence (one with ``times_s``, e.g.
        :class:`server.sources.LazyFrames`) is kept as it is: no frame is built here."""
        times = getattr(frames, "times_s", None)
        fs: Sequence[PlaybackFrame]
        if times is not None:
            fs = frames
        else:
            fs = frames if isinstance(frames, list) and cache is not None else list(frames)
            times = [f.t_s for f in fs]
        events = list(log.events) if log is not None and log.events is not None else []
        return cls(
            name=name,
            frames=fs,
            clock=Clock(times),
            cache=cache if cache is not None else SetsCache(fs),
            log=log,
            events=events,
            cause=cause_of(None if log is None else log.autopsy),
        )

    @property
    def overview(self) -> Sequence[PlaybackFrame]:
        """The frames the timeline, plots and traces draw: all of them, or for a lazy
        sequence its overview built so far (``LazyFrames.overview``)."""
        ov = getattr(self.frames, "overview", None)
        return self.frames if ov is None else ov()


def _timeline_html(
    frames: Sequence[PlaybackFrame], t: float, window: TimeWindow | None = None
) -> str:
    """A horizontal bar of the phases in ``window`` (default: all) with a cursor at time ``t``.

    The bar carries ``data-ecmp-bar``: the page script seeks on a click or drag on
    it and zooms on the wheel (:mod:`server.timeline`).
    """
    t0, t1 = frames[0].t_s, frames[-1].t_s
    w = window if window is not None else TimeWindow.full(t0, t1)
    span = max(w.b - w.a, 1e-9)
    parts = []
    for phase, a, b in phase_segments(frames):
        a, b = max(a, w.a), min(b, w.b)
        if b < a:
            continue
        width = 100.0 * (b - a) / span
        c = colors.hex_color(PHASE_COLORS.get(phase, colors.GREY))
        parts.append(
            f'<div title="{esc(phase)} {a:.2f}-{b:.2f} s" '
            f'style="position:absolute;left:{100.0 * (a - w.a) / span:.3f}%;width:{width:.3f}%;'
            f'min-width:1px;top:0;bottom:0;background:{c};pointer-events:none"></div>'
        )
    x = 100.0 * w.fraction_of(t)
    if 0.0 <= x <= 100.0:
        parts.append(
            f'<div style="position:absolute;left:{x:.3f}%;top:-3px;bottom:-3px;width:2px;'
            'background:#000;pointer-events:none"></div>'
        )
    names = sorted({f.phase for f in frames})
    legend = " ".join(
        f'<span style="color:{colors.hex_color(PHASE_COLORS.get(p, colors.GREY))}">■</span>'
        f"{esc(p) if p else 'unknown'}"
        for p in names
    )
    shown = (
        f" · showing {w.a:.2f}–{w.b:.2f} s (double-click: all)"
        if w.zoomed
        else " · wheel: zoom, click/drag: seek"
    )
    return (
        '<div data-ecmp-bar="1" title="click or drag to seek, wheel to zoom" '
        'style="position:relative;height:14px;margin:4px 0 2px 0;background:#eee;'
        'cursor:col-resize;overflow:hidden">'
        + "".join(parts)
        + f'</div><div style="font-size:11px">{legend}{esc(shown)}</div>'
    )


def _autopsy_text(info: dict[str, object]) -> str:
    """Capture margin and saturated contacts of a frame ('' when unknown; escaped)."""
    parts = []
    cm = info.get("capture_margin_ankle_m")
    if isinstance(cm, (int, float)):
        where = "inside" if cm >= 0 else "**outside**"
        parts.append(f"capture margin {cm * 100:+.1f} cm (ξ {where} the ankle set)")
    sat = []
    for s in info.get("contact_states") or []:  # type: ignore[attr-defined, union-attr]
        flags = [
            e
            for e, on in (
                ("tilting", s.get("tilting")),
                ("sliding", s.get("sliding")),
                ("twisting", s.get("twisting_upper") or s.get("twisting_lower")),
                ("lifting", s.get("lifting")),
            )
            if on
        ]
        if flags:
            sat.append(f"{md_text(s.get('contact', '?'))} {'+'.join(flags)}")
    if sat:
        parts.append("contacts: " + ", ".join(sat))
    return ("  \n" + " · ".join(parts)) if parts else ""


def frame_label(i: int, n: int) -> str:
    """The one frame numbering of the viewer: "frame 1/n" … "frame n/n" (the scrubber too)."""
    return f"frame {i + 1}/{n}"


def frames_note(session: PlaybackSession) -> str:
    """How many frames play, and of how many in the log (one numbering: 1 … n)."""
    n = len(session.frames)
    fs = session.frames
    rate = (n - 1) / (fs[-1].t_s - fs[0].t_s) if n > 1 and fs[-1].t_s > fs[0].t_s else None
    at = "" if rate is None else f" at {rate:.4g} Hz"
    log = session.log
    total = 0 if log is None else len(log.times_ns)
    if total == 0 or total == n:
        return f"{n} frames{at}" + (" (every log frame)" if total == n else "")
    t = log.times_ns  # type: ignore[union-attr]
    log_rate = (total - 1) / ((int(t[-1]) - int(t[0])) * 1e-9) if total > 1 else None
    of = f"{total} frames" + ("" if log_rate is None else f" at {log_rate:.4g} Hz")
    return f"{n} frames{at} of the log's {of}"


def _fall_text(session: PlaybackSession, t: float) -> str:
    """ " · FELL at t = … s" from the log's autopsy (DESIGN.md contract 3) once it happened."""
    ap = session.log.autopsy if session.log is not None else None
    if not ap or not ap.get("fell"):
        return ""
    ft = ap.get("fall_time_s")
    if not isinstance(ft, (int, float)):
        return " · **FELL**"
    if t + 1e-9 >= ft:
        return f" · **FELL at t = {ft:.2f} s**"
    return f" · falls at t = {ft:.2f} s"


def _info_text(info: dict[str, object]) -> str:
    """The analysis and autopsy facts of a frame for the status line ('' when none)."""
    err = info.get("derived_error")  # a long log's background worker failed on this frame
    failed = f"  \ncapture margin failed: {md_text(str(err))}" if err else ""
    return _limiting_text(info) + _autopsy_text(info) + failed


def _limiting_text(info: dict[str, object]) -> str:
    """The limiting constraint of a frame for the status line ('' when unknown)."""
    lim = info.get("limiting")
    if isinstance(lim, dict):  # the one definition (ecmp_viz.analysis.limiting)
        c, who = lim.get("constraint"), lim.get("contact")
        if not c:
            return ""
        m = lim.get("margin_m")
        where = "" if not isinstance(m, (int, float)) else f" (margin {m * 100:+.1f} cm)"
        of = f" of {md_text(who)}" if who else ""
        return f"  \nanalysis: limiting **{md_text(c)}**{of}{where}"
    if not lim:
        return ""
    d = info.get("limiting_distance")
    where = ""
    if isinstance(d, (int, float)):
        where = (
            " (the feasible set is empty)"
            if not np.isfinite(d)
            else f" ({'excludes e_nom by' if d > 0 else 'e_nom inside by'} {abs(d) * 100:.1f} cm)"
        )
    inside = info.get("in_feasible")
    real = (
        ""
        if inside is None
        else (
            " · e_real in the modulated set"
            if inside
            else " · e_real **outside** the modulated set"
        )
    )
    return f"  \nanalysis: limiting **{md_text(lim)}**{where}{real}"


def _series_of(frames: Sequence[PlaybackFrame]) -> dict[str, np.ndarray]:
    t = np.array([f.t_s for f in frames])
    dxi = np.full(len(frames), np.nan)
    cm = np.array(
        [
            float(v)
            if isinstance(v := f.info.get("capture_margin_ankle_m"), (int, float))
            else np.nan
            for f in frames
        ]
    )
    ez = np.array([f.scenario.frame.e_z for f in frames])
    tau = np.array([f.scenario.frame.tau_c for f in frames])
    for i, f in enumerate(frames):
        fr = f.scenario.frame
        if fr.dcm is not None and fr.dcm_desired is not None:
            dxi[i] = float(np.linalg.norm((fr.dcm - fr.dcm_desired)[:2]))
    return {
        "t": t,
        "dxi": dxi,
        "capture": cm,
        "zero": np.zeros(len(frames)),
        "e_z": ez,
        "tau_x": tau[:, 0],
        "tau_y": tau[:, 1],
        "tau_z": tau[:, 2],
    }


PlotLines = list[tuple[str, list[tuple[str, str, colors.RGB]]]]


def plot_specs(s: dict[str, np.ndarray]) -> PlotLines:
    """The playback's plots as (title, [(series key, label, colour)]) (uPlot and video)."""
    specs = [
        ("|Δξ| [m]", [("dxi", "|Δξ|", colors.DCM)]),
        ("e_z [m]", [("e_z", "e_z", colors.ECMP)]),
        (
            "τ_c [N·m]",
            [
                ("tau_x", "x", colors.RED),
                ("tau_y", "y", colors.GREEN),
                ("tau_z", "z", colors.BLUE),
            ],
        ),
    ]
    if not np.isfinite(s["dxi"]).any():
        # No desired DCM (imported logs): the capture margin takes the DCM error's place.
        if np.isfinite(s["capture"]).any():
            specs[0] = (
                "capture margin [m] (> 0: ξ inside the ankle set)",
                [("capture", "margin", colors.DCM), ("zero", "0", colors.GREY)],
            )
        else:
            specs = specs[1:]  # no DCM in this sequence
    return specs


class PlaybackPanel:
    """The playback GUI of one session (removed with :meth:`remove`).

    Args:
        gui: the server's GUI API.
        session: the loaded sequence.
        on_seek: called after the clock moved (scrubber, step); redraws.
        on_close: called by the "close playback" button.
        robot: the log's own robot and what to say about it (None: the TORO model).
    """

    def __init__(
        self,
        gui: viser.GuiApi,
        session: PlaybackSession,
        on_seek: Callable[[], object],
        on_close: Callable[[], None] | None = None,
        robot: LogRobot | None = None,
        on_clear_overrides: Callable[[], object] | None = None,
    ) -> None:
        self.session = session
        self._on_seek = on_seek
        self._quiet = False
        #: The frame whose drawing failed and why (shown until a frame draws).
        self.error: tuple[int, str] | None = None
        clock = session.clock
        n = len(clock)
        self.window = TimeWindow.full(float(clock.times[0]), float(clock.times[-1]))
        self._last_now = 0.0
        self.folder = gui.add_folder(folder_title(session.name), order=0)
        with self.folder:
            self.notes = gui.add_markdown(self._notes_markdown(robot))
            # the bar above the status line, whose height changes: a drag stays on the bar
            self.timeline = gui.add_html(_timeline_html(session.overview, clock.t, self.window))
            self.now_state = gui.add_html(cursor_state_html(clock.t, self.window))
            self.events = gui.add_html(self._events_html(clock.t))
            self.status = gui.add_markdown("")
            self.override = gui.add_markdown("", visible=False)
            self.clear_override = gui.add_button(
                "clear override", icon=viser.Icon.X, color="orange", visible=False
            )
            # 1-based like the status line ("frame 1/n" … "frame n/n")
            self.scrubber = gui.add_slider("frame", 1, max(n, 2), 1, 1, disabled=n < 2)
            self.play = gui.add_button("play", icon=viser.Icon.PLAYER_PLAY)
            self.steps = gui.add_button_group("step", ("|◀", "◀ 1", "1 ▶", "▶|"))
            self.speed = gui.add_slider("speed ×", SPEED_RANGE[0], SPEED_RANGE[1], 0.1, 1.0)
            self.loop = gui.add_checkbox("loop", True)
            self.plots = self._add_plots(gui)
            self.close = gui.add_button("close playback", icon=viser.Icon.X, color="gray")
        self.scrubber.on_update(lambda _: self._quiet or self._seek(int(self.scrubber.value) - 1))  # type: ignore[func-returns-value, type-var]
        self.play.on_click(lambda _: self.toggle())
        self.steps.on_click(lambda _: self._step(self.steps.value))
        self.speed.on_update(lambda _: self._set_speed())
        self.loop.on_update(lambda _: setattr(clock, "loop", bool(self.loop.value)))
        self._last_plot = 0.0
        self._refreshed = 0.0  # a lazy sequence's plots follow its overview (_refresh_plots)
        self._plotted = len(self.plots[0].data[0]) if self.plots else 0
        if on_close is not None:
            self.close.on_click(lambda _: on_close())
        if on_clear_overrides is not None:
            self.clear_override.on_click(lambda _: on_clear_overrides())  # type: ignore[type-var]

    def show_overrides(self, text: str) -> None:
        """Say that what-if values replace the logged ones (``text``: which; "" none)."""
        on = bool(text)
        if self.override.visible != on or self.override.content != text:
            self.override.content = f"⚠ **override active**: {text}" if on else ""
            self.override.visible = on
            self.clear_override.visible = on

    def show_error(self, i: int, message: str) -> None:
        """Frame ``i`` failed to draw: the status says so (markdown ``message``)."""
        self.error = (i, message)
        self._quiet = True
        try:
            self.scrubber.value = i + 1  # type: ignore[misc]
        finally:
            self._quiet = False
        self.status.content = message

    def _notes_markdown(self, robot: LogRobot | None) -> str:
        """The frame count, the robot line, its note and the unusable frames (escaped)."""
        lines = [frames_note(self.session)]
        if folder_title(self.session.name) != f"Playback: {self.session.name}":
            lines.insert(0, f"**{md_text(self.session.name)}**")  # in full (the title is cut)
        if robot is not None:
            lines.append(robot.summary)
            if robot.note:
                lines.append(robot.note)
        log = self.session.log
        if log is not None and log.autopsy:
            lines.append(verdict_markdown(log.autopsy))
        if log is not None:
            u = unusable_markdown(log.unusable, log.picked)
            if u:
                lines.append(u)
        return "\n\n".join(lines)

    def _events_html(self, t: float) -> str:
        w = self.window
        body = events_html(self.session.events, w.a, w.b, t, self.session.cause)
        return f'<div style="overflow:hidden">{body}</div>'

    # --------------------------------------------------------------- control
    def _set_speed(self) -> None:
        clock = self.session.clock
        clock.speed = self.speed.value  # NaN is ignored, the rest clamped (Clock.speed)
        if self.speed.value != clock.speed:  # the slider shows the speed in use
            self.speed.value = clock.speed  # type: ignore[misc]

    def toggle(self) -> None:
        """Play / pause."""
        c = self.session.clock
        if not c.playing and c.index == len(c) - 1 and not c.loop:
            c.seek_index(0)
        c.playing = not c.playing
        self._show_play_state()

    def _show_play_state(self) -> None:
        playing = self.session.clock.playing
        self.play.label = "pause" if playing else "play"
        self.play.icon = viser.Icon.PLAYER_PAUSE if playing else viser.Icon.PLAYER_PLAY

    def _seek(self, i: int) -> None:
        self.session.clock.seek_index(i)
        self._on_seek()

    def _step(self, which: str) -> None:
        c = self.session.clock
        if which == "|◀":
            c.playing = False
            c.seek_index(0)
        elif which == "▶|":
            c.playing = False
            c.seek_index(len(c) - 1)
        else:
            c.step(-1 if which.startswith("◀") else 1)
        self._show_play_state()
        self._on_seek()

    # ------------------------------------------------- keyboard, seek, zoom
    def key(self, name: str) -> None:
        """A key of :data:`server.timeline.KEYS` (Space, ←/→, Shift+←/→, Home/End)."""
        cmd, n = key_command(name)
        if cmd == "toggle":
            self.toggle()
            self._on_seek()
        elif cmd == "step":
            c = self.session.clock
            c.playing = False
            c.seek_index(min(max(c.index + n, 0), len(c) - 1))  # keys clamp, never wrap
            self._show_play_state()
            self._on_seek()
        else:
            self._step("|◀" if cmd == "first" else "▶|")

    def seek_fraction(self, arg: str) -> None:
        """Seek to the time at a fraction of the window (a click on a plot or the bar)."""
        c = self.session.clock
        c.playing = False
        c.seek_time(self.window.time_at(parse_fraction(arg)))
        c.seek_index(c.index)  # land on the frame, so the status shows its time
        self._show_play_state()
        self._on_seek()

    def seek_time(self, arg: str) -> None:
        """Seek to the frame nearest a time [s] (a click on an event in the events rows)."""
        c = self.session.clock
        c.playing = False
        c.seek_index(int(np.argmin(np.abs(np.asarray(c.times) - parse_time(arg)))))
        self._show_play_state()
        self._on_seek()

    def zoom(self, arg: str) -> None:
        """``"<fraction>:in|out"`` (the wheel) or ``"reset"`` (a double click)."""
        kind, f = parse_zoom(arg)
        if kind == "reset":
            self.window = self.window.reset()
        else:
            self.window = self.window.zoom(f, ZOOM_STEP if kind == "in" else 1.0 / ZOOM_STEP)
        self._apply_window()

    def _apply_window(self) -> None:
        """Pin every plot's x scale to the window and redraw the bars."""
        for h in self.plots:
            h.scales = self._scales()
        t = self.session.clock.t
        self.timeline.content = _timeline_html(self.session.overview, t, self.window)
        self.events.content = self._events_html(t)
        self.now_state.content = cursor_state_html(t, self.window)

    def _scales(self) -> dict[str, uplot.Scale]:
        w = self.window
        b = w.b if w.b > w.a else w.a + 1e-3
        return {"x": uplot.Scale(time=False, auto=False, range=(w.a, b))}

    # ---------------------------------------------------------------- redraw
    def show(self, i: int, force_plots: bool = False) -> None:
        """Reflect frame ``i`` in the widgets (no callbacks fire)."""
        f = self.session.frames[i]
        c = self.session.clock
        self._quiet = True
        try:
            self.scrubber.value = i + 1  # type: ignore[misc]
        finally:
            self._quiet = False
        self.error = None
        self.status.content = (
            f"t = **{f.t_s:.3f} s** / {self.session.frames[-1].t_s:.3f} s · "
            f"{frame_label(i, len(c))} · phase: **{md_text(f.phase) if f.phase else '—'}**"
            + _fall_text(self.session, f.t_s)
            + _info_text(f.info)
        )
        self._show_play_state()
        now = time.monotonic()
        moved = c.playing and not self.window.a <= f.t_s <= self.window.b
        if moved:  # playing past the zoomed window: the window follows
            self.window = self.window.centred_on(f.t_s)
            self._apply_window()
        if force_plots or now - self._last_plot >= 1.0 / _PLOT_HZ or not c.playing:
            self._last_plot = now
            self._refresh_plots(now)
            self.timeline.content = _timeline_html(self.session.overview, f.t_s, self.window)
            self.events.content = self._events_html(f.t_s)
        if force_plots or now - self._last_now >= 1.0 / _CURSOR_HZ or not c.playing:
            self._last_now = now
            self.now_state.content = cursor_state_html(f.t_s, self.window)

    def _refresh_plots(self, now: float) -> None:
        """A lazy sequence (a long log): redraw the plots from its overview as the
        background worker fills it (at most every 2 s; the same plots, new data)."""
        if getattr(self.session.frames, "overview", None) is None or now - self._refreshed < 2.0:
            return
        self._refreshed = now
        ov = self.session.overview
        if len(ov) == self._plotted:
            return
        s = _series_of(ov)
        specs = plot_specs(s)
        if len(specs) != len(self.plots):
            return  # another set of plots (e.g. no DCM after all): kept as drawn
        for h, (_title, lines) in zip(self.plots, specs):
            h.data = (s["t"], *(np.nan_to_num(s[k], nan=0.0) for k, _, _ in lines))
        self._series: dict[str, np.ndarray] = s
        self._plotted = len(ov)

    def _add_plots(self, gui: viser.GuiApi) -> list[viser.GuiUplotHandle]:
        s = _series_of(self.session.overview)
        self._series = s
        # The "now" line is drawn by the page script over each plot (server/timeline.py),
        # not as a series: it must not change the y scale. uPlot's drag-to-zoom is off:
        # a drag seeks, the wheel zooms (the x scale is pinned to self.window).
        sync = uplot.Cursor(
            sync=uplot.Cursor_Sync(key="ecmp-playback"),
            drag=uplot.Cursor_Drag(x=False, y=False, setScale=False),
        )
        scales = self._scales()
        specs = plot_specs(s)
        out = []
        for title, lines in specs:
            data = (s["t"], *(np.nan_to_num(s[k], nan=0.0) for k, _, _ in lines))
            series = (
                uplot.Series(label="t [s]"),
                *(
                    uplot.Series(label=lab, stroke=colors.hex_color(c), width=1.5)
                    for _, lab, c in lines
                ),
            )
            out.append(
                gui.add_uplot(
                    data,
                    series,
                    title=title,
                    cursor=sync,
                    scales=scales,
                    axes=PLOT_AXES,
                    padding=PLOT_PADDING,
                    aspect=2.4,
                )
            )
        return out

    def remove(self) -> None:
        """Remove the panel from the GUI."""
        self.folder.remove()


#: The plots' axes: x as uPlot's default; y wide enough for "-0.025" (the default 50 px
#: cut the minus sign off, so a negative tick read as a positive one).
PLOT_AXES = (uplot.Axis(), uplot.Axis(size=64))

#: The plots' padding (top, right, bottom, left) [px]. viser's default (0, 24, 0, 0) has
#: no room above the plot area, so the label of a tick at the top of the y range (e.g.
#: "0.1" on the |Δξ| plot) was cut in half; 10 px holds the upper half of a label.
PLOT_PADDING = (10, 24, 0, 0)

#: The longest playback folder title [characters]: a longer one wraps in the panel
#: and its second line lies over the status line (viser's folder legend).
TITLE_CHARS = 44


def folder_title(name: str, limit: int = TITLE_CHARS) -> str:
    """``Playback: <name>``, the name cut in the middle (…) to fit ``limit`` characters.

    The notes under the title then give the name in full.
    """
    head = "Playback: "
    room = max(limit - len(head), 8)
    if len(name) <= room:
        return head + name
    keep = room - 1
    return head + name[: keep - keep // 2] + "…" + name[len(name) - keep // 2 :]


class TraceView:
    """CoM, DCM and eCMP trajectories of a sequence (their marker colours), drawn once."""

    def __init__(self, scene: viser.SceneApi, root: str = "/traces") -> None:
        self._scene = scene
        self._root = root
        self._handles: list[viser.SceneNodeHandle] = []

    def draw(self, frames: Sequence[PlaybackFrame]) -> None:
        """Replace the traces by those of ``frames``."""
        self.clear()
        com = np.array([f.scenario.frame.com for f in frames])
        dcm = [f.scenario.frame.dcm for f in frames]
        ecmp = []
        for f in frames:
            p = f.markers.get("ecmp_cmd")
            if p is None:
                e = nominal_ecmp(f.scenario.frame, f.scenario.k_nom)
                p = None if e is None else np.array([e[0], e[1], f.scenario.frame.e_z])
            ecmp.append(p)
        self._polyline("com", com, colors.COM)
        if all(d is not None for d in dcm):
            self._polyline("dcm", np.array(dcm), colors.DCM)
        if all(e is not None for e in ecmp):
            self._polyline("ecmp", np.array(ecmp), colors.ECMP)

    def _polyline(self, name: str, pts: np.ndarray, rgb: colors.RGB) -> None:
        if len(pts) < 2 or np.ptp(pts, axis=0).max() < 1e-6:
            return
        segs = np.stack([pts[:-1], pts[1:]], axis=1).astype(np.float32)
        self._handles.append(
            self._scene.add_line_segments(
                f"{self._root}/{name}", segs, colors=rgb, thickness=1.5, thickness_units="screen"
            )
        )

    def clear(self) -> None:
        """Remove every trace."""
        for h in self._handles:
            h.remove()
        self._handles = []


class PlaybackDriver:
    """Ticks a session's clock at up to 60 Hz while playing and calls ``on_frame``.

    Args:
        get_session: returns the current session (None when nothing is loaded).
        on_frame: called (in this driver's thread) when the frame index changed.
    """

    def __init__(
        self,
        get_session: Callable[[], PlaybackSession | None],
        on_frame: Callable[[], object],
    ) -> None:
        self._get = get_session
        self._on_frame = on_frame
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="ecmp-playback", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        last = time.monotonic()
        while not self._stop.wait(1.0 / _TICK_HZ):
            now = time.monotonic()
            dt, last = now - last, now
            s = self._get()
            if s is not None and s.clock.tick(dt):
                self._on_frame()

    def stop(self) -> None:
        """Stop the thread."""
        self._stop.set()
        self._thread.join(timeout=5.0)
