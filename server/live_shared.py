"""The one live MuJoCo simulation of a viewer, shared by the browser tabs that watch it.

:class:`SharedLive` owns the runner (thread or child process), the newest
snapshot, the recording state and a short history of the controller's
signals for the live plots. Each tab's :class:`~server.live_gui.LiveMode`
attaches to it as a *viewer*; a snapshot asks every watching tab for a
redraw and every tab's panel for a status line. The physics never waits for
a tab: :meth:`_on_snapshot` only stores and notifies.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

from ecmp_viz.sim.live import LiveSession, LiveSnapshot
from ecmp_viz.wbc.qp import Strategies
from server.live_runner import LiveRunner

if TYPE_CHECKING:
    from server.live_process import ProcessLiveRunner

_log = logging.getLogger(__name__)

#: A dead simulation process is restarted at most this often per minute.
MAX_RESTARTS = 3
#: How long the status line says that the process was restarted [s].
NOTICE_S = 20.0
#: Seconds of history the live plots show.
HISTORY_S = 8.0


class Viewer(Protocol):
    """What the shared session needs of a tab's live mode."""

    watching: bool

    def on_live_snapshot(self, snap: LiveSnapshot) -> None: ...

    def on_live_state(self) -> None: ...

    def on_live_stopped(self, why: str) -> None: ...


@dataclass
class History:
    """The live plots' signals of the last :data:`HISTORY_S` seconds (copies).

    Attributes:
        t: simulated time [s]; dxi: |ξ − ξ_d| [m]; e_z: commanded e_z [m];
        tau: commanded τ_c (N, 3) [N·m].
    """

    t: np.ndarray
    dxi: np.ndarray
    e_z: np.ndarray
    tau: np.ndarray


