"""LogReader: stream an ecmp_viz log, jump to any frame, survive truncation.

Opening builds an index of frame times (the ``/ecmp/state`` messages) and of
the chunk that holds each frame, from the message indexes the writer puts
after every chunk (found through the MCAP summary, or by a linear scan of
record headers when the summary is missing). Chunk bodies are read only when a
frame in them is requested, so ``LogReader(path).frame(len - 1)`` on a long log
costs the index plus one chunk.

A truncated file (crashed writer, cut copy) yields every complete frame before
the cut; a :class:`loaders.errors.LogTruncatedWarning` says how many, and the
message is also kept in :attr:`LogReader.warnings`.

Example:
    >>> with LogReader("run.mcap") as log:                 # doctest: +SKIP
    ...     last = log.frame(len(log) - 1)
    ...     d = last.scenario_dict(log.meta)
"""

from __future__ import annotations

import json
import warnings
from collections import OrderedDict
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from loaders import _index as mx
from loaders.errors import (
    LogFormatError,
    LogIncompleteFramesWarning,
    LogTruncatedWarning,
    LogWarning,
    MissingChannelsError,
)
from loaders.frames import Frame, parse_frame
from loaders.schema import (
    CHANNEL_VERSION_KEY,
    REQUIRED_TOPICS,
    TOPIC_META,
    TOPIC_STATE,
    LogMeta,
    check_version,
)

_CACHE_CHUNKS = 2


def _loads(b: bytes) -> Any:
    # NaN/Infinity literals (written by other tools) become None like our nulls;
    # numbers are floats ("-0" keeps its sign: %.17g writes integral floats bare)
    return json.loads(b, parse_constant=_none, parse_int=float)


def _none(_s: str) -> None:
    return None


