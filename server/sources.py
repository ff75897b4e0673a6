"""Where playback sequences come from: ecmp_viz MCAP logs (via :mod:`loaders`).

A log ticks at up to 1 kHz; the viewer plays a subsampled sequence
(``rate_hz``, default 50 Hz), which keeps the per-frame sets cheap to cache.
A frame that cannot be played (NaN/inf in a field, contact data that do not
form a valid frame) is not skipped silently: it is listed in
:attr:`LoadedLog.unusable` with the reason, and the GUI shows the count and
the list. Logs without a desired DCM (imported ones) play with their measured
DCM; what the log says about its robot model is kept in :class:`LogModel`.
"""

from __future__ import annotations

import itertools
import threading
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, overload

import numpy as np

from ecmp_viz.analysis.events import Event
from ecmp_viz.errors import EcmpVizError
from ecmp_viz.scenario import scenario_from_dict
from loaders.errors import LoaderError
from loaders.schema import LogMeta
from server.autopsy_data import Tracks, capture_margin_ankle, frame_autopsy_info, playback_autopsy
from server.playback import NearestFirst, PlaybackFrame

#: Default playback rate of a log [Hz]: the analysis's
#: (``ecmp_viz.pipeline.analyze.DEFAULT_RATE_HZ``),
#: so a log and its analysis play the same frames (a 100 Hz log: every frame).
DEFAULT_RATE_HZ = 100.0
#: A log with at least this many playback frames opens lazily (:func:`open_log`): at
#: 100 Hz, 200 s; the eager read of every frame then takes longer than the 2 s to the
#: first frame drawn of issue 17.2.
LAZY_MIN_FRAMES = 20_000
#: Frames of a lazy log's overview (timeline phases, plots, traces): about one per
#: second of a 10-minute log, built by the background worker before anything else.
OVERVIEW_FRAMES = 600


@dataclass(frozen=True)
class Unusable:
    """A log frame the playback could not use.

    Attributes:
        index: frame number in the log.
        t_s: its time since the log's first frame [s].
        reason: why (the non-finite fields, or the frame error's message).
    """

    index: int
    t_s: float
    reason: str


@dataclass(frozen=True)
class LogModel:
    """What a log's metadata says about its robot model (SCHEMA.md ``/ecmp/meta``).

    Attributes:
        format: ``"urdf"``, ``"mjcf"`` or ``"none"``.
        path: ``model_path`` (relative to ``assets/`` or absolute), or None.
        xml: the embedded ``model_xml``, or None.
        robot_name: ``robot_name``.
        source: ``source`` (``ecmp_viz.sim``, ``rollout``, ``ros2bag``, ...).
        log_path: the log file (a relative model path is also looked up next to it).
    """

    format: str
    path: str | None
    xml: str | None = field(repr=False)
    robot_name: str
    source: str
    log_path: Path


@dataclass(frozen=True)
class LoadedLog:
    """A log turned into a playback sequence.

    Attributes:
        name: file name.
        frames: the subsampled frames (a :class:`LazyFrames` for a long log, see
            :func:`open_log`).
        log_indices: index of each playback frame in the log.
        skipped: log indices of the unusable frames (see ``unusable`` for why).
        warnings: the reader's warnings (truncation, ...).
        model_path: the robot model named by the log's metadata, if any.
        times_ns: every frame time of the log [ns] (index with ``log_indices``).
        unusable: the frames that could not be played, with the reason.
        model: the log's robot model description (None: not from a log).
        picked: how many log frames the playback tried (kept + unusable).
        autopsy: the ``autopsy`` (DESIGN.md contract 3) of the analysis summary, or
            of the library run on the played frames (None: not computed).
        events: the contact events that go with it (None: not computed).
        scenario: the ``scenario`` tag of the log's metadata (e.g. an ``ecmp_viz.sim``
            scenario such as ``roller-board``), or None.
    """

    name: str
    frames: Sequence[PlaybackFrame]
    log_indices: Sequence[int]
    skipped: list[int]
    warnings: list[str]
    model_path: str | None
    times_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    unusable: tuple[Unusable, ...] = ()
    model: LogModel | None = None
    picked: int = 0
    autopsy: dict[str, Any] | None = None
    events: tuple[Event, ...] | None = None
    scenario: str | None = None


