"""The controller's optional ``law`` object (schema 1.2): the τ_c and e_z the ankle QP
(eq. 64) saw, logged next to the realisable commands. Round trips with and without it,
logs written before it (schema 1.1) and by other tools, bad records, any float."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.writer import Writer
from synthetic import synthetic_meta, synthetic_tick

from loaders._encode import jsonable
from loaders.errors import FrameRecordError, LogWriteError
from loaders.reader import LogReader
from loaders.schema import (
    CHANNEL_VERSION_KEY,
    JSON_SCHEMAS,
    TICK_TOPICS,
    TOPIC_CONTROLLER,
    TOPIC_META,
    schema_bytes,
    validation_schema,
)
from loaders.writer import LogWriter, open_log


def _write(path, ticks, background=False):
    with open_log(path, synthetic_meta(), background=background, max_ticks_per_chunk=40) as w:
        for i, rec in enumerate(ticks):
            w.write_record({"log_time_ns": i * 1_000_000, **rec})


def _ticks(n):
    return [synthetic_tick(i, law=i % 3 != 0) for i in range(n)]


@pytest.mark.parametrize("lazy", [False, True])
def test_law_round_trips_exactly_where_present_and_is_none_where_absent(tmp_path, lazy):
    ticks = _ticks(120)
    p = tmp_path / "law.mcap"
    _write(p, ticks)
    with LogReader(p, lazy=lazy) as r:
        assert len(r) == 120 and r.warnings == []
        for i, rec in enumerate(ticks):
            f = r.frame(i)
            ctl, law = f.controller, rec["controller"].get("law")
            assert f.is_finite
            if law is None:
                assert ctl.tau_c_law_Nm is None and ctl.e_z_law_m is None
            else:
                np.testing.assert_array_equal(ctl.tau_c_law_Nm, law["tau_c_Nm"])
                assert ctl.e_z_law_m == law["e_z_m"]
            # the commands are untouched by the law object
            np.testing.assert_array_equal(ctl.tau_c_cmd_Nm, rec["controller"]["tau_c_cmd_Nm"])
            assert ctl.e_z_cmd_m == rec["controller"]["e_z_cmd_m"]


def test_background_writer_writes_the_law_as_the_eager_one(tmp_path):
    ticks = _ticks(90)
    _write(tmp_path / "a.mcap", ticks)
    _write(tmp_path / "b.mcap", ticks, background=True)
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()


def test_a_tick_without_law_is_written_as_before_the_law_existed(tmp_path):
    """The fast template writes no ``law`` key when there is none, and the controller
    message of a tick with one parses to the same JSON as json.dumps of the record."""
    p = tmp_path / "x.mcap"
    ticks = [synthetic_tick(0), synthetic_tick(1, law=True)]
    _write(p, ticks)
    from mcap.reader import make_reader

    with open(p, "rb") as f:
        msgs = [
            json.loads(m.data)
            for _, ch, m in make_reader(f).iter_messages(log_time_order=True)
            if ch.topic == TOPIC_CONTROLLER
        ]
    assert "law" not in msgs[0]
    assert msgs[1]["law"] == jsonable(ticks[1]["controller"]["law"])
    assert msgs[1] == jsonable(ticks[1]["controller"])


_ABSENT = object()


def _old_log(path, law_value=_ABSENT, version="ecmp_viz/1.1"):
    """A log as written before schema 1.2 (or by another tool), with the stock MCAP writer
    and json.dumps: no ``law`` in the controller (else ``law_value`` as its ``law``)."""
    meta = synthetic_meta().to_json()
    meta["schema_version"] = version
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        ids = {}
        for t in (TOPIC_META, *TICK_TOPICS):
            sid = w.register_schema(t, "jsonschema", schema_bytes(t))
            ids[t] = w.register_channel(t, "json", sid, {CHANNEL_VERSION_KEY: version})
        w.add_message(ids[TOPIC_META], 0, json.dumps(meta).encode(), 0)
        for i in range(5):
            rec = synthetic_tick(i)
            if law_value is not _ABSENT:
                rec["controller"]["law"] = law_value
            t = i * 1_000_000
            for topic, key in zip(TICK_TOPICS, ("state", "centroidal", "contacts", "controller")):
                body = rec[key]
                if key == "contacts":
                    body = {"contacts": [_full_contact(c) for c in rec[key]]}
                w.add_message(ids[topic], t, json.dumps(jsonable(body)).encode(), t)
        w.finish()


def _full_contact(c):
    """A contact record with everything the reader needs (the writer fills these)."""
    return {
        "type": "surface",
        "mu": 0.4,
        "normal": [0.0, 0.0, 1.0],
        "half_length_x_m": 0.095,
        "half_length_y_m": 0.0475,
        "f_min_N": 0.0,
        **c,
    }


def test_a_log_written_before_the_law_object_loads_with_none(tmp_path):
    from ecmp_viz.figures.data import LogSeries
    from ecmp_viz.pipeline.figure_logs import read_log_series

    p = tmp_path / "old.mcap"
    _old_log(p)
    with LogReader(p) as r:
        assert r.meta.schema_version == "ecmp_viz/1.1" and len(r) == 5
        for i in range(5):
            f = r.frame(i)
            assert f.is_finite
            assert f.controller.tau_c_law_Nm is None and f.controller.e_z_law_m is None
    s: LogSeries = read_log_series(p)
    assert np.isnan(s.e_z_law).all() and np.isnan(s.tau_c_law).all()
    e_z, tau, from_law = s.law_section(2)  # falls back on the commanded values
    assert not from_law and e_z == s.e_z_cmd[2]
    np.testing.assert_array_equal(tau, s.tau_c_cmd[2])


def test_an_explicit_null_law_is_none(tmp_path):
    p = tmp_path / "null.mcap"
    _old_log(p, law_value=None, version="ecmp_viz/1.2")
    with LogReader(p) as r:
        f = r.frame(0)
    assert f.controller.tau_c_law_Nm is None and f.controller.e_z_law_m is None and f.is_finite


@pytest.mark.parametrize(
    ("law", "field"),
    [
        (3.0, "law"),
        ({"tau_c_Nm": [1.0, 2.0]}, "law.tau_c_Nm"),
        ({"tau_c_Nm": [1.0, 2.0, 3.0]}, "law.e_z_m"),
        ({"tau_c_Nm": [1.0, 2.0, "x"], "e_z_m": 0.0}, "law.tau_c_Nm"),
        ({"tau_c_Nm": [1.0, 2.0, 3.0], "e_z_m": "low"}, "law.e_z_m"),
    ],
)
def test_a_malformed_law_in_a_foreign_log_names_the_field(tmp_path, law, field):
    p = tmp_path / "bad.mcap"
    _old_log(p, law_value=law, version="ecmp_viz/1.2")
    with LogReader(p) as r:
        with pytest.raises(FrameRecordError) as e:
            r.frame(0)
    assert e.value.field == field and e.value.topic == TOPIC_CONTROLLER


@pytest.mark.parametrize(
    ("law", "field"),
    [
        (3.0, "law"),
        ({"tau_c_Nm": np.zeros(3)}, "law.e_z_m"),
        ({"e_z_m": 0.0}, "law.tau_c_Nm"),
        ({"tau_c_Nm": np.zeros(2), "e_z_m": 0.0}, "law.tau_c_Nm"),
        ({"tau_c_Nm": np.zeros(3), "e_z_m": np.zeros(2)}, "law.e_z_m"),
        ({"tau_c_Nm": ["a", 0, 0], "e_z_m": 0.0}, "law.tau_c_Nm"),
    ],
)
def test_writer_rejects_a_bad_law_naming_the_field(tmp_path, law, field):
    rec = synthetic_tick(0)
    rec["controller"]["law"] = law
    with LogWriter(tmp_path / "x.mcap", synthetic_meta()) as w:
        with pytest.raises(LogWriteError) as e:
            w.write_tick(0, **rec)
        assert e.value.field == field and e.value.topic == TOPIC_CONTROLLER
        w.write_tick(1, **synthetic_tick(1, law=True))  # the writer is still usable
    with LogReader(tmp_path / "x.mcap") as r:
        assert len(r) == 1 and r.frame(0).controller.tau_c_law_Nm is not None


finite_or_not = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.sampled_from([0.0, -0.0, 5e-324, 1.7976931348623157e308, 0.1]),
)


@settings(max_examples=40, deadline=None)
@given(
    present=st.booleans(),
    tau=st.lists(finite_or_not, min_size=3, max_size=3),
    e_z=finite_or_not,
)
def test_any_law_value_round_trips_follows_the_schema_and_nonfinite_is_reported(
    tmp_path_factory, present, tau, e_z
):
    jsonschema = pytest.importorskip("jsonschema")
    from mcap.reader import make_reader

    p = tmp_path_factory.mktemp("law") / "x.mcap"
    rec = synthetic_tick(0)
    if present:
        rec["controller"]["law"] = {"tau_c_Nm": np.array(tau), "e_z_m": e_z}
    with LogWriter(p, synthetic_meta()) as w:
        w.write_tick(0, **rec)
    with open(p, "rb") as f:  # strict JSON, valid against the stored controller schema
        for schema, ch, m in make_reader(f).iter_messages():
            if ch.topic == TOPIC_CONTROLLER:
                d = json.loads(m.data, parse_constant=lambda s: pytest.fail(s))
                stored = validation_schema(json.loads(schema.data))
                jsonschema.Draft202012Validator(stored).validate(d)
                assert ("law" in d) is present
    with LogReader(p) as r:
        f = r.frame(0)
    ctl = f.controller
    if not present:
        assert ctl.tau_c_law_Nm is None and ctl.e_z_law_m is None and f.is_finite
        return
    for a, b in zip(ctl.tau_c_law_Nm, tau):
        assert (
            (a == b and math.copysign(1, a) == math.copysign(1, b))
            if math.isfinite(b)
            else math.isnan(a)
        )
    assert ctl.e_z_law_m == e_z if math.isfinite(e_z) else math.isnan(ctl.e_z_law_m)
    bad = set(f.nonfinite_fields)
    assert ("/ecmp/controller.law.tau_c_Nm" in bad) is (not all(map(math.isfinite, tau)))
    assert ("/ecmp/controller.law.e_z_m" in bad) is (not math.isfinite(e_z))


def test_the_stored_schema_requires_both_law_fields():
    jsonschema = pytest.importorskip("jsonschema")
    v = jsonschema.Draft202012Validator(validation_schema(JSON_SCHEMAS[TOPIC_CONTROLLER]))
    ok = jsonable(synthetic_tick(0, law=True)["controller"])
    v.validate(ok)
    v.validate({**ok, "law": None})
    for bad in ({"tau_c_Nm": [0.0, 0.0, 0.0]}, {"e_z_m": 0.0}, {"tau_c_Nm": [0.0], "e_z_m": 0.0}):
        with pytest.raises(jsonschema.ValidationError):
            v.validate({**ok, "law": bad})
