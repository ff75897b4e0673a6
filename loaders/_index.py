"""Low-level MCAP layout: where the chunks are, from the summary or a linear scan.

The official ``mcap`` reader trusts the summary and reads short records
without noticing; a crashed writer leaves neither summary nor footer and
possibly a half-written chunk. This module finds every *complete* chunk with
bounded reads (record headers only; chunk bodies are skipped with ``seek``),
so a truncated log is recovered up to its last complete chunk.

Damage is survived, not trusted: every chunk found through the summary is
checked against its own record header (opcode, sizes, compression; its CRC
comes from there); when one does not match (bytes inserted or removed, a
duplicated chunk) the summary is dropped and the file scanned linearly. The
linear scan, on a record that cannot be one (unknown opcode, a chunk whose
sizes disagree), searches forward for the next well-formed chunk record and
notes the skipped bytes in :attr:`McapLayout.damaged`; a record that runs
past the end of the file, with no chunk after it, is the truncation point.
"""

from __future__ import annotations

import io
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import BinaryIO

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.records import Channel, ChunkIndex, Schema

from loaders.errors import EmptyLogError, LogFormatError, NotMcapError

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
OP_CHUNK, OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_DATA_END = 0x06, 0x07, 0x08, 0x0F
_FOOTER_LEN = 1 + 8 + 20
_HDR = struct.Struct("<BQ")
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, len(compression)


@dataclass(frozen=True)
class ChunkInfo:
    """One complete chunk record.

    Attributes:
        offset: file offset of the chunk record (its opcode byte).
        start_ns, end_ns: first and last message log time in the chunk [ns].
        compression: ``""``, ``"zstd"`` or ``"lz4"``.
        data_offset: file offset of the (compressed) records.
        data_size: their size in bytes.
        uncompressed_size: size after decompression.
        uncompressed_crc: CRC32 of the decompressed records (0: not set).
        mi_offset: file offset of the message index block after the chunk (-1: none).
        mi_length: its length in bytes.
    """

    offset: int
    start_ns: int
    end_ns: int
    compression: str
    data_offset: int
    data_size: int
    uncompressed_size: int
    uncompressed_crc: int
    mi_offset: int = -1
    mi_length: int = 0


@dataclass
class McapLayout:
    """What :func:`scan_layout` found.

    Attributes:
        channels, schemas: by id (from the summary, or from chunks read so far).
        chunks: complete chunks, in file order.
        from_summary: the summary section was present and used.
        truncated: the data section ends before its DataEnd record.
        lost_bytes: bytes after the last complete record (0 when not truncated).
        damaged: (file offset, what) of each stretch of bytes the scan skipped
            because it held no well-formed record.
    """

    channels: dict[int, Channel] = field(default_factory=dict)
    schemas: dict[int, Schema] = field(default_factory=dict)
    chunks: list[ChunkInfo] = field(default_factory=list)
    from_summary: bool = False
    truncated: bool = False
    lost_bytes: int = 0
    damaged: list[tuple[int, str]] = field(default_factory=list)


def _read_exact(f: BinaryIO, offset: int, n: int) -> bytes:
    f.seek(offset)
    b = f.read(n)
    if len(b) != n:
        raise EOFError
    return b


def check_magic(path: str | Path, f: BinaryIO, size: int) -> None:
    """Raise a typed error unless the file starts with the MCAP magic."""
    if size == 0:
        raise EmptyLogError(path)
    head = _read_exact(f, 0, min(size, 8))
    if head != MAGIC[: len(head)]:
        raise NotMcapError(path, head)
    if size < 8 + _HDR.size:
        raise LogFormatError(path, f"truncated: only {size} bytes, no complete MCAP record")


def scan_layout(path: str | Path, f: BinaryIO) -> McapLayout:
    """Find channels, schemas and complete chunks of an MCAP file.

    Uses the summary when the footer is intact, else scans the data section
    record by record (seeking over chunk bodies).

    Raises:
        EmptyLogError, NotMcapError, LogFormatError: as named.
    """
    f.seek(0, io.SEEK_END)
    size = f.tell()
    check_magic(path, f, size)
    layout = _from_summary(f, size)
    if layout is not None:
        return layout
    return _linear_scan(f, size)