def touchdown_markers(step: object) -> dict[str, np.ndarray]:
    """Planned / adjusted touchdown points of a controller's ``step`` entry (floor height).

    Reads ``planned_m`` (or ``nominal_m``) and ``target_m`` (or ``adjusted_m``),
    2 or 3 numbers each; anything else gives no marker.
    """
    out: dict[str, np.ndarray] = {}
    if not isinstance(step, dict) or step.get("active") is False:
        return out
    for name, keys in (
        ("planned", ("planned_m", "nominal_m")),
        ("adjusted", ("target_m", "adjusted_m")),
    ):
        for k in keys:
            v = step.get(k)
            try:
                a = np.asarray(v, dtype=float).reshape(-1)
            except (TypeError, ValueError):
                continue
            if a.size in (2, 3) and np.all(np.isfinite(a)):
                out[f"touchdown_{name}"] = np.array([a[0], a[1], a[2] if a.size == 3 else 0.0])
                break
    return out


def playback_picks(
    times: np.ndarray, rate_hz: float, times_ns: Sequence[int] | None = None
) -> np.ndarray:
    """Log indices played: the frames at ``times_ns``, else on a ``rate_hz`` grid, else all."""
    t0 = int(times[0]) if len(times) else 0
    if times_ns is not None:
        want = np.asarray(list(times_ns), dtype=np.int64)
        i = np.searchsorted(times, want).clip(0, max(len(times) - 1, 0))
        return np.unique(i[times[i] == want]) if len(times) else np.zeros(0, int)
    if rate_hz > 0 and len(times) > 1:
        grid = np.arange(t0, int(times[-1]) + 1, int(1e9 / rate_hz))
        return np.unique(np.searchsorted(times, grid, side="left").clip(0, len(times) - 1))
    return np.arange(len(times))


def playback_frame(
    f: Any, meta: Any, source: str, t0: int, autopsy: bool
) -> PlaybackFrame | Unusable:
    """One log frame (``loaders.frames.LogFrame``) as a playback frame, or why it is unusable.

    ``autopsy``: compute its capture margin now (else only the wrenches are kept).
    """
    t_s = (f.log_time_ns - t0) * 1e-9
    if not f.is_finite:
        bad = ", ".join(f.nonfinite_fields)
        return Unusable(f.index, t_s, f"NaN or infinite: {bad}")
    try:
        sc = scenario_from_dict(f.scenario_dict(meta), source=source, where=f"frame {f.index}")
    except EcmpVizError as exc:  # a bad frame is listed, not fatal
        return Unusable(f.index, t_s, " ".join(str(exc).split()))
    markers: dict[str, np.ndarray] = {}
    phase = ""
    ctl = f.controller
    if ctl is not None:
        phase = ctl.phase
        z = ctl.ankle_section().e_z  # the markers sit on the ankle set's section
        for key, xy in (
            ("ecmp_nominal", ctl.ecmp_nominal_xy_m),
            ("ecmp_ankle", ctl.ecmp_ankle_xy_m),
            ("ecmp_cmd", ctl.ecmp_cmd_xy_m),
        ):
            markers[key] = np.array([xy[0], xy[1], z])
        markers.update(touchdown_markers(ctl.step))
    push = None
    if f.disturbance is not None and np.linalg.norm(f.disturbance.force_N) > 0:
        push = (f.disturbance.point_m, f.disturbance.force_N)
    st = f.state
    joints = dict(zip(meta.joint_names, (float(q) for q in st.joint_positions)))
    active = [c for c in f.contacts if c.active]
    wrenches = tuple(
        None if c.wrench_N_Nm is None else np.asarray(c.wrench_N_Nm, float) for c in active
    )
    return PlaybackFrame(
        t_s=t_s,
        scenario=sc,
        phase=phase,
        base_position=st.base_position_m,
        base_wxyz=st.base_quat_wxyz,
        joints=joints,
        markers=markers,
        push=push,
        info=frame_autopsy_info(sc, wrenches, compute=autopsy),
    )


