"""One browser tab's viewer: its explorer scenario, playback, what-if overrides, lesson and layers.

:class:`TabSession` draws into one client's GUI and scene (``client.gui``,
``client.scene``), so two tabs never change each other: each has its own
panels, playback clock, overrides, render worker and playback driver. The
app (:class:`server.app.App`) creates one per connected tab, and a headless
one for API use before any tab connects (the first tab takes its state
over). What is shared lives in the app: the scenarios, the explorer's LRU
sets cache, the screenshot queue and the live simulation
(:class:`~server.live_shared.SharedLive`).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import viser

from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.sets import FrameSets
from ecmp_viz.scenario import Scenario
from server.analysis_source import load_any
from server.autopsy_view import CauseView
from server.camera import CameraPresets, View, oblique
from server.cones_view import CONE_LAYERS, ConesView
from server.live_gui import LiveMode
from server.log_robot import LogRobot, build_log_robot
from server.md import md_text
from server.mjcf_robot import MjcfRobotView
from server.panels import NO_LOG, ExplorerPanel
from server.playback import PlaybackFrame, sweep_frames
from server.playback_gui import (
    PlaybackDriver,
    PlaybackPanel,
    PlaybackSession,
    TraceView,
    frame_label,
)
from server.props import PropsView, sim_world
from server.readout import HoverReadout
from server.records import Rendered, describe
from server.render import LIVE_SOURCE, RenderMixin
from server.robot import TORO_URDF, RobotView
from server.robot_models import ModelChoice, choose_model
from server.scene import FrameView, add_floor
from server.sources import LoadedLog
from server.stance import scenario_stance
from server.teaching import TeachingPanel
from server.video_gui import LessonVideoControls, VideoControls
from server.volume_view import VolumeView
from server.whatif import Overrides
from server.worker import LatestWorker

if TYPE_CHECKING:
    from collections import OrderedDict

    from server.app import App

_log = logging.getLogger(__name__)


@dataclass
class TabState:
    """What a new tab takes over from the session it replaces (see :meth:`TabSession.state`).

    Attributes:
        name: explorer scenario.
        overrides: what-if values.
        playback: the loaded playback (shared frames and sets cache; a new clock).
        index, playing: the playback's frame and whether it plays.
        layers: layer visibilities.
        lesson: the lesson shown (None: none).
    """

    name: str
    overrides: Overrides = field(default_factory=Overrides)
    playback: PlaybackSession | None = None
    index: int = 0
    playing: bool = False
    layers: dict[str, bool] = field(default_factory=dict)
    lesson: int | None = None


class TabSession(RenderMixin):
    """The viewer of one browser tab (or the headless one); see the module docstring.

    Args:
        app: the app (shared scenarios, caches, live session, output folder).
        target: the client (a tab) or the server (headless) whose GUI and scene it uses.
        client_id: the tab's id (None: headless).
    """

    def __init__(
        self,
        app: App,
        target: viser.ViserServer | viser.ClientHandle,
        client_id: int | None = None,
    ) -> None:
        self.app = app
        self.client_id = client_id
        self.server = target  # RenderMixin: atomic(); robots: .scene
        self.gui = target.gui
        self.scenarios = app.scenarios
        self.lessons = app.lessons
        self._lesson_names = app.lesson_names
        self.log_dir = app.log_dir
        self.log_names = app.log_names
        self.closed = False
        scene = target.scene
        scene.set_up_direction("+z")
        # Shadows of the robot and the markers would darken the sets on the floor.
        scene.configure_default_lights(cast_shadow=False)
        add_floor(scene)
        self.view = FrameView(scene)
        self.traces = TraceView(scene)
        self.volume = VolumeView(scene)
        self.cones = ConesView(scene)
        self.autopsy_view = CauseView(scene)
        self.props = PropsView(scene)  # the bar, the roller board (server/props.py)
        self._lesson_base = {ls.scene_name(i): ls.base for i, ls in enumerate(self.lessons)}
        #: The tab's client (None: headless): its camera takes the presets.
        self.client = target if isinstance(target, viser.ClientHandle) else None
        self.robot: RobotView | MjcfRobotView | None = None
        self._toro: RobotView | None = None
        self._robots = app.robots
        self._robot_visible = True
        self._log_robots: dict[tuple[object, ...], LogRobot] = {}
        self.log_robot: LogRobot | None = None
        if app.robots and TORO_URDF.exists():
            try:
                self._toro = self.robot = RobotView(target)
            except Exception:  # noqa: BLE001 - the viewer works without the robot
                _log.exception("cannot load %s; continuing without the robot", TORO_URDF)
        self._lock: threading.Lock = app.cache_lock
        self._cache: OrderedDict[tuple[object, ...], FrameSets] = app.sets_cache
        self._state_lock = threading.Lock()
        self._name = next(iter(self.scenarios))
        self._overrides = Overrides()
        self._session: PlaybackSession | None = None
        self.playback_panel: PlaybackPanel | None = None
        self._version = 0
        self.current: Rendered | None = None
        self.error: str | None = None
        self.panel = ExplorerPanel(
            self.gui,
            list(self.scenarios),
            on_scenario=self.select_scenario,
            on_overrides=self.set_overrides,
            on_reset=self.reset_overrides,
            on_layer=self.set_layer,
            on_sweep=lambda: self.play_sweep(),
            log_names=self.log_names,
            on_log=self.open_log,
        )
        self._worker = LatestWorker(self._render, on_error=self._render_failed)
        self._driver = PlaybackDriver(lambda: self._session, self._worker.request)
        self.live = LiveMode(
            self.gui,
            self._worker.request,
            enter=self._enter_live,
            play_log=self.play_file,
            play_analysis=self.play_file,
            record_dir=app.out_dir / "recordings",
            leave=lambda: self.select_scenario(self._name),
            shared=app.live_shared,
            publish=app.publish,
        )
        self._live_sets: tuple[float, Overrides, FrameSets, int] | None = None
        self.teaching = TeachingPanel(self.gui, self.lessons, on_show=self.show_lesson)
        self.cameras = CameraPresets(self.gui, self._shown, self._lesson_view)
        self.hover = HoverReadout(scene, self.panel.legend.show_readout)
        with self.gui.add_folder("Export", expand_by_default=False, order=90):
            self.shot_button = self.gui.add_button("save screenshot (PNG)", icon=viser.Icon.CAMERA)
            self.shot_status = self.gui.add_markdown("")
            self.lesson_video = LessonVideoControls(self.gui, self)
        self.video: VideoControls | None = None
        self.shot_button.on_click(lambda ev: ev.client and app.request_screenshot(ev.client))  # type: ignore[type-var]

    # ------------------------------------------------------------- state
    @property
    def scenario(self) -> Scenario:
        """The explorer's scenario (before overrides)."""
        return self.scenarios[self._name]

    @property
    def session(self) -> PlaybackSession | None:
        """The loaded playback, or None in explorer mode."""
        return self._session

    def state(self) -> TabState:
        """This tab's state, for a tab that takes it over."""
        s = self._session
        return TabState(
            name=self._name,
            overrides=self._overrides,
            playback=s,
            index=0 if s is None else s.clock.index,
            playing=bool(s is not None and s.clock.playing),
            layers={k: bool(cb.value) for k, cb in self.panel.layers.items()},
            lesson=self.teaching.index,
        )

    def restore(self, st: TabState) -> None:
        """Show ``st`` (a playback is shown with its frames and sets cache, on a new clock)."""
        for layer, on in st.layers.items():
            if self.panel.layers[layer].value != on:
                self.set_layer(layer, on)
        if st.playback is not None:
            pb = st.playback
            session = self.load_playback(
                pb.frames, pb.name, prefetch=False, log=pb.log, cache=pb.cache
            )
            session.clock.seek_index(st.index)
            session.clock.playing = st.playing
        else:
            self.select_scenario(st.name)
        if st.overrides.active:
            self.set_overrides(st.overrides)
        self.request_redraw()

    # ------------------------------------------------------------- control
    def select_scenario(self, name: str) -> int:
        """Explorer mode: show a scenario with its own values (overrides reset)."""
        if name not in self.scenarios:
            raise KeyError(f"unknown scenario {name!r}; valid: {', '.join(self.scenarios)}")
        self.live.stop()
        self.close_playback(redraw=False)
        with self._state_lock:
            self._name = name
            self._overrides = Overrides()
        s = self.scenarios[name]
        with self.panel.quiet():
            self.panel.scenario.value = name  # type: ignore[misc]
        self.panel.show_frame_values(s.frame)
        self.panel.show_source(None)
        self.panel.description.content = describe(s)
        self._pose_for_scenario(name, s)
        return self._worker.request()

    def _pose_for_scenario(self, name: str, s: Scenario) -> None:
        """Robot on the scenario's contacts (server/stance.py); the bar and the board."""
        self.props.show(s.frame, self._lesson_base.get(name, name))
        if self.robot is None:
            return
        stances = self.app.stances
        if name not in stances:
            stances[name] = scenario_stance(s.frame)
        st = stances[name]
        if st is not None and isinstance(self.robot, RobotView):
            self.robot.pose(st.base_position, st.base_wxyz, st.joints)
            return
        if not isinstance(self.robot, RobotView):  # only our TORO-like robot is posed here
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
        """The view of the lesson on screen (None when this tab shows no lesson)."""
        i = self.teaching.index
        cur = self.current
        if i is None or cur is None or cur.name != self._lesson_names[i]:
            return None
        cam = self.lessons[i].camera
        return View(*cam) if cam is not None else oblique(cur.frame, cur.sets)

    def hover_at(self, arg: str) -> None:
        """The page's pointer over the canvas → the read-out of the sets under it."""
        cur = self.current
        self.hover.hover(
            None if self.client is None else self.client.camera,
            arg,
            None if cur is None else cur.sets,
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
        cache: object = None,
    ) -> PlaybackSession:
        """Playback mode: play a frame sequence (sets cached per frame index).

        Args:
            frames: the sequence (times non-decreasing).
            name: shown in the panel title.
            prefetch: compute the sets of every frame in a background thread.
            log: the log the frames come from: its own robot is drawn, and its
                unusable frames are listed (None: a sweep; the TORO model).
            cache: the :class:`~server.playback.SetsCache` of another tab's playback
                of the same frames (None: a new one).
        """
        self.live.stop()
        self.close_playback(redraw=False)
        session = PlaybackSession.create(name, frames, log, cache=cache)  # type: ignore[arg-type]
        self.app.retain_cache(session.cache)
        with self._state_lock:
            self._overrides = Overrides()
        self.log_robot = self._robot_for(log)
        # a simulated log's bar / board (its scenario tag); a sweep: none
        self.props.show_log(sim_world(log.scenario if log else None), frames[0].scenario.frame)
        self.playback_panel = PlaybackPanel(
            self.gui,
            session,
            self._worker.request,
            on_close=self.close_playback,
            robot=self.log_robot,
            on_clear_overrides=self.reset_overrides,
        )
        with self.playback_panel.folder:
            self.video = VideoControls(self.gui, self, session)
        self.traces.draw(session.overview)
        self.panel.show_frame_values(session.frames[0].scenario.frame)
        self.panel.show_source(f"playback: {name}")
        if prefetch:
            session.cache.prefetch()
            derived = getattr(session.frames, "start_derived", None)
            if derived is not None:  # a long log: its overview and margins fill in
                derived()
        with self._state_lock:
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
                self.panel.log.value = name  # type: ignore[misc]
        return session

    def play_file(self, path: Path, analysis: Path | None = None) -> PlaybackSession:
        """Play a log, an analysis file (with its log) or a log with its analysis next to it."""
        loaded = load_any(path, analysis)
        return self.load_playback(loaded.frames, name=loaded.name, log=loaded)

    def _enter_live(self) -> None:
        """Leave playback for the live session (overrides reset)."""
        self.close_playback(redraw=False)
        self.props.clear()
        with self._state_lock:
            self._overrides = Overrides()
            self._live_sets = None
        self.panel.show_frame_values(self.scenario.frame)  # forget moved sliders
        self.panel.show_source(LIVE_SOURCE)

    def show_lesson(self, i: int) -> int:
        """Teaching mode: show lesson ``i``'s scene with its slider values and layers."""
        lesson = self.lessons[i]
        self.select_scenario(self._lesson_names[i])
        for layer, on in lesson.layers.items():
            self.set_layer(layer, on)
        if lesson.overrides.active:
            ticket = self.set_overrides(lesson.overrides)
        else:
            ticket = self.request_redraw()
        if self.client is not None:  # the lesson's view, once its scene is drawn
            self.wait_idle(ticket, timeout=5.0)
            self.cameras.show(self.client, "lesson")
        return ticket

    def play_sweep(self) -> PlaybackSession:
        """Play the explorer scenario with e_z swept from 0.3 m to -0.5 m (fig. 10)."""
        s = self.scenario
        session = self.load_playback(sweep_frames(s), name=f"{self._name} e_z sweep")
        session.clock.playing = True
        return session

    def close_playback(self, redraw: bool = True) -> None:
        """Back to explorer mode."""
        with self._state_lock:
            session, self._session = self._session, None
        if session is None:
            return
        session.clock.playing = False
        self.app.release_cache(session.cache)
        if self.playback_panel is not None:
            self.playback_panel.remove()
            self.playback_panel = None
        self.traces.clear()
        self.log_robot = None
        self._show_robot(self._toro)
        if self.panel.log is not None:
            with self.panel.quiet():
                self.panel.log.value = NO_LOG  # type: ignore[misc]
        if redraw:
            self.select_scenario(self._name)

    def set_overrides(self, overrides: Overrides) -> int:
        """Override e_z / τ_c / μ of the shown frame and recompute every set.

        The sliders follow (without firing their callbacks again).
        """
        with self._state_lock:
            self._overrides = overrides
        self.panel.show_overrides(overrides)
        return self._worker.request()

    def reset_overrides(self) -> int:
        """Back to the scenario's (or the logged / live frame's) own values."""
        session = self._session
        snap = self.live.snapshot
        if self.live.running and snap is not None:
            with self._state_lock:
                self._overrides = Overrides()
            self.panel.show_frame_values(snap.frame())
            return self._worker.request()
        if session is None:
            return self.select_scenario(self._name)
        with self._state_lock:
            self._overrides = Overrides()
        self.panel.show_frame_values(session.frames[session.clock.index].scenario.frame)
        return self._worker.request()

    def set_layer(self, layer: str, visible: bool) -> None:
        """Show or hide one layer of the scene ("robot" and "volume" included)."""
        cb = self.panel.layers.get(layer)
        if cb is not None:
            cb.value = visible  # type: ignore[misc]  # no-op when the call came from the checkbox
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

    def _render_failed(self, exc: BaseException) -> None:
        """Show a failed redraw in the browser, with the frame it was for."""
        s = self._session
        where = "" if s is None else f" at {frame_label(s.clock.index, len(s.clock))}"
        self.error = f"{type(exc).__name__}: {exc}"
        cur = self.current
        shown = (
            f"the scene still shows {frame_label(cur.index, len(s.clock))}"
            if s is not None and cur is not None and cur.index is not None
            else "the scene shows the last frame drawn"
        )
        msg = f"⚠ **drawing failed{where}**: {md_text(self.error)}; {shown}"
        panel = self.playback_panel
        if panel is not None and panel.session is s:
            panel.show_error(s.clock.index, msg)
        self.panel.numbers.content = msg

    def close(self, keep_cache: bool = False) -> None:
        """Stop this tab's threads (its GUI goes with the tab; headless: see App)."""
        if self.closed:
            return
        self.closed = True
        self.live.stop()
        self.app.live_shared.detach(self.live)
        with self._state_lock:
            session, self._session = self._session, None
        if session is not None:
            session.clock.playing = False
            if not keep_cache:
                self.app.release_cache(session.cache)
        self._driver.stop()
        self._worker.stop()

    # -------------------------------------------------------------- helpers
    def shot_done(self, path: Path | None, error: str) -> None:
        """The screenshot of this tab was saved (or failed)."""
        if path is None:
            self.shot_status.content = f"Screenshot failed: {md_text(error)}"
            return
        self.shot_status.content = f"Saved {md_text(path)} (and sent as a download)."
