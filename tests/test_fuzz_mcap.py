"""Damaged logs: the reader never tracebacks, and every intact chunk's frames come back.

The damage is made here, on a small log written by LogWriter (11 chunks: the
metadata and 10 of 40 ticks): truncation at every chunk boundary and inside
every chunk, byte flips, CRC errors, duplicated and re-ordered chunks, and
re-chunking by the stock ``mcap`` writer (which splits frames across chunks).
What must come back is counted independently of ``loaders``: the chunk
records, their byte ranges and the frames in each are found with the stock
``mcap`` stream reader (``breakup_chunk`` checks the CRC).
"""

from __future__ import annotations

import io
import json
import warnings
from dataclasses import dataclass
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer
from synthetic import synthetic_meta, synthetic_tick

from ecmp_viz.cli import main
from loaders.errors import LoaderError, LogDamagedWarning
from loaders.reader import LogReader
from loaders.schema import TOPIC_STATE
from loaders.writer import LogWriter

N_TICKS, PER_CHUNK = 400, 40


@dataclass(frozen=True)
class ChunkSpan:
    """A chunk record's byte range [start, end) (its message indexes follow) and frames."""

    start: int
    end: int
    frames: frozenset[int]  # log times of the /ecmp/state messages in it
    topics: dict[str, frozenset[int]]  # log times of each topic's messages in it


def _chunks(data: bytes) -> list[ChunkSpan]:
    """Chunk records of an MCAP file and their state frames, by the stock mcap reader."""
    topic: dict[int, str] = {}
    out = []
    for rec in StreamReader(io.BytesIO(data), skip_magic=False, emit_chunks=True).records:
        if not isinstance(rec, Chunk):
            if isinstance(rec, Channel):
                topic[rec.id] = rec.topic
            continue
        inner = breakup_chunk(rec, validate_crc=True)
        topic.update({r.id: r.topic for r in inner if isinstance(r, Channel)})
        times: dict[str, set[int]] = {}
        for r in inner:
            if isinstance(r, Message):
                times.setdefault(topic[r.channel_id], set()).add(r.log_time)
        body = data.find(bytes(rec.data))  # the compressed records are unique in the file
        start = body - (9 + 8 + 8 + 8 + 4 + 4 + len(rec.compression) + 8)
        assert data[start] == 0x06
        by_topic = {k: frozenset(v) for k, v in times.items()}
        out.append(
            ChunkSpan(start, body + len(rec.data), by_topic.get(TOPIC_STATE, frozenset()), by_topic)
        )
    return out


def _complete_frames(spans: list[ChunkSpan]) -> set[int]:
    """Log times at which every per-tick topic has a message in one of ``spans``."""
    topics = synthetic_meta().tick_topics
    have = {k: set().union(*(s.topics.get(k, frozenset()) for s in spans)) for k in topics}
    return set.intersection(*have.values())


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> tuple[bytes, list[ChunkSpan], dict[int, bytes]]:
    """The intact log, its chunks, and the reference frames (log time -> state JSON)."""
    p = tmp_path_factory.mktemp("fuzz") / "intact.mcap"
    with LogWriter(p, synthetic_meta(), max_ticks_per_chunk=PER_CHUNK) as w:
        for i in range(N_TICKS):
            w.write_tick(i * 1_000_000, **synthetic_tick(i))
    data = p.read_bytes()
    spans = _chunks(data)
    assert len(spans) == 1 + N_TICKS // PER_CHUNK
    assert sum(len(s.frames) for s in spans) == N_TICKS
    with LogReader(p) as r:
        ref = {int(t): _state(f) for t, f in zip(r.times_ns, r, strict=True)}
    return data, spans, ref


def _state(frame) -> bytes:  # noqa: ANN001
    s = frame.state
    return json.dumps([s.base_position_m.tolist(), s.joint_positions.tolist()]).encode()


def _read(tmp_path: Path, data: bytes, name: str = "damaged.mcap"):
    """(frames by log time, warnings) of a damaged file, or the typed error it raised."""
    p = tmp_path / name
    p.write_bytes(data)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            with LogReader(p) as r:
                frames = {int(t): _state(f) for t, f in zip(r.times_ns, r, strict=True)}
        except LoaderError as exc:  # typed: allowed; anything else is a bug
            return exc, [str(w.message) for w in caught]
    return frames, [str(w.message) for w in caught]


def _expect_intact(frames, ref, spans, damaged_bytes):  # noqa: ANN001
    """Every frame of a chunk untouched by the damage is back, and no frame is wrong."""
    assert isinstance(frames, dict), frames
    for s in spans:
        if not any(s.start <= b < s.end for b in damaged_bytes):
            missing = s.frames - frames.keys()
            assert not missing, f"chunk at {s.start}: {len(missing)} intact frames lost"
    for t, v in frames.items():
        assert ref[t] == v, f"frame at {t} ns differs from the original"


