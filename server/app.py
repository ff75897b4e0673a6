"""The ecmp-viz web app: a viser server showing frames, their eCMP sets and what-if sliders.

``ecmp-viz`` (= ``ecmp-viz serve``) calls :func:`serve`, which blocks until
Ctrl-C. Tests and benchmarks use the non-blocking :func:`start` / :class:`App`.

Threads: viser runs GUI callbacks in its thread pool; they only record the
requested state and call :meth:`LatestWorker.request`. One worker thread
computes the sets and redraws, so a slider drag never queues up
computations and the scene always ends at the newest value.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import sys
import tempfile
import threading
import time
from collections import OrderedDict
from collections.abc import Sequence
from concurrent.futures import Future
from pathlib import Path

import numpy as np
import viser

from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.sets import FrameSets
from ecmp_viz.scenario import Scenario
from server.analysis_source import load_any
from server.autopsy_view import CauseView
from server.bridge import ClientBridge
from server.camera import CameraPresets, View, oblique
from server.cones_view import CONE_LAYERS, ConesView
from server.export import ScreenshotQueue
from server.guard import AccessPolicy, exposure_warning, guarded_viser_server
from server.live_gui import LiveMode
from server.log_robot import LogRobot, build_log_robot
from server.md import md_text
from server.mjcf_robot import MjcfRobotView
from server.panels import NO_LOG, ExplorerPanel
from server.playback import PlaybackFrame, sweep_frames
from server.playback_gui import PlaybackDriver, PlaybackPanel, PlaybackSession, TraceView
from server.props import PropsView
from server.readout import HoverReadout
from server.records import Rendered, bundled_scenarios, describe
from server.render import RenderMixin
from server.robot import TORO_URDF, RobotView
from server.robot_models import ModelChoice, choose_model
from server.scene import FrameView
from server.sources import LoadedLog
from server.stance import Stance, scenario_stance
from server.teaching import LESSONS, TeachingPanel, lesson_scenarios
from server.timeline import install_timeline_commands
from server.volume_view import VolumeView
from server.whatif import (
    Overrides,
)
from server.worker import LatestWorker

_log = logging.getLogger(__name__)

#: The bundled demo logs (``python -m loaders.demo``); the first is shown by default.
DEMO_DIR = Path(__file__).resolve().parent.parent / "assets" / "demo"
DEMO_LOG = DEMO_DIR / "balance-push.mcap"
#: Initial camera: front-right, above, looking at the feet and the CoM [m].
CAMERA_POSITION = (2.0, -2.35, 1.75)
CAMERA_LOOK_AT = (0.0, 0.0, 0.72)
CAMERA_FOV_RAD = 0.75


class App(RenderMixin):
    """The viewer: scene, explorer and playback panels and a render worker on one viser server.

    Two modes: the *explorer* shows one scenario of the dropdown; a *playback*
    (:meth:`load_playback`) plays a frame sequence. The what-if sliders work in
    both, overriding the shown frame's values.

    Args:
        host: interface to bind (127.0.0.1 by default: never all interfaces
            unless asked).
        port: TCP port (pick a free one).
        scenarios: scenarios for the explorer dropdown (default: the bundled ones).
        robot: show the TORO-like URDF when ``assets/toro/toro.urdf`` exists.
        log_dir: directory whose ``*.mcap`` files the "log" dropdown offers (only
            those names: the browser cannot open arbitrary paths); None: none.
        verbose: let viser log its own messages.
        out_dir: where live recordings and screenshots are saved (default: a
            per-process folder in the system temp directory).
        allow_origins: further origins whose pages may open the websocket
            (``scheme://host[:port]``; the page's own origin always may).
        token: the access token every request must carry: "auto" (a random
            one iff ``host`` is not loopback), True / False, or the token
            (see :mod:`server.guard`).
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 8080,
        scenarios: dict[str, Scenario] | None = None,
        robot: bool = True,
        log_dir: Path | None = DEMO_DIR,
        verbose: bool = False,
        out_dir: Path | None = None,
        allow_origins: Sequence[str] = (),
        token: str | bool = "auto",
    ) -> None:
        self.access = AccessPolicy.create(host, tuple(allow_origins), token)
        self.log_dir = log_dir
        self.out_dir = (
            Path(out_dir)
            if out_dir is not None
            else Path(tempfile.gettempdir()) / f"ecmp-viz-{os.getpid()}"
        )
        self.log_names = (
            sorted(p.name for p in log_dir.glob("*.mcap"))
            if log_dir is not None and log_dir.is_dir()
            else []
        )
        self.scenarios = dict(scenarios) if scenarios is not None else bundled_scenarios()
        if not self.scenarios:
            raise ValueError("no scenarios to show")
        lessons = lesson_scenarios(self.scenarios)
        self.lessons = [ls for i, ls in enumerate(LESSONS) if ls.scene_name(i) in lessons]
        self._lesson_names = list(lessons)
        self._lesson_base = {ls.scene_name(i): ls.base for i, ls in enumerate(LESSONS)}
        self._stances: dict[str, Stance | None] = {}
        self.scenarios.update(lessons)
        self.bridge = ClientBridge()  # keys, plot clicks, zoom from the page (server/bridge.py)
        if verbose:
            self.server = guarded_viser_server(
                host, port, self.access, bridge=self.bridge, verbose=True
            )
        else:  # viser prints its banner whatever `verbose` says; serve() prints one line
            with contextlib.redirect_stdout(io.StringIO()):
                self.server = guarded_viser_server(
                    host, port, self.access, bridge=self.bridge, verbose=False
                )
        self.bridge.attach(self.server)
        self.server.gui.configure_theme(control_width="large", show_logo=False)
        scene = self.server.scene
        scene.set_up_direction("+z")
        # Shadows of the robot and the markers would darken the sets on the floor.
        scene.configure_default_lights(cast_shadow=False)
        scene.add_grid(
            "/floor",
            width=4.0,
            height=4.0,
            cell_size=0.1,
            section_size=0.5,
            cell_color=(215, 215, 215),
            section_color=(160, 160, 160),
        )
        self.server.initial_camera.position = CAMERA_POSITION
        self.server.initial_camera.look_at = CAMERA_LOOK_AT
        self.server.initial_camera.fov = CAMERA_FOV_RAD
        self.view = FrameView(scene)
        self.traces = TraceView(scene)
        self.volume = VolumeView(scene)
        self.cones = ConesView(scene)
        self.autopsy_view = CauseView(scene)
        self.props = PropsView(scene)
        self.robot: RobotView | MjcfRobotView | None = None
        self._toro: RobotView | None = None
        self._robots = robot
        self._robot_visible = True
        self._log_robots: dict[tuple[object, ...], LogRobot] = {}
        self.log_robot: LogRobot | None = None
        if robot and TORO_URDF.exists():
            try:
                self._toro = self.robot = RobotView(self.server)
            except Exception:  # noqa: BLE001 - the viewer works without the robot
                _log.exception("cannot load %s; continuing without the robot", TORO_URDF)
        self._lock = threading.Lock()
        self._name = next(iter(self.scenarios))
        self._overrides = Overrides()
        self._session: PlaybackSession | None = None
        self.playback_panel: PlaybackPanel | None = None
        self._cache: OrderedDict[tuple[object, ...], FrameSets] = OrderedDict()
        self._version = 0
        self.current: Rendered | None = None
        self.panel = ExplorerPanel(
            self.server.gui,
            list(self.scenarios),
            on_scenario=self.select_scenario,
            on_overrides=self.set_overrides,
            on_reset=self.reset_overrides,
            on_layer=self.set_layer,
            on_sweep=lambda: self.play_sweep(),
            log_names=self.log_names,
            on_log=self.open_log,
        )
        self._worker = LatestWorker(self._render)
        self._driver = PlaybackDriver(lambda: self._session, self._worker.request)
        self.live = LiveMode(
            self.server.gui,
            self._worker.request,
            enter=self._enter_live,
            play_log=self.play_file,
            play_analysis=self.play_file,
            record_dir=self.out_dir / "recordings",
            leave=lambda: self.select_scenario(self._name),
        )
        self._live_sets: tuple[float, Overrides, FrameSets, int] | None = None
        self.teaching = TeachingPanel(self.server.gui, self.lessons, on_show=self.show_lesson)
        self.cameras = CameraPresets(self.server.gui, self._shown, self._lesson_view)
        with self.server.gui.add_folder("Export", expand_by_default=False, order=90):
            self.shot_button = self.server.gui.add_button(
                "save screenshot (PNG)", icon=viser.Icon.CAMERA
            )
            self.shot_status = self.server.gui.add_markdown("")
        self.screenshots = ScreenshotQueue(self.out_dir / "screenshots", on_done=self._shot_done)
        self.shot_button.on_click(lambda ev: ev.client and self.request_screenshot(ev.client))
        self.last_screenshot: Path | None = None
        install_timeline_commands(self.bridge, lambda _cid: self.playback_panel)
        self.hover = HoverReadout(scene, self.panel.legend.show_readout)
        self.bridge.on("hover", self._hover)
        self.select_scenario(self._name)

    # ------------------------------------------------------------- control
    @property
    def url(self) -> str:
        """http://host:port of the server (with ``/?token=…`` when it needs one)."""
        return self.access.url(self.server.get_host(), self.server.get_port())

    @property
    def scenario(self) -> Scenario:
        """The explorer's scenario (before overrides)."""
        return self.scenarios[self._name]

    @property
    def session(self) -> PlaybackSession | None:
        """The loaded playback, or None in explorer mode."""
        return self._session

    def select_scenario(self, name: str) -> int:
        """Explorer mode: show a scenario with its own values (overrides reset)."""
        if name not in self.scenarios:
            raise KeyError(f"unknown scenario {name!r}; valid: {', '.join(self.scenarios)}")
        self.live.stop()
        self.close_playback(redraw=False)
        with self._lock:
            self._name = name
            self._overrides = Overrides()
        s = self.scenarios[name]
        with self.panel.quiet():
            self.panel.scenario.value = name
        self.panel.show_frame_values(s.frame)
        self.panel.description.content = describe(s)
        self._pose_for_scenario(name, s)
        return self._worker.request()

    def _pose_for_scenario(self, name: str, s: Scenario) -> None:
        """Robot on the scenario's contacts (server/stance.py); the bar and the board."""
        self.props.show(s.frame, self._lesson_base.get(name, name))
        if self.robot is None:
            return
        if name not in self._stances:
            self._stances[name] = scenario_stance(s.frame)
        st = self._stances[name]
        if st is not None and isinstance(self.robot, RobotView):
            self.robot.pose(st.base_position, st.base_wxyz, st.joints)
            return
        feet = [c for c in s.frame.contacts if c.kind == "surface"]
        if len(feet) == 1 and feet[0].name.startswith(("left", "right")):
            side = "left" if feet[0].name.startswith("left") else "right"
            self.robot.stand_between(feet[0].position[:2], soles=(f"{side}_sole",))
        else:
            mid = np.mean([c.position[:2] for c in feet], axis=0) if feet else s.frame.com[:2]
            self.robot.stand_between(mid)

    def _shown(self) -> tuple[Frame, FrameSets | None] | None:
        cur = self.current
        return None if cur is None else (cur.frame, cur.sets)

    def _lesson_view(self) -> View | None:
        """The view of the lesson on screen (None when the explorer shows no lesson)."""
        i = self.teaching.index
        cur = self.current
        if i is None or cur is None or cur.name != self._lesson_names[i]:
            return None
        cam = self.lessons[i].camera
        return View(*cam) if cam is not None else oblique(cur.frame, cur.sets)

    def _hover(self, client_id: int, arg: str) -> None:
        """The page's pointer over the canvas → the read-out of the sets under it."""
        client = self.server.get_clients().get(client_id)
        cur = self.current
        self.hover.hover(
            None if client is None else client.camera, arg, None if cur is None else cur.sets
        )

    def _show_robot(self, robot: RobotView | MjcfRobotView | None) -> None:
        """Make ``robot`` the drawn one (the others hidden)."""
        for r in (self._toro, *(lr.view for lr in self._log_robots.values())):
            if r is not None and r is not robot:
                r.set_visible(False)
        if robot is not None:
            robot.set_visible(self._robot_visible)
        self.robot = robot

    def _robot_for(self, loaded: LoadedLog | None) -> LogRobot | None:
        """Draw the log's own robot (built once per model); None: the TORO model."""
        choice = choose_model(None if loaded is None else loaded.model)
        if choice.kind == "toro":
            self._show_robot(self._toro)
            return None
        if not self._robots:
            choice = ModelChoice("none", note="robot drawing is off (robot=False)")
        key = (choice.kind, str(choice.path), hash(choice.xml), choice.note)
        lr = self._log_robots.get(key)
        if lr is None:
            root = f"/log_robot_{len(self._log_robots)}"
            lr = self._log_robots[key] = build_log_robot(self.server, choice, root=root)
        self._show_robot(lr.view)
        return lr

    def load_playback(
        self,
        frames: Sequence[PlaybackFrame],
        name: str,
        prefetch: bool = True,
        log: LoadedLog | None = None,
    ) -> PlaybackSession:
        """Playback mode: play a frame sequence (sets cached per frame index).

        Args:
            frames: the sequence (times non-decreasing).
            name: shown in the panel title.
            prefetch: compute the sets of every frame in a background thread.
            log: the log the frames come from: its own robot is drawn, and its
                unusable frames are listed (None: a sweep; the TORO model).
        """
        self.live.stop()
        self.close_playback(redraw=False)
        session = PlaybackSession.create(name, frames, log)
        with self._lock:
            self._overrides = Overrides()
        self.log_robot = self._robot_for(log)
        self.props.clear()
        self.playback_panel = PlaybackPanel(
            self.server.gui,
            session,
            self._worker.request,
            on_close=self.close_playback,
            robot=self.log_robot,
        )
        self.traces.draw(session.frames)
        self.panel.show_frame_values(session.frames[0].scenario.frame)
        if prefetch:
            session.cache.prefetch()
        with self._lock:
            self._session = session
        self._worker.request()
        return session

    def open_log(self, name: str) -> PlaybackSession:
        """Play ``name``, a file of :attr:`log_dir` (other names are refused)."""
        if name not in self.log_names or self.log_dir is None:
            raise KeyError(f"unknown log {name!r}; valid: {', '.join(self.log_names)}")
        session = self.play_file(self.log_dir / name)
        if self.panel.log is not None:
            with self.panel.quiet():
                self.panel.log.value = name
        return session

    def play_file(self, path: Path, analysis: Path | None = None) -> PlaybackSession:
        """Play a log, an analysis file (with its log) or a log with its analysis next to it.

        Args:
            path: a log or ``analysis.mcap`` (see :func:`load_any`).
            analysis: the analysis of ``path`` (default: looked for next to it).
        """
        loaded = load_any(path, analysis)
        return self.load_playback(loaded.frames, name=loaded.name, log=loaded)

    def _enter_live(self) -> None:
        """Leave playback for the live session (overrides reset)."""
        self.close_playback(redraw=False)
        self.props.clear()
        with self._lock:
            self._overrides = Overrides()
            self._live_sets = None
        self.panel.show_frame_values(self.scenario.frame)  # forget moved sliders

    def show_lesson(self, i: int) -> int:
        """Teaching mode: show lesson ``i``'s scene with its slider values and layers."""
        lesson = self.lessons[i]
        self.select_scenario(self._lesson_names[i])
        for layer, on in lesson.layers.items():
            self.set_layer(layer, on)
        ticket = (
            self.set_overrides(lesson.overrides)
            if lesson.overrides.active
            else self.request_redraw()
        )
        self.wait_idle(ticket, timeout=5.0)
        for client in self.server.get_clients().values():  # the lesson's view
            self.cameras.show(client, "lesson")
        return ticket

    def request_screenshot(self, client: viser.ClientHandle) -> Future[Path] | None:
        """Start saving ``client``'s view as a PNG (the button); None while one is pending.

        Returns at once (the render is awaited in a thread of :class:`ScreenshotQueue`).
        """
        fut = self.screenshots.request(client)
        self.shot_status.content = (
            "Rendering …" if fut is not None else "A screenshot is still being rendered."
        )
        return fut

    def _shot_done(self, _client: viser.ClientHandle, path: Path | None, error: str) -> None:
        if path is None:
            self.shot_status.content = f"Screenshot failed: {md_text(error)}"
            return
        self.last_screenshot = path
        self.shot_status.content = f"Saved {md_text(path)} (and sent as a download)."

    def screenshot(self, client: viser.ClientHandle | None = None) -> Path:
        """Save the view of ``client`` (default: the first connected) as a PNG; wait for it.

        Raises:
            RuntimeError: no browser is connected (the browser renders the picture), a
                screenshot of that tab is pending, or the render failed / timed out.
        """
        if client is None:
            clients = self.server.get_clients()
            if not clients:
                raise RuntimeError("no browser connected: the screenshot is rendered by one")
            client = clients[min(clients)]
        fut = self.request_screenshot(client)
        if fut is None:
            raise RuntimeError("a screenshot of this browser tab is still being rendered")
        return fut.result(timeout=self.screenshots.timeout + 30.0)

    def play_sweep(self) -> PlaybackSession:
        """Play the explorer scenario with e_z swept from 0.3 m to -0.5 m (fig. 10)."""
        s = self.scenario
        session = self.load_playback(sweep_frames(s), name=f"{self._name} e_z sweep")
        session.clock.playing = True
        return session

    def close_playback(self, redraw: bool = True) -> None:
        """Back to explorer mode."""
        with self._lock:
            session, self._session = self._session, None
        if session is None:
            return
        session.clock.playing = False
        session.cache.stop()
        if self.playback_panel is not None:
            self.playback_panel.remove()
            self.playback_panel = None
        self.traces.clear()
        self.log_robot = None
        self._show_robot(self._toro)
        if self.panel.log is not None:
            with self.panel.quiet():
                self.panel.log.value = NO_LOG
        if redraw:
            self.select_scenario(self._name)

    def set_overrides(self, overrides: Overrides) -> int:
        """Override e_z / τ_c / μ of the shown frame and recompute every set.

        The sliders follow (without firing their callbacks again).
        """
        with self._lock:
            self._overrides = overrides
        self.panel.show_overrides(overrides)
        return self._worker.request()

    def reset_overrides(self) -> int:
        """Back to the scenario's (or the logged / live frame's) own values."""
        session = self._session
        snap = self.live.snapshot
        if self.live.running and snap is not None:
            with self._lock:
                self._overrides = Overrides()
            self.panel.show_frame_values(snap.frame())
            return self._worker.request()
        if session is None:
            return self.select_scenario(self._name)
        with self._lock:
            self._overrides = Overrides()
        self.panel.show_frame_values(session.frames[session.clock.index].scenario.frame)
        return self._worker.request()

    def set_layer(self, layer: str, visible: bool) -> None:
        """Show or hide one layer of the scene ("robot" and "volume" included)."""
        cb = self.panel.layers.get(layer)
        if cb is not None:
            cb.value = visible  # no-op when the call came from the checkbox itself
        if layer == "robot":
            self._robot_visible = visible
            if self.robot is not None:
                self.robot.set_visible(visible)
            return
        if layer == "volume":
            self.volume.set_visible(visible)
            self._worker.request()
            return
        if layer in CONE_LAYERS:
            self.cones.set_visible(layer.removeprefix("cone_"), visible)
            self._worker.request()
            return
        self.view.set_visible(layer, visible)

    def request_redraw(self) -> int:
        """Ask the worker to redraw the current state; returns a ticket for :meth:`wait_idle`."""
        return self._worker.request()

    def wait_idle(self, ticket: int | None = None, timeout: float = 10.0) -> bool:
        """Block until the redraw for ``ticket`` (default: the latest request) is done."""
        return self._worker.wait(ticket, timeout)

    def stop(self) -> None:
        """Stop the live session, playback, the render worker and the server."""
        self.live.stop()
        self.close_playback(redraw=False)
        self._driver.stop()
        self._worker.stop()
        self.bridge.stop()
        self.server.stop()

    # -------------------------------------------------------------- render


