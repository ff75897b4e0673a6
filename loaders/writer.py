"""LogWriter: write an ecmp_viz log (MCAP, JSON + JSON Schema), one tick at a time.

Crash safety: chunks are closed only between ticks, so every frame lies in one
chunk, and each closed chunk (with its message index) is flushed to the OS
before the next tick is written. A process killed without :meth:`finish` loses
at most the chunk in progress (``chunk_size_bytes`` of uncompressed JSON or
``max_ticks_per_chunk`` ticks, whichever comes first); :class:`loaders.reader.LogReader`
recovers everything before it. ``fsync=True`` also survives a power cut, at a
cost per chunk.

Example:
    >>> with LogWriter("run.mcap", meta) as log:            # doctest: +SKIP
    ...     log.write_tick(t_ns, state=..., centroidal=..., contacts=[...])
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import struct
import weakref
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np
from mcap.writer import CompressionType, Writer

import ecmp_viz
from loaders._encode import TickPacker, TickRenderer, dumps_small, layout_size
from loaders.errors import LogWriteError
from loaders.schema import (
    ALL_TOPICS,
    CHANNEL_VERSION_KEY,
    SCHEMA_NAMES,
    SCHEMA_VERSION,
    TOPIC_CONTROLLER,
    TOPIC_META,
    LogMeta,
    schema_bytes,
)

if TYPE_CHECKING:
    from typing_extensions import Self

_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}


class _TickWriter:
    """What both writers share: time checks, errors, ``write_record``, context manager."""

    path: Path
    _closed: bool
    _last_t: int | None

    def write_tick(
        self,
        log_time_ns: int,
        *,
        state: Mapping[str, Any],
        centroidal: Mapping[str, Any],
        contacts: Sequence[Mapping[str, Any]],
        controller: Mapping[str, Any] | None = None,
        disturbance: Mapping[str, Any] | None = None,
    ) -> None:
        raise NotImplementedError

    def finish(self) -> None:
        raise NotImplementedError

    def write_record(self, record: Mapping[str, Any]) -> None:
        """Write a tick given as one mapping: ``log_time_ns`` plus the channel keys of
        :meth:`write_tick` (``state``, ``centroidal``, ``contacts``, ...)."""
        if "log_time_ns" not in record:
            raise LogWriteError(self.path, "*", "log_time_ns", "missing")
        self.write_tick(
            record["log_time_ns"],
            state=record.get("state"),  # type: ignore[arg-type]
            centroidal=record.get("centroidal"),  # type: ignore[arg-type]
            contacts=record.get("contacts"),  # type: ignore[arg-type]
            controller=record.get("controller"),
            disturbance=record.get("disturbance"),
        )

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.finish()  # also on an exception: what was written stays a valid log

    def _raise(self, topic: str, field: str, message: str) -> None:
        raise LogWriteError(self.path, topic, field, message)

    def _check_time(self, log_time_ns: int) -> int:
        if self._closed:
            raise LogWriteError(self.path, "*", "log_time_ns", "writer is finished")
        t = int(log_time_ns)
        if t != log_time_ns or t < 0:
            raise LogWriteError(
                self.path,
                "*",
                "log_time_ns",
                f"must be a non-negative integer [ns], got {log_time_ns!r}",
            )
        if self._last_t is not None and t <= self._last_t:
            raise LogWriteError(
                self.path, "*", "log_time_ns", f"must increase strictly ({t} after {self._last_t})"
            )
        return t


class LogWriter(_TickWriter):
    """Writes one ecmp_viz log file.

    Args:
        path: output file (overwritten).
        meta: the log's metadata record; ``meta.tick_topics`` says whether the
            controller channel is written at every tick.
        start_time_ns: log time of the metadata message [ns].
        chunk_size_bytes: close a chunk once it holds this many bytes of JSON.
        max_ticks_per_chunk: ... or this many ticks (bounds the loss on a crash).
        compression: ``"zstd"``, ``"lz4"`` or ``"none"``.
        fsync: ``os.fsync`` after every chunk (survives power loss, slower).
        foxglove: also write the channels Foxglove draws (robot links, markers;
            :mod:`loaders.foxglove`), about 1.6x the file size at 1 kHz.

    Raises:
        LogWriteError: a record is malformed (names the channel and field).
    """

    def __init__(
        self,
        path: str | Path,
        meta: LogMeta,
        *,
        start_time_ns: int = 0,
        chunk_size_bytes: int = 1 << 20,
        max_ticks_per_chunk: int = 1000,
        compression: str = "zstd",
        fsync: bool = False,
        foxglove: bool = False,
    ) -> None:
        if compression not in _COMPRESSION:
            raise ValueError(f"compression must be one of {sorted(_COMPRESSION)}")
        if chunk_size_bytes <= 0 or max_ticks_per_chunk <= 0:
            raise ValueError("chunk_size_bytes and max_ticks_per_chunk must be positive")
        self.path = Path(path)
        self.meta = meta
        self._chunk_size = int(chunk_size_bytes)
        self._max_ticks = int(max_ticks_per_chunk)
        self._fsync = fsync
        self._packer = TickPacker(
            len(meta.joint_names),
            {c.name: c for c in meta.contacts},
            TOPIC_CONTROLLER in meta.tick_topics,
            self._raise,
        )
        self._renderer = TickRenderer(len(meta.joint_names))
        self._last_t: int | None = None
        self._bytes = 0
        self._ticks_in_chunk = 0
        self.ticks_written = 0
        self._closed = False
        self._stream = open(self.path, "wb")  # noqa: SIM115 - closed in finish()
        self._w = Writer(
            self._stream,
            chunk_size=1 << 62,  # chunks are closed by us, between ticks
            compression=_COMPRESSION[compression],
        )
        self._w.start(profile="", library=f"ecmp_viz/{ecmp_viz.__version__}")
        self._ch: dict[str, int] = {}
        for topic in ALL_TOPICS:
            sid = self._w.register_schema(SCHEMA_NAMES[topic], "jsonschema", schema_bytes(topic))
            self._ch[topic] = self._w.register_channel(
                topic, "json", sid, {CHANNEL_VERSION_KEY: SCHEMA_VERSION}
            )
        self._fox = None
        if foxglove:
            from loaders.foxglove import FoxgloveChannels  # lazy: pinocchio

            self._fox = FoxgloveChannels(self._w, meta, self.path)
        data = dumps_small(meta.to_json()).encode()
        self._w.add_message(self._ch[TOPIC_META], int(start_time_ns), data, int(start_time_ns))
        if self._fox is not None:
            self._fox.start(int(start_time_ns))  # the robot description, after the metadata
        self._close_chunk()  # the metadata survives even a crash before the first tick

    def write_tick(
        self,
        log_time_ns: int,
        *,
        state: Mapping[str, Any],
        centroidal: Mapping[str, Any],
        contacts: Sequence[Mapping[str, Any]],
        controller: Mapping[str, Any] | None = None,
        disturbance: Mapping[str, Any] | None = None,
    ) -> None:
        """Write one tick (one frame) on every channel.

        Args:
            log_time_ns: tick time [ns], strictly increasing.
            state: ``base_position_m`` (3), ``base_quat_wxyz`` (4, w first),
                ``base_linear_velocity_mps`` (3, world), ``base_angular_velocity_radps``
                (3, world), ``joint_positions`` and ``joint_velocities`` (n, meta order).
            centroidal: ``com_m``, ``com_velocity_mps``, ``dcm_m``, ``tau_c_Nm``,
                ``angular_momentum_Nms`` (3 each), optional ``com_acceleration_mps2``.
            contacts: one mapping per contact: ``name``, ``active``, ``position_m``,
                ``quat_wxyz`` or ``rotation`` (R_world_contact 3×3) for surfaces,
                ``normal`` for points, optional ``wrench_N_Nm`` (6, world, about
                ``position_m``); geometry and limits default to ``meta.contacts``.
            controller: required iff ``/ecmp/controller`` is in ``meta.tick_topics``:
                ``dcm_desired_m``, ``ecmp_desired_m`` (3), ``ecmp_nominal_xy_m``,
                ``ecmp_ankle_xy_m``, ``ecmp_cmd_xy_m`` (2), ``e_z_cmd_m``,
                ``tau_c_cmd_Nm`` (3), ``vdot`` {nom, ankle, hhv, cmd}, ``phase`` (str),
                optional ``step`` (small mapping), optional ``law`` {``tau_c_Nm`` (3),
                ``e_z_m``} (what the ankle QP saw; schema 1.2; omitted when None).
            disturbance: the push at this tick, if any: ``force_N``, ``point_m``
                (3 each), optional ``body``. None when there is no push.

        Raises:
            LogWriteError: a record is malformed, or time does not increase.
        """
        t = self._check_time(log_time_ns)
        key, vals, step = self._packer.pack(state, centroidal, contacts, controller, disturbance)
        self._write_packed(t, key, vals, step)

    def finish(self) -> None:
        """Close the last chunk, write the summary and footer, close the file."""
        if self._closed:
            return
        self._closed = True
        try:
            self._w.finish()
            self._stream.flush()
            if self._fsync:
                os.fsync(self._stream.fileno())
        finally:
            self._stream.close()

    # ------------------------------------------------------------------ internals

    def _write_packed(self, t: int, key: tuple[Any, ...], vals: Any, step: str) -> None:
        add = self._w.add_message
        ch = self._ch
        rendered = list(self._renderer.render(key, vals, step))
        for topic, s in rendered:
            data = s.encode()
            self._bytes += len(data)
            add(ch[topic], t, data, t)
        if self._fox is not None:
            self._fox.write_rendered(t, rendered, self.ticks_written)
        self._last_t = t
        self.ticks_written += 1
        self._ticks_in_chunk += 1
        if self._bytes >= self._chunk_size or self._ticks_in_chunk >= self._max_ticks:
            self._close_chunk()

    def _close_chunk(self) -> None:
        self._w.flush()  # finalises the chunk + its message index, flushes the stream
        if self._fsync:
            os.fsync(self._stream.fileno())
        self._bytes = 0
        self._ticks_in_chunk = 0


def _key_from_json(k: Any) -> Any:
    return tuple(_key_from_json(x) for x in k) if isinstance(k, list) else k


def _background_main(
    conn: Any, path: str, meta_json: dict[str, Any], kwargs: dict[str, Any]
) -> None:
    """Child process of :class:`BackgroundLogWriter`: render JSON and write the MCAP."""
    try:
        w = LogWriter(path, LogMeta.from_json(meta_json, path), **kwargs)
    except Exception as e:  # noqa: BLE001 - reported to the parent, which raises
        conn.send_bytes(b"E" + str(e).encode())
        return
    conn.send_bytes(b"R")
    keys: dict[int, tuple[Any, tuple[Any, ...], int]] = {}
    n_joints = len(w.meta.joint_names)
    try:
        while True:
            try:
                msg = conn.recv_bytes()
            except EOFError:  # the parent died: close the log properly
                break
            kind = msg[:1]
            if kind == b"T":
                t, kid = struct.unpack_from("<QI", msg, 1)
                key, size = keys[kid][1], keys[kid][2]
                vals = np.frombuffer(msg, dtype=np.float64, count=size, offset=13)
                step = msg[13 + 8 * size :].decode()
                w._write_packed(t, key, vals, step)
            elif kind == b"K":
                kid, key = json.loads(msg[1:])
                key = _key_from_json(key)
                keys[kid] = (kid, key, layout_size(key, n_joints))
            elif kind == b"F":
                break
        w.finish()
        conn.send_bytes(b"R")
    except Exception as e:  # noqa: BLE001
        try:
            conn.send_bytes(b"E" + f"{type(e).__name__}: {e}".encode())
        except OSError:
            pass


class BackgroundLogWriter(_TickWriter):
    """A :class:`LogWriter` whose JSON encoding and file I/O run in a child process.

    The calling process only validates and packs each tick (~20 µs) and sends
    the numbers through a pipe; the child renders JSON and writes MCAP. Same
    API and same file as :class:`LogWriter`. If the parent dies, the child sees
    the pipe close and finishes the file (summary included); if the child dies,
    the next call raises :class:`LogWriteError`. A slow disk applies
    back-pressure (the pipe blocks) instead of dropping ticks.

    Args:
        path, meta, **kwargs: as :class:`LogWriter`.
    """

    def __init__(self, path: str | Path, meta: LogMeta, **kwargs: Any) -> None:
        self.path = Path(path)
        self.meta = meta
        self._packer = TickPacker(
            len(meta.joint_names),
            {c.name: c for c in meta.contacts},
            TOPIC_CONTROLLER in meta.tick_topics,
            self._raise,
        )
        self._keys: dict[tuple[Any, ...], int] = {}
        self._last_t: int | None = None
        self._closed = False
        self.ticks_written = 0
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe(duplex=True)
        self._proc = ctx.Process(
            target=_background_main,
            args=(child, str(path), meta.to_json(), kwargs),
            name="ecmp_viz-log-writer",
            daemon=False,
        )
        self._proc.start()
        child.close()
        # if finish() is never called, closing our end at exit lets the child see EOF,
        # finish the file and exit (multiprocessing joins it at interpreter exit)
        self._finalizer = weakref.finalize(self, self._conn.close)
        self._expect_ready("start")

    def write_tick(
        self,
        log_time_ns: int,
        *,
        state: Mapping[str, Any],
        centroidal: Mapping[str, Any],
        contacts: Sequence[Mapping[str, Any]],
        controller: Mapping[str, Any] | None = None,
        disturbance: Mapping[str, Any] | None = None,
    ) -> None:
        """As :meth:`LogWriter.write_tick`."""
        t = self._check_time(log_time_ns)
        key, vals, step = self._packer.pack(state, centroidal, contacts, controller, disturbance)
        kid = self._keys.get(key)
        try:
            if kid is None:
                kid = self._keys[key] = len(self._keys)
                self._conn.send_bytes(b"K" + json.dumps([kid, key]).encode())
            self._conn.send_bytes(
                b"".join((b"T", struct.pack("<QI", t, kid), vals.tobytes(), step.encode()))
            )
        except OSError as e:
            self._closed = True
            raise LogWriteError(self.path, "*", "*", f"background writer died: {e}") from None
        self._last_t = t
        self.ticks_written += 1

    def finish(self) -> None:
        """Let the child write the summary and footer; wait for it."""
        if self._closed:
            return
        self._closed = True
        try:
            self._conn.send_bytes(b"F")
        except OSError as e:
            raise LogWriteError(self.path, "*", "*", f"background writer died: {e}") from None
        self._expect_ready("finish")
        self._proc.join(timeout=30)
        self._conn.close()

    def _expect_ready(self, what: str) -> None:
        try:
            reply = self._conn.recv_bytes()
        except (EOFError, OSError):
            reply = b"Eprocess exited"
        if reply[:1] != b"R":
            self._closed = True
            self._proc.join(timeout=5)
            raise LogWriteError(
                self.path, "*", "*", f"background writer failed at {what}: {reply[1:].decode()}"
            )


def open_log(
    path: str | Path, meta: LogMeta, *, background: bool = False, **kwargs: Any
) -> LogWriter | BackgroundLogWriter:
    """Open a log for writing: in process, or with encoding in a child process.

    Use ``background=True`` in a real-time loop (1 kHz simulation): the caller
    then pays only validation and packing per tick.
    """
    return (
        BackgroundLogWriter(path, meta, **kwargs) if background else LogWriter(path, meta, **kwargs)
    )