def test_truncated_at_every_chunk_boundary_and_inside_every_chunk(tmp_path, log):
    data, spans, ref = log
    for s in spans[1:]:
        for cut in (s.start, s.start + 20, (s.start + s.end) // 2, s.end - 1, s.end):
            frames, _ = _read(tmp_path, data[:cut])
            before = set().union(*(c.frames for c in spans if c.end <= cut))
            assert isinstance(frames, dict) and frames.keys() == before, cut
            assert all(ref[t] == v for t, v in frames.items())


@pytest.mark.parametrize("k", [1, 5, 10])
@pytest.mark.parametrize("where", ["body", "crc"])
def test_one_corrupt_chunk_is_skipped_and_counted(tmp_path, log, k, where):
    """A flipped byte in a chunk's data or CRC: that chunk only; the warning counts it.

    With the summary intact this is the case the reader used to miss (no CRC check).
    """
    data, spans, ref = log
    s = spans[k]
    pos = s.end - 7 if where == "body" else s.start + 9 + 24  # uncompressed_crc field
    bad = bytearray(data)
    bad[pos] ^= 0x5A
    frames, warns = _read(tmp_path, bytes(bad))
    _expect_intact(frames, ref, spans, [pos])
    assert frames.keys() == set(ref) - s.frames
    damage = [w for w in warns if "damaged" in w]
    assert len(damage) == 1 and f"; {len(s.frames)} frames lost" in damage[0], warns


def test_a_duplicated_chunk_is_read_once(tmp_path, log):
    data, spans, ref = log
    s, nxt = spans[4], spans[5]
    dup = data[: nxt.start] + data[s.start : nxt.start] + data[nxt.start :]
    frames, warns = _read(tmp_path, dup)
    assert frames == ref
    assert any("appear twice" in w for w in warns)


def test_reordered_chunks_are_read_in_time_order(tmp_path, log):
    data, spans, ref = log
    a, b, c = spans[3], spans[4], spans[5]
    swapped = data[: a.start] + data[b.start : c.start] + data[a.start : b.start] + data[c.start :]
    frames, _ = _read(tmp_path, swapped)
    assert frames == ref and list(frames) == sorted(frames)


@pytest.mark.parametrize("chunk_size", [700, 5000, 30000])
def test_rechunked_by_the_stock_writer_loses_nothing(tmp_path, log, chunk_size):
    """The stock writer closes chunks by size, so one frame's messages span chunks."""
    data, _spans, ref = log
    out = io.BytesIO()
    w = Writer(out, chunk_size=chunk_size, compression=CompressionType.LZ4)
    w.start()
    schemas, channels = {}, {}
    for rec in StreamReader(io.BytesIO(data), skip_magic=False, emit_chunks=True).records:
        if isinstance(rec, Chunk):
            for r in breakup_chunk(rec):
                if isinstance(r, Schema):
                    schemas[r.id] = w.register_schema(r.name, r.encoding, r.data)
                elif isinstance(r, Channel):
                    channels[r.id] = w.register_channel(
                        r.topic, r.message_encoding, schemas[r.schema_id], r.metadata
                    )
                else:
                    w.add_message(channels[r.channel_id], r.log_time, r.data, r.publish_time)
    w.finish()
    new = out.getvalue()
    spans = _chunks(new)
    assert len(spans) > 11  # re-chunked for real
    frames, warns = _read(tmp_path, new)
    assert frames == ref and not warns
    cut = spans[len(spans) // 2].start + 30  # and cut inside a chunk of it
    frames, _ = _read(tmp_path, new[:cut])
    complete = _complete_frames([s for s in spans if s.end <= cut])
    assert frames.keys() == complete and 0 < len(frames) < len(ref)


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(
    flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(1, 255)), min_size=1, max_size=4),
    cut=st.one_of(st.none(), st.floats(0.05, 1.0)),
)
def test_random_damage_never_tracebacks_and_keeps_intact_chunks(tmp_path, log, flips, cut):
    data, spans, ref = log
    bad = bytearray(data)
    where = []
    for frac, mask in flips:
        pos = min(int(frac * len(bad)), len(bad) - 1)
        bad[pos] ^= mask
        where.append(pos)
    if cut is not None:
        bad = bad[: max(1, int(cut * len(bad)))]
    frames, _warns = _read(tmp_path, bytes(bad))
    meta_chunk = spans[0]
    if not isinstance(frames, dict):
        # refusing the file is allowed only when the magic, the first records or the
        # metadata chunk were hit (nothing can be read without them)
        assert any(b < meta_chunk.end for b in where) or len(bad) < meta_chunk.end + 64, frames
        return
    lost_after_cut = {t for s in spans if s.end > len(bad) for t in s.frames}
    ok_spans = [s for s in spans if s.end <= len(bad)]
    _expect_intact(frames, ref, ok_spans, where)
    assert not (frames.keys() & lost_after_cut - set().union(*(s.frames for s in ok_spans)))


def test_analyze_a_damaged_log_warns_and_exits_0(tmp_path, log, capsys):
    data, spans, _ref = log
    bad = bytearray(data)
    bad[spans[3].end - 9] ^= 0xFF
    p = tmp_path / "bad.mcap"
    p.write_bytes(bytes(bad))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LogDamagedWarning)
        code = main(["analyze", str(p), "--out", str(tmp_path / "out"), "--rate", "20"])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    assert json.loads(cap.out)["frames"] == N_TICKS - len(spans[3].frames)
    assert "40 frames lost" in cap.err and "Traceback" not in cap.err


DEMOS = sorted((Path(__file__).resolve().parents[1] / "assets" / "demo").glob("*.mcap"))


@pytest.mark.parametrize("demo", DEMOS, ids=lambda p: p.stem)
def test_bundled_demo_logs_with_a_corrupt_chunk(tmp_path, demo):
    data = demo.read_bytes()
    spans = _chunks(data)
    with LogReader(demo) as r:
        ref = {int(t): _state(f) for t, f in zip(r.times_ns, r, strict=True)}
    assert len(ref) == sum(len(s.frames) for s in spans)
    s = max(spans, key=lambda c: len(c.frames))
    bad = bytearray(data)
    bad[(s.start + s.end) // 2] ^= 0x01
    frames, warns = _read(tmp_path, bytes(bad))
    _expect_intact(frames, ref, spans, [(s.start + s.end) // 2])
    assert frames.keys() == set(ref) - s.frames
    assert any(f"; {len(s.frames)} frames lost" in w for w in warns), warns