def start(
    host: str = "127.0.0.1",
    port: int = 8080,
    scenarios: dict[str, Scenario] | None = None,
    robot: bool = True,
    log_dir: Path | None = DEMO_DIR,
    verbose: bool = False,
    out_dir: Path | None = None,
    allow_origins: Sequence[str] = (),
    token: str | bool = "auto",
) -> App:
    """Start the viewer without blocking; call ``app.stop()`` when done (see :class:`App`)."""
    return App(
        host=host,
        port=port,
        scenarios=scenarios,
        robot=robot,
        log_dir=log_dir,
        verbose=verbose,
        out_dir=out_dir,
        allow_origins=allow_origins,
        token=token,
    )


def serve(
    log: str | Path | None = None,
    host: str = "127.0.0.1",
    port: int = 8080,
    out_dir: str | Path | None = None,
    allow_origins: Sequence[str] = (),
    token: bool = True,
) -> int:
    """Serve the viewer until Ctrl-C (``ecmp-viz serve``).

    Args:
        log: an MCAP log to play (its directory feeds the "log" dropdown);
            ``None`` plays the bundled demo (``assets/demo``) when it exists, else
            shows the scenario explorer.
        host: interface to bind.
        port: TCP port.
        out_dir: where live recordings and screenshots go (default: a temp folder).
        allow_origins: further origins allowed to open the websocket (``--allow-origin``).
        token: require an access token off loopback (``--no-token``: False).

    Returns:
        0 after Ctrl-C; 2 (one line on stderr) when the log cannot be read.
    """
    try:
        access = AccessPolicy.create(host, tuple(allow_origins), "auto" if token else False)
    except ValueError as exc:
        print(f"ecmp-viz: error: {exc}", file=sys.stderr)
        return 2
    loaded = None
    if log is not None:
        try:
            loaded = load_any(Path(log))
        except Exception as exc:  # noqa: BLE001 - one line on stderr, exit code 2
            msg = " ".join(str(exc).split())
            print(f"ecmp-viz: error: {log}: {msg}", file=sys.stderr)
            return 2
    app: App | None = None
    try:
        log_dir = Path(log).resolve().parent if log is not None else DEMO_DIR
        app = start(
            host=host,
            port=port,
            log_dir=log_dir,
            out_dir=None if out_dir is None else Path(out_dir),
            allow_origins=access.allowed_origins,
            token=access.token or False,
        )
        for line in exposure_warning(host, app.server.get_port(), app.access):
            print(f"ecmp-viz: warning: {line}", file=sys.stderr)
        if loaded is not None:
            app.load_playback(loaded.frames, name=loaded.name, log=loaded)
            if app.panel.log is not None and Path(log).name in app.log_names:
                with app.panel.quiet():
                    app.panel.log.value = Path(log).name
        elif DEMO_LOG.name in app.log_names:
            try:
                app.open_log(DEMO_LOG.name)
            except Exception:  # noqa: BLE001 - the explorer still works
                _log.exception("cannot play the demo log %s", DEMO_LOG)
        print(f"ecmp-viz: serving on {app.url} (Ctrl-C to stop)", flush=True)
        # Short sleeps, not one long one: SIGINT may be delivered to any thread
        # (viser's, the render worker's), and then only wakes the main thread
        # when it next runs Python code, i.e. when its sleep ends.
        while True:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        if app is not None:
            app.stop()
    return 0


__all__: Sequence[str] = ("App", "Rendered", "bundled_scenarios", "serve", "start")
