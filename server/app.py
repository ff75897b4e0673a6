"""The ecmp-viz web app: a viser server showing frames, their eCMP sets and what-if sliders.

``ecmp-viz`` (= ``ecmp-viz serve``) calls :func:`serve`, which blocks until
Ctrl-C. Tests and benchmarks use the non-blocking :func:`start` / :class:`App`.

Every browser tab has its own :class:`~server.session.TabSession`. Threads:
viser runs GUI callbacks in its thread pool; they only record the requested
state and call the tab's :meth:`LatestWorker.request`. One worker thread per
tab computes the sets and redraws, so a slider drag never queues up
computations and the scene always ends at the newest value.
"""

from __future__ import annotations

import contextlib
import functools
import io
import logging
import os
import sys
import tempfile
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Sequence
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import viser

from ecmp_viz.geometry.sets import FrameSets
from ecmp_viz.scenario import Scenario
from server.analysis_source import load_any
from server.bridge import ClientBridge
from server.export import ScreenshotQueue
from server.files import PublishedFiles
from server.guard import AccessPolicy, exposure_warning, guarded_viser_server
from server.live_shared import SharedLive
from server.playback import SetsCache
from server.playback_gui import PlaybackPanel
from server.records import Rendered, bundled_scenarios
from server.session import TabSession, TabState
from server.stance import Stance
from server.teaching import LESSONS, lesson_scenarios
from server.timeline import install_timeline_commands
from server.video import compose_snapshot

_log = logging.getLogger(__name__)

#: The bundled demo logs (``python -m ecmp_viz.pipeline.demo``); the first is shown by default.
DEMO_DIR = Path(__file__).resolve().parent.parent / "assets" / "demo"
DEMO_LOG = DEMO_DIR / "balance-push.mcap"
#: Initial camera: front-right, above, looking at the feet and the CoM [m].
CAMERA_POSITION = (2.0, -2.35, 1.75)
CAMERA_LOOK_AT = (0.0, 0.0, 0.72)
CAMERA_FOV_RAD = 0.75