class LogReader:
    """Random-access, streaming reader of one ecmp_viz log.

    Args:
        path: the ``.mcap`` file.

    Attributes:
        path: the file.
        meta: the metadata record.
        warnings: messages of the warnings raised while opening (truncation, ...).
        truncated: the file ended before its data section was complete.

    Raises:
        EmptyLogError, NotMcapError: not a log at all.
        MissingChannelsError: an MCAP file without the ecmp_viz channels.
        SchemaVersionError: written with another major schema version.
        LogFormatError: anything else that makes the file unreadable.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.warnings: list[str] = []
        self._f = open(self.path, "rb")  # noqa: SIM115 - closed in close()
        try:
            self._open()
        except BaseException:
            self._f.close()
            raise

    # ------------------------------------------------------------------ opening

    def _open(self) -> None:
        layout = mx.scan_layout(self.path, self._f)
        self._layout = layout
        self.truncated = layout.truncated
        self._chunks = layout.chunks
        self._cache: OrderedDict[int, dict[int, dict[int, bytes]]] = OrderedDict()
        self._topic_ids: dict[str, int] = {}
        if not self._chunks:
            self._fail_no_chunks(layout)
        walked: dict[int, dict[int, np.ndarray]] = {}
        if not layout.from_summary:
            # channels live inside the chunks: walk chunks until ours are all known
            for ci in range(len(self._chunks)):
                walked[ci] = self._index_chunk_by_walking(ci)
                self._resolve_topics()
                if all(t in self._topic_ids for t in REQUIRED_TOPICS):
                    break
        self._check_channels()
        self._read_meta()
        missing = [t for t in self.meta.tick_topics if t not in self._topic_ids]
        if missing:
            raise MissingChannelsError(self.path, missing, sorted(self._topic_ids))
        tick_ids = [self._topic_ids[t] for t in self.meta.tick_topics if t != TOPIC_STATE]
        state_id = self._topic_ids[TOPIC_STATE]
        times: list[np.ndarray] = []
        counts = np.zeros(len(self._chunks), dtype=np.int64)
        dropped = 0
        for ci, c in enumerate(self._chunks):
            mi = walked.pop(ci, None)
            if mi is None:
                mi = mx.read_message_index(self._f, c)
                if not mi or any(ch not in layout.channels for ch in mi):
                    mi = self._index_chunk_by_walking(ci)
            st = mi.get(state_id)
            if st is None or st.size == 0:
                continue
            ok = np.ones(st.size, dtype=bool)
            for tid in tick_ids:
                other = mi.get(tid)
                if other is None:
                    ok[:] = False
                elif other.size != st.size or not np.array_equal(other, st):
                    ok &= np.isin(st, other)
            kept = st[ok].astype(np.int64)
            dropped += int(st.size - kept.size)
            times.append(kept)
            counts[ci] = kept.size
        self._times = np.concatenate(times) if times else np.zeros(0, dtype=np.int64)
        self._times.flags.writeable = False
        self._chunk_first = np.concatenate([[0], np.cumsum(counts)])
        if self._times.size > 1 and not np.all(np.diff(self._times) > 0):
            raise LogFormatError(
                self.path,
                "frame times are not strictly increasing (file not written by LogWriter?)",
            )
        if layout.truncated:
            self._warn(
                LogTruncatedWarning,
                f"log is truncated ({layout.lost_bytes} bytes after the last complete "
                f"chunk were dropped); recovered {len(self)} complete frames"
                + (f", {dropped} incomplete ones dropped" if dropped else ""),
            )
        elif dropped:
            self._warn(
                LogIncompleteFramesWarning,
                f"{dropped} frames lack a per-tick message and were dropped; "
                f"{len(self)} frames kept",
            )

    def _warn(self, cls: type[LogWarning], msg: str) -> None:
        text = f"{self.path}: {msg}"
        self.warnings.append(text)
        warnings.warn(text, cls, stacklevel=4)

    def _fail_no_chunks(self, layout: mx.McapLayout) -> None:
        if layout.truncated:
            raise LogFormatError(
                self.path, "truncated before the first complete chunk: no frame can be recovered"
            )
        found = sorted({c.topic for c in layout.channels.values()})
        if found and not set(REQUIRED_TOPICS) <= set(found):
            raise MissingChannelsError(
                self.path, [t for t in REQUIRED_TOPICS if t not in found], found
            )
        raise LogFormatError(
            self.path, "MCAP file has no chunks (unchunked MCAP files are not ecmp_viz logs)"
        )

    def _index_chunk_by_walking(self, ci: int) -> dict[int, np.ndarray]:
        data = self._decoded_records(ci)
        per: dict[int, list[int]] = {}
        for op, off, length in mx.iter_chunk_records(data):
            if op == mx.OP_MESSAGE:
                ch, t = mx.message_head(data, off)
                per.setdefault(ch, []).append(t)
            elif op in (mx.OP_CHANNEL, mx.OP_SCHEMA):
                rec = mx.parse_channel_or_schema(data, op, off, length)
                if isinstance(rec, mx.Channel):
                    self._layout.channels[rec.id] = rec
                else:
                    self._layout.schemas[rec.id] = rec
        return {ch: np.asarray(ts, dtype=np.uint64) for ch, ts in per.items()}

    def _resolve_topics(self) -> None:
        for cid, c in self._layout.channels.items():
            self._topic_ids.setdefault(c.topic, cid)

    def _check_channels(self) -> None:
        self._resolve_topics()
        found = sorted(self._topic_ids)
        missing = [t for t in REQUIRED_TOPICS if t not in self._topic_ids]
        if missing:
            if self.truncated and TOPIC_META in self._topic_ids:
                raise LogFormatError(self.path, f"truncated: channels {missing} never written")
            raise MissingChannelsError(self.path, missing, found)
        for t in REQUIRED_TOPICS:
            ch = self._layout.channels[self._topic_ids[t]]
            if ch.message_encoding != "json":
                raise LogFormatError(
                    self.path, f"{t}: message encoding {ch.message_encoding!r}, expected 'json'"
                )
            if CHANNEL_VERSION_KEY in ch.metadata:
                check_version(ch.metadata[CHANNEL_VERSION_KEY], self.path)

    def _read_meta(self) -> None:
        mid = self._topic_ids[TOPIC_META]
        for ci in range(len(self._chunks)):
            if self._layout.from_summary:
                mi = mx.read_message_index(self._f, self._chunks[ci])
                if mi and mid not in mi:
                    continue
            for t_ch in self._decoded(ci).values():
                if mid in t_ch:
                    try:
                        d = json.loads(t_ch[mid])
                    except ValueError as e:
                        raise LogFormatError(self.path, f"{TOPIC_META}: bad JSON: {e}") from None
                    self.meta = LogMeta.from_json(d, self.path)
                    return
        raise LogFormatError(self.path, f"no {TOPIC_META} message (metadata) in the log")

    # ------------------------------------------------------------------ chunks

    def _decoded_records(self, ci: int) -> bytes:
        return mx.read_chunk(self._f, self._chunks[ci], self.path)

    def _decoded(self, ci: int) -> dict[int, dict[int, bytes]]:
        """log_time -> channel id -> message payload, for one chunk (LRU cached)."""
        hit = self._cache.get(ci)
        if hit is not None:
            self._cache.move_to_end(ci)
            return hit
        data = self._decoded_records(ci)
        out: dict[int, dict[int, bytes]] = {}
        for op, off, length in mx.iter_chunk_records(data):
            if op == mx.OP_MESSAGE:
                ch, t = mx.message_head(data, off)
                out.setdefault(t, {})[ch] = data[off + mx.MESSAGE_DATA_OFFSET : off + length]
        self._cache[ci] = out
        while len(self._cache) > _CACHE_CHUNKS:
            self._cache.popitem(last=False)
        return out

    def _chunk_of(self, i: int) -> int:
        return int(np.searchsorted(self._chunk_first, i, side="right")) - 1

    def _build(self, i: int, t: int, by_ch: dict[int, bytes]) -> Frame:
        msgs: dict[str, Any] = {}
        names = self._layout.channels
        for ch, payload in by_ch.items():
            topic = names[ch].topic
            try:
                msgs[topic] = _loads(payload)
            except ValueError as e:
                raise LogFormatError(
                    self.path, f"{topic} at log_time_ns={t}: bad JSON: {e}"
                ) from None
        return parse_frame(self.path, i, t, msgs, len(self.meta.joint_names))

    # ------------------------------------------------------------------ public API

    def __len__(self) -> int:
        return int(self._times.size)

    @property
    def times_ns(self) -> np.ndarray:
        """Frame times [ns], int64, strictly increasing (read-only)."""
        return self._times

    @property
    def duration_ns(self) -> int:
        """Time from the first to the last frame [ns] (0 for fewer than 2 frames)."""
        return int(self._times[-1] - self._times[0]) if len(self) > 1 else 0

    @property
    def chunk_count(self) -> int:
        """Number of complete chunks in the file."""
        return len(self._chunks)

    def index_at(self, log_time_ns: int) -> int:
        """Index of the last frame at or before ``log_time_ns`` (0 if before the first)."""
        return max(int(np.searchsorted(self._times, log_time_ns, side="right")) - 1, 0)

    def frame(self, i: int) -> Frame:
        """Frame ``i`` (negative counts from the end); reads only its chunk.

        Raises:
            IndexError: out of range.
            FrameRecordError: the frame's messages are malformed.
        """
        n = len(self)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(f"frame {i} out of range (log has {n} frames)")
        t = int(self._times[i])
        return self._build(i, t, self._decoded(self._chunk_of(i))[t])

    def iter_frames(self, start: int = 0, stop: int | None = None) -> Iterator[Frame]:
        """Frames ``start`` .. ``stop - 1`` in order, one chunk in memory at a time."""
        stop = len(self) if stop is None else min(stop, len(self))
        i = max(start, 0)
        while i < stop:
            ci = self._chunk_of(i)
            end = min(int(self._chunk_first[ci + 1]), stop)
            dec = self._decoded(ci)
            for j in range(i, end):
                t = int(self._times[j])
                yield self._build(j, t, dec[t])
            i = end

    def __iter__(self) -> Iterator[Frame]:
        return self.iter_frames()

    def scenario_dict(self, i: int, **kwargs: Any) -> dict[str, Any]:
        """``frame(i).scenario_dict(meta, **kwargs)``: the contract-2 dict of frame i."""
        return self.frame(i).scenario_dict(self.meta, **kwargs)

    def close(self) -> None:
        """Close the file."""
        self._cache.clear()
        self._f.close()

    def __enter__(self) -> LogReader:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def open_log_reader(path: str | Path) -> LogReader:
    """Open an ecmp_viz log for reading (same as ``LogReader(path)``)."""
    return LogReader(path)
