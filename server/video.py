"""Video export for lectures: a playback range or the lessons, as an H.264 MP4.

Each frame is rendered by the connected browser tab (``client.get_render``)
and composited with the legend and the plots (:mod:`server.compose`), then
encoded with PyAV (its wheel bundles ffmpeg with libx264) in yuv420p at the
chosen frame rate. :func:`export_video` drives the tab's own playback clock
frame by frame: seek, redraw, wait for the redraw, check that the scene shows
that frame, then ask the browser for its render (viser sends the render
request on the tab's connection after the scene updates, so the picture shows
them). The file is written as ``NAME.part.mp4`` and renamed when the last
frame is encoded: a failure or a cancel (the "cancel export" button,
:class:`ExportCancelled`) removes it and never leaves a file that looks
finished. The plots of a range export show that range only.

The same compositor serves the screenshot button (:func:`compose_snapshot`).
"""

from __future__ import annotations

import functools
import os
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import av
import numpy as np
import viser

from server import colors
from server.compose import LegendRow, Overlay, PlotSpec, compose, even, panel_width
from server.cones_view import CONE_LAYERS
from server.legend import swatches
from server.playback_gui import _series_of, frame_label, plot_specs
from server.scene import LAYERS

if TYPE_CHECKING:
    from server.playback import Clock
    from server.playback_gui import PlaybackSession
    from server.session import TabSession

#: Default height of the 3D view in the video [px] (at most the browser's canvas).
VIDEO_HEIGHT = 540
#: Frame rates offered; any in (0, MAX_FPS] is accepted by the API.
MAX_FPS = 60.0
#: Longest export [frames] (10 min at 30 fps would be 18 000: refuse, it ties up the tab).
MAX_FRAMES = 3600
#: How long one browser render may take [s] (software WebGL on a loaded machine: ~10 s).
RENDER_TIMEOUT_S = 120.0
#: Time tolerance when picking the frame at a video frame's time [s].
_EPS_S = 1e-6
#: Redraws of one frame before giving up (another request moved the clock meanwhile).
_ATTEMPTS = 3


class VideoExportError(RuntimeError):
    """The export failed (a frame did not draw or render, the encoder failed)."""


class ExportCancelled(VideoExportError):
    """The export was cancelled (its ``.part.mp4`` file is removed)."""


class NoBrowserError(VideoExportError):
    """No browser tab is connected to render the frames."""


@dataclass(frozen=True)
class VideoResult:
    """A written video.

    Attributes:
        path: the MP4.
        frames, width, height, fps: what was encoded.
        seconds: wall time of the export [s].
        view_width: width of the 3D view in each frame [px] (the panel is to its right).
        swatches: legend label -> (x0, y0, x1, y1) pixel box of its swatch in the frame.
    """

    path: Path
    frames: int
    width: int
    height: int
    fps: float
    seconds: float
    view_width: int
    swatches: dict[str, tuple[int, int, int, int]] = field(default_factory=dict)

    @property
    def seconds_per_frame(self) -> float:
        return self.seconds / max(self.frames, 1)


# ----------------------------------------------------------------- legend, panel
def _legend_styles() -> dict[str, tuple[tuple[colors.RGB, ...], str]]:
    """Colours and swatch style of each layer that has a colour: the viewer's legend's."""
    return swatches()


def legend_rows(visible: dict[str, bool] | None = None) -> list[LegendRow]:
    """The legend rows of the visible layers (None: all), with the viewer's colours."""
    labels = {**LAYERS, **CONE_LAYERS}
    rows = []
    for k, (cs, style) in _legend_styles().items():
        if visible is not None and not visible.get(k, False):
            continue
        label = labels.get(k, k)
        if k == "points":
            label = "CoM · DCM · eCMP (ringed: desired)"
        rows.append(LegendRow(label, cs, style))
    return rows


def _visible_layers(tab: TabSession) -> dict[str, bool]:
    return {k: bool(cb.value) for k, cb in tab.panel.layers.items()}


def playback_overlay(
    session: PlaybackSession,
    width: int,
    height: int,
    visible: dict[str, bool] | None,
    frames: tuple[int, int] | None = None,
) -> Overlay:
    """The panel of a playback: the legend and its plots (the viewer's series and colours).

    ``frames`` = (first, last) playback frame indices: the plots show only those
    frames (their time axis and y-scales those of the exported range); None: all.
    """
    s = _series_of(session.frames)
    if frames is not None:
        a, b = frames
        n = len(s["t"])
        s = {k: (v[a : b + 1] if len(v) == n else v) for k, v in s.items()}
    specs = [PlotSpec(title, tuple(lines)) for title, lines in plot_specs(s)]
    return Overlay(width, height, legend_rows(visible), s, specs)


