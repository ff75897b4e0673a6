"""Read a rosbag2 bag as ``ros2 bag record`` leaves it, with the ``rosbags`` library.

Layouts (each checked in ``tests/test_import_ros2_layouts.py`` on bags written
by the ``rosbags`` writer):

* a bag directory with ``metadata.yaml`` (one or several split files,
  storage ``mcap`` or ``sqlite3``, compression ``file``/``message`` zstd);
* a directory without ``metadata.yaml`` (the recorder was killed before it
  wrote it): its ``*.mcap`` / ``*.db3`` files in name order, with a warning;
* one ``.mcap`` or ``.db3`` file, or a whole-file ``.mcap.zstd`` / ``.db3.zstd``;
* an interrupted MCAP (no footer, a cut chunk): every complete message before
  the cut is kept (also from the readable part of a cut zstd/lz4 chunk), and a
  warning says where the bag was cut; a cut ``.db3`` likewise keeps the
  messages stored before its first missing page.

``rosbags`` reads the intact storages and decodes CDR without ROS: its
typestore gets the definitions stored in the bag and, for bags that store none
(older sqlite3 bags), the ROS 2 Humble standard messages. Only the recovery of
cut files is ours: MCAP records are parsed with the ``mcap`` package's
readers, a cut sqlite3 file is read with the standard ``sqlite3`` module.
"""

from __future__ import annotations

import io
import tempfile
from collections.abc import Collection, Iterator
from contextlib import ExitStack, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from loaders.errors import LogFormatError

#: A whole-file zstd bag may not decompress to more than this [bytes].
MAX_DECOMPRESSED_BYTES = 8 << 30
STORAGE_SUFFIXES = (".mcap", ".db3")


