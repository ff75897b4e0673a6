"""The live session's runner in a child process (same interface as ``LiveRunner``).

The simulation is CPU-bound Python; in the server's process it shares the
interpreter lock with viser and the render worker, so with a browser connected
it cannot use a second core. :class:`ProcessLiveRunner` runs a
:class:`~server.live_runner.LiveRunner` in a child process instead
(``python -m server.live_process R W``, two inherited pipe descriptors; not
``multiprocessing`` spawning, which would re-run the parent's main script)
and forwards commands (by name, plain-data arguments) and snapshots (≤ 30 Hz)
as tagged JSON (:mod:`server.ipc`; no pickle on the pipes). The child exits
when told to, or when the pipe closes (the server died).

Errors come back typed (every ``EcmpVizError``; anything else is sent as a
RuntimeError with its words). The reader thread logs and skips a message it
cannot decode; when the child dies, waiting calls fail at once and
``on_exit`` tells the owner (:class:`~server.live_gui.LiveMode` restarts it).

No viser here: the child imports only ``server.live_runner`` and ``ecmp_viz.sim``.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import os
import queue
import subprocess
import sys
import threading
from collections.abc import Callable
from multiprocessing.connection import Connection
from pathlib import Path

from ecmp_viz.sim.live import LiveSession, LiveSnapshot
from ecmp_viz.wbc.qp import Strategies
from server import ipc
from server.live_runner import LiveRunner, LiveStats

_log = logging.getLogger(__name__)
_START_TIMEOUT_S = 120.0
#: The child's scheduling niceness increment: the simulation must keep wall-clock
#: time, a browser can drop frames (Chromium raises its own GPU process to nice -8;
#: on 2 cores with headless Chromium: RTF 0.95-0.98 at nice 0 / -5, 1.00 at -10).
#: Negative values need root or CAP_SYS_NICE; without them the child runs at
#: normal priority. ``ECMP_VIZ_LIVE_NICE`` overrides.
LIVE_NICE = -10


def _raise_priority() -> int | None:
    """Apply :data:`LIVE_NICE` (or ``$ECMP_VIZ_LIVE_NICE``) to this process; its niceness."""
    try:
        inc = int(os.environ.get("ECMP_VIZ_LIVE_NICE", LIVE_NICE))
    except ValueError:
        inc = LIVE_NICE
    try:
        return os.nice(inc)
    except (OSError, AttributeError):  # not permitted / not POSIX: normal priority
        return None


def _portable(exc: BaseException) -> BaseException:
    """``exc`` if it survives the pipe (:mod:`server.ipc`), else a RuntimeError with its words."""
    try:
        ipc.decode(ipc.encode(exc))
    except Exception:  # noqa: BLE001 - any failure to round-trip: send words instead
        return RuntimeError(f"{type(exc).__name__}: {exc}")
    return exc


def _child(inbox: Connection, conn: Connection) -> None:
    """Child process: run a LiveRunner, answer commands, send snapshots."""
    name, strategies, speed = ipc.recv(inbox)
    _raise_priority()
    lock = threading.Lock()
    holder: dict[str, LiveRunner] = {}

    def send(msg: tuple) -> None:
        with lock:
            ipc.send(conn, msg)

    def on_snapshot(snap: LiveSnapshot) -> None:
        r = holder.get("runner")
        stats = LiveStats() if r is None else r.stats
        send(("snap", snap, stats, False if r is None else r.paused))

    try:
        session = LiveSession(name, strategies)
    except Exception as exc:  # noqa: BLE001 - reported to the parent
        send(("failed", _portable(exc)))
        return
    send(("ready", session.snapshot))
    runner = LiveRunner(session, on_snapshot=on_snapshot, speed=speed)
    holder["runner"] = runner
    try:
        while True:
            try:
                msg = ipc.recv(inbox)
            except (EOFError, OSError):
                break
            except ipc.MessageError as exc:  # only the server writes here: log, go on
                print(f"live child: skipped a message ({exc})", file=sys.stderr)
                continue
            if msg[0] == "stop":
                break
            _kind, ident, method, args = msg
            try:
                value = runner.call(method, *args)
                ipc.encode(value)  # a result the pipe cannot carry is an error of the call
                send(("result", ident, True, value))
            except Exception as exc:  # noqa: BLE001 - handed back to the caller
                send(("result", ident, False, _portable(exc)))
    finally:
        runner.stop()


class ProcessLiveRunner:
    """A live session in a child process, driven like :class:`LiveRunner`.

    Args:
        name: scenario.
        strategies: enabled strategies.
        on_snapshot: called (in a reader thread of this process) with each snapshot.
        speed: simulated seconds per wall second.
        on_exit: called (in the reader thread) with the child's exit code when it
            died without being told to stop.

    Raises:
        RuntimeError: the child could not build the session (its error in the message).
    """

    def __init__(
        self,
        name: str,
        strategies: Strategies,
        on_snapshot: Callable[[LiveSnapshot], None] | None = None,
        speed: float = 1.0,
        on_exit: Callable[[int | None], None] | None = None,
    ) -> None:
        self.name = name
        self._on_exit = on_exit
        self._stopping = False
        self._dead = False
        to_r, to_w = os.pipe()
        from_r, from_w = os.pipe()
        root = str(Path(__file__).resolve().parent.parent)
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH", "")) if p)
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "server.live_process", str(to_r), str(from_w)],
            pass_fds=(to_r, from_w),
            env=env,
            cwd=root,
        )
        os.close(to_r)
        os.close(from_w)
        self._out = Connection(to_w, readable=False)
        self._conn = Connection(from_r, writable=False)
        ipc.send(self._out, (name, strategies, float(speed)))
        self._on_snapshot = on_snapshot
        self._send_lock = threading.Lock()
        self._pending: dict[int, queue.Queue] = {}
        self._ids = itertools.count()
        self.stats = LiveStats()
        self.paused = False
        self.last_error: BaseException | None = None
        if not self._conn.poll(_START_TIMEOUT_S):
            self.stop()
            raise RuntimeError("the live simulation process did not start")
        msg = ipc.recv(self._conn)
        if msg[0] != "ready":
            self.stop()
            raise RuntimeError(f"the live simulation could not start: {msg[1]}")
        self.first_snapshot: LiveSnapshot = msg[1]
        self._reader = threading.Thread(target=self._read, name="ecmp-live-reader", daemon=True)
        self._reader.start()

    @property
    def alive(self) -> bool:
        """Whether the child process runs."""
        return self._proc.poll() is None

    def call(self, method: str, *args: object, wait: bool = True, timeout: float = 60.0):
        """Run a :meth:`LiveRunner.call` command in the child; its result if ``wait``."""
        if self._dead:
            raise RuntimeError("the live simulation process has exited")
        ident = next(self._ids)
        box: queue.Queue = queue.Queue(maxsize=1)
        self._pending[ident] = box
        try:
            with self._send_lock:
                ipc.send(self._out, ("call", ident, method, args))
        except (OSError, ValueError):
            self._pending.pop(ident, None)
            raise RuntimeError("the live simulation process has exited") from None
        if not wait:
            return None
        try:
            ok, value = box.get(timeout=timeout)
        except queue.Empty:
            raise TimeoutError("the live simulation process did not answer") from None
        finally:
            self._pending.pop(ident, None)
        if not ok:
            raise value if isinstance(value, BaseException) else RuntimeError(str(value))
        if method == "set_paused":
            self.paused = bool(value)
        elif method == "reset" and args:
            self.name = str(args[0])
        return value

    def _read(self) -> None:
        """Reader thread: one bad message is logged and skipped; it ends with the child."""
        while True:
            try:
                msg = ipc.recv(self._conn)
            except (EOFError, OSError):
                break
            except Exception as exc:  # noqa: BLE001 - a message that cannot be decoded
                self._bad_message(exc)
                continue
            try:
                self._handle(msg)
            except Exception as exc:  # noqa: BLE001 - a malformed message or a failed draw
                self._bad_message(exc)
        self._child_exited()

    def _bad_message(self, exc: BaseException) -> None:
        self.last_error = exc
        _log.warning("live simulation: skipped a message (%s: %s)", type(exc).__name__, exc)

    def _handle(self, msg: tuple) -> None:
        if msg[0] == "snap":
            _k, snap, stats, paused = msg
            self.stats, self.paused = stats, bool(paused)
            if self._on_snapshot is not None:
                self._on_snapshot(snap)
        elif msg[0] == "result":
            _k, ident, ok, value = msg
            box = self._pending.get(ident)
            if box is not None:
                box.put((bool(ok), value))
        else:
            raise ValueError(f"unknown message kind {msg[0]!r}")

    def _child_exited(self) -> None:
        """The pipe closed: fail the calls waiting for an answer; report an unasked exit."""
        self._dead = True
        for box in list(self._pending.values()):
            with contextlib.suppress(queue.Full):
                box.put_nowait((False, RuntimeError("the live simulation process exited")))
        if self._stopping or self._on_exit is None:
            return
        try:
            code = self._proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            code = None
        self._on_exit(code)

    def stop(self) -> None:
        """Stop the child (terminated if it does not exit within 5 s)."""
        self._stopping = True
        try:
            with self._send_lock:
                ipc.send(self._out, ("stop",))
        except (OSError, ValueError):
            pass
        try:
            self._proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self._proc.terminate()
            self._proc.wait(timeout=5.0)
        self._out.close()
        self._conn.close()


def main(argv: list[str] | None = None) -> int:
    """Child entry point: ``python -m server.live_process READ_FD WRITE_FD``."""
    args = sys.argv[1:] if argv is None else argv
    inbox = Connection(int(args[0]), writable=False)
    out = Connection(int(args[1]), readable=False)
    _child(inbox, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