def playback_header(session: PlaybackSession, i: int) -> str:
    """The panel's header for frame ``i`` (plain text; drawn without mathtext)."""
    f = session.frames[i]
    return (
        f"{session.name}\nt = {f.t_s:.3f} s · {frame_label(i, len(session.frames))}"
        f" · {f.phase or '—'}"
    )


def compose_snapshot(tab: TabSession, view: np.ndarray) -> np.ndarray:
    """A screenshot of ``tab``: its render ``view`` with the legend and (in playback) the plots."""
    h = view.shape[0]
    visible = _visible_layers(tab)
    session = tab.session
    if session is not None:
        i = session.clock.index
        ov = playback_overlay(session, panel_width(h), h, visible)
        panel = ov.render(session.frames[i].t_s, playback_header(session, i))
    else:
        cur = tab.current
        ov = Overlay(panel_width(h), h, legend_rows(visible))
        panel = ov.render(None, "" if cur is None else cur.name)
    return compose(view, panel)


# ------------------------------------------------------------------- browser
def client_of(tab: TabSession) -> viser.ClientHandle:
    """The browser tab of ``tab`` (NoBrowserError: a headless session or a closed tab)."""
    c = tab.server
    if not isinstance(c, viser.ClientHandle) or tab.closed:
        raise NoBrowserError("no browser connected: the video's frames are rendered by one")
    return c


def render_size(client: viser.ClientHandle, height: int) -> tuple[int, int]:
    """(height, width) of the render: at most the tab's canvas, its aspect, even."""
    cam = client.camera
    ih = int(getattr(cam, "image_height", 0) or 0)
    iw = int(getattr(cam, "image_width", 0) or 0)
    h = min(int(height), ih) if ih > 0 else int(height)
    aspect = iw / ih if ih > 0 and iw > 0 else float(getattr(cam, "aspect", 16 / 9) or 16 / 9)
    w = int(round(h * aspect))
    if iw > 0:
        w = min(w, iw)
    return even(h), even(w)


def _grab(
    tab: TabSession,
    client: viser.ClientHandle,
    size: tuple[int, int],
    check: Callable[[], bool],
    prepare: Callable[[], object] | None = None,
) -> np.ndarray:
    """Redraw the tab, wait for it, then render it in the browser (``check``: drawn right).

    ``prepare`` (e.g. seek the clock) runs before each attempt: a click in the tab
    that moved the clock meanwhile is undone.
    """
    why = ""
    for _ in range(_ATTEMPTS):
        if prepare is not None:
            prepare()
        ticket = tab.request_redraw()
        if not tab.wait_idle(ticket, timeout=60.0):
            raise VideoExportError("the scene did not finish drawing within 60 s")
        cur = tab.current
        if cur is None or not check():
            why = tab.error or "the scene shows another frame"
            continue
        version = cur.version
        try:
            img = client.get_render(
                height=size[0], width=size[1], transport_format="jpeg", timeout=RENDER_TIMEOUT_S
            )
        except (TimeoutError, RuntimeError) as exc:
            if client.client_id not in tab.app.server.get_clients():
                raise NoBrowserError(f"the browser tab closed during the export ({exc})") from exc
            raise VideoExportError(f"the browser did not render the frame: {exc}") from exc
        now = tab.current
        if now is not None and now.version == version:
            return np.asarray(img)
        why = "the scene was redrawn while the browser rendered it"
    raise VideoExportError(f"frame not drawn after {_ATTEMPTS} attempts: {why}")


# ------------------------------------------------------------------- encoder
class _Mp4:
    """An H.264 (yuv420p) MP4 written to ``NAME.part.mp4``, renamed on :meth:`close`."""

    def __init__(self, path: Path, fps: float, width: int, height: int) -> None:
        self.path = path
        self.part = path.with_name(path.stem + ".part" + path.suffix)
        path.parent.mkdir(parents=True, exist_ok=True)
        self._c = av.open(str(self.part), mode="w", format="mp4")
        from fractions import Fraction

        rate = Fraction(fps).limit_denominator(1001)
        self._s = self._c.add_stream("libx264", rate=rate)
        self._s.width, self._s.height = width, height
        self._s.pix_fmt = "yuv420p"
        self._s.options = {"crf": "20", "preset": "veryfast"}
        self.size = (height, width)
        self.frames = 0

    def write(self, rgb: np.ndarray, repeat: int = 1) -> None:
        if rgb.shape[:2] != self.size:
            raise VideoExportError(f"frame size {rgb.shape[:2]} != the video's {self.size}")
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
        for _ in range(repeat):
            frame.pts = self.frames
            for pkt in self._s.encode(frame):
                self._c.mux(pkt)
            self.frames += 1

    def close(self) -> Path:
        for pkt in self._s.encode():
            self._c.mux(pkt)
        self._c.close()
        os.replace(self.part, self.path)
        return self.path

    def abort(self) -> None:
        try:
            self._c.close()
        except Exception:  # noqa: BLE001 - the part file goes anyway
            pass
        self.part.unlink(missing_ok=True)


