"""The live MuJoCo session in the viewer: its panel and the glue to the runner thread.

:class:`LivePanel` is the GUI (scenario, push, strategies, μ, reset, pause,
record / replay / analyse); :class:`LiveMode` owns the
:class:`~ecmp_viz.sim.live.LiveRunner` and keeps the newest snapshot for the
app's render worker. The runner thread calls :meth:`LiveMode._on_snapshot`
(≤ 30 Hz), which only stores the snapshot and asks for a redraw, so the
physics never waits for the scene.

Recordings are written with :func:`ecmp_viz.pipeline.sim_log.write_log` (100 Hz, every
10th tick) into the app's recording directory; "analyse" runs
:func:`ecmp_viz.pipeline.analyze.analyze_log` into ``<recording stem>/`` next to it.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import viser

from ecmp_viz.errors import EcmpVizError
from ecmp_viz.geometry.constraints import KINDS
from ecmp_viz.scenario import Scenario
from ecmp_viz.sim.live import LIVE_SCENARIOS, LiveSession, LiveSnapshot
from ecmp_viz.sim.runner import scenario
from ecmp_viz.wbc.qp import Strategies
from server.live_runner import LiveRunner
from server.md import md_text
from server.playback import PlaybackFrame

if TYPE_CHECKING:
    from server.live_process import ProcessLiveRunner

_log = logging.getLogger(__name__)

#: Push panel ranges: peak [N], duration [s].
PEAK_RANGE = (0.0, 600.0)
DURATION_RANGE = (0.05, 1.0)
#: Recordings are written at 100 Hz (every 10th 1 kHz tick), like the demo logs.
RECORD_STRIDE = 10
#: A dead simulation process is restarted at most this often per minute.
MAX_RESTARTS = 3
#: How long the status line says that the process was restarted [s].
NOTICE_S = 20.0


def snapshot_frame(snap: LiveSnapshot) -> PlaybackFrame:
    """A live snapshot as a playback frame (the scene draws both the same way).

    The frame is at the commanded e_z and τ_c; the markers are the commanded,
    ankle and nominal eCMPs; touchdown targets become ``touchdown_*`` markers.
    """
    z = float(snap.e_cmd[2])
    markers = {
        "ecmp_cmd": snap.e_cmd,
        "ecmp_ankle": np.array([snap.e_ankle_xy[0], snap.e_ankle_xy[1], z]),
        "ecmp_nominal": np.array([snap.e_nom[0], snap.e_nom[1], z]),
    }
    for k, xy in snap.touchdown.items():
        markers[f"touchdown_{k}"] = np.array([xy[0], xy[1], 0.0])
    sc = Scenario(frame=snap.frame(), constraints=KINDS, name=snap.scenario, k_nom=snap.k_nom)
    return PlaybackFrame(
        t_s=snap.t_s,
        scenario=sc,
        phase=snap.phase,
        base_position=snap.base_position,
        base_wxyz=snap.base_wxyz,
        joints=snap.joints,
        markers=markers,
        push=snap.push,
    )


class LivePanel:
    """GUI of the live session (every callback goes to :class:`LiveMode`).

    Args:
        gui: the server's GUI API.
        mode: the live mode it drives.
    """

    def __init__(self, gui: viser.GuiApi, mode: LiveMode) -> None:
        self._mode = mode
        self._quiet = False
        with gui.add_folder("Live simulation (MuJoCo)", expand_by_default=False, order=5):
            self.status = gui.add_markdown("Not running.")
            self.scenario = gui.add_dropdown(
                "live scenario", list(LIVE_SCENARIOS), initial_value=LIVE_SCENARIOS[0]
            )
            self.start = gui.add_button("start live session", icon=viser.Icon.PLAYER_PLAY)
            with gui.add_folder("Push"):
                self.direction = gui.add_slider(
                    "direction [deg]", -180.0, 180.0, 5.0, 180.0, hint="0° = +x (forward)"
                )
                self.peak = gui.add_slider("peak [N]", *PEAK_RANGE, 5.0, 150.0)
                self.duration = gui.add_slider("duration [s]", *DURATION_RANGE, 0.01, 0.2)
                self.body = gui.add_dropdown(
                    "push on", ("pelvis", "roller_board"), initial_value="pelvis"
                )
                self.push = gui.add_button("apply push", icon=viser.Icon.ARROW_BIG_RIGHT)
            with gui.add_folder("Strategies"):
                self.ankle = gui.add_checkbox("ankle (always on)", True, disabled=True)
                self.hip = gui.add_checkbox("hip", True)
                self.height = gui.add_checkbox("height", True)
                self.step = gui.add_checkbox(
                    "step",
                    False,
                    hint="stand: a step in place when the ankles saturate (sec. 5.2.2); "
                    "walk-in-place: the touchdown moves (eqs. 75-78); other scenarios do not step",
                )
            self.mu = gui.add_slider("controller μ", 0.02, 1.2, 0.01, 0.4)
            self.controls = gui.add_button_group("session", ("reset", "pause", "stop"))
            self.record = gui.add_button("● record", color="red")
            self.replay = gui.add_button("replay recording", disabled=True)
            self.analyse = gui.add_button("analyse recording", disabled=True)
        self.start.on_click(lambda _: mode.start(self.scenario.value))  # type: ignore[type-var]
        self.scenario.on_update(  # type: ignore[type-var]
            lambda _: self._quiet or (mode.running and mode.start(self.scenario.value))
        )
        self.push.on_click(lambda _: mode.push_from_panel())
        for cb in (self.hip, self.height, self.step):
            cb.on_update(lambda _: self._quiet or mode.set_strategies(self.strategies()))  # type: ignore[func-returns-value, type-var]
        self.mu.on_update(lambda _: self._quiet or mode.set_mu(float(self.mu.value)))  # type: ignore[type-var]
        self.controls.on_click(lambda _: self._control(self.controls.value))
        self.record.on_click(lambda _: mode.toggle_recording())  # type: ignore[type-var]
        self.replay.on_click(lambda _: mode.replay())  # type: ignore[type-var]
        self.analyse.on_click(lambda _: mode.analyse())  # type: ignore[type-var]

    def strategies(self) -> Strategies:
        """The strategy switches of the panel."""
        return Strategies(
            hip=bool(self.hip.value), height=bool(self.height.value), step=bool(self.step.value)
        )

    def _control(self, which: str) -> None:
        m = self._mode
        if which == "reset":
            m.start(self.scenario.value)
        elif which == "pause":
            m.toggle_pause()
        elif which == "stop":
            m.stop(notify=True)

    def show_defaults_of(self, name: str) -> None:
        """Push panel and μ at scenario ``name``'s defaults (no callbacks fire)."""
        cfg = scenario(name)
        self._quiet = True
        try:
            p = cfg.push
            if p is not None:
                self.direction.value = float(((p.direction_deg + 180.0) % 360.0) - 180.0)  # type: ignore[misc]
                self.peak.value = float(min(max(p.peak_N, PEAK_RANGE[0]), PEAK_RANGE[1]))  # type: ignore[misc]
                self.duration.value = float(min(max(p.duration_s, DURATION_RANGE[0]), 1.0))  # type: ignore[misc]
                self.body.value = p.body  # type: ignore[misc]
            else:
                self.body.value = "pelvis"  # type: ignore[misc]
            self.mu.value = float(cfg.mu)  # type: ignore[misc]
            self.scenario.value = name  # type: ignore[misc]
        finally:
            self._quiet = False


