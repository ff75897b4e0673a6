"""Runs a live session (:mod:`ecmp_viz.sim.live`) in a background thread at wall-clock speed.

:class:`LiveRunner` paces the session to the wall clock without locking to
it: when behind it simulates a longer chunk to catch up (at most
:data:`~ecmp_viz.sim.live.MAX_CHUNK_S` per chunk); when more than
:data:`~ecmp_viz.sim.live.MAX_LAG_S` behind it drops the missed wall time
(counted in :attr:`LiveStats.dropped_s`) instead of spiralling. After every
chunk the snapshot goes to a callback (≤ :data:`~ecmp_viz.sim.live.SNAPSHOT_HZ`
per second: the runner waits until the wall clock is a snapshot period, 1/30 s
of simulated time, ahead and simulates it in one chunk; so the session is up to
one period behind the wall clock, never ahead). User actions are
commands by name (:data:`COMMANDS`) drained between chunks, so only the
runner thread touches the simulation; :mod:`server.live_process` sends the
same commands to a runner in a child process.

No viser here (the child process imports this module).
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

from ecmp_viz.sim.live import MAX_CHUNK_S, MAX_LAG_S, SNAPSHOT_HZ, LiveSession, LiveSnapshot

#: Commands of :meth:`LiveRunner.call`.
COMMANDS = (
    "push",
    "set_strategies",
    "set_mu",
    "start_recording",
    "stop_recording",
    "reset",
    "set_paused",
    "stats",
)


@dataclass
class LiveStats:
    """Pacing statistics of a :class:`LiveRunner` since its (re)start.

    Attributes:
        sim_s: simulated seconds.
        wall_s: wall seconds while running (not paused).
        busy_s: wall seconds spent simulating.
        cpu_s: CPU seconds of the runner thread spent simulating (robust to other
            processes' load: ``sim_s / cpu_s`` is the real-time factor one free core gives).
        dropped_s: wall seconds dropped because the simulation fell behind.
        chunks: chunks simulated.
        snapshots: snapshots delivered to the callback.
    """

    sim_s: float = 0.0
    wall_s: float = 0.0
    busy_s: float = 0.0
    cpu_s: float = 0.0
    dropped_s: float = 0.0
    chunks: int = 0
    snapshots: int = 0

    @property
    def rtf(self) -> float:
        """Real-time factor: simulated over wall time (1.0 when keeping up)."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else 0.0

    @property
    def capacity(self) -> float:
        """Simulated over busy time: how much faster than real time it could run."""
        return self.sim_s / self.busy_s if self.busy_s > 0 else 0.0

    @property
    def cpu_rtf(self) -> float:
        """Simulated over CPU time: the real-time factor on an otherwise idle core."""
        return self.sim_s / self.cpu_s if self.cpu_s > 0 else 0.0


class LiveRunner:
    """Steps a :class:`LiveSession` in a daemon thread at wall-clock speed.

    Every user action goes through :meth:`call` (a queue the thread drains
    between chunks, commands by name with plain-data arguments), so the
    session is only touched by its thread.

    Args:
        session: the session to step (swap it with :meth:`replace_session`).
        on_snapshot: called in the runner thread with each new snapshot (≤ 30 Hz).
        speed: simulated seconds per wall second.
    """

    def __init__(
        self,
        session: LiveSession,
        on_snapshot: Callable[[LiveSnapshot], None] | None = None,
        speed: float = 1.0,
    ) -> None:
        self.session = session
        self._on_snapshot = on_snapshot
        self.speed = float(speed)
        self.paused = False
        self.stats = LiveStats()
        self.last_error: BaseException | None = None
        self._commands: queue.Queue[tuple[str, tuple[object, ...], queue.Queue]] = queue.Queue()
        self._stop = threading.Event()
        self._wake = threading.Event()  # set by a command or stop: end the wait for the clock
        self._reset_clock = True
        self._command_s = 0.0
        self._thread = threading.Thread(target=self._run, name="ecmp-live", daemon=True)
        self._thread.start()

    def call(self, method: str, *args: object, wait: bool = True, timeout: float = 60.0):
        """Run a command in the runner thread between chunks; its result if ``wait``.

        Args:
            method: one of :data:`COMMANDS`: a :class:`LiveSession` method, ``"reset"``
                (args of :class:`LiveSession`: a new session replaces the old one;
                returns its first snapshot) or ``"set_paused"``.
            args: its arguments (plain data: the same calls go to a child process in
                ``server.live_process``).

        Raises:
            KeyError: unknown command.
            TimeoutError: the thread did not get to it in ``timeout`` seconds.
            Exception: whatever the command raised (when waiting).
        """
        if method not in COMMANDS:
            raise KeyError(f"unknown live command {method!r}; valid: {', '.join(COMMANDS)}")
        box: queue.Queue = queue.Queue(maxsize=1)
        self._commands.put((method, args, box))
        self._wake.set()
        if not wait:
            return None
        try:
            ok, value = box.get(timeout=timeout)
        except queue.Empty:
            raise TimeoutError("the live session did not answer") from None
        if not ok:
            raise value
        return value

    def replace_session(self, session: LiveSession) -> None:
        """Swap the session (in the runner thread: use ``call("reset", ...)`` from others)."""
        self.session = session
        self.stats = LiveStats()
        self._reset_clock = True

    def set_paused(self, paused: bool) -> None:
        """Pause or resume stepping (the wall clock restarts on resume)."""
        self.paused = bool(paused)
        self._reset_clock = True

    def stop(self) -> None:
        """Stop the thread."""
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=10.0)

    @property
    def alive(self) -> bool:
        """Whether the thread is running."""
        return self._thread.is_alive()

    def _drain(self) -> None:
        while True:
            try:
                method, args, box = self._commands.get_nowait()
            except queue.Empty:
                return
            t0 = time.monotonic()
            try:
                box.put((True, self._dispatch(method, args)))
            except Exception as exc:  # noqa: BLE001 - handed back to the caller
                box.put((False, exc))
            self._publish()
            # the command's time (a rebuild, a reset) is not lag: the clock skips it, and
            # the lag built up before it is kept (a reset or pause restarts the clock)
            self._command_s += time.monotonic() - t0

    def _dispatch(self, method: str, args: tuple) -> object:
        if method == "reset":
            self.replace_session(LiveSession(*args))
            return self.session.snapshot
        if method == "set_paused":
            self.set_paused(*args)  # type: ignore[arg-type]
            return self.paused
        if method == "stats":
            return replace(self.stats)
        return getattr(self.session, method)(*args)

    def _publish(self) -> None:
        if self._on_snapshot is None:
            return
        self.stats.snapshots += 1
        try:
            self._on_snapshot(self.session.snapshot)
        except Exception as exc:  # noqa: BLE001 - drawing must not stop the physics
            self.last_error = exc

    def _run(self) -> None:
        wall0 = sim0 = 0.0
        last = time.monotonic()
        while not self._stop.is_set():
            self._wake.clear()
            self._drain()
            s = self.session
            now = time.monotonic()
            if self._command_s:
                wall0 += self._command_s
                last += self._command_s
                self._command_s = 0.0
            if self._reset_clock:
                wall0, sim0, last = now, s.t, now
                self._reset_clock = False
            if self.paused or s.fallen:
                self._wake.wait(1.0 / SNAPSHOT_HZ)
                last = time.monotonic()
                wall0, sim0 = last, s.t
                continue
            self.stats.wall_s += now - last
            last = now
            lag = sim0 + (now - wall0) * self.speed - s.t
            if lag > MAX_LAG_S:  # drop: the missed wall time is not simulated
                self.stats.dropped_s += (lag - MAX_CHUNK_S) / self.speed
                wall0 += (lag - MAX_CHUNK_S) / self.speed
                lag = MAX_CHUNK_S
            # one chunk per snapshot period: waking for every tick of lag would run 1-tick
            # chunks whose fixed cost (record, snapshot, pickling; ~0.5 ms) doubles the tick's
            # and sends hundreds of snapshots per second
            period = max(s.timestep, min(MAX_CHUNK_S, 1.0 / SNAPSHOT_HZ * self.speed))
            if lag < period:
                self._wake.wait(min(1.0 / SNAPSHOT_HZ, (period - lag) / self.speed + 1e-4))
                continue
            chunk = min(lag, period)
            t0, c0, before = time.monotonic(), time.thread_time(), s.t
            try:
                s.advance(chunk)
            except Exception as exc:  # noqa: BLE001 - keep the thread, show the error
                self.last_error = exc
                s.fallen = True
            self.stats.busy_s += time.monotonic() - t0
            self.stats.cpu_s += time.thread_time() - c0
            self.stats.sim_s += s.t - before
            self.stats.chunks += 1
            self._publish()