def default_path(tab: TabSession, kind: str = "video") -> Path:
    """``<out_dir>/videos/ecmp-viz-<kind>-<time>-<tab>.mp4`` (never a name from a log)."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return tab.app.out_dir / "videos" / f"ecmp-viz-{kind}-{stamp}-{tab.client_id}.mp4"


def frame_times(t_start: float, t_end: float, fps: float) -> np.ndarray:
    """The times of the frames of [t_start, t_end) at ``fps``: the video lasts t_end - t_start."""
    if not all(np.isfinite(v) for v in (t_start, t_end, fps)):
        raise ValueError("t_start, t_end and fps must be finite")
    if not 0.0 < fps <= MAX_FPS:
        raise ValueError(f"fps must be in (0, {MAX_FPS:g}], got {fps:g}")
    if t_end <= t_start:
        raise ValueError(f"empty range: t_end {t_end:g} s <= t_start {t_start:g} s")
    n = int(np.floor((t_end - t_start) * fps + 1e-6))
    if n < 1:
        raise ValueError(
            f"the range {t_start:g}-{t_end:g} s is shorter than one frame at {fps:g} fps"
        )
    if n > MAX_FRAMES:
        raise ValueError(f"{n} frames is more than the {MAX_FRAMES} one export may have")
    return t_start + np.arange(n) / fps


# -------------------------------------------------------------------- exports
Progress = Callable[[int, int], None]


def export_video(
    tab: TabSession,
    t_start: float,
    t_end: float,
    fps: float,
    out_path: Path | None = None,
    height: int = VIDEO_HEIGHT,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
) -> VideoResult:
    """Export the playback range [t_start, t_end) of ``tab`` at ``fps`` as an H.264 MP4.

    The tab's clock is paused and stepped to each frame time; it is put back
    (frame and play state) afterwards.

    Args:
        tab: the browser tab's session (its playback is exported).
        t_start, t_end: the range [s] of the playback's times (clamped to them).
        fps: frames per second of the video (also the sampling of the range).
        out_path: the MP4 (default: :func:`default_path`).
        height: height of the 3D view [px] (at most the tab's canvas).
        progress: called with (frames done, frames) after each frame.
        cancel: set to stop; the partial file is removed (:class:`ExportCancelled`).

    Raises:
        NoBrowserError: no browser tab renders ``tab``.
        VideoExportError: no playback, a frame failed, the encoder failed.
        ValueError: a bad range or fps.
    """
    client = client_of(tab)
    session = tab.session
    if session is None:
        raise VideoExportError("no playback loaded: open a log or play a sweep first")
    clock = session.clock
    t0, t1 = float(clock.times[0]), float(clock.times[-1])
    # the last frame's time is in the range when t_end is past it
    times = frame_times(max(t_start, t0), min(t_end, t1 + 1.0 / fps), fps)
    path = Path(out_path) if out_path is not None else default_path(tab)
    size = render_size(client, height)
    # the plots show the exported frames only: the first and last frame the video shows
    ts = np.asarray(clock.times, float)
    first, last = (
        max(int(np.searchsorted(ts, float(x) + _EPS_S, side="right")) - 1, 0)
        for x in (times[0], times[-1])
    )
    overlay = playback_overlay(
        session, panel_width(size[0]), size[0], _visible_layers(tab), frames=(first, last)
    )
    was_playing, was_index = clock.playing, clock.index
    started = time.perf_counter()
    mp4: _Mp4 | None = None
    try:
        for k, t in enumerate(times):
            if cancel is not None and cancel.is_set():
                raise ExportCancelled(f"cancelled after {k} of {len(times)} frames")
            if tab.session is not session:
                raise VideoExportError("the playback was closed during the export")
            # frame times are sums of floats (0.1 s steps): a frame at t - 1e-16 is at t
            i = clock.seek_time(float(t) + _EPS_S)
            seek = functools.partial(_seek, clock, float(t) + _EPS_S)
            view = _grab(tab, client, size, functools.partial(_shows, tab, session, i), seek)
            panel = overlay.render(session.frames[i].t_s, playback_header(session, i))
            frame = compose(view, panel)
            if mp4 is None:
                mp4 = _Mp4(path, fps, frame.shape[1], frame.shape[0])
            mp4.write(frame)
            if progress is not None:
                progress(k + 1, len(times))
        assert mp4 is not None
        out = mp4.close()
        h, w = mp4.size
    except BaseException as exc:
        if mp4 is not None:
            mp4.abort()
        if isinstance(exc, (VideoExportError, ValueError)):
            raise
        if isinstance(exc, (av.FFmpegError, OSError)):
            raise VideoExportError(f"writing {path.name} failed: {exc}") from exc
        raise
    finally:
        if tab.session is session:
            clock.seek_index(was_index)
            clock.playing = was_playing
            tab.request_redraw()
    return VideoResult(
        out,
        len(times),
        w,
        h,
        fps,
        time.perf_counter() - started,
        size[1],
        _offset(overlay.swatch_boxes, size[1]),
    )


def _seek(clock: Clock, t: float) -> None:
    clock.playing = False
    clock.seek_time(t)


def _shows(tab: TabSession, session: PlaybackSession, i: int) -> bool:
    cur = tab.current
    return tab.session is session and cur is not None and cur.index == i


def _shows_name(tab: TabSession, name: str) -> bool:
    cur = tab.current
    return cur is not None and cur.name == name


def _offset(
    boxes: dict[str, tuple[int, int, int, int]], dx: int
) -> dict[str, tuple[int, int, int, int]]:
    return {k: (x0 + dx, y0, x1 + dx, y1) for k, (x0, y0, x1, y1) in boxes.items()}


def export_lessons(
    tab: TabSession,
    seconds_per_lesson: float = 4.0,
    fps: float = 10.0,
    out_path: Path | None = None,
    lessons: Sequence[int] | None = None,
    height: int = VIDEO_HEIGHT,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
) -> VideoResult:
    """Export the lessons (each one scene held ``seconds_per_lesson``) as an H.264 MP4.

    Each lesson is shown in the tab as its "show" button does, rendered once by
    the browser and held; the panel shows the legend of its layers and its
    caption. The tab goes back to what it showed before.

    Raises:
        NoBrowserError, VideoExportError, ValueError: as :func:`export_video`.
    """
    client = client_of(tab)
    idx = list(range(len(tab.lessons))) if lessons is None else list(lessons)
    if not idx or any(not 0 <= i < len(tab.lessons) for i in idx):
        raise ValueError(f"lessons must be indices in 0..{len(tab.lessons) - 1}")
    if not (np.isfinite(seconds_per_lesson) and 0.1 <= seconds_per_lesson <= 60.0):
        raise ValueError("seconds_per_lesson must be in [0.1, 60]")
    per = max(1, int(round(seconds_per_lesson * fps)))
    frame_times(0.0, len(idx) * per / fps, fps)  # validates fps and the length
    path = Path(out_path) if out_path is not None else default_path(tab, "lessons")
    size = render_size(client, height)
    before = tab.state()
    started = time.perf_counter()
    mp4: _Mp4 | None = None
    boxes: dict[str, tuple[int, int, int, int]] = {}
    try:
        for k, i in enumerate(idx):
            if cancel is not None and cancel.is_set():
                raise ExportCancelled(f"cancelled after {k} of {len(idx)} lessons")
            lesson = tab.lessons[i]
            tab.show_lesson(i)
            name = tab._lesson_names[i]
            view = _grab(tab, client, size, functools.partial(_shows_name, tab, name))
            ov = Overlay(
                panel_width(size[0]),
                size[0],
                legend_rows(_visible_layers(tab)),
                text=_plain(lesson.caption),
            )
            boxes = ov.swatch_boxes
            frame = compose(view, ov.render(None, f"Lesson {i + 1}\n{lesson.title}"))
            if mp4 is None:
                mp4 = _Mp4(path, fps, frame.shape[1], frame.shape[0])
            mp4.write(frame, repeat=per)
            if progress is not None:
                progress(k + 1, len(idx))
        assert mp4 is not None
        out = mp4.close()
        h, w = mp4.size
        n = mp4.frames
    except BaseException as exc:
        if mp4 is not None:
            mp4.abort()
        if isinstance(exc, (av.FFmpegError, OSError)):
            raise VideoExportError(f"writing {path.name} failed: {exc}") from exc
        raise
    finally:
        tab.restore(before)
    return VideoResult(
        out, n, w, h, fps, time.perf_counter() - started, size[1], _offset(boxes, size[1])
    )


def _plain(markdown: str) -> str:
    """A caption's markdown as plain text (emphasis marks dropped)."""
    return markdown.replace("**", "").replace("__", "")