def _from_summary(f: BinaryIO, size: int) -> McapLayout | None:
    if size < 8 + _FOOTER_LEN + 8:
        return None
    try:
        tail = _read_exact(f, size - 8 - _FOOTER_LEN, _FOOTER_LEN + 8)
    except EOFError:
        return None
    op, length = _HDR.unpack_from(tail)
    if tail[-8:] != MAGIC or op != OP_FOOTER or length != 20:
        return None
    summary_start, _offsets_start, summary_crc = struct.unpack_from("<QQI", tail, 9)
    footer_pos = size - 8 - _FOOTER_LEN
    if summary_start == 0 or not 8 <= summary_start < footer_pos:
        return None
    try:
        data = _read_exact(f, summary_start, footer_pos - summary_start)
    except EOFError:
        return None
    if summary_crc:
        crc = zlib.crc32(tail[: 1 + 8 + 16], zlib.crc32(data))
        if crc != summary_crc:
            return None
    layout = McapLayout(from_summary=True)
    indexes: list[ChunkIndex] = []
    pos = 0
    try:
        while pos < len(data):
            op, length = _HDR.unpack_from(data, pos)
            body = data[pos + 9 : pos + 9 + length]
            if len(body) != length:
                return None
            rs = ReadDataStream(io.BytesIO(body))
            if op == OP_SCHEMA:
                s = Schema.read(rs)
                layout.schemas[s.id] = s
            elif op == OP_CHANNEL:
                c = Channel.read(rs)
                layout.channels[c.id] = c
            elif op == OP_CHUNK_INDEX:
                indexes.append(ChunkIndex.read(rs))
            pos += 9 + length
    except (struct.error, UnicodeDecodeError, EOFError, ValueError):
        return None
    if not indexes:
        return None
    for ci in sorted(indexes, key=lambda c: c.chunk_start_offset):
        head = _chunk_header(f, ci.chunk_start_offset, size)
        if head is None:
            return None  # the summary does not describe this file's data: scan it
        c, _end = head
        if (c.data_size, c.compression, c.uncompressed_size) != (
            ci.compressed_size,
            ci.compression,
            ci.uncompressed_size,
        ):
            return None
        offs = list(ci.message_index_offsets.values())
        layout.chunks.append(
            replace(
                c,
                mi_offset=min(offs) if offs else -1,
                mi_length=ci.message_index_length if offs else 0,
            )
        )
    return layout


_COMPRESSIONS = ("", "zstd", "lz4")


def _chunk_header(f: BinaryIO, pos: int, size: int) -> tuple[ChunkInfo, int] | None:
    """The chunk record at ``pos`` and its end offset, or None if there is none there.

    Checks the opcode, that the record fits in the file, a known compression,
    start <= end and that the record length equals its header plus its data.
    """
    try:
        head = _read_exact(f, pos, min(9 + _CHUNK_HEAD.size + 4 + 8 + 8, size - pos))
    except EOFError:
        return None
    if len(head) < 9 + _CHUNK_HEAD.size + 8 or head[0] != OP_CHUNK:
        return None
    (length,) = struct.unpack_from("<Q", head, 1)
    end = pos + 9 + length
    start, stop, usize, crc, clen = _CHUNK_HEAD.unpack_from(head, 9)
    if end > size or start > stop or clen > 4 or len(head) < 9 + _CHUNK_HEAD.size + clen + 8:
        return None
    try:
        comp = head[9 + _CHUNK_HEAD.size : 9 + _CHUNK_HEAD.size + clen].decode("ascii")
    except UnicodeDecodeError:
        return None
    (dlen,) = struct.unpack_from("<Q", head, 9 + _CHUNK_HEAD.size + clen)
    doff = pos + 9 + _CHUNK_HEAD.size + clen + 8
    if comp not in _COMPRESSIONS or doff + dlen != end:
        return None
    return ChunkInfo(pos, start, stop, comp, doff, dlen, usize, crc), end


def _resync(f: BinaryIO, pos: int, size: int) -> int | None:
    """Offset of the next well-formed chunk record after ``pos`` (None: there is none)."""
    block = 1 << 20
    at = pos + 1
    while at < size:
        f.seek(at)
        buf = f.read(block + 64)
        i = buf.find(bytes([OP_CHUNK]))
        while i != -1 and i < block:
            if _chunk_header(f, at + i, size) is not None:
                return at + i
            i = buf.find(bytes([OP_CHUNK]), i + 1)
        at += block
    return None


def _linear_scan(f: BinaryIO, size: int) -> McapLayout:
    layout = McapLayout()
    pos = 8
    pending: ChunkInfo | None = None  # chunk whose message index block is being read
    mi_start = -1
    data_end = False
    while True:
        if pos + 9 > size:
            break
        op, length = _HDR.unpack(_read_exact(f, pos, 9))
        end = pos + 9 + length
        chunk = _chunk_header(f, pos, size) if op == OP_CHUNK else None
        if end > size or not OP_HEADER <= op <= OP_DATA_END or (op == OP_CHUNK and chunk is None):
            # not a record: damage (skip to the next chunk record) or the cut of a truncation
            nxt = _resync(f, pos, size)
            if pending is not None:
                layout.chunks.append(pending if end > size else _with_mi(pending, mi_start, pos))
                pending = None
            if nxt is None:
                break
            layout.damaged.append((pos, f"{nxt - pos} bytes without a valid record"))
            pos = nxt
            continue
        if op != OP_MESSAGE_INDEX and pending is not None:
            layout.chunks.append(_with_mi(pending, mi_start, pos))
            pending = None
        if chunk is not None:
            pending = chunk[0]
            mi_start = end
        elif op in (OP_SCHEMA, OP_CHANNEL):
            rs = ReadDataStream(io.BytesIO(_read_exact(f, pos + 9, length)))
            try:
                if op == OP_SCHEMA:
                    s = Schema.read(rs)
                    layout.schemas[s.id] = s
                else:
                    c = Channel.read(rs)
                    layout.channels[c.id] = c
            except (struct.error, UnicodeDecodeError, EOFError, ValueError):
                layout.damaged.append((pos, "unreadable schema or channel record"))
        elif op in (OP_DATA_END, OP_FOOTER):
            data_end = True
            pos = end
            break
        pos = end
    if pending is not None:
        # the file ends inside (or right after) this chunk's message index: it may
        # be incomplete, so the reader indexes the chunk from its records instead
        layout.chunks.append(pending)
    layout.truncated = not data_end
    layout.lost_bytes = size - pos if not data_end else 0
    return layout


