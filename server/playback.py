"""Playback model: a sequence of frames, a clock over their times, a per-frame sets cache.

Pure Python/numpy (no viser): :mod:`server.playback_gui` puts controls on it.
A sequence comes from a log (:func:`server.sources.frames_from_log`), from the
analysis results, or from a sweep of one scenario (:func:`sweep_frames`).
Logged sets (``PlaybackFrame.sets``) are used as they are (completed once when
they carry ``extra["complete"]``: an analysis' per-constraint sets left out above
100 Hz); missing ones are computed once per frame index and cached, so scrubbing
back and forth never recomputes.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ecmp_viz.geometry.sets import FrameSets, compute_sets
from ecmp_viz.scenario import Scenario

_log = logging.getLogger(__name__)

#: Playback speed range (× real time).
SPEED_RANGE = (0.1, 2.0)


@dataclass(frozen=True)
class PlaybackFrame:
    """One instant of a sequence.

    Attributes:
        t_s: time since the start of the sequence [s].
        scenario: the frame (+ constraint list and gains) at that instant.
        phase: strategy phase ("nominal", "ankle_saturated", "hip_height", ...; "" unknown).
        sets: precomputed sets (e.g. from the analysis), or None to compute them.
        base_position: robot base position [m] (None: no robot pose logged).
        base_wxyz: robot base orientation, quaternion **wxyz**.
        joints: joint positions [rad] by joint name.
        markers: extra named 3D points [m] (e.g. "ecmp_cmd", "ecmp_ankle").
        push: (point [m], force [N]) of an external push, or None.
        info: extra per-frame facts for the status line (e.g. the analysis's
            "limiting", "limiting_distance", "in_feasible").
    """

    t_s: float
    scenario: Scenario
    phase: str = ""
    sets: FrameSets | None = None
    base_position: np.ndarray | None = None
    base_wxyz: np.ndarray | None = None
    joints: dict[str, float] | None = None
    markers: dict[str, np.ndarray] = field(default_factory=dict)
    push: tuple[np.ndarray, np.ndarray] | None = None
    info: dict[str, object] = field(default_factory=dict)


class Clock:
    """Frame index over sorted frame times: play/pause, speed, loop, step, seek.

    Advancing is driven by :meth:`tick` with the elapsed wall time, so the
    caller owns the thread (and tests can tick deterministically).

    Args:
        times_s: frame times [s], non-decreasing, at least one.
    """

    def __init__(self, times_s: Sequence[float]) -> None:
        t = np.asarray(times_s, dtype=float)
        if t.ndim != 1 or len(t) == 0:
            raise ValueError("a playback needs at least one frame time")
        if not np.all(np.isfinite(t)):
            raise ValueError("frame times must be finite")
        if np.any(np.diff(t) < 0):
            raise ValueError("frame times must be non-decreasing")
        self.times = t
        self.index = 0
        self.t = float(t[0])
        self.playing = False
        self.loop = True
        self._speed = 1.0

    def __len__(self) -> int:
        return len(self.times)

    @property
    def speed(self) -> float:
        """Playback speed (× real time), clamped to :data:`SPEED_RANGE`.

        A value that is not a number (NaN, a string from a crafted message) keeps
        the current speed; ±inf, 0 and negative values clamp to the range.
        """
        return self._speed

    @speed.setter
    def speed(self, v: float) -> None:
        try:
            x = float(v)
        except (TypeError, ValueError):
            return
        if x != x:  # NaN
            return
        self._speed = float(min(max(x, SPEED_RANGE[0]), SPEED_RANGE[1]))

    @property
    def duration(self) -> float:
        """Last minus first frame time [s]."""
        return float(self.times[-1] - self.times[0])

    def seek_index(self, i: int) -> int:
        """Jump to frame ``i`` (clamped); returns the new index."""
        self.index = int(min(max(i, 0), len(self.times) - 1))
        self.t = float(self.times[self.index])
        return self.index

    def seek_time(self, t: float) -> int:
        """Jump to the last frame at or before time ``t`` [s] (NaN: stays)."""
        if not np.isfinite(t):
            t = self.t if t != t else (self.times[-1] if t > 0 else self.times[0])
        i = int(np.searchsorted(self.times, t, side="right")) - 1
        self.seek_index(max(i, 0))
        self.t = float(min(max(t, self.times[0]), self.times[-1]))
        return self.index

    def step(self, n: int = 1) -> int:
        """Move ``n`` frames (pauses playback); wraps when looping."""
        self.playing = False
        i = self.index + n
        if self.loop:
            i %= len(self.times)
        return self.seek_index(i)

    def tick(self, wall_dt: float) -> bool:
        """Advance by ``wall_dt`` seconds of wall time × speed; True if the index changed."""
        if not self.playing or len(self.times) < 2 or not np.isfinite(wall_dt) or wall_dt < 0:
            return False
        old = self.index
        t = self.t + wall_dt * self._speed
        t0, t1 = float(self.times[0]), float(self.times[-1])
        if t > t1:
            if self.loop:
                span = max(t1 - t0, 1e-9)
                t = t0 + (t - t0) % span
            else:
                t, self.playing = t1, False
        self.seek_time(t)
        self.t = t
        return self.index != old


class NearestFirst:
    """The indices 0..n-1, each once, nearest a movable cursor first (thread-safe).

    :meth:`next` gives the undone index closest to the cursor (ties: the earlier one),
    :meth:`focus` moves the cursor (a seek), :meth:`mark` records one done elsewhere.
    """

    def __init__(self, n: int) -> None:
        self.n = int(n)
        self._done = np.zeros(self.n, dtype=bool)
        self._left = self.n
        self._cursor = 0
        self._r = 0
        self._lock = threading.Lock()

    def focus(self, i: int) -> None:
        with self._lock:
            i = min(max(int(i), 0), max(self.n - 1, 0))
            # everything nearer than r to the old cursor is done, so everything nearer
            # than r - |move| to the new one is: the scan resumes there
            self._r = max(0, self._r - abs(i - self._cursor))
            self._cursor = i

    def mark(self, i: int) -> None:
        with self._lock:
            if 0 <= i < self.n and not self._done[i]:
                self._done[i] = True
                self._left -= 1

    def next(self) -> int | None:
        with self._lock:
            c = self._cursor
            while self._left > 0 and self._r <= self.n:
                for j in (c - self._r, c + self._r):
                    if 0 <= j < self.n and not self._done[j]:
                        self._done[j] = True
                        self._left -= 1
                        return j
                self._r += 1
            return None


class SetsCache:
    """Sets of every frame of a sequence, computed at most once per index.

    Args:
        frames: the sequence.
        compute: ``(scenario) -> FrameSets``; default :func:`compute_sets` with the
            scenario's constraint list.
    """

    def __init__(
        self,
        frames: Sequence[PlaybackFrame],
        compute: Callable[[Scenario], FrameSets] | None = None,
    ) -> None:
        self._frames = frames
        self._compute = compute or (lambda s: compute_sets(s.frame, constraints=s.constraints))
        self._sets: dict[int, FrameSets] = {}
        self._lock = threading.Lock()
        self.computed = 0
        #: frame index -> why its sets failed in the prefetch ("Type: message").
        self.errors: dict[int, str] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._order = NearestFirst(len(frames))
        self._prefetch_ident: int | None = None
        self._idle = threading.Event()
        self._idle.set()

    def __len__(self) -> int:
        return len(self._sets)

    def get(self, i: int) -> tuple[FrameSets, float]:
        """The sets of frame ``i`` and the seconds spent computing them now (0 if cached).

        A call from outside the prefetch thread moves its cursor to ``i`` (the frame
        shown): the prefetch continues nearest to it.
        """
        if threading.get_ident() != self._prefetch_ident:
            self._order.focus(i)
            self._idle.clear()  # the prefetch waits while the viewer asks (one GIL)
            try:
                return self._get(i)
            finally:
                self._idle.set()
        return self._get(i)

    def _get(self, i: int) -> tuple[FrameSets, float]:
        f = self._frames[i]
        complete = None if f.sets is None else f.sets.extra.get("complete")
        if f.sets is not None and not callable(complete):
            return f.sets, 0.0
        with self._lock:
            s = self._sets.get(i)
        if s is not None:
            return s, 0.0
        t0 = time.perf_counter()
        # logged sets with a part left to compute (an analysis' per-constraint sets)
        s = complete() if callable(complete) else self._compute(f.scenario)
        dt = time.perf_counter() - t0
        with self._lock:
            if i not in self._sets:
                self._sets[i] = s
                self.computed += 1
        return s, dt

    def status(self, i: int) -> str:
        """What the GUI can show for frame ``i``: "ok", "pending", "unknown: <sets>"
        (no method could compute them) or "error: <why>" (the computation raised)."""
        f = self._frames[i]
        with self._lock:
            err = self.errors.get(i)
            s = self._sets.get(i)
            if s is None and f.sets is not None and not callable(f.sets.extra.get("complete")):
                s = f.sets
        if err is not None:
            return f"error: {err}"
        if s is None:
            return "pending"
        unknown: frozenset[str] = getattr(s, "unknown", frozenset())
        return f"unknown: {', '.join(sorted(unknown))}" if unknown else "ok"

    def prefetch(self, order: Sequence[int] | None = None) -> None:
        """Compute every missing frame's sets in a background thread (idempotent).

        ``order``: the frames in this order; None: nearest the cursor (the frame last
        asked for with :meth:`get`) first, following it when it moves.
        """
        if self._thread is not None:
            return
        fixed = None if order is None else iter(list(order))

        def run() -> None:
            self._prefetch_ident = threading.get_ident()
            while True:
                self._idle.wait(timeout=1.0)
                i = next(fixed, None) if fixed is not None else self._order.next()
                if i is None or self._stop.is_set():
                    return
                try:
                    self.get(i)
                except Exception as exc:  # noqa: BLE001 - one bad frame must not end the prefetch
                    with self._lock:
                        self.errors[i] = f"{type(exc).__name__}: {exc}"
                    _log.exception("sets of frame %d failed", i)

        self._thread = threading.Thread(target=run, name="ecmp-prefetch", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop prefetching (and a lazy sequence's own worker and log: ``close``)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        close = getattr(self._frames, "close", None)
        if close is not None:
            close()


def sweep_frames(
    scenario: Scenario,
    e_z: Sequence[float] | None = None,
    duration_s: float = 4.0,
) -> list[PlaybackFrame]:
    """A sequence that lowers the section height e_z of one scenario (paper fig. 10).

    Not a log: the same frame at different e_z, for exploring how every set
    changes with the vertical eCMP (phase is "sweep").

    Args:
        scenario: the frame to sweep.
        e_z: the heights [m]; default 0.3 m down to -0.5 m in 41 steps.
        duration_s: time the sweep takes at 1× [s].
    """
    values = np.linspace(0.3, -0.5, 41) if e_z is None else np.asarray(e_z, dtype=float)
    ts = np.linspace(0.0, duration_s, len(values))
    out = []
    for t, z in zip(ts, values):
        f = scenario.frame.replace(e_z=float(z))
        s = Scenario(
            frame=f,
            constraints=scenario.constraints,
            name=scenario.name,
            k_nom=scenario.k_nom,
            k_hhv=scenario.k_hhv,
            k_step=scenario.k_step,
        )
        out.append(PlaybackFrame(t_s=float(t), scenario=s, phase="sweep"))
    return out


def phase_segments(frames: Sequence[PlaybackFrame]) -> list[tuple[str, float, float]]:
    """Consecutive runs of the same phase as (phase, t_start, t_end) [s]."""
    segs: list[tuple[str, float, float]] = []
    for f in frames:
        if segs and segs[-1][0] == f.phase:
            segs[-1] = (f.phase, segs[-1][1], f.t_s)
        else:
            if segs:
                segs[-1] = (segs[-1][0], segs[-1][1], f.t_s)
            segs.append((f.phase, f.t_s, f.t_s))
    return segs
