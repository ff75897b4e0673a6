"""The live MuJoCo session in one browser tab: its panel and the glue to the shared runner.

:class:`LivePanel` is the GUI (scenario, push, strategies, μ, reset, pause,
record / replay / analyse, live plots); :class:`LiveMode` is one tab's view of
the app's :class:`~server.live_shared.SharedLive` (one simulation, any number
of tabs watching it). The runner thread calls
:meth:`LiveMode.on_live_snapshot` (≤ 30 Hz), which only asks the tab's render
worker for a redraw, so the physics never waits for the scene. Pause, resume,
a fall, a reset and a stop refresh the status line at once (not only when a
frame arrives: a paused or fallen simulation sends none).

Recordings are written with :func:`ecmp_viz.pipeline.sim_log.write_log` (100 Hz, every
10th tick) into the app's recording directory; "analyse" runs
:func:`ecmp_viz.pipeline.analyze.analyze_log` into ``<recording stem>/`` next to it.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import viser
from viser import uplot

from ecmp_viz.errors import EcmpVizError
from ecmp_viz.geometry.constraints import KINDS
from ecmp_viz.scenario import Scenario
from ecmp_viz.sim.live import LIVE_SCENARIOS, LiveSnapshot
from ecmp_viz.sim.runner import scenario
from ecmp_viz.wbc.qp import Strategies
from server import colors
from server.live_shared import NOTICE_S, SharedLive
from server.md import md_text
from server.playback import PlaybackFrame
from server.playback_gui import PLOT_AXES, PLOT_PADDING

if TYPE_CHECKING:
    from server.live_process import ProcessLiveRunner
    from server.live_runner import LiveRunner

_log = logging.getLogger(__name__)

#: Push panel ranges: peak [N], duration [s].
PEAK_RANGE = (0.0, 600.0)
DURATION_RANGE = (0.05, 1.0)
#: Recordings are written at 100 Hz (every 10th 1 kHz tick), like the demo logs.
RECORD_STRIDE = 10
#: Push panel defaults (a scenario without a push of its own shows these).
PUSH_DEFAULTS = (180.0, 150.0, 0.2)
#: Rate of the live plots [Hz].
PLOT_HZ = 2.0


def snapshot_frame(snap: LiveSnapshot) -> PlaybackFrame:
    """A live snapshot as a playback frame (the scene draws both the same way).

    The frame is at the ankle set's e_z and τ_c (the law's, else the commanded,
    :meth:`LiveSnapshot.ankle_section`); the markers are the commanded eCMP (at its
    own height) and the ankle and nominal eCMPs on that section; touchdown targets
    become ``touchdown_*`` markers.
    """
    z = snap.ankle_section().e_z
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
    """GUI of the live session in one tab (every callback goes to its :class:`LiveMode`).

    Args:
        gui: the tab's GUI API.
        mode: the live mode it drives.
    """

    def __init__(self, gui: viser.GuiApi, mode: LiveMode) -> None:
        self._mode = mode
        self._quiet = False
        with gui.add_folder("Live simulation (MuJoCo)", expand_by_default=False, order=5):
            self.status = gui.add_markdown("Not running.")
            self.message = gui.add_markdown("")
            self.scenario = gui.add_dropdown(
                "live scenario", list(LIVE_SCENARIOS), initial_value=LIVE_SCENARIOS[0]
            )
            self.start = gui.add_button("start live session", icon=viser.Icon.PLAYER_PLAY)
            with gui.add_folder("Push"):
                self.direction = gui.add_slider(
                    "direction [deg]",
                    -180.0,
                    180.0,
                    5.0,
                    PUSH_DEFAULTS[0],
                    hint="0° = +x (forward)",
                )
                self.peak = gui.add_slider("peak [N]", *PEAK_RANGE, 5.0, PUSH_DEFAULTS[1])
                self.duration = gui.add_slider(
                    "duration [s]", *DURATION_RANGE, 0.01, PUSH_DEFAULTS[2]
                )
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
            self.reset = gui.add_button("reset", icon=viser.Icon.REFRESH)
            self.pause = gui.add_button("pause", icon=viser.Icon.PLAYER_PAUSE)
            self.stop = gui.add_button("stop", icon=viser.Icon.PLAYER_STOP, color="gray")
            self.record = gui.add_button("● record", color="red")
            self.replay = gui.add_button("replay recording", disabled=True)
            self.analyse = gui.add_button("analyse recording", disabled=True)
            with gui.add_folder("Live plots (last seconds)", expand_by_default=True):
                self.plots = _add_live_plots(gui)

        def on(action: Callable[[], object]) -> Callable[[object], None]:
            def cb(_: object) -> None:
                if not self._quiet:
                    action()

            return cb

        def change_scenario() -> None:
            if mode.running:
                mode.start(self.scenario.value)

        self.start.on_click(on(lambda: mode.start(self.scenario.value)))
        self.scenario.on_update(on(change_scenario))
        self.push.on_click(on(mode.push_from_panel))
        for box in (self.hip, self.height, self.step):
            box.on_update(on(lambda: mode.set_strategies(self.strategies())))
        self.mu.on_update(on(lambda: mode.set_mu(float(self.mu.value))))
        self.reset.on_click(on(lambda: self._control("reset")))
        self.pause.on_click(on(lambda: self._control("pause")))
        self.stop.on_click(on(lambda: self._control("stop")))
        self.record.on_click(on(mode.toggle_recording))
        self.replay.on_click(on(mode.replay))
        self.analyse.on_click(on(mode.analyse))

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
        """Push panel, strategies and μ at scenario ``name``'s defaults (no callbacks fire)."""
        cfg = scenario(name)
        self._quiet = True
        try:
            p = cfg.push
            if p is not None:
                self.direction.value = float(((p.direction_deg + 180.0) % 360.0) - 180.0)  # type: ignore[misc]
                self.peak.value = float(min(max(p.peak_N, PEAK_RANGE[0]), PEAK_RANGE[1]))  # type: ignore[misc]
                self.duration.value = float(min(max(p.duration_s, DURATION_RANGE[0]), 1.0))  # type: ignore[misc]
                self.body.value = p.body  # type: ignore[misc]
            else:  # not the previous scenario's push
                self.direction.value, self.peak.value, self.duration.value = PUSH_DEFAULTS  # type: ignore[misc]
                self.body.value = "pelvis"  # type: ignore[misc]
            s = cfg.strategies
            self.hip.value, self.height.value, self.step.value = s.hip, s.height, s.step  # type: ignore[misc]
            self.mu.value = float(cfg.mu)  # type: ignore[misc]
            self.scenario.value = name  # type: ignore[misc]
        finally:
            self._quiet = False

    def show_running(self, snap: LiveSnapshot) -> None:
        """Scenario, strategies and μ of the running session (no callbacks fire)."""
        self._quiet = True
        try:
            if self.scenario.value != snap.scenario and snap.scenario in LIVE_SCENARIOS:
                self.scenario.value = snap.scenario  # type: ignore[misc]
            on = set(snap.strategies)
            for name, cb in (("hip", self.hip), ("height", self.height), ("step", self.step)):
                if cb.value != (name in on):
                    cb.value = name in on  # type: ignore[misc]
            if abs(float(self.mu.value) - float(snap.mu)) > 1e-9:
                self.mu.value = float(snap.mu)  # type: ignore[misc]
        finally:
            self._quiet = False


