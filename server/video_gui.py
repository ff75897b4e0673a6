"""The video export's controls: a playback range (in the playback panel) and the lessons.

The export runs in a thread of its own (never in viser's callback threads),
one per tab at a time; the status line shows the progress, then the written
file (escaped) or the error. The file is also sent to the browser as a download.
"cancel export" (shown while one runs) stops it after the frame being encoded;
the partial ``.part.mp4`` file is removed and the status says so.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import viser

from server.md import md_text
from server.video import (
    ExportCancelled,
    NoBrowserError,
    VideoExportError,
    VideoResult,
    export_lessons,
    export_video,
)

if TYPE_CHECKING:
    from server.playback_gui import PlaybackSession
    from server.session import TabSession

#: Frame rates of the dropdown.
FPS_CHOICES = ("10", "15", "24", "30")


Job = Callable[[Callable[[int, int], None], threading.Event], VideoResult]


class _Runner:
    """One export at a time for a tab, in a thread; reports to a markdown status."""

    def __init__(
        self,
        status: viser.GuiMarkdownHandle,
        button: viser.GuiButtonHandle,
        cancel_button: viser.GuiButtonHandle,
    ) -> None:
        self.status = status
        self.button = button
        self.cancel_button = cancel_button
        self.cancel_event = threading.Event()
        self.thread: threading.Thread | None = None
        self.result: VideoResult | None = None
        self.error: str = ""
        self.cancelled = False
        cancel_button.on_click(lambda _: None if self.cancel() else None)

    @property
    def busy(self) -> bool:
        return self.thread is not None and self.thread.is_alive()

    def start(self, tab: TabSession, job: Job) -> bool:
        """Run ``job(progress, cancel)``; False (and a note) while an export of this tab runs."""
        if self.busy:
            self.status.content = "An export of this tab is still running."
            return False
        self.result, self.error, self.cancelled = None, "", False
        self.cancel_event = threading.Event()
        self.button.disabled = True
        self.cancel_button.visible = True
        self.status.content = "Exporting …"
        self.thread = threading.Thread(
            target=self._run, args=(tab, job, self.cancel_event), daemon=True, name="ecmp-video"
        )
        self.thread.start()
        return True

    def cancel(self) -> bool:
        """Ask the running export to stop (False: none runs)."""
        if not self.busy:
            return False
        self.cancel_event.set()
        self.status.content = "Cancelling … (after the frame being encoded)"
        return True

    def _progress(self, k: int, n: int) -> None:
        if not self.cancel_event.is_set():
            self.status.content = f"Exporting … {k}/{n}"

    def _run(self, tab: TabSession, job: Job, cancel: threading.Event) -> None:
        try:
            r = job(self._progress, cancel)
        except ExportCancelled as exc:
            self.cancelled = True
            self.error = str(exc)
            self.status.content = f"Export {md_text(exc)}; the partial file was removed."
        except NoBrowserError as exc:
            self.error = str(exc)
            self.status.content = f"⚠ **No browser**: {md_text(exc)}"
        except (VideoExportError, ValueError) as exc:
            self.error = str(exc)
            self.status.content = f"⚠ **Export failed**: {md_text(exc)} (no file written)"
        else:
            self.result = r
            self.status.content = (
                f"Saved {md_text(r.path)}  \n{r.frames} frames, {r.width}×{r.height} px, "
                f"{r.fps:g} fps, {r.seconds_per_frame * 1e3:.0f} ms per frame (sent as a download)."
            )
            _send(tab, r.path)
        finally:
            try:
                self.button.disabled = False
                self.cancel_button.visible = False
            except RuntimeError:  # the panel was removed meanwhile
                pass


def _send(tab: TabSession, path: Path) -> None:
    c = tab.server
    if isinstance(c, viser.ClientHandle):
        c.send_file_download(path.name, path.read_bytes(), save_immediately=True)


class VideoControls:
    """Range start/end, fps and "export video" (add inside the playback panel's folder)."""

    def __init__(self, gui: viser.GuiApi, tab: TabSession, session: PlaybackSession) -> None:
        t = session.clock.times
        t0, t1 = float(t[0]), float(t[-1])
        self.tab, self.session = tab, session
        with gui.add_folder("Export video", expand_by_default=False):
            self.start = gui.add_number("from t [s]", t0, min=t0, max=t1, step=0.01)
            self.end = gui.add_number("to t [s]", t1, min=t0, max=t1, step=0.01)
            self.fps = gui.add_dropdown("fps", FPS_CHOICES, initial_value="10")
            self.button = gui.add_button("export video (MP4)", icon=viser.Icon.MOVIE)
            self.cancel = gui.add_button(
                "cancel export", icon=viser.Icon.X, color="red", visible=False
            )
            self.status = gui.add_markdown("")
        self.runner = _Runner(self.status, self.button, self.cancel)
        self.button.on_click(lambda _: None if self.run() else None)

    def run(self) -> bool:
        """Export the chosen range (in a thread); False while one is running."""
        a, b, fps = float(self.start.value), float(self.end.value), float(self.fps.value)
        # the range's end is included (the last frame is at t_end)
        return self.runner.start(
            self.tab,
            lambda p, c: export_video(self.tab, a, b + 1.0 / fps, fps, progress=p, cancel=c),
        )


class LessonVideoControls:
    """Seconds per lesson and "export lessons as video" (in the Export folder)."""

    def __init__(self, gui: viser.GuiApi, tab: TabSession) -> None:
        self.tab = tab
        self.seconds = gui.add_slider("seconds per lesson", 1.0, 10.0, 0.5, 4.0)
        self.button = gui.add_button("export lessons as video (MP4)", icon=viser.Icon.MOVIE)
        self.cancel = gui.add_button("cancel export", icon=viser.Icon.X, color="red", visible=False)
        self.status = gui.add_markdown("")
        self.runner = _Runner(self.status, self.button, self.cancel)
        self.button.on_click(lambda _: None if self.run() else None)

    def run(self) -> bool:
        """Export every lesson (in a thread); False while an export of this tab runs."""
        s = float(self.seconds.value)
        return self.runner.start(
            self.tab, lambda p, c: export_lessons(self.tab, s, 10.0, progress=p, cancel=c)
        )