class App:
    """The viewer: one viser server, one :class:`~server.session.TabSession` per browser tab.

    Each tab has its own explorer scenario, playback, what-if overrides, lesson
    and layers (see :mod:`server.session`); the live MuJoCo simulation is one
    :class:`~server.live_shared.SharedLive` that any tab may watch. Before any
    tab connects (and for scripts, tests and benchmarks), a headless session
    (drawn into a second, unreachable viser server, so no tab ever receives
    it) holds the state; the first tab takes it over, later
    tabs start from that same state. Attributes the app does not have itself
    (``current``, ``panel``, ``select_scenario``, ``wait_idle`` …) are those of
    :attr:`default`: the newest connected tab's session, else the headless one.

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
        self.lesson_names = list(lessons)
        self.scenarios.update(lessons)
        self.robots = robot
        self.files = PublishedFiles()
        self.bridge = ClientBridge()  # keys, plot clicks, zoom, hover (server/bridge.py)
        if verbose:
            self.server = guarded_viser_server(
                host, port, self.access, routes=self.files.route, bridge=self.bridge, verbose=True
            )
        else:  # viser prints its banner whatever `verbose` says; serve() prints one line
            with contextlib.redirect_stdout(io.StringIO()):
                self.server = guarded_viser_server(
                    host,
                    port,
                    self.access,
                    routes=self.files.route,
                    bridge=self.bridge,
                    verbose=False,
                )
        self.bridge.attach(self.server)
        #: Robot poses per explorer scenario (server/stance.py), shared by the tabs.
        self.stances: dict[str, Stance | None] = {}
        self.server.gui.configure_theme(control_width="large", show_logo=False)
        self.server.initial_camera.position = CAMERA_POSITION
        self.server.initial_camera.look_at = CAMERA_LOOK_AT
        self.server.initial_camera.fov = CAMERA_FOV_RAD
        self.cache_lock = threading.Lock()
        self.sets_cache: OrderedDict[tuple[object, ...], FrameSets] = OrderedDict()
        self._cache_refs: dict[int, tuple[SetsCache, int]] = {}
        self.live_shared = SharedLive(self.out_dir / "recordings")
        self.screenshots = ScreenshotQueue(self.out_dir / "screenshots", on_done=self._shot_done)
        self.last_screenshot: Path | None = None
        self.sessions: dict[int, TabSession] = {}
        self._sessions_lock = threading.Condition(threading.RLock())
        self._connecting = 0
        #: Tabs that closed while (or before) their session was being built: it is
        #: closed when done instead of joining ``sessions`` (viser may run a tab's
        #: connect and disconnect callbacks concurrently, in either order).
        self._gone: deque[int] = deque(maxlen=256)
        self._home: TabState | None = None
        self._stopped = False
        # The headless session draws into a server no browser can open (loopback, a
        # random token nobody is told): the tabs of `self.server` never receive it.
        with contextlib.redirect_stdout(io.StringIO()):
            self._backstage = guarded_viser_server(
                "127.0.0.1", 0, AccessPolicy.create("127.0.0.1", (), True), verbose=False
            )
        self._headless: TabSession | None = TabSession(self, self._backstage)
        self._headless.select_scenario(next(iter(self.scenarios)))
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)
        install_timeline_commands(self.bridge, self._playback_panel_of)
        self.bridge.on("hover", self._hover)

    def _tab(self, client_id: int) -> TabSession | None:
        with self._sessions_lock:
            return self.sessions.get(client_id)

    def _playback_panel_of(self, client_id: int) -> PlaybackPanel | None:
        tab = self._tab(client_id)
        return None if tab is None else tab.playback_panel

    def _hover(self, client_id: int, arg: str) -> None:
        tab = self._tab(client_id)
        if tab is not None:
            tab.hover_at(arg)

    # ------------------------------------------------------------- sessions
    @property
    def default(self) -> TabSession:
        """The session API calls go to: the newest tab's, else the headless one."""
        with self._sessions_lock:
            # a tab taking the headless state over: wait for its session
            self._sessions_lock.wait_for(lambda: not self._connecting, timeout=60.0)
            if self.sessions:
                return self.sessions[max(self.sessions)]
            if self._headless is None:  # every tab closed: a headless one again
                self._headless = TabSession(self, self._backstage)
                self._headless.restore(self._home_state())
            return self._headless

    def session_of(self, client_id: int) -> TabSession:
        """The session of the tab ``client_id`` (KeyError: no such tab)."""
        with self._sessions_lock:
            return self.sessions[client_id]

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") or name in _OWN:
            raise AttributeError(name)
        return getattr(self.default, name)

    def _home_state(self) -> TabState:
        return self._home if self._home is not None else TabState(next(iter(self.scenarios)))

    def _connect(self, client: viser.ClientHandle) -> None:
        """A tab connected: give it a session (the first takes the headless one's state)."""
        with self._sessions_lock:
            if self._stopped:
                return
            self._connecting += 1
            head, self._headless = self._headless, None
            if head is not None:
                self._home = head.state()
                head.close(keep_cache=True)
                head.server.gui.reset()
                head.server.scene.reset()
            home = self._home_state()
        try:
            tab = TabSession(self, client, client.client_id)
            try:
                tab.restore(home)
            except Exception:  # noqa: BLE001 - e.g. a log gone: the explorer still works
                _log.exception("cannot restore the state in tab %s", client.client_id)
                tab.select_scenario(next(iter(self.scenarios)))
            with self._sessions_lock:
                gone = self._stopped or client.client_id in self._gone
                if not gone:
                    self.sessions[client.client_id] = tab
            if gone:  # the tab closed meanwhile: its session would outlive it
                tab.close()
                return
        finally:
            with self._sessions_lock:
                self._connecting -= 1
                self._sessions_lock.notify_all()

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._sessions_lock:
            tab = self.sessions.pop(client.client_id, None)
            if tab is None:  # its session is still being built (or not yet begun)
                self._gone.append(client.client_id)
        if tab is not None:
            tab.close()

    # --------------------------------------------------------- shared parts
    def retain_cache(self, cache: SetsCache) -> None:
        """One more playback uses ``cache`` (its prefetch stops when the last lets go)."""
        with self.cache_lock:
            c, n = self._cache_refs.get(id(cache), (cache, 0))
            self._cache_refs[id(cache)] = (c, n + 1)

    def release_cache(self, cache: SetsCache) -> None:
        with self.cache_lock:
            c, n = self._cache_refs.get(id(cache), (cache, 1))
            if n > 1:
                self._cache_refs[id(cache)] = (c, n - 1)
                return
            self._cache_refs.pop(id(cache), None)
        cache.stop()

    def publish(self, path: Path) -> str:
        """Serve ``path`` (and the files beside it) to the browser; its URL path."""
        return self.files.publish(path)

    @property
    def url(self) -> str:
        """http://host:port of the server (with ``/?token=…`` when it needs one)."""
        return self.access.url(self.server.get_host(), self.server.get_port())

    def request_screenshot(self, client: viser.ClientHandle) -> Future[Path] | None:
        """Start saving ``client``'s view as a PNG (the button); None while one is pending.

        The PNG has the tab's legend (and, in playback, its plots) beside the view.

        Returns at once (the render is awaited in a thread of :class:`ScreenshotQueue`).
        """
        tab = self.sessions.get(client.client_id)
        compose = None if tab is None else functools.partial(compose_snapshot, tab)
        fut = self.screenshots.request(client, compose=compose)
        if tab is not None:
            tab.shot_status.content = (
                "Rendering …" if fut is not None else "A screenshot is still being rendered."
            )
        return fut

    def _shot_done(self, client: viser.ClientHandle, path: Path | None, error: str) -> None:
        if path is not None:
            self.last_screenshot = path
        tab = self.sessions.get(client.client_id)
        if tab is not None:
            tab.shot_done(path, error)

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

    def stop(self) -> None:
        """Stop the live session, every tab's threads and the server."""
        with self._sessions_lock:
            self._stopped = True
            tabs = list(self.sessions.values())
            self.sessions.clear()
            head, self._headless = self._headless, None
        self.live_shared.stop()
        self.bridge.stop()
        for t in (*tabs, *([head] if head is not None else [])):
            t.close()
        with self.cache_lock:
            caches = [c for c, _ in self._cache_refs.values()]
            self._cache_refs.clear()
        for c in caches:
            c.stop()
        with contextlib.redirect_stdout(io.StringIO()):  # viser prints "Server stopped"
            self.server.stop()
            self._backstage.stop()


#: Attributes of the App itself (never looked up on the default session).
_OWN = frozenset(
    {
        "sessions",
        "_sessions_lock",
        "_headless",
        "_home",
        "_stopped",
        "_cache_refs",
        "files",
        "_connecting",
        "_gone",
        "_backstage",
        "bridge",
        "stances",
    }
)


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
            assert log is not None  # loaded from it
            if app.panel.log is not None and Path(log).name in app.log_names:
                with app.panel.quiet():
                    app.panel.log.value = Path(log).name  # type: ignore[misc]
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