def _add_live_plots(gui: viser.GuiApi) -> list[viser.GuiUplotHandle]:
    """|Δξ|, e_z and τ_c of the last seconds (filled by :meth:`LiveMode.update_plots`)."""
    specs = [
        ("|Δξ| [m] (live)", [("|Δξ|", colors.DCM)]),
        ("e_z commanded [m] (live)", [("e_z", colors.ECMP)]),
        (
            "τ_c commanded [N·m] (live)",
            [("x", colors.RED), ("y", colors.GREEN), ("z", colors.BLUE)],
        ),
    ]
    out = []
    for title, lines in specs:
        z = np.zeros(2)
        data = (np.array([0.0, 1e-3]), *(z for _ in lines))
        series = (
            uplot.Series(label="t [s]"),
            *(uplot.Series(label=lab, stroke=colors.hex_color(c), width=1.5) for lab, c in lines),
        )
        out.append(
            gui.add_uplot(
                data,
                series,
                title=title,
                scales={"x": uplot.Scale(time=False)},
                axes=PLOT_AXES,
                padding=PLOT_PADDING,
                aspect=2.6,
            )
        )
    return out


class LiveMode:
    """One tab's live session: its panel, watching the app's :class:`SharedLive`.

    Args:
        gui: the tab's GUI API.
        request_redraw: asks the tab's render worker for a redraw.
        enter: called before the tab shows the live session (it leaves playback/explorer).
        play_log: plays a log file (after "replay") in the tab.
        play_analysis: plays a log with its analysis directory (after "analyse").
        record_dir: where recordings go (used when ``shared`` is None).
        leave: called when the user stops the session from the panel (back to the explorer).
        process: run the simulation in a child process (used when ``shared`` is None).
        shared: the app's live session (None: one of its own).
        publish: makes a report file reachable from the browser; returns its URL path
            (None: reports are named, not linked).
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
        shared: SharedLive | None = None,
        publish: Callable[[Path], str] | None = None,
    ) -> None:
        self.shared = shared if shared is not None else SharedLive(record_dir, process)
        self._leave = leave
        self._request = request_redraw
        self._enter = enter
        self._play_log = play_log
        self._play_analysis = play_analysis
        self._publish = publish
        #: Whether this tab shows the live session.
        self.watching = False
        self._status_t = 0.0
        self._shown: tuple[object, ...] | None = None
        self._plot_t = 0.0
        self.panel = LivePanel(gui, self)
        self.shared.attach(self)

    # ------------------------------------------------------------ shared state
    @property
    def process(self) -> bool:
        return self.shared.process

    @process.setter
    def process(self, on: bool) -> None:
        self.shared.process = bool(on)

    @property
    def running(self) -> bool:
        """Whether this tab shows a running live session."""
        return self.watching and self.shared.running

    @property
    def runner(self) -> LiveRunner | ProcessLiveRunner | None:
        return self.shared.runner if self.watching else None

    @property
    def snapshot(self) -> LiveSnapshot | None:
        return self.shared.snapshot if self.watching else None

    @property
    def last_recording(self) -> Path | None:
        return self.shared.last_recording

    @property
    def last_analysis(self) -> Path | None:
        return self.shared.last_analysis

    @property
    def _notice(self) -> tuple[str, float] | None:
        return self.shared.notice

    @property
    def _recording(self) -> bool:
        return self.shared.recording

    def detach(self) -> None:
        """The tab closed: stop watching (the simulation stops with its last watcher)."""
        self.watching = False
        self.shared.detach(self)
        if self.shared.watchers == 0:
            self.shared.stop()

    # -------------------------------------------------------------- session
    def start(self, name: str) -> LiveSnapshot:
        """(Re)start the live session of ``name``; a tab joining a running session only watches.

        A new scenario starts with its own push, strategies and μ in the panel; "reset"
        of the running scenario keeps the panel's strategies.
        """
        sh = self.shared
        snap = sh.snapshot
        if not self.watching and sh.running and snap is not None and snap.scenario == name:
            self._enter()
            self.watching = True
            sh.notify_state()
            self._request()
            return snap
        if snap is None or snap.scenario != name or not sh.running:
            self.panel.show_defaults_of(name)
        strategies = self.panel.strategies()
        if not self.watching:
            self._enter()
            self.watching = True
        self.panel.status.content = f"Starting {md_text(name)} …"
        snap = sh.start(name, strategies)
        return snap

    def stop(self, notify: bool = False) -> None:
        """This tab leaves the live session; the simulation stops when no tab watches it.

        Args:
            notify: call ``leave`` afterwards (the user pressed "stop").
        """
        if not self.watching:
            return
        self.watching = False
        if self.shared.watchers == 0:
            self.shared.stop()
        else:
            self.shared.notify_state()
        self.on_live_stopped("Not running.")
        if notify and self._leave is not None:
            self._leave()

    # ------------------------------------------------------ from SharedLive
    def on_live_snapshot(self, snap: LiveSnapshot) -> None:
        self._request()

    def on_live_state(self) -> None:
        """Pause, resume, fall, reset, recording: refresh the status now."""
        snap = self.shared.snapshot
        if self.watching and snap is not None:
            self.panel.show_running(snap)
        self.show_status(snap, force=True)

    def on_live_stopped(self, why: str) -> None:
        was = self.watching
        self.watching = False
        p = self.panel
        p.start.label = "start live session"
        p.record.label = "● record"
        p.pause.label = "pause"
        self.show_status(None, force=True, stopped=why)
        if was:
            self._request()

    def call(self, method: str, *args: object) -> object:
        """Run a runner command (None when this tab does not watch a session)."""
        return self.shared.call(method, *args) if self.running else None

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
            self.shared.notice = (f"μ refused: {md_text(exc)}", time.monotonic() + NOTICE_S)
            self.shared.notify_state()
            return False
        return True

    def toggle_pause(self) -> bool:
        """Pause / resume; returns whether it is paused now."""
        if not self.running:
            return False
        return self.shared.set_paused(not self.shared.paused)

    # ------------------------------------------------------------ recording
    def toggle_recording(self) -> Path | None:
        """Start recording, or stop and write the log; returns the log written (if any)."""
        sh = self.shared
        if not self.running:
            return None
        if not sh.recording:
            self.call("start_recording")
            sh.recording = True  # the last recording's message and path stay shown
            sh.notify_state()
            return None
        record = self.call("stop_recording")
        sh.recording = False
        if not isinstance(record, dict):
            sh.notify_state()
            return None
        from ecmp_viz.pipeline.sim_log import write_log  # only when a recording is saved

        sh.record_dir.mkdir(parents=True, exist_ok=True)
        sh.count += 1
        name = f"live-{record['meta']['scenario']}-{time.strftime('%H%M%S')}-{sh.count}.mcap"
        path = sh.record_dir / name
        write_log(record, path, stride=RECORD_STRIDE)
        sh.last_recording = path
        n = len(record["time_ns"])
        frames = len(range(0, n, RECORD_STRIDE))
        sh.message = (
            f"Recorded **{md_text(name)}**: {frames} frames at 100 Hz "
            f"({n} simulation ticks)  \nsaved as {md_text(path)}"
        )
        sh.notify_state()
        return path

    def replay(self) -> object:
        """Play the last recording in this tab (the tab leaves the live session)."""
        path = self.shared.last_recording
        if path is None:
            return None
        self.stop()
        return self._play_log(path)

    def analyse(self) -> object:
        """Analyse the last recording and play it with its analysis (this tab leaves live)."""
        sh = self.shared
        rec = sh.last_recording
        if rec is None:
            return None
        from ecmp_viz.pipeline.analyze import analyze_log  # only when asked

        out = rec.with_suffix("")
        self.panel.message.content = f"Analysing {md_text(rec.name)} …"
        analyze_log(rec, out, workers=1)
        sh.last_analysis = out / "analysis.mcap"
        report = out / "report.html"
        link = ""
        if report.is_file():
            url = self._publish(report) if self._publish is not None else None
            link = (
                f"  \n[open the report]({url}) ({md_text(report)})"
                if url
                else f"  \nreport: {md_text(report)}"
            )
        sh.message = f"Analysed **{md_text(rec.name)}** into {md_text(out)}{link}"
        self.stop()
        self.show_status(None, force=True)
        return self._play_analysis(rec, sh.last_analysis)

    # --------------------------------------------------------------- status
    def status_text(self, snap: LiveSnapshot | None, stopped: str = "Not running.") -> str:
        """The status line of this tab (markdown, escaped)."""
        sh = self.shared
        r = sh.runner
        if r is None or snap is None:
            return stopped
        n = sh.watchers
        if not self.watching:
            return (
                f"A live session ({md_text(snap.scenario)}) runs, shown in {n} other tab(s): "
                "press *start* with that scenario to watch it."
            )
        st = r.stats
        if sh.fell_at is not None:
            state = f"**FELL at t = {sh.fell_at:.2f} s** (press reset)"
        elif r.paused:
            state = "**paused**"
        else:
            state = "running"
        rec = " · ● recording" if sh.recording else ""
        now = time.monotonic()
        if sh.notice is not None and now < sh.notice[1]:
            rec += f"  \n{sh.notice[0]}"
        shared = f"  \nshared live session: {n} tabs" if n > 1 else ""
        return (
            f"{md_text(snap.scenario)} · t = **{snap.t_s:.2f} s** · {state} · RTF {st.rtf:.2f}"
            f" (dropped {st.dropped_s:.2f} s) · phase **{md_text(snap.phase)}** · "
            f"{md_text(', '.join(snap.strategies))}{rec}{shared}"
        )

    def show_status(
        self, snap: LiveSnapshot | None, force: bool = False, stopped: str = "Not running."
    ) -> None:
        """Status line, buttons and message; at most 4 times a second unless ``force``
        or the state (paused, fell, recording, watchers) changed."""
        sh = self.shared
        state = (self.watching, sh.running, sh.paused, sh.fell_at, sh.recording, sh.watchers)
        now = time.monotonic()
        if not force and state == self._shown and now - self._status_t < 0.25:
            return
        self._status_t, self._shown = now, state
        p = self.panel
        p.status.content = self.status_text(snap, stopped)
        p.message.content = sh.message
        p.pause.label = "resume" if self.running and sh.paused else "pause"
        p.pause.icon = (
            viser.Icon.PLAYER_PLAY if self.running and sh.paused else viser.Icon.PLAYER_PAUSE
        )
        p.record.label = "■ stop recording" if self.running and sh.recording else "● record"
        if self.watching and sh.running:
            p.start.label = "restart live session"
        elif sh.running:
            p.start.label = "watch the running live session"
        else:
            p.start.label = "start live session"
        p.replay.disabled = p.analyse.disabled = sh.last_recording is None
        if self.running and snap is not None:
            self.update_plots()

    def update_plots(self, force: bool = False) -> None:
        """Refill the live plots from the shared history (at :data:`PLOT_HZ`)."""
        now = time.monotonic()
        if not force and now - self._plot_t < 1.0 / PLOT_HZ:
            return
        self._plot_t = now
        h = self.shared.history()
        if len(h.t) < 2:
            return
        cols = [(h.dxi,), (h.e_z,), (h.tau[:, 0], h.tau[:, 1], h.tau[:, 2])]
        for handle, ys in zip(self.panel.plots, cols):
            handle.data = (h.t, *(np.nan_to_num(y, nan=0.0) for y in ys))
