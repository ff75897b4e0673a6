"""A single background thread that runs only the latest requested job.

Slider drags send many updates per second; recomputing the sets for each
would queue up. :class:`LatestWorker` keeps one pending job: a new request
replaces an unstarted one, so the scene always converges to the newest value
and never lags behind by more than one computation.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

_log = logging.getLogger(__name__)


class LatestWorker:
    """Run ``job()`` in a daemon thread whenever :meth:`request` is called.

    Requests that arrive while a job is running are coalesced into one run.
    Exceptions of ``job`` are logged and kept in :attr:`last_error`; the
    worker keeps running.

    Args:
        job: the work to do (reads the current state itself).
        name: thread name.
        on_error: called (in the worker thread) with the exception of a failed job,
            e.g. to show it in the browser.
    """

    def __init__(
        self,
        job: Callable[[], None],
        name: str = "ecmp-render",
        on_error: Callable[[BaseException], None] | None = None,
    ) -> None:
        self._job = job
        self._on_error = on_error
        self._cv = threading.Condition()
        self._requested = 0
        self._done = 0
        self._stopped = False
        self.last_error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def request(self) -> int:
        """Ask for a run; returns a ticket for :meth:`wait`."""
        with self._cv:
            self._requested += 1
            self._cv.notify_all()
            return self._requested

    def wait(self, ticket: int | None = None, timeout: float = 10.0) -> bool:
        """Block until the run that covers ``ticket`` (default: the latest) finished."""
        with self._cv:
            target = self._requested if ticket is None else ticket
            return self._cv.wait_for(lambda: self._done >= target or self._stopped, timeout)

    def stop(self) -> None:
        """Stop the thread after the current job."""
        with self._cv:
            self._stopped = True
            self._cv.notify_all()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout=5.0)

    def _run(self) -> None:
        while True:
            with self._cv:
                self._cv.wait_for(lambda: self._requested > self._done or self._stopped)
                if self._stopped:
                    return
                target = self._requested
            try:
                self._job()
            except Exception as exc:  # noqa: BLE001 - a bad frame must not kill the viewer
                self.last_error = exc
                _log.exception("render job failed")
                if self._on_error is not None:
                    try:
                        self._on_error(exc)
                    except Exception:  # noqa: BLE001 - reporting must not kill the worker
                        _log.exception("reporting the failed render failed")
            with self._cv:
                self._done = target
                self._cv.notify_all()