class LiveMode:
    """The live session of an app: runner thread, newest snapshot, recordings.

    Args:
        gui: the server's GUI API.
        request_redraw: asks the app's render worker for a redraw.
        enter: called before a session starts (the app leaves playback/explorer).
        play_log: plays a log file (after "replay") in the app.
        play_analysis: plays a log with its analysis directory (after "analyse").
        record_dir: where recordings go (created on first use).
        leave: called when the user stops the session from the panel (back to the explorer).
        process: run the simulation in a child process (its own interpreter lock, so
            it uses a second core); False: in a thread of this process.
    """

    def __init__(
        self,
        gui: viser.GuiApi,
        request_redraw: Callable[[], object],
        enter: Callable[[], None],
        play_log: Callable[[Path], object],
        play_analysis: Callable[[Path, Path], object],
        record_dir: Path,
        leave: Callable[[], object] | None = None,
        process: bool = True,
    ) -> None:
        self.process = process
        self._leave = leave
        self._request = request_redraw
        self._enter = enter
        self._play_log = play_log
        self._play_analysis = play_analysis
        self.record_dir = record_dir
        self.runner: LiveRunner | ProcessLiveRunner | None = None
        self.snapshot: LiveSnapshot | None = None
        self.last_recording: Path | None = None
        self.last_analysis: Path | None = None
        self._lock = threading.Lock()
        self._count = 0
        self._recording = False
        self._status_t = 0.0
        #: A line the status shows until the given monotonic time (e.g. "restarted").
        self._notice: tuple[str, float] | None = None
        self._restarts: list[float] = []
        self.panel = LivePanel(gui, self)

    @property
    def running(self) -> bool:
        """Whether a live session is shown."""
        return self.runner is not None

    # -------------------------------------------------------------- session
    def start(self, name: str) -> LiveSnapshot:
        """(Re)start the live session of scenario ``name`` with the panel's strategies and μ."""
        strategies = self.panel.strategies()
        with self._lock:
            runner = self.runner
        if runner is None:
            self._enter()
            self.panel.show_defaults_of(name)
            self.panel.status.content = f"Starting {md_text(name)} …"
            if self.process:
                from server.live_process import ProcessLiveRunner

                runner = ProcessLiveRunner(
                    name, strategies, on_snapshot=self._on_snapshot, on_exit=self._child_exited
                )
                snap = runner.first_snapshot
            else:
                session = LiveSession(name, strategies)
                runner = LiveRunner(session, on_snapshot=self._on_snapshot)
                snap = session.snapshot
            with self._lock:
                self.runner = runner
        else:
            snap = runner.call("reset", name, strategies)
            self.panel.show_defaults_of(name)
        self._recording = False
        self.panel.record.label = "● record"
        self.panel.start.label = "restart live session"
        self._on_snapshot(snap)
        return snap

    def stop(self, notify: bool = False) -> None:
        """Stop the session (a recording in progress is discarded).

        Args:
            notify: call ``leave`` afterwards (the user pressed "stop").
        """
        with self._lock:
            runner, self.runner = self.runner, None
            self.snapshot = None
        if runner is None:
            return
        runner.stop()
        self.panel.start.label = "start live session"
        self.panel.status.content = "Not running."
        self.panel.record.label = "● record"
        if notify and self._leave is not None:
            self._leave()

    def _child_exited(self, code: int | None) -> None:
        """The simulation process died: restart the scenario and say so (in the reader thread).

        A process that dies :data:`MAX_RESTARTS` times within a minute is not restarted.
        """
        with self._lock:
            if self.runner is None or getattr(self.runner, "alive", True):
                return  # stopped meanwhile, or already replaced by a running one
            dead, self.runner = self.runner, None
            self.snapshot = None
        name = getattr(dead, "name", self.panel.scenario.value)
        with contextlib.suppress(OSError, ValueError, RuntimeError):
            dead.stop()  # close its pipes (the process is gone)
        now = time.monotonic()
        self._restarts = [t for t in self._restarts if now - t < 60.0] + [now]
        why = f"the live simulation process died (exit code {code})"
        _log.warning("%s", why)
        if len(self._restarts) > MAX_RESTARTS:
            self.panel.start.label = "start live session"
            self.panel.status.content = f"Stopped: {why}, {MAX_RESTARTS + 1} times in a minute."
            return
        self.panel.status.content = f"Restarting: {why} …"
        try:
            self.start(name)
        except (RuntimeError, OSError) as exc:
            self.panel.status.content = f"Stopped: {why}; the restart failed: {md_text(exc)}"
            return
        self._notice = (f"⚠ restarted: {why}", time.monotonic() + NOTICE_S)

    def _on_snapshot(self, snap: LiveSnapshot) -> None:
        with self._lock:
            self.snapshot = snap
        self._request()

    def call(self, method: str, *args: object) -> object:
        """Run a :meth:`LiveRunner.call` command (None when not running)."""
        runner = self.runner
        return None if runner is None else runner.call(method, *args)

    # --------------------------------------------------------------- actions
    def push(self, peak_N: float, direction_deg: float, duration_s: float, body: str = "pelvis"):
        """Push the robot now (see :meth:`LiveSession.push`)."""
        self.call("push", peak_N, direction_deg, duration_s, body)

    def push_from_panel(self) -> None:
        """The "apply push" button."""
        p = self.panel
        if not self.running:
            self.start(p.scenario.value)
        self.push(
            float(p.peak.value), float(p.direction.value), float(p.duration.value), p.body.value
        )

    def set_strategies(self, strategies: Strategies) -> None:
        """Switch strategies in the running session."""
        self.call("set_strategies", strategies)

    def set_mu(self, mu: float) -> bool:
        """Change the controller's μ in the running session; False (and said so) if refused."""
        try:
            self.call("set_mu", mu)
        except EcmpVizError as exc:
            self._notice = (f"μ refused: {md_text(exc)}", time.monotonic() + NOTICE_S)
            return False
        return True

    def toggle_pause(self) -> bool:
        """Pause / resume; returns whether it is paused now."""
        r = self.runner
        if r is None:
            return False
        return bool(r.call("set_paused", not r.paused))

    # ------------------------------------------------------------ recording
    def toggle_recording(self) -> Path | None:
        """Start recording, or stop and write the log; returns the log written (if any)."""
        if not self.running:
            return None
        if not self._recording:
            self.call("start_recording")
            self._recording = True
            self.panel.record.label = "■ stop recording"
            return None
        record: Any = self.call("stop_recording")  # the record dict (or None)
        self._recording = False
        self.panel.record.label = "● record"
        if record is None:
            return None
        from ecmp_viz.pipeline.sim_log import write_log  # only when a recording is saved

        self.record_dir.mkdir(parents=True, exist_ok=True)
        self._count += 1
        name = f"live-{record['meta']['scenario']}-{time.strftime('%H%M%S')}-{self._count}.mcap"
        path = self.record_dir / name
        write_log(record, path, stride=RECORD_STRIDE)
        self.last_recording = path
        self.panel.replay.disabled = False
        self.panel.analyse.disabled = False
        self.panel.status.content = (
            f"Recorded **{md_text(name)}** ({len(record['time_ns'])} ticks)."
        )
        return path

    def replay(self) -> object:
        """Play the last recording (stops the live session)."""
        if self.last_recording is None:
            return None
        self.stop()
        return self._play_log(self.last_recording)

    def analyse(self) -> object:
        """Analyse the last recording and play it with its analysis (stops the session)."""
        if self.last_recording is None:
            return None
        from ecmp_viz.pipeline.analyze import analyze_log  # only when asked

        out = self.last_recording.with_suffix("")
        self.panel.status.content = f"Analysing {md_text(self.last_recording.name)} …"
        analyze_log(self.last_recording, out, workers=1)
        self.last_analysis = out / "analysis.mcap"
        self.stop()
        return self._play_analysis(self.last_recording, self.last_analysis)

    # --------------------------------------------------------------- status
    def show_status(self, snap: LiveSnapshot) -> None:
        """The status line (time, real-time factor, phase), at most 4 times a second."""
        now = time.monotonic()
        if now - self._status_t < 0.25:
            return
        self._status_t = now
        r = self.runner
        if r is None:
            return
        st = r.stats
        state = "paused" if r.paused else ("**fell** (reset)" if snap.fallen else "running")
        rec = " · ● recording" if self._recording else ""
        if self._notice is not None and now < self._notice[1]:
            rec += f"  \n{self._notice[0]}"
        self.panel.status.content = (
            f"{md_text(snap.scenario)} · t = **{snap.t_s:.2f} s** · {state} · RTF {st.rtf:.2f}"
            f" (dropped {st.dropped_s:.2f} s) · phase **{md_text(snap.phase)}** · "
            f"{md_text(', '.join(snap.strategies))}{rec}"
        )
