"""ecmp_viz log reader on bad input: each case a typed error or a warning + partial result."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer
from synthetic import synthetic_meta, synthetic_tick

from loaders.errors import (
    EmptyLogError,
    LogFormatError,
    LogTruncatedWarning,
    MissingChannelsError,
    NotMcapError,
    SchemaVersionError,
)
from loaders.reader import LogReader
from loaders.schema import (
    CHANNEL_VERSION_KEY,
    REQUIRED_TOPICS,
    TOPIC_CONTROLLER,
    TOPIC_META,
    schema_bytes,
)
from loaders.writer import LogWriter


def write_log(path, n, **kw):
    ticks = [synthetic_tick(i) for i in range(n)]
    with LogWriter(path, synthetic_meta(), **kw) as w:
        for i, rec in enumerate(ticks):
            w.write_tick(i * 1_000_000, **rec)
    return ticks


def test_empty_file(tmp_path):
    p = tmp_path / "empty.mcap"
    p.write_bytes(b"")
    with pytest.raises(EmptyLogError, match="empty.mcap: file is empty"):
        LogReader(p)


@pytest.mark.parametrize(
    "content", [b"hello world, not an mcap file", b"\x89PNG\r\n\x1a\n" * 4, b"x"]
)
def test_not_mcap(tmp_path, content):
    p = tmp_path / "photo.mcap"
    p.write_bytes(content)
    with pytest.raises(NotMcapError, match="photo.mcap: not an MCAP file"):
        LogReader(p)


def test_mcap_from_another_tool_names_missing_channels(tmp_path):
    p = tmp_path / "other.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("foo.Bar", "jsonschema", b"{}")
        ch = w.register_channel("/camera/info", "json", sid)
        for i in range(10):
            w.add_message(ch, i, b"{}", i)
        w.finish()
    with pytest.raises(MissingChannelsError) as e:
        LogReader(p)
    assert e.value.missing == REQUIRED_TOPICS
    assert e.value.found == ("/camera/info",)
    assert "/ecmp/state" in str(e.value) and "/camera/info" in str(e.value)


def test_truncated_at_many_offsets_keeps_every_complete_frame(tmp_path):
    p = tmp_path / "full.mcap"
    ticks = write_log(p, 400, max_ticks_per_chunk=40)
    data = p.read_bytes()
    with LogReader(p) as r:
        ref_times = r.times_ns.copy()
    cut = tmp_path / "cut.mcap"
    offsets = sorted(set(np.linspace(9, len(data) - 1, 60).astype(int).tolist()))
    last = -1
    for off in offsets:
        cut.write_bytes(data[:off])
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                r = LogReader(cut)
            except LogFormatError as e:
                assert last == -1, f"offset {off}: error after frames were readable: {e}"
                assert "truncated" in str(e)
                continue
        with r:
            n = len(r)
            assert n >= last, f"offset {off}: fewer frames than at a shorter cut"
            last = n
            np.testing.assert_array_equal(r.times_ns, ref_times[:n])
            assert n % 40 == 0  # whole chunks only
            if r.truncated:
                assert [w.category for w in caught] == [LogTruncatedWarning]
                assert f"recovered {n} complete frames" in r.warnings[0]
            if n:
                f = r.frame(n - 1)
                np.testing.assert_array_equal(
                    f.state.joint_positions, ticks[n - 1]["state"]["joint_positions"]
                )
                assert sum(1 for _ in r) == n
    assert last == 400


def test_summary_cut_after_data_end_reads_everything_without_warning(tmp_path):
    p = tmp_path / "full.mcap"
    write_log(p, 100, max_ticks_per_chunk=30)
    with open(p, "rb") as f:
        from mcap.reader import make_reader

        summary_start = make_reader(f).get_summary()  # noqa: F841 - summary exists
    data = p.read_bytes()
    # DataEnd record is 13 bytes (opcode, length 4, crc); find it before the summary
    idx = data.rfind(b"\x0f\x04\x00\x00\x00\x00\x00\x00\x00")
    cut = tmp_path / "nosummary.mcap"
    cut.write_bytes(data[: idx + 13])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with LogReader(cut) as r:
            assert len(r) == 100 and not r.truncated and r.warnings == []


TESTS = str(Path(__file__).resolve().parent)
CRASH = """
import os, signal, sys
sys.path.insert(1, sys.argv[2])  # tests/: the synthetic-log fixture
from synthetic import synthetic_meta, synthetic_tick
from loaders.writer import LogWriter
w = LogWriter(sys.argv[1], synthetic_meta(), max_ticks_per_chunk=100)
for i in range(1050):
    w.write_tick(i * 1_000_000, **synthetic_tick(i))
