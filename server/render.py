"""From the app's state to the scene: the render worker's job and the scene/panel update.

:class:`RenderMixin` is the half of :class:`server.session.TabSession` (one
browser tab) that runs in the render worker thread: it reads the mode
(explorer, playback, live) and the what-if overrides, gets the sets (the
LRU cache, the playback's per-frame cache or the analysis, or a fresh
computation at most :data:`LIVE_SETS_HZ` times a second for the live
session) and updates every scene layer inside one ``server.atomic()`` block.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from typing import TYPE_CHECKING

import numpy as np
import viser

from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.sets import FrameSets, compute_sets
from ecmp_viz.scenario import Scenario
from server import colors
from server.autopsy_view import CauseView
from server.cones_view import ConesView
from server.live_gui import LiveMode, snapshot_frame
from server.md import md_text
from server.playback import PlaybackFrame
from server.records import Rendered
from server.scene import FrameView
from server.volume_view import VolumeView
from server.whatif import (
    Overrides,
    apply_overrides,
    nominal_ecmp,
    summarize,
    summary_markdown,
)

if TYPE_CHECKING:
    from ecmp_viz.sim.live import LiveSnapshot
    from server.mjcf_robot import MjcfRobotView
    from server.panels import ExplorerPanel
    from server.playback_gui import PlaybackPanel, PlaybackSession
    from server.props import PropsView
    from server.robot import RobotView

_CACHE_SIZE = 256
#: What the explorer's folder says while the live session is shown.
LIVE_SOURCE = "live session (MuJoCo)"
#: Rate of the set computations of the live session [Hz] (the robot moves at 30 Hz).
LIVE_SETS_HZ = 10.0


class RenderMixin:
    """Render half of the app (see the module docstring); the app sets these attributes."""

    server: viser.ViserServer | viser.ClientHandle
    scenarios: dict[str, Scenario]
    view: FrameView
    volume: VolumeView
    cones: ConesView
    autopsy_view: CauseView
    robot: RobotView | MjcfRobotView | None
    props: PropsView
    panel: ExplorerPanel
    playback_panel: PlaybackPanel | None
    live: LiveMode
    current: Rendered | None
    _lock: threading.Lock
    _state_lock: threading.Lock
    _name: str
    _overrides: Overrides
    _session: PlaybackSession | None
    _cache: OrderedDict[tuple[object, ...], FrameSets]
    _live_sets: tuple[float, Overrides, FrameSets, int] | None
    _version: int

    def sets_for(
        self, key: object, scenario: Scenario, overrides: Overrides
    ) -> tuple[Frame, FrameSets, float]:
        """The (overridden) frame and its sets, from the LRU cache when computed before."""
        frame = apply_overrides(scenario.frame, overrides)
        k = (key, overrides)
        with self._lock:
            sets = self._cache.get(k)
            if sets is not None:
                self._cache.move_to_end(k)
                return frame, sets, 0.0
        t0 = time.perf_counter()
        sets = compute_sets(frame, constraints=scenario.constraints)
        dt = time.perf_counter() - t0
        with self._lock:
            self._cache[k] = sets
            while len(self._cache) > _CACHE_SIZE:
                self._cache.popitem(last=False)
        return frame, sets, dt

    def _render(self) -> None:
        with self._state_lock:
            name, overrides, session = self._name, self._overrides, self._session
        snap = self.live.snapshot
        if snap is not None and self.live.running:
            self._render_live(snap, overrides)
            return
        if session is None:
            self.panel.show_source(None)  # e.g. the live session ended in another tab
            scenario = self.scenarios[name]
            frame, sets, compute_s = self.sets_for(name, scenario, overrides)
            self.draw(name, scenario, frame, sets, overrides, compute_s, key=(name, overrides))
            return
        i = session.clock.index
        pf = session.frames[i]
        if overrides.active:
            frame, sets, compute_s = self.sets_for((id(session), i), pf.scenario, overrides)
        else:
            frame = pf.scenario.frame
            sets, compute_s = session.cache.get(i)
        self.panel.show_frame_values(pf.scenario.frame, keep_overrides=True)
        key = (id(session), i, overrides)
        self.draw(session.name, pf.scenario, frame, sets, overrides, compute_s, pf, i, key)
        panel = self.playback_panel
        if panel is not None and panel.session is session:
            try:
                panel.show(i)
                panel.show_overrides(overrides.describe())
            except RuntimeError:  # the panel was removed meanwhile (playback closed)
                pass

    def _render_live(self, snap: LiveSnapshot, overrides: Overrides) -> None:
        """Draw a live snapshot; its sets are recomputed at most LIVE_SETS_HZ times a second."""
        pf = snapshot_frame(snap)
        frame = apply_overrides(pf.scenario.frame, overrides)
        now = time.monotonic()
        cached = self._live_sets
        compute_s = 0.0
        failed: str | None = None
        if (
            cached is None
            or cached[1] != overrides
            or now - cached[0] >= 1.0 / LIVE_SETS_HZ
            or snap.fallen
        ):
            t0 = time.perf_counter()
            try:
                sets = compute_sets(frame, constraints=pf.scenario.constraints)
            except Exception as exc:  # noqa: BLE001 - e.g. no contact after a fall: keep the last
                failed = f"{type(exc).__name__}: {exc}"
                if cached is None:  # none yet in this live session: say so, draw nothing
                    self.live.show_status(snap)
                    self.panel.show_source(LIVE_SOURCE)
                    self._say_no_live_sets(snap, failed, "none computed yet in this session")
                    return
                sets = cached[2]
            compute_s = time.perf_counter() - t0
            cached = (now, overrides, sets, (cached[3] + 1) if cached else 0)
            self._live_sets = cached
        self.live.show_status(snap)
        self.panel.show_source(LIVE_SOURCE)
        if compute_s > 0.0:  # the sliders follow the commanded e_z / τ_c (at the sets' rate)
            self.panel.show_frame_values(pf.scenario.frame, keep_overrides=True)
        self.draw(
            f"live: {snap.scenario}",
            pf.scenario,
            frame,
            cached[2],
            overrides,
            compute_s,
            pf,
            key=("live", cached[3], overrides),
            numbers=compute_s > 0.0 and failed is None,
        )
        if failed is not None:  # say so: the numbers of the last sets would not be this frame's
            self._say_no_live_sets(snap, failed, "the scene shows the last sets computed")

    def _say_no_live_sets(self, snap: LiveSnapshot, failed: str, shown: str) -> None:
        fell = "the robot fell; " if snap.fallen else ""
        self.panel.numbers.content = (
            f"**live: {md_text(snap.scenario)}** at t = {snap.t_s:.2f} s  \n"
            f"⚠ {fell}no eCMP sets for this frame ({md_text(failed)}); {shown}"
        )

    def draw(
        self,
        name: str,
        scenario: Scenario,
        frame: Frame,
        sets: FrameSets,
        overrides: Overrides,
        compute_s: float = 0.0,
        playback_frame: PlaybackFrame | None = None,
        index: int | None = None,
        key: object = None,
        numbers: bool = True,
    ) -> Rendered:
        """Update the scene and the numbers panel for a frame and its sets.

        ``key`` identifies the frame and overrides for the 3D-volume cache
        (None: not cached); ``numbers=False`` leaves the numbers panel as it is.
        """
        t0 = time.perf_counter()
        summary = summarize(frame, sets, scenario.k_nom)
        e_nom = nominal_ecmp(frame, scenario.k_nom)
        pf = playback_frame
        with self.server.atomic():
            self.view.draw(
                frame,
                sets,
                e_nom,
                markers=None if pf is None else pf.markers,
                push=None if pf is None else pf.push,
            )
            if pf is not None:
                self.props.follow(frame)  # a log's board under the feet
            if self.robot is not None and pf is not None and pf.base_position is not None:
                wxyz = pf.base_wxyz if pf.base_wxyz is not None else np.array([1.0, 0, 0, 0])
                self.robot.pose(pf.base_position, wxyz, pf.joints)
            session = self._session
            if pf is not None and session is not None and index is not None:
                self.autopsy_view.draw(frame, pf.info, pf.t_s, session.cause)
            else:
                self.autopsy_view.clear()
            self.cones.draw(key if key is not None else object(), frame, sets)
            self.volume.draw(
                key if key is not None else object(),
                frame,
                sets.constraints,
                bounded=not sets.unbounded.get("feasible", False),
            )
        if numbers:
            self.panel.numbers.content = summary_markdown(name, frame, summary, colors.SET_LABELS)
        self._version += 1
        r = Rendered(
            name=name,
            frame=frame,
            sets=sets,
            summary=summary,
            overrides=overrides,
            version=self._version,
            compute_s=compute_s,
            draw_s=time.perf_counter() - t0,
            index=index,
        )
        self.current = r
        cams = getattr(self, "cameras", None)  # "follow robot" (server/camera.py)
        if cams is not None:
            cams.on_frame(frame.com)
        return r