def frames_from_log(
    path: str | Path,
    rate_hz: float = DEFAULT_RATE_HZ,
    times_ns: Sequence[int] | None = None,
    autopsy: bool = True,
) -> LoadedLog:
    """Read an ecmp_viz MCAP log into playback frames.

    Args:
        path: the ``.mcap`` file.
        rate_hz: playback rate; every log frame when it is at or above the log's rate.
        times_ns: play exactly the log frames at these times [ns] instead (e.g. the
            instants of an analysis); times not in the log are ignored.
        autopsy: compute each frame's capture margin and contact states (the
            autopsy library); False when an analysis file brings them.

    Raises:
        loaders.errors.LogError subclasses: the file is not a readable log.
        ValueError: no usable frame (the message gives the first reasons).
    """
    from loaders.reader import LogReader  # only when a log is opened

    frames: list[PlaybackFrame] = []
    kept: list[int] = []
    unusable: list[Unusable] = []
    tracks = Tracks()
    with LogReader(path) as log:
        meta = log.meta
        times = log.times_ns
        t0 = int(times[0]) if len(times) else 0
        picks = playback_picks(times, rate_hz, times_ns)
        for i in picks:
            f = log.frame(int(i))
            pf = playback_frame(f, meta, Path(path).name, t0, autopsy)
            if isinstance(pf, Unusable):
                unusable.append(pf)
                continue
            frames.append(pf)
            kept.append(f.index)
            tracks.add(f.contacts, pf.scenario)
        warns = list(log.warnings)
    if not frames:
        why = "; ".join(f"frame {u.index}: {u.reason}" for u in unusable[:3])
        raise ValueError(f"{path}: no usable frame" + (f" ({why})" if why else ""))
    verdict, events = playback_autopsy(frames, tracks, meta.mass_kg) if autopsy else (None, None)
    return LoadedLog(
        name=Path(path).name,
        frames=frames,
        log_indices=kept,
        skipped=[u.index for u in unusable],
        warnings=warns,
        model_path=meta.model_path,
        times_ns=np.asarray(times),
        unusable=tuple(unusable),
        model=_log_model(meta, path),
        picked=len(picks),
        autopsy=verdict,
        events=events,
        scenario=_scenario_tag(meta.tags),
    )


def _log_model(meta: LogMeta, path: str | Path) -> LogModel:
    """The robot model a log names (its metadata), for the eager and the lazy path alike."""
    return LogModel(
        format=meta.model_format,
        path=meta.model_path,
        xml=meta.model_xml,
        robot_name=meta.robot_name,
        source=meta.source,
        log_path=Path(path).resolve(),
    )


def _scenario_tag(tags: object) -> str | None:
    """The metadata's ``scenario`` tag when it is a string (SCHEMA.md ``tags``)."""
    v = tags.get("scenario") if isinstance(tags, dict) else None
    return v if isinstance(v, str) else None