os.kill(os.getpid(), signal.SIGKILL)   # no finish(), Python buffers lost
"""


def test_writer_killed_without_finish(tmp_path):
    p = tmp_path / "crash.mcap"
    r = subprocess.run(
        [sys.executable, "-c", CRASH, str(p), TESTS], capture_output=True, timeout=120
    )
    assert r.returncode == -signal.SIGKILL, r.stderr
    with pytest.warns(LogTruncatedWarning, match="recovered 1000 complete frames"):
        log = LogReader(p)
    with log:
        assert len(log) == 1000  # ten closed chunks; the 50 ticks in progress are lost
        assert log.frame(-1).log_time_ns == 999_000_000
        assert log.meta.robot_name == "toro-synthetic"


def test_crash_before_first_tick_still_has_metadata(tmp_path):
    p = tmp_path / "crash0.mcap"
    code = CRASH.replace("range(1050)", "range(0)")
    r = subprocess.run(
        [sys.executable, "-c", code, str(p), TESTS], capture_output=True, timeout=120
    )
    assert r.returncode == -signal.SIGKILL, r.stderr
    with pytest.warns(LogTruncatedWarning, match="recovered 0 complete frames"):
        log = LogReader(p)
    assert len(log) == 0 and log.meta.joint_names[0] == "joint_00"
    log.close()


def test_nan_frames_are_flagged_and_file_stays_strict_json(tmp_path):
    p = tmp_path / "nan.mcap"
    bad = {3, 4, 10}
    with LogWriter(p, synthetic_meta()) as w:
        for i in range(20):
            rec = synthetic_tick(i)
            if i in bad:
                rec["centroidal"]["dcm_m"] = np.array([np.nan, 0.0, np.inf])
                rec["state"]["joint_velocities"][2] = -np.inf
            w.write_tick(i, **rec)
    with LogReader(p) as r:
        flagged = {f.index for f in r if not f.is_finite}
        assert flagged == bad
        f = r.frame(3)
        assert set(f.nonfinite_fields) == {"/ecmp/centroidal.dcm_m", "/ecmp/state.joint_velocities"}
        assert np.isnan(f.centroidal.dcm_m[0]) and np.isnan(f.centroidal.dcm_m[2])
    from mcap.reader import make_reader

    with open(p, "rb") as fh:
        for _s, _c, m in make_reader(fh).iter_messages():
            json.loads(m.data, parse_constant=lambda s: pytest.fail(f"non-JSON constant {s}"))


def test_frames_without_contact(tmp_path):
    p = tmp_path / "flight.mcap"
    with LogWriter(p, synthetic_meta()) as w:
        for i in range(5):
            rec = synthetic_tick(i)
            if i >= 2:
                rec["contacts"] = (
                    [] if i == 2 else [{**c, "active": False} for c in rec["contacts"]]
                )
            w.write_tick(i, **rec)
    with LogReader(p) as r:
        assert r.frame(2).contacts == ()
        assert r.scenario_dict(2)["contacts"] == []
        assert r.scenario_dict(3)["contacts"] == []  # inactive contacts are not constraints
        assert len(r.frame(3).contacts) == 2 and not r.frame(3).contacts[0].active


def _foreign_versioned_log(path, version):
    meta = synthetic_meta().to_json()
    meta["schema_version"] = version
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        ids = {}
        for t in (*REQUIRED_TOPICS, TOPIC_CONTROLLER):
            sid = w.register_schema(t, "jsonschema", schema_bytes(t))
            ids[t] = w.register_channel(t, "json", sid, {CHANNEL_VERSION_KEY: version})
        w.add_message(ids[TOPIC_META], 0, json.dumps(meta).encode(), 0)
        w.finish()


def test_newer_major_schema_is_rejected(tmp_path):
    p = tmp_path / "future.mcap"
    _foreign_versioned_log(p, "ecmp_viz/2.0")
    with pytest.raises(SchemaVersionError) as e:
        LogReader(p)
    assert e.value.found == "ecmp_viz/2.0" and "future.mcap" in str(e.value)


def test_newer_minor_schema_is_read(tmp_path):
    p = tmp_path / "minor.mcap"
    _foreign_versioned_log(p, "ecmp_viz/1.9")
    with LogReader(p) as r:
        assert len(r) == 0 and r.meta.schema_version == "ecmp_viz/1.9"


def test_garbage_version_is_a_format_error(tmp_path):
    p = tmp_path / "garbage.mcap"
    _foreign_versioned_log(p, "v1")
    with pytest.raises(LogFormatError, match="bad schema version"):
        LogReader(p)
