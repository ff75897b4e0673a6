"""ecmp_viz log format: write -> read round trips, random access, interoperability."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from synthetic import synthetic_meta, synthetic_tick

from loaders.errors import LogWriteError
from loaders.reader import LogReader
from loaders.schema import JSON_SCHEMAS, TOPIC_CONTROLLER, TOPIC_META, validation_schema
from loaders.writer import LogWriter, open_log


def write_log(path, n, meta=None, **kw):
    meta = meta or synthetic_meta()
    ticks = [synthetic_tick(i, hand=(i % 7 == 0)) for i in range(n)]
    with LogWriter(path, meta, **kw) as w:
        for i, rec in enumerate(ticks):
            w.write_tick(i * 1_000_000, **rec)
    return meta, ticks


def assert_tick_equal(frame, rec):
    s = rec["state"]
    for k, v in s.items():
        np.testing.assert_array_equal(getattr(frame.state, k), v, err_msg=k)
    for k, v in rec["centroidal"].items():
        np.testing.assert_array_equal(getattr(frame.centroidal, k), v, err_msg=k)
    assert [c.name for c in frame.contacts] == [c["name"] for c in rec["contacts"]]
    for c, r in zip(frame.contacts, rec["contacts"]):
        np.testing.assert_array_equal(c.position_m, r["position_m"])
        if r.get("wrench_N_Nm") is None:
            assert c.wrench_N_Nm is None
        else:
            np.testing.assert_array_equal(c.wrench_N_Nm, r["wrench_N_Nm"])
    ctl = rec["controller"]
    assert frame.controller.phase == ctl["phase"]
    assert frame.controller.vdot == ctl["vdot"]
    np.testing.assert_array_equal(frame.controller.ecmp_cmd_xy_m, ctl["ecmp_cmd_xy_m"])
    if rec["disturbance"] is None:
        assert frame.disturbance is None
    else:
        np.testing.assert_array_equal(frame.disturbance.force_N, rec["disturbance"]["force_N"])
        assert frame.disturbance.body == rec["disturbance"]["body"]


def test_round_trip_exact_and_random_access(tmp_path):
    p = tmp_path / "log.mcap"
    meta, ticks = write_log(p, 1200, max_ticks_per_chunk=250)
    with LogReader(p) as r:
        assert r.warnings == [] and not r.truncated
        assert len(r) == 1200 and r.chunk_count >= 5
        assert r.meta == meta
        np.testing.assert_array_equal(r.times_ns, np.arange(1200) * 1_000_000)
        assert r.duration_ns == 1199 * 1_000_000
        for i in (0, 1, 249, 250, 251, 777, 1199, -1):
            assert_tick_equal(r.frame(i), ticks[i])
        frames = list(r)
        assert [f.index for f in frames] == list(range(1200))
        for f, rec in zip(frames[::37], ticks[::37]):
            assert_tick_equal(f, rec)
        assert r.index_at(250_500_000) == 250
        with pytest.raises(IndexError):
            r.frame(1200)


def test_hand_point_contact_and_scenario_dict(tmp_path):
    p = tmp_path / "log.mcap"
    write_log(p, 10)
    with LogReader(p) as r:
        d = r.scenario_dict(0)  # tick 0 has the hand contact
    assert set(d) >= {
        "mass",
        "com",
        "delta_z",
        "e_z",
        "tau_c",
        "dcm",
        "dcm_desired",
        "ecmp_desired",
        "contacts",
        "k_nom",
        "k_hhv",
    }
    assert d["mass"] == 79.2 and d["delta_z"] == 0.9 and d["k_nom"] == 3.0
    foot, hand = d["contacts"][0], d["contacts"][2]
    assert foot["type"] == "surface" and foot["rotation"] == np.eye(3).tolist()
    assert foot["half_length_x"] == 0.095 and foot["mu"] == 0.4 and foot["f_min"] == 0.0
    assert hand == {
        "type": "point",
        "name": "right_hand",
        "position": [0.3, -0.6, 1.1],
        "normal": [-1.0, 0.0, 0.0],
        "f_n_min": -5.0,
        "f_n_max": 35.0,
        "mu": None,
        "f_t_max": 35.0,
    }
    json.dumps(d, allow_nan=False)  # plain JSON types only


def test_scenario_dict_is_accepted_by_frame_from_dict(tmp_path):
    from ecmp_viz.scenario import frame_from_dict  # a broken module fails here, not skips

    p = tmp_path / "log.mcap"
    meta, ticks = write_log(p, 3)
    with LogReader(p) as r:
        fr = frame_from_dict(r.scenario_dict(0))
    c, ctl = ticks[0]["centroidal"], ticks[0]["controller"]  # as written, not as decoded
    assert fr.mass == meta.mass_kg
    np.testing.assert_array_equal(fr.com, c["com_m"])
    np.testing.assert_array_equal(fr.tau_c, ctl["tau_c_cmd_Nm"])  # the commanded section
    assert fr.e_z == ctl["e_z_cmd_m"]
    assert fr.delta_z == pytest.approx(meta.delta_z_m, rel=1e-12)
    assert len(fr.contacts) == len(ticks[0]["contacts"])


def test_messages_follow_their_json_schema_and_mcap_reads_it(tmp_path):
    jsonschema = pytest.importorskip("jsonschema")
    from mcap.reader import make_reader

    p = tmp_path / "log.mcap"
    write_log(p, 300)
    seen = set()
    with open(p, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {"jsonschema"}
        assert {c.message_encoding for c in summary.channels.values()} == {"json"}
        validators = {}
        for schema, channel, msg in reader.iter_messages():
            d = json.loads(msg.data, parse_constant=lambda s: pytest.fail(s))
            if schema.id not in validators:
                stored = validation_schema(json.loads(schema.data))  # "nullable" -> type lists
                validators[schema.id] = jsonschema.Draft202012Validator(stored)
            validators[schema.id].validate(d)
            seen.add(channel.topic)
    assert seen == set(JSON_SCHEMAS)
    for s in JSON_SCHEMAS.values():
        jsonschema.Draft202012Validator.check_schema(s)


def test_background_writer_writes_the_same_file(tmp_path):
    meta = synthetic_meta()
    ticks = [synthetic_tick(i) for i in range(600)]
    for name, bg in (("a.mcap", False), ("b.mcap", True)):
        with open_log(tmp_path / name, meta, background=bg, max_ticks_per_chunk=200) as w:
            for i, rec in enumerate(ticks):
                w.write_record({"log_time_ns": i * 1000, **rec})
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()


def test_writer_without_controller_and_lz4(tmp_path):
    meta = synthetic_meta(with_controller=False)
    p = tmp_path / "log.mcap"
    with LogWriter(p, meta, compression="lz4") as w:
        for i in range(50):
            w.write_tick(i, **{**synthetic_tick(i, with_controller=False), "controller": None})
    with LogReader(p) as r:
        assert len(r) == 50 and r.frame(3).controller is None
        d = r.scenario_dict(3)
        assert d["e_z"] == 0.0 and "dcm_desired" not in d
        np.testing.assert_array_equal(d["tau_c"], r.frame(3).centroidal.tau_c_Nm)


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda r: r["state"].update(joint_positions=np.zeros(5)), "joint_positions"),
        (lambda r: r["state"].pop("base_quat_wxyz"), "base_quat_wxyz"),
        (lambda r: r["centroidal"].update(dcm_m="x"), "dcm_m"),
        (lambda r: r["contacts"][0].pop("position_m"), "contacts[0].position_m"),
        (lambda r: r["contacts"][0].update(name="nose"), "contacts[0].type"),
        (lambda r: r["contacts"][0].update(mu=math.nan), "contacts[0].mu"),
        (lambda r: r["controller"].update(vdot={"nom": 1.0}), "vdot"),
        (lambda r: r["controller"].update(phase=3), "phase"),
        (lambda r: r.update(controller=None), "controller"),
    ],
)
def test_writer_rejects_bad_records_naming_the_field(tmp_path, mutate, field):
    rec = synthetic_tick(0)
    mutate(rec)
    with LogWriter(tmp_path / "x.mcap", synthetic_meta()) as w:
        with pytest.raises(LogWriteError) as e:
            w.write_tick(0, **rec)
        assert e.value.field == field
        w.write_tick(1, **synthetic_tick(1))  # the writer is still usable
    with LogReader(tmp_path / "x.mcap") as r:
        assert len(r) == 1


def test_writer_rejects_time_going_backwards(tmp_path):
    with LogWriter(tmp_path / "x.mcap", synthetic_meta()) as w:
        w.write_tick(10, **synthetic_tick(0))
        for bad in (10, 5, -1, 1.5):
            with pytest.raises(LogWriteError, match="log_time_ns"):
                w.write_tick(bad, **synthetic_tick(1))


finite_or_not = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.sampled_from([0.0, -0.0, 1e-300, 5e-324, 1.7976931348623157e308, 0.1]),
)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(finite_or_not, min_size=3, max_size=3), st.lists(finite_or_not, min_size=4, max_size=4)
)
def test_any_float_round_trips_and_nonfinite_is_reported(tmp_path_factory, com, vdot):
    p = tmp_path_factory.mktemp("h") / "x.mcap"
    rec = synthetic_tick(0)
    rec["centroidal"]["com_m"] = np.array(com)
    rec["controller"]["vdot"] = dict(zip(("nom", "ankle", "hhv", "cmd"), vdot))
    with LogWriter(p, synthetic_meta()) as w:
        w.write_tick(0, **rec)
    with LogReader(p) as r:
        f = r.frame(0)
    got = f.centroidal.com_m
    for a, b in zip(got, com):
        assert (
            (a == b and math.copysign(1, a) == math.copysign(1, b))
            if math.isfinite(b)
            else math.isnan(a)
        )
    bad_expected = not all(math.isfinite(x) for x in com + vdot)
    assert f.is_finite is not bad_expected
    if not all(math.isfinite(x) for x in com):
        assert "/ecmp/centroidal.com_m" in f.nonfinite_fields
    for k, x in zip(("nom", "ankle", "hhv", "cmd"), vdot):
        assert f.controller.vdot[k] == x if math.isfinite(x) else math.isnan(f.controller.vdot[k])


def test_meta_is_first_and_chunked_alone(tmp_path):
    from mcap.reader import make_reader

    p = tmp_path / "log.mcap"
    write_log(p, 5)
    with open(p, "rb") as f:
        summary = make_reader(f).get_summary()
    first = summary.chunk_indexes[0]
    topics = {summary.channels[c].topic for c in first.message_index_offsets}
    assert topics == {TOPIC_META}
    assert TOPIC_CONTROLLER in {c.topic for c in summary.channels.values()}


FORGETFUL = """
import sys
sys.path.insert(1, sys.argv[2])  # tests/: the synthetic-log fixture
from synthetic import synthetic_meta, synthetic_tick
from loaders.writer import open_log
w = open_log(sys.argv[1], synthetic_meta(), background=True, max_ticks_per_chunk=100)
for i in range(250):
    w.write_tick(i, **synthetic_tick(i))
# no finish(): the process exits normally
"""


def test_background_writer_finishes_the_file_when_the_caller_forgets(tmp_path):
    import subprocess
    import sys

    p = tmp_path / "bg.mcap"
    tests = str(Path(__file__).resolve().parent)
    r = subprocess.run(
        [sys.executable, "-c", FORGETFUL, str(p), tests], capture_output=True, timeout=120
    )
    assert r.returncode == 0, r.stderr
    with LogReader(p) as log:
        assert len(log) == 250 and not log.truncated and log.warnings == []
