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

Damage costs only the damaged chunks: opening reads every chunk once,
checks its CRC (also when the summary is present) and indexes its records
(not the message index blocks, which no CRC protects). A chunk that fails
(CRC, codec, garbled record) is skipped with a
:class:`loaders.errors.LogDamagedWarning` that says how many frames were lost;
a repeated chunk's frames are read once; chunks out of time order are read in
time order. A frame's messages may lie in several chunks (the stock ``mcap``
writer splits chunks by size, not between ticks): each frame is assembled from
every chunk that holds a message at its time.

Example:
    >>> with LogReader("run.mcap") as log:                 # doctest: +SKIP
    ...     last = log.frame(len(log) - 1)
    ...     d = last.scenario_dict(log.meta)
"""

from __future__ import annotations

import json
import struct
import warnings
from collections import OrderedDict
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from loaders import _index as mx
from loaders.errors import (
    LogDamagedWarning,
    LogFormatError,
    LogIncompleteFramesWarning,
    LogTruncatedWarning,
    LogWarning,
    MissingChannelsError,
)
from loaders.frames import LogFrame, parse_frame
from loaders.schema import (
    CHANNEL_VERSION_KEY,
    REQUIRED_TOPICS,
    TOPIC_META,
    TOPIC_STATE,
    LogMeta,
    check_version,
)

_CACHE_CHUNKS = 4


def _none(_s: str) -> None:
    return None


#: ``json.loads(b, parse_constant=_none, parse_int=float)``'s decoder, built once (``loads``
#: builds one per call when given options: ~40 % of decoding a frame's messages)
_DECODER = json.JSONDecoder(parse_constant=_none, parse_int=float)


def _loads(b: bytes) -> Any:
    """``json.loads(b, parse_constant=_none, parse_int=float)``, the same text decoding
    (``json.detect_encoding``) and errors.

    NaN/Infinity literals (written by other tools) become None like our nulls;
    numbers are floats ("-0" keeps its sign: %.17g writes integral floats bare)."""
    return _DECODER.decode(b.decode(json.detect_encoding(b), "surrogatepass"))


def _unique(a: np.ndarray) -> np.ndarray:
    """``np.unique`` by sorting (numpy's hash-based unique is slow on log times: multiples
    of 1 ms in ns share their low bits; 20 ms per 1000-frame chunk)."""
    s = np.sort(a, kind="stable")
    if s.size < 2:
        return s
    keep = np.empty(s.size, dtype=bool)
    keep[0] = True
    np.not_equal(s[1:], s[:-1], out=keep[1:])
    return s[keep]


def _isin_sorted(a: np.ndarray, b_sorted: np.ndarray) -> np.ndarray:
    """``np.isin(a, b)`` for a sorted, duplicate-free ``b_sorted``."""
    if not b_sorted.size:
        return np.zeros(a.shape, dtype=bool)
    if a.shape == b_sorted.shape and np.array_equal(a, b_sorted):
        return np.ones(a.shape, dtype=bool)  # the usual case: every tick has every topic
    i = np.searchsorted(b_sorted, a).clip(0, b_sorted.size - 1)
    return b_sorted[i] == a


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

    def __init__(
        self, path: str | Path, lazy: bool = False, cache_chunks: int = _CACHE_CHUNKS
    ) -> None:
        self.path = Path(path)
        self.warnings: list[str] = []
        self._lazy_wanted = lazy
        self._cache_size = max(1, int(cache_chunks))
        self.lazy = False
        self._bad_chunks: dict[int, str] = {}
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
        self._cache: OrderedDict[int, dict[int, dict[int, bytes]]] = OrderedDict()
        self._topic_ids: dict[str, int] = {}
        if not layout.chunks:
            self._fail_no_chunks(layout)
        self._chunks: list[mx.ChunkInfo] = []
        index: list[dict[int, np.ndarray]] = []
        bad: list[tuple[mx.ChunkInfo, str]] = []
        if self._lazy_wanted:
            index = self._lazy_index(layout)
            self.lazy = bool(index)
            if self.lazy:
                self._chunks = list(layout.chunks)
        # eager: every chunk once: CRC, codec and records checked, message times indexed
        for c in [] if self.lazy else layout.chunks:
            try:
                mi = self._index_chunk(c)
            except LogFormatError as e:
                bad.append((c, e.what))
                continue
            self._chunks.append(c)
            index.append(mi)
        if not self._chunks:
            raise LogFormatError(self.path, f"no readable chunk ({bad[0][1]})")
        self._check_channels()
        self._read_meta(index)
        missing = [t for t in self.meta.tick_topics if t not in self._topic_ids]
        if missing:
            raise MissingChannelsError(self.path, missing, sorted(self._topic_ids))
        tick_ids = [self._topic_ids[t] for t in self.meta.tick_topics if t != TOPIC_STATE]
        state_id = self._topic_ids[TOPIC_STATE]

        def times_of(ch: int) -> np.ndarray:
            parts = [mi[ch] for mi in index if ch in mi]
            return np.concatenate(parts).astype(np.int64) if parts else np.zeros(0, np.int64)

        all_state = times_of(state_id)
        uniq = _unique(all_state)
        repeated = int(all_state.size - uniq.size)
        ok = np.ones(uniq.size, dtype=bool)
        for tid in tick_ids:
            ok &= _isin_sorted(uniq, _unique(times_of(tid)))
        self._times = uniq[ok]
        self._times.flags.writeable = False
        dropped = int(uniq.size - self._times.size)
        # message time -> the chunks holding a message at that time (one entry per
        # time and chunk: about one per frame and chunk boundary, 12 bytes each)
        pt, pc = [], []
        for ci, mi in enumerate(index):
            if mi:
                u = _unique(np.concatenate(list(mi.values())).astype(np.int64))
                pt.append(u)
                pc.append(np.full(u.size, ci, dtype=np.int32))
        pair_t = np.concatenate(pt) if pt else np.zeros(0, np.int64)
        pair_c = np.concatenate(pc) if pc else np.zeros(0, np.int32)
        order = np.argsort(pair_t, kind="stable")
        self._pair_c = pair_c[order]
        pair_t = pair_t[order]
        idx = np.int32 if pair_t.size < 2**31 else np.int64
        self._lo = np.searchsorted(pair_t, self._times, side="left").astype(idx)
        self._hi = np.searchsorted(pair_t, self._times, side="right").astype(idx)
        if bad or layout.damaged:
            self._warn_damage(bad, layout, state_id)
        if repeated:
            self._warn(
                LogIncompleteFramesWarning,
                f"{repeated} frames appear twice (a repeated chunk); each was read once",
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

    def _lazy_index(self, layout: mx.McapLayout) -> list[dict[int, np.ndarray]]:
        """Per chunk, its message times from the message index blocks; [] if unusable.

        Lazy opening needs an intact summary (its CRC checked by ``scan_layout``) and a
        well-formed message index after every chunk; otherwise the reader opens eagerly.
        """
        if not layout.from_summary or any(c.mi_offset < 0 for c in layout.chunks):
            return []
        entries = [mx.read_message_index_entries(self._f, c) for c in layout.chunks]
        if not all(entries):
            return []
        self._entries = entries
        self._raw: OrderedDict[int, bytes] = OrderedDict()
        return [{ch: tv[0] for ch, tv in e.items()} for e in entries]

    def _warn_damage(
        self, bad: list[tuple[mx.ChunkInfo, str]], layout: mx.McapLayout, state_id: int
    ) -> None:
        """One warning: which chunks were skipped and how many frames were lost."""
        lost_t: list[np.ndarray] = []
        exact = not layout.damaged
        for c, _why in bad:
            mi = mx.read_message_index(self._f, c)
            if state_id in mi:
                lost_t.append(mi[state_id].astype(np.int64))
            else:
                exact = False
        known = _unique(np.concatenate(lost_t)) if lost_t else np.zeros(0, np.int64)
        lost = int(np.count_nonzero(~_isin_sorted(known, self._times)))
        rate = self.meta.rate_hz
        if not exact and rate and self._times.size > 1:
            # the frames missing from the regular time grid
            period = 1e9 / float(rate)
            gaps = np.diff(self._times) / period
            lost = max(lost, int(np.sum(np.round(gaps[gaps > 1.5]) - 1)))
        first = bad[0][1] if bad else f"at byte {layout.damaged[0][0]}: {layout.damaged[0][1]}"
        n = len(bad) + len(layout.damaged)
        how_many = f"{lost}" if exact else (f"about {lost}" if rate else "an unknown number of")
        self._warn(
            LogDamagedWarning,
            f"{n} damaged chunk(s) skipped (first: {first}); {how_many} frames lost, "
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

    def _index_chunk(self, c: mx.ChunkInfo) -> dict[int, np.ndarray]:
        """Log times of each channel's messages in a chunk, from its (CRC-checked) records.

        Raises:
            LogFormatError: the chunk does not decompress, fails its CRC or holds a
                record that cannot be parsed.
        """
        data = mx.read_chunk(self._f, c, self.path)
        per: dict[int, list[int]] = {}
        try:
            for op, off, length in mx.iter_chunk_records(data):
                if op == mx.OP_MESSAGE:
                    if length < mx.MESSAGE_DATA_OFFSET:
                        raise ValueError("short message record")
                    ch, t = mx.message_head(data, off)
                    per.setdefault(ch, []).append(t)
                elif op in (mx.OP_CHANNEL, mx.OP_SCHEMA):
                    rec = mx.parse_channel_or_schema(data, op, off, length)
                    if isinstance(rec, mx.Channel):
                        self._layout.channels.setdefault(rec.id, rec)
                    else:
                        self._layout.schemas.setdefault(rec.id, rec)
        except (ValueError, EOFError, UnicodeDecodeError, struct.error) as e:
            raise LogFormatError(self.path, f"chunk at {c.offset}: bad record ({e})") from None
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

    def _read_meta(self, index: list[dict[int, np.ndarray]]) -> None:
        mid = self._topic_ids[TOPIC_META]
        for ci, mi in enumerate(index):
            if mid not in mi:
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

    def _decoded(self, ci: int) -> dict[int, dict[int, bytes]]:
        """log_time -> channel id -> message payload, for one chunk (LRU cached)."""
        hit = self._cache.get(ci)
        if hit is not None:
            self._cache.move_to_end(ci)
            return hit
        if ci in self._bad_chunks:
            raise LogFormatError(self.path, self._bad_chunks[ci])
        try:
            data = mx.read_chunk(self._f, self._chunks[ci], self.path)  # CRC checked here
            out: dict[int, dict[int, bytes]] = {}
            for op, off, length in mx.iter_chunk_records(data):
                if op == mx.OP_MESSAGE:
                    if length < mx.MESSAGE_DATA_OFFSET:
                        raise LogFormatError(
                            self.path, f"chunk at {self._chunks[ci].offset}: short message record"
                        )
                    ch, t = mx.message_head(data, off)
                    out.setdefault(t, {})[ch] = data[off + mx.MESSAGE_DATA_OFFSET : off + length]
        except LogFormatError as e:
            if not self.lazy:
                raise
            # lazy: the damage is found now; this chunk's frames fail, the others read
            self._bad_chunks[ci] = e.what
            self._warn(LogDamagedWarning, f"damaged chunk skipped ({e.what}); its frames fail")
            raise
        self._cache[ci] = out
        while len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return out

    def _raw_chunk(self, ci: int) -> bytes:
        """Lazy mode: the decompressed (CRC-checked) records of chunk ci (LRU cached)."""
        hit = self._raw.get(ci)
        if hit is not None:
            self._raw.move_to_end(ci)
            return hit
        if ci in self._bad_chunks:
            raise LogFormatError(self.path, self._bad_chunks[ci])
        try:
            data = mx.read_chunk(self._f, self._chunks[ci], self.path)  # CRC checked here
        except LogFormatError as e:
            # the damage is found now: this chunk's frames fail, the others read
            self._bad_chunks[ci] = e.what
            self._warn(LogDamagedWarning, f"damaged chunk skipped ({e.what}); its frames fail")
            raise
        self._raw[ci] = data
        while len(self._raw) > self._cache_size:
            self._raw.popitem(last=False)
        return data

    def _lazy_messages(self, i: int, t: int, chunks: np.ndarray) -> dict[int, bytes]:
        """Lazy mode: frame i's payloads sliced out of its chunks by the message index.

        The index is not CRC-protected: each record found at an indexed offset must be
        a message of that channel at that time, or the frame fails (typed error).
        """
        by_ch: dict[int, bytes] = {}
        for ci in sorted(set(chunks.tolist())):
            data = self._raw_chunk(ci)
            for ch, (ts, offs) in self._entries[ci].items():
                k = int(np.searchsorted(ts, t))
                while k < ts.size and int(ts[k]) == t:
                    off = int(offs[k])
                    ok = (
                        off + 9 + mx.MESSAGE_DATA_OFFSET <= len(data) and data[off] == mx.OP_MESSAGE
                    )
                    if ok:
                        (length,) = struct.unpack_from("<Q", data, off + 1)
                        end = off + 9 + length
                        ok = end <= len(data) and mx.message_head(data, off + 9) == (ch, t)
                    if not ok:
                        raise LogFormatError(
                            self.path, f"frame {i}: the message index does not match chunk {ci}"
                        )
                    by_ch[ch] = data[off + 9 + mx.MESSAGE_DATA_OFFSET : end]
                    k += 1
        return by_ch

    def _messages(self, i: int) -> dict[int, bytes]:
        """channel id -> payload of frame i, from every chunk with a message at its time."""
        t = int(self._times[i])
        chunks = self._pair_c[self._lo[i] : self._hi[i]]
        if self.lazy:
            return self._lazy_messages(i, t, chunks)
        first = int(chunks[0])
        if chunks[-1] == first and (chunks == first).all():
            hit = self._decoded(first).get(t)
            if hit is None:  # lazy: the (unprotected) message index named a missing time
                raise LogFormatError(self.path, f"frame {i}: no message at log_time_ns={t}")
            return hit
        by_ch: dict[int, bytes] = {}
        for ci in sorted(set(chunks.tolist())):
            by_ch.update(self._decoded(ci).get(t, {}))
        return by_ch

    def _build(self, i: int, t: int, by_ch: dict[int, bytes]) -> LogFrame:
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
        """Number of complete, intact chunks in the file."""
        return len(self._chunks)

    def index_at(self, log_time_ns: int) -> int:
        """Index of the last frame at or before ``log_time_ns`` (0 if before the first)."""
        return max(int(np.searchsorted(self._times, log_time_ns, side="right")) - 1, 0)

    def frame(self, i: int) -> LogFrame:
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
        return self._build(i, int(self._times[i]), self._messages(i))

    def iter_frames(self, start: int = 0, stop: int | None = None) -> Iterator[LogFrame]:
        """Frames ``start`` .. ``stop - 1`` in order, one chunk in memory at a time."""
        stop = len(self) if stop is None else min(stop, len(self))
        for j in range(max(start, 0), stop):
            yield self._build(j, int(self._times[j]), self._messages(j))

    def __iter__(self) -> Iterator[LogFrame]:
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
