"""Faults of the live session: bad μ / push values, bad pipe messages, a dead child process.

Before: ``set_mu(-1)`` changed the config and then failed, the child's
``InvalidContactError`` could not be unpickled in the server, the reader
thread died and the stream stopped for good.
"""

from __future__ import annotations

import math
import os
import queue
import signal
import threading
from multiprocessing import Pipe

import pytest
from helpers import until

from ecmp_viz.errors import InvalidContactError
from ecmp_viz.sim.live import LiveSession
from ecmp_viz.sim.runner import ScenarioConfigError
from server import ipc
from server.live_process import ProcessLiveRunner


@pytest.fixture(scope="module")
def session():
    return LiveSession("stand")


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf, -math.inf, "x", None])
def test_bad_mu_is_refused_before_anything_changes(session, bad):
    cfg, tasks = session.config, session.sim.controller.contact_tasks
    with pytest.raises(InvalidContactError) as e:
        session.set_mu(bad)  # type: ignore[arg-type]
    assert e.value.field == "mu"
    assert session.config is cfg and session.sim.controller.contact_tasks is tasks
    t = session.t
    snap = session.advance(0.02)
    assert snap.t_s > t and not snap.fallen


def test_good_mu_reaches_the_contacts(session):
    session.set_mu(0.55)
    assert session.config.mu == 0.55
    assert {round(t.contact.mu, 9) for t in session.sim.controller.contact_tasks} == {0.55}


@pytest.mark.parametrize(
    "args",
    [(math.nan, 0.0, 0.2), (50.0, math.inf, 0.2), (50.0, 0.0, 0.0), (-5.0, 0.0, 0.2), ("x", 0, 1)],
)
def test_bad_push_is_refused(session, args):
    push = session.config.push
    with pytest.raises(ScenarioConfigError, match="push"):
        session.push(*args)
    assert session.config.push is push


# ------------------------------------------------------------- reader thread
def _bare_runner(conn) -> ProcessLiveRunner:
    """A ProcessLiveRunner reading from ``conn`` (no child process)."""
    r = object.__new__(ProcessLiveRunner)
    r._conn = conn
    r._on_snapshot = None
    r._on_exit = None
    r._pending = {}
    r._stopping = False
    r._dead = False
    r.last_error = None
    r.paused = False
    return r


def test_reader_survives_bad_messages():
    ours, theirs = Pipe()
    r = _bare_runner(ours)
    box: queue.Queue = queue.Queue(maxsize=1)
    r._pending[7] = box
    waiting: queue.Queue = queue.Queue(maxsize=1)
    r._pending[8] = waiting
    reader = threading.Thread(target=r._read, daemon=True)
    reader.start()
    theirs.send_bytes(b"\x80not a message")
    theirs.send_bytes(b'{"__dc__": "os:system", "fields": {}}')  # a class not of ours
    ipc.send(theirs, ("snap", 1))  # wrong arity
    ipc.send(theirs, ("nonsense",))
    ipc.send(theirs, 42)
    ipc.send(theirs, ("result", 7, False, InvalidContactError("left_sole", "mu", "must be >= 0")))
    ok, err = box.get(timeout=5)
    assert not ok and isinstance(err, InvalidContactError) and err.contact == "left_sole"
    assert reader.is_alive() and r.last_error is not None
    theirs.close()  # the child is gone: waiting calls fail at once, the reader ends
    ok, err = waiting.get(timeout=5)
    assert not ok and "exited" in str(err)
    reader.join(timeout=5)
    assert not reader.is_alive() and r._dead
    with pytest.raises(RuntimeError, match="exited"):
        r.call("stats")


# ---------------------------------------------------------- the child process
# gui_server: a bare viser server for the module (tests/conftest.py)


def test_bad_mu_in_the_child_comes_back_typed_and_the_stream_goes_on(gui_server, tmp_path):
    from server.live_gui import LiveMode

    snaps: list[float] = []
    mode = LiveMode(gui_server.gui, lambda: None, lambda: None, print, print, tmp_path)
    mode.start("stand")
    try:
        runner = mode.runner
        assert isinstance(runner, ProcessLiveRunner)
        orig = runner._on_snapshot
        runner._on_snapshot = lambda s: (snaps.append(s.t_s), orig(s))
        with pytest.raises(InvalidContactError) as e:
            runner.call("set_mu", -1.0)
        assert e.value.field == "mu" and "-1" in str(e.value)
        assert mode.set_mu(-1.0) is False  # the GUI's path: refused, said so
        assert mode._notice is not None and "refused" in mode._notice[0]
        n = len(snaps)
        until(lambda: len(snaps) > n + 5, 30, "snapshots after the refused μ")
        assert runner._reader.is_alive()
        assert mode.set_mu(0.6) is True
    finally:
        mode.stop()


def test_a_killed_child_is_restarted_and_the_status_says_so(gui_server, tmp_path):
    from server.live_gui import LiveMode

    mode = LiveMode(gui_server.gui, lambda: None, lambda: None, print, print, tmp_path)
    mode.start("stand")
    try:
        first = mode.runner
        assert isinstance(first, ProcessLiveRunner) and first.alive
        os.kill(first._proc.pid, signal.SIGKILL)
        until(
            lambda: mode.runner is not None and mode.runner is not first and mode.runner.alive,
            120,
            "the restarted simulation process",
        )
        until(lambda: mode.snapshot is not None, 30, "a snapshot of the new process")
        assert mode._notice is not None and "restarted" in mode._notice[0]
        assert "-9" in mode._notice[0]  # killed by SIGKILL
        mode._status_t = 0.0
        mode.show_status(mode.snapshot)
        assert "restarted" in mode.panel.status.content
        assert mode.runner.call("stats") is not None
    finally:
        mode.stop()