class LazyFrames(Sequence[PlaybackFrame]):
    """The playback frames of a long log, built when asked for (issue 17.2).

    Opening reads only the log's index (``LogReader(path, lazy=True)``: the summary's
    message indexes, no chunk decoded); frame ``i`` decodes its chunk (CRC checked
    then) and is kept in a bounded LRU of ``cache`` frames. A frame that cannot be
    played is replaced by the nearest earlier playable one (before the first
    playable frame: the next one) and listed in :attr:`unusable`. The derived
    per-frame quantity (the capture margin of the ankle set,
    ``info["capture_margin_ankle_m"]``) is filled in by a background thread,
    nearest the last frame asked for first (:meth:`start_derived`); until then the
    frame's ``info`` lacks it.

    Args:
        path: the log.
        rate_hz: playback rate (as :func:`frames_from_log`).
        cache: frames kept built.
    """

    def __init__(self, path: str | Path, rate_hz: float = DEFAULT_RATE_HZ, cache: int = 4096):
        from loaders.reader import LogReader  # only when a log is opened

        self.path = Path(path)
        self._log = LogReader(path, lazy=True, cache_chunks=8)
        self.meta = self._log.meta
        self.warnings = self._log.warnings
        times = self._log.times_ns
        self.times_ns = np.asarray(times)
        self._t0 = int(times[0]) if len(times) else 0
        self.log_indices = playback_picks(times, rate_hz)
        self.times_s = (times[self.log_indices] - self._t0) * 1e-9
        self._cache: OrderedDict[int, PlaybackFrame] = OrderedDict()
        self._size = max(16, int(cache))
        self._lock = threading.RLock()  # the reader is not thread-safe
        self.unusable: dict[int, Unusable] = {}
        self._margin = np.full(len(self.log_indices), np.nan)
        self._has_margin = np.zeros(len(self.log_indices), dtype=bool)
        self._order = NearestFirst(len(self.log_indices))
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._worker_ident: int | None = None
        self._idle = threading.Event()
        self._idle.set()
        #: frame index -> why its derived quantities failed ("Type: message").
        self.errors: dict[int, str] = {}
        n = len(self.log_indices)
        grid = np.linspace(0, max(n - 1, 0), min(n, OVERVIEW_FRAMES))
        self._overview_idx = np.unique(grid.astype(int))
        self._overview: dict[int, PlaybackFrame] = {}
        self.lazy = self._log.lazy

    def __len__(self) -> int:
        return len(self.log_indices)

    @overload
    def __getitem__(self, i: int) -> PlaybackFrame: ...
    @overload
    def __getitem__(self, i: slice) -> list[PlaybackFrame]: ...

    def __getitem__(self, i: int | slice) -> PlaybackFrame | list[PlaybackFrame]:
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        n = len(self)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(f"frame {i} out of range ({n} frames)")
        if threading.get_ident() != self._worker_ident:
            self._order.focus(i)  # the cursor: derived quantities fill in around it
            self._idle.clear()  # the background thread waits while the viewer asks
            try:
                return self._frame(i)
            finally:
                self._idle.set()
        return self._frame(i)

    def _frame(self, i: int) -> PlaybackFrame:
        with self._lock:
            pf = self._cache.get(i)
            if pf is not None:
                self._cache.move_to_end(i)
                return pf
            pf = self._build(i)
            self._cache[i] = pf
            while len(self._cache) > self._size:
                self._cache.popitem(last=False)
            return pf

    def _build(self, i: int) -> PlaybackFrame:
        # the nearest playable frame at or before i; before the first one, the next one
        for j in itertools.chain(range(i, -1, -1), range(i + 1, len(self))):
            got = self._try(j)
            if isinstance(got, PlaybackFrame):
                if self._has_margin[i]:
                    got.info["capture_margin_ankle_m"] = _margin_value(self._margin[i])
                if i in self.errors:  # rebuilt after the LRU dropped it: still marked
                    got.info["derived_error"] = self.errors[i]
                return got if j == i else replace(got, t_s=float(self.times_s[i]))
            self.unusable[j] = got
        raise ValueError(f"{self.path}: no playable frame")

    def _try(self, j: int) -> PlaybackFrame | Unusable:
        if j in self.unusable:
            return self.unusable[j]
        li = int(self.log_indices[j])
        try:
            f = self._log.frame(li)
        except LoaderError as exc:  # e.g. a damaged chunk, found when it is decoded
            return Unusable(li, float(self.times_s[j]), " ".join(str(exc).split()))
        return playback_frame(f, self.meta, self.path.name, self._t0, autopsy=False)

    def margin(self, i: int) -> float | None:
        """The capture margin of frame i if computed yet (None: not yet, or no set)."""
        return _margin_value(self._margin[i]) if self._has_margin[i] else None

    @property
    def derived_done(self) -> int:
        """Frames whose derived quantities are computed."""
        return int(self._has_margin.sum())

    def start_derived(self) -> None:
        """Fill in the overview, then the capture margins nearest the cursor first, in a
        background thread that waits while the viewer asks for a frame.

        A frame whose margin cannot be computed keeps the error in :attr:`errors` (and
        in its ``info["derived_error"]``); the thread goes on with the next one.
        """
        if self._thread is not None:
            return

        def run() -> None:
            self._worker_ident = threading.get_ident()
            for i in self._overview_idx:
                if self._stop.is_set():
                    return
                self._idle.wait(timeout=1.0)
                try:
                    self._overview[int(i)] = self._frame(int(i))
                except Exception as exc:  # noqa: BLE001 - one bad frame must not stop it
                    self.errors[int(i)] = f"{type(exc).__name__}: {exc}"
            while not self._stop.is_set():
                self._idle.wait(timeout=1.0)
                i = self._order.next()
                if i is None:
                    return
                try:
                    pf = self._frame(i)
                    m = capture_margin_ankle(pf.scenario)
                except Exception as exc:  # noqa: BLE001 - one bad frame must not stop it
                    msg = f"{type(exc).__name__}: {exc}"
                    self.errors[i] = msg
                    self._has_margin[i] = True  # done (its margin stays None)
                    with self._lock:
                        cached = self._cache.get(i)
                    if cached is not None:
                        cached.info["derived_error"] = msg
                    continue
                self._margin[i] = np.nan if m is None else m
                self._has_margin[i] = True
                pf.info["capture_margin_ankle_m"] = m

        self._thread = threading.Thread(target=run, name="ecmp-derived", daemon=True)
        self._thread.start()

    def overview(self) -> list[PlaybackFrame]:
        """The frames of the overview grid built so far (always the first), in order:
        what the timeline, the plots and the traces of a long log draw."""
        with self._lock:
            if 0 not in self._overview:
                self._overview[0] = self._frame(0)
            return [self._overview[k] for k in sorted(self._overview)]

    def close(self) -> None:
        """Stop the background thread and close the log."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        with self._lock:
            self._log.close()


def open_log(
    path: str | Path,
    rate_hz: float = DEFAULT_RATE_HZ,
    lazy_min: int | None = None,
    frames: LazyFrames | None = None,
) -> LoadedLog:
    """A log as a playback: :func:`frames_from_log`, or for a long log (``lazy_min``
    playback frames or more, default :data:`LAZY_MIN_FRAMES`) a :class:`LazyFrames`
    (frames built when shown; a log without a summary is indexed by the eager reader
    first, still without building its frames).

    ``frames``: the log already opened lazily at ``rate_hz`` (closed if not used).

    The lazy log has no load-time autopsy and lists its unusable frames as they are
    met (``frames.unusable``); its derived quantities fill in from
    :meth:`LazyFrames.start_derived` (started by the playback).
    """
    lazy = LazyFrames(path, rate_hz) if frames is None else frames
    if len(lazy) < (LAZY_MIN_FRAMES if lazy_min is None else lazy_min):
        lazy.close()
        return frames_from_log(path, rate_hz)
    meta = lazy.meta
    return LoadedLog(
        name=Path(path).name,
        frames=lazy,
        log_indices=lazy.log_indices.tolist(),
        skipped=[],
        warnings=list(lazy.warnings),
        model_path=meta.model_path,
        times_ns=lazy.times_ns,
        unusable=(),
        model=_log_model(meta, path),
        picked=len(lazy),
        scenario=_scenario_tag(meta.tags),
    )


def _margin_value(x: float) -> float | None:
    return None if np.isnan(x) else float(x)