def _with_mi(c: ChunkInfo, start: int, stop: int) -> ChunkInfo:
    if stop <= start:
        return c
    return ChunkInfo(
        c.offset,
        c.start_ns,
        c.end_ns,
        c.compression,
        c.data_offset,
        c.data_size,
        c.uncompressed_size,
        c.uncompressed_crc,
        start,
        stop - start,
    )


def read_message_index(f: BinaryIO, c: ChunkInfo) -> dict[int, np.ndarray]:
    """Log times [ns] (uint64, file order) of each channel's messages in a chunk.

    Returns an empty dict when the chunk has no (complete, well-formed) message index.
    """
    return {ch: tv[0] for ch, tv in read_message_index_entries(f, c).items()}


def read_message_index_entries(
    f: BinaryIO, c: ChunkInfo
) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Per channel, (log times [ns], record offsets in the decompressed chunk), uint64.

    The offsets point at each message record's opcode byte (MCAP message index). Not
    protected by any CRC: a reader that uses them checks the record it finds there.
    Empty when the chunk has no (complete, well-formed) message index.
    """
    if c.mi_offset < 0:
        return {}
    try:
        block = _read_exact(f, c.mi_offset, c.mi_length)
        out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        pos = 0
        while pos + 9 <= len(block):
            op, length = _HDR.unpack_from(block, pos)
            if op == OP_MESSAGE_INDEX and length >= 6:
                ch, n = struct.unpack_from("<HI", block, pos + 9)
                pairs = np.frombuffer(block, dtype="<u8", count=n // 8, offset=pos + 15)
                out[ch] = (pairs[0::2], pairs[1::2])
            pos += 9 + length
    except (EOFError, struct.error, ValueError):
        return {}
    return out


def read_chunk(f: BinaryIO, c: ChunkInfo, path: str | Path) -> bytes:
    """Decompressed records of a chunk.

    Raises:
        LogFormatError: unknown compression, or data that does not decompress.
    """
    raw = _read_exact(f, c.data_offset, c.data_size)
    try:
        if c.compression == "zstd":
            import zstandard

            data = zstandard.ZstdDecompressor().decompress(raw, max_output_size=c.uncompressed_size)
        elif c.compression == "lz4":
            import lz4.frame

            data = lz4.frame.decompress(raw)
        elif c.compression == "":
            data = raw
        else:
            raise LogFormatError(
                path, f"chunk at {c.offset}: unknown compression {c.compression!r}"
            )
    except LogFormatError:
        raise
    except Exception as e:  # noqa: BLE001 - any codec error means a corrupt chunk
        raise LogFormatError(path, f"chunk at {c.offset}: cannot decompress: {e}") from None
    if len(data) != c.uncompressed_size:
        raise LogFormatError(path, f"chunk at {c.offset}: decompressed size mismatch")
    if c.uncompressed_crc and zlib.crc32(data) != c.uncompressed_crc:
        raise LogFormatError(path, f"chunk at {c.offset}: CRC mismatch")
    return data


def iter_chunk_records(data: bytes) -> Iterator[tuple[int, int, int]]:
    """``(opcode, body_offset, body_length)`` of each record in decompressed chunk data."""
    pos = 0
    n = len(data)
    unpack = _HDR.unpack_from
    while pos + 9 <= n:
        op, length = unpack(data, pos)
        if pos + 9 + length > n:
            return
        yield op, pos + 9, length
        pos += 9 + length


def parse_channel_or_schema(data: bytes, op: int, off: int, length: int) -> Channel | Schema:
    """Parse a Channel or Schema record body found in a chunk."""
    rs = ReadDataStream(io.BytesIO(data[off : off + length]))
    return Channel.read(rs) if op == OP_CHANNEL else Schema.read(rs)


_MSG = struct.Struct("<HIQ")  # channel id, sequence, log time


def message_head(data: bytes, off: int) -> tuple[int, int]:
    """``(channel_id, log_time_ns)`` of a Message record body."""
    ch, _seq, t = _MSG.unpack_from(data, off)
    return ch, t


MESSAGE_DATA_OFFSET = 22  # channel 2 + sequence 4 + log time 8 + publish time 8