class SharedLive:
    """The live session of an app (one at a time, watched by any number of tabs).

    Args:
        record_dir: where recordings go (created on first use).
        process: run the simulation in a child process (its own interpreter lock);
            False: in a thread of this process.
    """

    def __init__(self, record_dir: Path, process: bool = True) -> None:
        self.record_dir = record_dir
        self.process = process
        self.runner: LiveRunner | ProcessLiveRunner | None = None
        self.snapshot: LiveSnapshot | None = None
        self.last_recording: Path | None = None
        self.last_analysis: Path | None = None
        self.recording = False
        #: Simulated time of the fall of the running session [s] (None: standing).
        self.fell_at: float | None = None
        #: A line the status shows until the given monotonic time (e.g. "restarted").
        self.notice: tuple[str, float] | None = None
        #: A message that stays in the status until the next start (e.g. "Recorded …").
        self.message: str = ""
        self.count = 0
        self.viewers: list[Viewer] = []
        self._restarts: list[float] = []
        self._lock = threading.RLock()
        # One start at a time (a "start" click and an "apply push" that starts the
        # session may race): two would each spawn a simulation, one of them orphaned.
        self._start_lock = threading.Lock()
        #: Which runner's snapshots count: bumped by each new runner and by stop, so a
        #: stopped runner's last snapshots (its reader thread) are dropped.
        self._generation = 0
        self._hist: deque[tuple[float, float, float, float, float, float]] = deque()
        self._strategies = Strategies()

    # -------------------------------------------------------------- viewers
    def attach(self, viewer: Viewer) -> None:
        with self._lock:
            if viewer not in self.viewers:
                self.viewers.append(viewer)

    def detach(self, viewer: Viewer) -> None:
        with self._lock:
            if viewer in self.viewers:
                self.viewers.remove(viewer)

    @property
    def watchers(self) -> int:
        """How many tabs show the live session."""
        with self._lock:
            return sum(1 for v in self.viewers if v.watching)

    def _each(self) -> list[Viewer]:
        with self._lock:
            return list(self.viewers)

    def notify_state(self) -> None:
        """Every tab refreshes its status (pause, fall, reset, stop, recording)."""
        for v in self._each():
            try:
                v.on_live_state()
            except Exception:  # noqa: BLE001 - one broken tab must not stop the others
                _log.exception("live status of a tab failed")

    @property
    def running(self) -> bool:
        return self.runner is not None

    @property
    def paused(self) -> bool:
        r = self.runner
        return bool(r is not None and r.paused)

    # -------------------------------------------------------------- session
    def start(self, name: str, strategies: Strategies) -> LiveSnapshot:
        """Start scenario ``name``, or reset the running session to it."""
        with self._start_lock:
            with self._lock:
                runner = self.runner
                self._strategies = strategies  # a restarted process gets them again
            if runner is None:
                with self._lock:
                    self._generation += 1
                    deliver = functools.partial(self._deliver, self._generation)
                if self.process:
                    from server.live_process import ProcessLiveRunner

                    runner = ProcessLiveRunner(
                        name, strategies, on_snapshot=deliver, on_exit=self._child_exited
                    )
                    snap = runner.first_snapshot
                else:
                    session = LiveSession(name, strategies)
                    runner = LiveRunner(session, on_snapshot=deliver)
                    snap = session.snapshot
                with self._lock:
                    self.runner = runner
            else:
                snap = runner.call("reset", name, strategies)
            self.recording = False
            self.fell_at = None
            with self._lock:
                self._hist.clear()
            self._on_snapshot(snap)
        self.notify_state()
        return snap

    def stop(self, why: str = "Not running.") -> None:
        """Stop the simulation (a recording in progress is discarded); every tab leaves it."""
        with self._lock:
            runner, self.runner = self.runner, None
            self._generation += 1
            self.snapshot = None
        if runner is None:
            return
        runner.stop()
        self.recording = False
        self.fell_at = None
        for v in self._each():
            v.on_live_stopped(why)

    def call(self, method: str, *args: object) -> object:
        """Run a runner command (None when not running)."""
        runner = self.runner
        return None if runner is None else runner.call(method, *args)

    def set_paused(self, paused: bool) -> bool:
        """Pause / resume; returns whether it is paused now (every tab's status follows)."""
        r = self.runner
        if r is None:
            return False
        out = bool(r.call("set_paused", bool(paused)))
        self.notify_state()
        return out

    def _child_exited(self, code: int | None) -> None:
        """The simulation process died: restart the scenario and say so (reader thread).

        A process that dies :data:`MAX_RESTARTS` times within a minute is not restarted.
        """
        with self._lock:
            if self.runner is None or getattr(self.runner, "alive", True):
                return  # stopped meanwhile, or already replaced by a running one
            dead, self.runner = self.runner, None
            self._generation += 1
            self.snapshot = None
        name = str(getattr(dead, "name", "stand"))
        strategies = self._strategies
        with contextlib.suppress(OSError, ValueError, RuntimeError):
            dead.stop()  # close its pipes (the process is gone)
        now = time.monotonic()
        self._restarts = [t for t in self._restarts if now - t < 60.0] + [now]
        why = f"the live simulation process died (exit code {code})"
        _log.warning("%s", why)
        if len(self._restarts) > MAX_RESTARTS:
            self._stopped_all(f"Stopped: {why}, {MAX_RESTARTS + 1} times in a minute.")
            return
        try:
            self.start(name, strategies)
        except (RuntimeError, OSError) as exc:
            self._stopped_all(f"Stopped: {why}; the restart failed: {exc}")
            return
        self.notice = (f"⚠ restarted: {why}", time.monotonic() + NOTICE_S)
        self.notify_state()

    def _stopped_all(self, why: str) -> None:
        self.recording = False
        for v in self._each():
            v.on_live_stopped(why)

    def _deliver(self, generation: int, snap: LiveSnapshot) -> None:
        """A runner's snapshot (its thread): see :meth:`_on_snapshot`."""
        self._on_snapshot(snap, generation)

    def _on_snapshot(self, snap: LiveSnapshot, generation: int | None = None) -> None:
        """Keep ``snap`` and tell the watching tabs; dropped when ``generation`` (the
        runner that made it) is no longer the current one."""
        fell_now = False
        with self._lock:
            if generation is not None and generation != self._generation:
                return
            self.snapshot = snap
            if snap.fallen and self.fell_at is None:
                self.fell_at = float(snap.t_s)
                fell_now = True
            dxi = float(np.linalg.norm(np.asarray(snap.dcm) - np.asarray(snap.dcm_desired)))
            tau = np.asarray(snap.tau_c_cmd, dtype=float)
            h = self._hist
            if h and snap.t_s < h[-1][0]:
                h.clear()  # reset: time went back
            h.append(
                (
                    float(snap.t_s),
                    dxi,
                    float(snap.e_cmd[2]),
                    float(tau[0]),
                    float(tau[1]),
                    float(tau[2]),
                )
            )
            while h and h[0][0] < snap.t_s - HISTORY_S:
                h.popleft()
        for v in self._each():
            if v.watching:
                v.on_live_snapshot(snap)
        if fell_now:
            self.notify_state()

    def history(self) -> History:
        """The plots' signals of the last :data:`HISTORY_S` seconds."""
        with self._lock:
            a = np.array(self._hist, dtype=float).reshape(-1, 6)
        return History(t=a[:, 0], dxi=a[:, 1], e_z=a[:, 2], tau=a[:, 3:6])
