"""Crafted messages of a connected tab: screenshot floods and a NaN playback speed.

Screenshot requests are bounded per tab and never hold viser's callback threads.

A tab that never answers a render request (a raw websocket client that
registers a camera and then only clicks "save screenshot") gets one pending
render; the other 39 clicks are refused at once and viser's thread pool stays
free for everyone else.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import first_scenario, msg, register, running_app, send_camera, ws_tab

from server.export import ScreenshotQueue


class _FakeClient:
    """A client handle whose browser renders (``delay_s`` later) or never answers."""

    def __init__(self, client_id: int, answer: bool, delay_s: float = 0.0) -> None:
        self.client_id = client_id
        self.camera = type("Cam", (), {"aspect": 1.0})()
        self._answer = answer
        self._delay = delay_s
        self.renders = 0
        self.downloads: list[str] = []

    def get_render(self, height, width, transport_format="png", timeout=None):
        self.renders += 1
        if not self._answer:
            time.sleep(timeout)
            raise TimeoutError("no render")
        time.sleep(self._delay)
        return np.full((height, width, 3), 200, np.uint8)

    def send_file_download(self, name, data, save_immediately=True):
        self.downloads.append(name)


def test_one_pending_render_per_tab_and_others_are_not_blocked(tmp_path):
    done: list[tuple[int, Path | None, str]] = []
    q = ScreenshotQueue(
        tmp_path, on_done=lambda c, p, e: done.append((c.client_id, p, e)), timeout=1.0
    )
    silent, good = _FakeClient(1, answer=False), _FakeClient(2, answer=True, delay_s=0.05)
    t0 = time.monotonic()
    accepted = [q.request(silent) for _ in range(40)]
    assert time.monotonic() - t0 < 0.5  # requests return at once
    assert sum(f is not None for f in accepted) == 1 and silent.renders <= 1
    fut = q.request(good)
    assert fut is not None
    path = fut.result(timeout=5)  # answered while the silent tab is still pending
    assert path.exists() and path.read_bytes().startswith(b"\x89PNG") and good.downloads
    assert q.pending == {1}
    with pytest.raises(RuntimeError, match="TimeoutError"):
        accepted[0].result(timeout=5)
    assert q.pending == frozenset() and silent.renders == 1
    assert sorted((c, p is None, bool(e)) for c, p, e in done) == [
        (1, True, True),
        (2, False, False),
    ]
    assert q.request(silent) is not None  # after the timeout the tab may ask again


def test_pending_renders_are_capped_over_all_tabs(tmp_path):
    q = ScreenshotQueue(tmp_path, timeout=0.5, max_pending=3)
    futs = [q.request(_FakeClient(i, answer=False)) for i in range(10)]
    assert sum(f is not None for f in futs) == 3
    for f in futs[:3]:
        with pytest.raises(RuntimeError):
            f.result(timeout=5)
    assert q.pending == frozenset()


# --------------------------------------------------- a real, silent browser tab
@pytest.fixture(scope="module")
def app(tmp_path_factory):
    out = tmp_path_factory.mktemp("out")
    with running_app(60, scenarios=first_scenario(), robot=False, log_dir=None, out_dir=out) as a:
        yield a


def test_nan_speed_from_a_websocket_never_freezes_playback(app):
    app.play_sweep()
    try:
        with ws_tab(app) as ws:
            register(ws, app)
            # the tab took the sweep over (its own panel and clock)
            t_end = time.monotonic() + 30
            while not app.sessions and time.monotonic() < t_end:
                time.sleep(0.05)
            session = app.session
            assert session is not None and session.clock.playing
            speed = app.playback_panel.speed
            # one at a time: viser may run two callbacks of one slider concurrently
            ws.send(msg("GuiUpdateMessage", uuid=speed._impl.uuid, updates={"value": 0.5}))
            t_end = time.monotonic() + 10
            while session.clock.speed != 0.5 and time.monotonic() < t_end:
                time.sleep(0.02)
            ws.send(msg("GuiUpdateMessage", uuid=speed._impl.uuid, updates={"value": math.nan}))
            # a later message of the same tab: once it is applied, the NaN was too
            marker = app.panel.layers["robot"]
            ws.send(msg("GuiUpdateMessage", uuid=marker._impl.uuid, updates={"value": False}))
            t_end = time.monotonic() + 10
            while marker.value is not False and time.monotonic() < t_end:
                time.sleep(0.02)
            assert marker.value is False
            time.sleep(0.5)  # the callbacks ran
            assert session.clock.speed == 0.5  # the clock kept its speed ...
            assert speed.value == 0.5  # ... and the slider shows it again
            i0, t0 = session.clock.index, time.monotonic()
            while session.clock.index == i0 and time.monotonic() - t0 < 5:
                time.sleep(0.02)
            assert session.clock.index != i0 and math.isfinite(session.clock.t)
    finally:
        app.close_playback()


def test_a_tab_that_never_renders_does_not_block_the_server(app):
    with ws_tab(app) as ws:
        stop = threading.Event()
        # drain the server's messages (never answering the render requests)
        drain = threading.Thread(
            target=lambda: _drain(ws, stop), name="drain", daemon=True
        )  # fmt: skip
        drain.start()
        register(ws, app)
        (cid,) = app.server.get_clients()
        uuid = app.shot_button._impl.uuid
        for _ in range(40):
            ws.send(msg("GuiUpdateMessage", uuid=uuid, updates={"value": True}))
        t_end = time.monotonic() + 10
        while app.screenshots.pending != {cid} and time.monotonic() < t_end:
            time.sleep(0.02)
        assert app.screenshots.pending == {cid}
        time.sleep(0.5)  # every click has reached its callback by now
        # viser's callback pool answers at once (before: 32 threads waited 30 s each)
        t0 = time.monotonic()
        app.server._thread_executor.submit(lambda: None).result(timeout=5)
        assert time.monotonic() - t0 < 1.0
        assert "still being rendered" in app.shot_status.content
        stop.set()
    with contextlib.suppress(Exception):
        drain.join(timeout=5)


def _drain(ws, stop: threading.Event) -> None:
    while not stop.is_set():
        try:
            ws.recv(timeout=0.2)
        except TimeoutError:
            continue
        except Exception:  # noqa: BLE001 - the connection closed
            return


def test_tabs_that_close_at_once_leave_no_session(app):
    """A tab closing while its session is still being built leaves no session behind.

    Before: the disconnect found no session to remove, then the connect callback added
    one; that zombie became the newest tab's session, the one the API calls reach.
    """
    for delay in (0.0, 0.01, 0.03, 0.05, 0.1, 0.2, 0.4):
        with ws_tab(app) as ws:
            send_camera(ws)
            time.sleep(delay)  # the connect callback is under way when the tab goes
    t_end = time.monotonic() + 60
    while (app.sessions or app.server.get_clients()) and time.monotonic() < t_end:
        time.sleep(0.05)
    time.sleep(1.0)  # a connect callback still running would add its session now
    assert app.sessions == {} and not app.server.get_clients()
    assert app.default is app._headless  # the API's calls go to the headless session again