@dataclass
class BagContents:
    """Decoded messages of the wanted topics.

    Attributes:
        types: topic -> message type (every topic of the bag).
        messages: wanted topic -> [(log_time_ns, decoded message)], in time order.
        warnings: what was guessed or lost (cut file, missing metadata.yaml).
    """

    types: dict[str, str] = field(default_factory=dict)
    messages: dict[str, list[tuple[int, Any]]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


def _err(path: Path, what: str) -> LogFormatError:
    return LogFormatError(path, what)


def _storage_files(bag: Path, out: BagContents) -> tuple[list[Path], str | None]:
    """The storage files of a bag path and the metadata's compression mode."""
    if bag.is_file():
        return [bag], None
    meta = bag / "metadata.yaml"
    if meta.is_file():
        from ruamel.yaml import YAML, YAMLError

        try:
            info = YAML(typ="safe").load(meta.read_text())["rosbag2_bagfile_information"]
            names = [Path(str(p)).name for p in info["relative_file_paths"]]
            mode = str(info.get("compression_mode") or "").lower() or None
        except (OSError, YAMLError, KeyError, TypeError, ValueError) as e:
            raise _err(
                meta,
                f"not a rosbag2 metadata.yaml ({e}); delete it to read the storage files alone",
            ) from None
        files = [bag / n for n in names]
        missing = [f.name for f in files if not f.exists()]
        if missing:
            raise _err(meta, f"storage file(s) {missing} listed but missing")
        return files, None if mode == "none" else mode
    files = sorted(
        p for p in bag.iterdir() if p.name.endswith(STORAGE_SUFFIXES + (".mcap.zstd", ".db3.zstd"))
    )
    if not files:
        raise _err(
            bag, "a directory without metadata.yaml and without .mcap/.db3 files: not a rosbag2 bag"
        )
    out.warnings.append(
        f"{bag}: no metadata.yaml (the recording was interrupted before rosbag2 wrote it?); "
        f"reading {', '.join(f.name for f in files)} in name order"
    )
    return files, None


def _decompress_file(src: Path, tmp: Path, out: BagContents) -> Path:
    """Stream-decompress a whole-file zstd bag into ``tmp``; a cut file keeps its prefix."""
    import zstandard

    dst = tmp / src.name[: -len(".zstd")]
    total = 0
    try:
        with open(src, "rb") as fi, open(dst, "wb") as fo:
            reader = zstandard.ZstdDecompressor().stream_reader(fi, read_across_frames=True)
            while chunk := reader.read(1 << 20):
                total += len(chunk)
                if total > MAX_DECOMPRESSED_BYTES:
                    raise _err(src, f"decompresses to more than {MAX_DECOMPRESSED_BYTES} bytes")
                fo.write(chunk)
    except zstandard.ZstdError as e:
        if total == 0:
            raise _err(src, f"not a zstd file ({e}); a .zstd bag is one zstd stream") from None
        out.warnings.append(f"{src}: zstd stream cut after {total} bytes ({e})")
    return dst


def _typestore(connections: list[Any]) -> Any:
    """A rosbags typestore: the bag's own definitions over the ROS 2 Humble messages."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    typs = dict(get_typestore(Stores.ROS2_HUMBLE).fielddefs)
    for c in connections:
        fmt = getattr(c.msgdef.format, "name", "")
        if fmt == "MSG" and c.msgdef.data:
            with suppress(Exception):  # a broken definition: fall back to the standard one
                typs.update(get_types_from_msg(c.msgdef.data, c.msgtype))
    store = get_typestore(Stores.EMPTY)
    store.register(typs)
    return store


def _read_storage(path: Path, topics: Collection[str], mode: str | None, out: BagContents) -> None:
    """One .mcap/.db3 file through rosbags; a cut MCAP goes to :func:`_recover_mcap`."""
    from rosbags.rosbag2 import Reader, ReaderError

    try:
        reader = Reader(path)
        reader.open()
    except ReaderError as e:
        if path.suffix == ".mcap" and not str(e).startswith(("File magic", "Profile")):
            _recover_mcap(path, topics, out, reason=str(e))
            return
        if path.suffix == ".db3" and _recover_db3(path, topics, out, reason=str(e)):
            return
        raise _err(path, _advice(path, str(e))) from None
    except Exception as e:  # noqa: BLE001 - apsw/sqlite raise their own error types
        if path.suffix == ".db3" and _recover_db3(path, topics, out, reason=str(e)):
            return
        raise _err(path, _advice(path, f"{type(e).__name__}: {e}")) from None
    try:
        conns = reader.connections
        for c in conns:
            out.types.setdefault(c.topic, c.msgtype)
        store = _typestore(conns)
        want = [c for c in conns if c.topic in topics]
        n = 0
        try:
            for c, t, raw in reader.messages(connections=want) if want else ():
                if mode == "message":
                    import zstandard

                    raw = zstandard.ZstdDecompressor().decompress(raw)
                out.messages.setdefault(c.topic, []).append(
                    (t, _decode(store, raw, c.msgtype, c.topic, t, path))
                )
                n += 1
        except LogFormatError:
            raise
        except Exception as e:  # noqa: BLE001 - a damaged sqlite page or record
            out.warnings.append(f"{path}: bag cut or damaged after {n} messages ({e}); kept them")
    finally:
        with suppress(Exception):
            reader.close()


def _decode(store: Any, raw: bytes, msgtype: str, topic: str, t: int, path: Path) -> Any:
    try:
        return store.deserialize_cdr(bytes(raw), msgtype)
    except KeyError:
        raise _err(
            path,
            f"{topic}: type {msgtype} has no definition in the bag and is not a "
            "standard ROS 2 message; record with a rosbag2 that stores definitions "
            "(Iron or later, or the mcap storage)",
        ) from None
    except Exception as e:  # noqa: BLE001 - rosbags raises several serde errors
        raise _err(
            path,
            f"{topic} at t={t} ns: cannot decode as {msgtype} ({e}); the bag's "
            "message definition does not match its data",
        ) from None


def _advice(path: Path, err: str) -> str:
    if path.suffix == ".db3":
        return (
            f"sqlite bag: {err}; if the recorder was killed, run `sqlite3 {path.name} "
            "'.recover'` into a new .db3, or re-record with the mcap storage"
        )
    if err.startswith("Profile"):
        return f"not a ROS 2 bag (MCAP profile is not ros2; ecmp-viz logs need no import): {err}"
    if path.suffix == ".bag":
        return f"ROS 1 bag: convert it first (`rosbags-convert --src {path.name}`)"
    return f"cannot read ROS 2 bag: {err}"


def _recover_mcap(path: Path, topics: Collection[str], out: BagContents, reason: str) -> None:
    """Every complete message of a cut MCAP (no footer, maybe a cut last chunk)."""
    from mcap.records import Channel, Chunk, Footer, Message, Schema
    from mcap.stream_reader import StreamReader, breakup_chunk
    from rosbags.interfaces import MessageDefinition, MessageDefinitionFormat

    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    msgs: list[Message] = []
    size = path.stat().st_size
    complete, cut_at = False, None

    def take(rec: Any) -> None:
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, Message):
            msgs.append(rec)

    with open(path, "rb") as f:
        sr = StreamReader(f, emit_chunks=True, record_size_limit=size)
        pos = 0  # where the record being read starts
        try:
            for rec in sr.records:
                if isinstance(rec, Chunk):
                    for r in breakup_chunk(rec, validate_crc=True):
                        take(r)
                elif isinstance(rec, Footer):
                    complete = True
                else:
                    take(rec)
                pos = sr._stream.count
        except Exception:  # noqa: BLE001 - the record at the cut is incomplete or damaged
            cut_at = pos
            for r in _partial_record(f, pos):
                take(r)
    if not channels:
        raise _err(path, f"cannot read ROS 2 bag ({reason}) and no channel before the cut")

    class _Conn:  # what _typestore needs of a rosbags connection
        def __init__(self, ch: Channel) -> None:
            s = schemas.get(ch.schema_id)
            self.topic, self.msgtype = ch.topic, s.name if s else ""
            fmt = (
                MessageDefinitionFormat.MSG
                if s and s.encoding == "ros2msg"
                else (MessageDefinitionFormat.NONE)
            )
            self.msgdef = MessageDefinition(fmt, s.data.decode("utf-8", "replace") if s else "")

    conns = {cid: _Conn(ch) for cid, ch in channels.items()}
    for c in conns.values():
        out.types.setdefault(c.topic, c.msgtype)
    store = _typestore(list(conns.values()))
    kept = 0
    for m in sorted(msgs, key=lambda m: m.log_time):
        cm = conns.get(m.channel_id)
        if cm is None or cm.topic not in topics:
            continue
        try:
            out.messages.setdefault(cm.topic, []).append(
                (m.log_time, store.deserialize_cdr(m.data, cm.msgtype))
            )
            kept += 1
        except Exception:  # noqa: BLE001 - a message cut by the end of the file
            continue
    if not complete:
        where = (
            f"inside the record at byte {cut_at} of {size}"
            if cut_at is not None
            else f"after {size} bytes"
        )
        last = max((m.log_time for m in msgs), default=0)
        out.warnings.append(
            f"{path}: bag was cut {where} (recording interrupted: {reason}); kept "
            f"{kept} complete messages of the mapped topics, up to t={last} ns"
        )


def _recover_db3(path: Path, topics: Collection[str], out: BagContents, reason: str) -> bool:
    """Messages of a cut sqlite3 bag, in insertion order, up to the first missing page.

    A copy is padded to the size its header declares (SQLite then opens it)
    and read with the standard ``sqlite3`` module until the first damaged page.
    Returns False when nothing is readable (no topics table).
    """
    import sqlite3

    from rosbags.interfaces import MessageDefinition, MessageDefinitionFormat

    raw_head = path.read_bytes()[:100]
    if len(raw_head) < 100 or not raw_head.startswith(b"SQLite format 3\x00"):
        return False
    page = int.from_bytes(raw_head[16:18], "big")
    page = 65536 if page == 1 else page
    declared = int.from_bytes(raw_head[28:32], "big") * page
    size = path.stat().st_size
    if not size < declared <= MAX_DECOMPRESSED_BYTES:
        return False
    with tempfile.TemporaryDirectory() as tmp:
        padded = Path(tmp) / path.name
        with open(path, "rb") as fi, open(padded, "wb") as fo:
            while chunk := fi.read(1 << 20):
                fo.write(chunk)
            # 0xFF, not zeros: a missing overflow page then points past the file and the
            # row fails, where zeros would end the blob early and return padding as data
            left = declared - size
            while left > 0:
                fo.write(b"\xff" * min(left, 1 << 20))
                left -= 1 << 20
        con = sqlite3.connect(f"file:{padded}?mode=ro&immutable=1", uri=True)
        try:
            try:
                tops = con.execute("SELECT id, name, type FROM topics").fetchall()
            except sqlite3.DatabaseError:
                return False
            defs: dict[str, str] = {}
            try:
                for typ, enc, text in con.execute(
                    "SELECT topic_type, encoding, encoded_message_definition FROM "
                    "message_definitions"
                ):
                    if enc == "ros2msg":
                        defs[str(typ)] = str(text)
            except sqlite3.DatabaseError:
                pass

            class _Conn:
                def __init__(self, topic: str, msgtype: str) -> None:
                    self.topic, self.msgtype = topic, msgtype
                    d = defs.get(msgtype, "")
                    fmt = MessageDefinitionFormat.MSG if d else MessageDefinitionFormat.NONE
                    self.msgdef = MessageDefinition(fmt, d)

            conns = {int(i): _Conn(str(n), str(t)) for i, n, t in tops}
            for c in conns.values():
                out.types.setdefault(c.topic, c.msgtype)
            store = _typestore(list(conns.values()))
            kept = 0
            try:
                for tid, t, data in con.execute(
                    "SELECT topic_id, timestamp, data FROM messages ORDER BY id"
                ):
                    row = conns.get(int(tid))
                    if row is None or row.topic not in topics:
                        continue
                    try:
                        msg = _decode(store, data, row.msgtype, row.topic, int(t), path)
                    except LogFormatError:
                        break  # a row reaching into the missing pages
                    out.messages.setdefault(row.topic, []).append((int(t), msg))
                    kept += 1
            except sqlite3.DatabaseError:
                pass
        finally:
            con.close()
    out.warnings.append(
        f"{path}: bag was cut: {size} of {declared} bytes ({reason}); kept {kept} messages "
        "of the mapped topics before the first missing page"
    )
    return True


def _partial_record(f: Any, pos: int) -> Iterator[Any]:
    """Records of the readable prefix of the cut chunk that starts at ``pos``, if it is one."""
    from mcap.data_stream import ReadDataStream
    from mcap.opcode import Opcode
    from mcap.records import Chunk

    f.seek(pos)
    rest = f.read()
    if len(rest) < 9 or rest[0] != Opcode.CHUNK:
        return iter(())
    try:
        chunk = Chunk.read(ReadDataStream(io.BytesIO(rest[9:])))
    except Exception:  # noqa: BLE001 - the chunk header itself is cut
        return iter(())
    return _partial_chunk(chunk)


def _partial_chunk(chunk: Any) -> Iterator[Any]:
    """Records of the readable prefix of a cut chunk, parsed by ``mcap``'s record types."""
    from mcap.data_stream import ReadDataStream
    from mcap.opcode import Opcode
    from mcap.records import Channel, Message, Schema

    data = bytes(chunk.data)
    try:
        if chunk.compression == "zstd":
            import zstandard

            data = zstandard.ZstdDecompressor().decompressobj().decompress(data)
        elif chunk.compression == "lz4":
            import lz4.frame

            data = lz4.frame.LZ4FrameDecompressor().decompress(data)
    except Exception:  # noqa: BLE001 - nothing readable in this chunk
        return
    off = 0
    while off + 9 <= len(data):
        op, n = data[off], int.from_bytes(data[off + 1 : off + 9], "little")
        if off + 9 + n > len(data):
            return
        s = ReadDataStream(io.BytesIO(data[off + 9 : off + 9 + n]))
        try:
            if op == Opcode.SCHEMA:
                yield Schema.read(s)
            elif op == Opcode.CHANNEL:
                yield Channel.read(s)
            elif op == Opcode.MESSAGE:
                yield Message.read(s, n)
        except Exception:  # noqa: BLE001 - a malformed record ends the readable prefix
            return
        off += 9 + n


def read_bag(bag: str | Path, topics: Collection[str]) -> BagContents:
    """Decoded messages of ``topics`` from a rosbag2 bag in any layout (module docstring).

    Raises:
        LogFormatError: not a bag, or unreadable, with what to do about it.
    """
    bag = Path(bag)
    if not bag.exists():
        raise _err(bag, "no such file or directory")
    out = BagContents()
    with ExitStack() as stack:
        files, mode = _storage_files(bag, out)
        for f in files:
            if f.suffix == ".zstd" or (bag.is_file() and f.name.endswith(".zstd")):
                if not f.name.endswith(tuple(s + ".zstd" for s in STORAGE_SUFFIXES)):
                    raise _err(f, "a .zstd bag must be .mcap.zstd or .db3.zstd")
                tmp = Path(stack.enter_context(tempfile.TemporaryDirectory()))
                f = _decompress_file(f, tmp, out)
            elif f.suffix not in STORAGE_SUFFIXES:
                raise _err(f, _advice(f, "expected a bag directory, .mcap, .db3 or .zstd file"))
            _read_storage(f, topics, mode, out)
    for t in out.messages:
        out.messages[t].sort(key=lambda x: x[0])
    return out


__all__ = ["BagContents", "read_bag"]
