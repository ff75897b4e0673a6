"""`analyze_log`'s workers (issue 17 goal 1): a frame's analysis input built from the log
frame's arrays is the frame the validating scenario parser builds from its dict.

The reference is the plain path: ``scenario_from_dict(lf.scenario_dict(meta))`` with the
DCM dropped without a desired one (DESIGN.md contract 2), every number checked by the
generic parser. Every frame of the demo logs (surface and point contacts, single and
double stance, flight) must give the same frame, bit for bit, and a frame that the parser
refuses must be refused with the parser's own error.
"""

from __future__ import annotations

import dataclasses
import json
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ecmp_viz.errors import ScenarioError
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.pipeline import analyze
from ecmp_viz.scenario import scenario_from_dict
from loaders.reader import LogReader

DEMO = Path(__file__).resolve().parents[1] / "assets" / "demo"


def plain_frame(lf: Any, meta: Any, source: str = "x") -> Frame:
    d = lf.scenario_dict(meta)
    if "dcm_desired" not in d:
        d.pop("dcm", None)
    return scenario_from_dict(d, f"{source}: frame {lf.index}").frame


def same_value(a: Any, b: Any) -> bool:
    """Equal bit for bit: arrays (dtype, shape, bytes), floats (type and bits), tuples."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (
            isinstance(a, np.ndarray)
            and isinstance(b, np.ndarray)
            and a.dtype == b.dtype
            and a.shape == b.shape
            and a.tobytes() == b.tobytes()
            and a.flags.writeable == b.flags.writeable
        )
    if isinstance(a, (tuple, list)):
        return type(a) is type(b) and len(a) == len(b) and all(map(same_value, a, b))
    if dataclasses.is_dataclass(a):
        return type(a) is type(b) and all(
            same_value(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a)
        )
    if isinstance(a, float) and isinstance(b, float):
        return type(a) is type(b) and (a == b and math.copysign(1, a) == math.copysign(1, b))
    return type(a) is type(b) and a == b


def frames_of(name: str, step: int = 7) -> tuple[Any, list[Any]]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with LogReader(DEMO / f"{name}.mcap") as log:
            return log.meta, [log.frame(i) for i in range(0, len(log), step)]


@pytest.mark.parametrize(
    "name", ["walk-push", "multi-contact", "roller-board-ankle", "balance-push"]
)
def test_checked_frame_is_the_parsers_frame(name):
    meta, frames = frames_of(name)
    kinds, fast = set(), 0
    for lf in frames:
        ref = plain_frame(lf, meta)
        got = analyze._checked_frame(lf, meta)
        assert got is not None, f"{name} frame {lf.index}: valid frame not built"
        fast += 1
        assert same_value(got, ref), f"{name} frame {lf.index}"
        kinds |= {c.kind for c in ref.contacts}
        inp = analyze.frame_input(lf, meta, "x", None)
        assert same_value(inp.frame, ref)
    assert fast == len(frames) > 10
    if name == "multi-contact":
        assert kinds == {"surface", "point"}  # both contact types compared


def _with_contact(lf: Any, **kw: Any) -> Any:
    act = [i for i, c in enumerate(lf.contacts) if c.active]
    cs = list(lf.contacts)
    cs[act[0]] = dataclasses.replace(cs[act[0]], **kw)
    return dataclasses.replace(lf, contacts=tuple(cs))


BAD = {
    "position far away": lambda lf, m: (_with_contact(lf, position_m=np.array([2e3, 0, 0])), m),
    "no mu": lambda lf, m: (_with_contact(lf, mu=None), m),
    "mu out of range": lambda lf, m: (_with_contact(lf, mu=1e3), m),
    "negative half length": lambda lf, m: (_with_contact(lf, half_length_x_m=-0.1), m),
    "zero half length": lambda lf, m: (_with_contact(lf, half_length_y_m=0.0), m),
    "NaN f_min": lambda lf, m: (_with_contact(lf, f_min_N=math.nan), m),
    "mass out of range": lambda lf, m: (lf, dataclasses.replace(m, mass_kg=1e6)),
    "huge torque": lambda lf, m: (
        dataclasses.replace(
            lf,
            controller=dataclasses.replace(
                lf.controller, tau_c_cmd_Nm=np.array([1e8, 0, 0]), tau_c_law_Nm=None, e_z_law_m=None
            ),
        ),
        m,
    ),
    "duplicate names": lambda lf, m: (
        dataclasses.replace(lf, contacts=(lf.contacts[0], lf.contacts[0])),
        m,
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_refused_frame_gets_the_parsers_error(case):
    meta, frames = frames_of("balance-push", step=50)
    lf, m = BAD[case](frames[2], meta)
    assert analyze._checked_frame(lf, m) is None
    with pytest.raises(ScenarioError) as ref:
        plain_frame(lf, m, "log.mcap")
    with pytest.raises(ScenarioError) as got:
        analyze.frame_input(lf, m, "log.mcap", None)
    assert str(got.value) == str(ref.value)


def test_analyze_outputs_equal_those_of_the_validating_parser(tmp_path, monkeypatch):
    """multi-contact (surface and point contacts) at every frame: analysis.mcap's decoded
    messages, summary.json and report.html identical with every frame parsed the plain way."""
    from test_analyze_parent import decoded

    log = DEMO / "multi-contact.mcap"
    fast = analyze.analyze_log(log, tmp_path / "fast", rate_hz=None, workers=1)
    with monkeypatch.context() as m:
        m.setattr(analyze, "_checked_frame", lambda lf, meta: None)
        slow = analyze.analyze_log(log, tmp_path / "plain", rate_hz=None, workers=1)
    assert fast == slow
    assert decoded(tmp_path / "fast" / "analysis.mcap") == decoded(
        tmp_path / "plain" / "analysis.mcap"
    )
    for name in ("summary.json", "report.html"):
        assert (tmp_path / "fast" / name).read_bytes() == (tmp_path / "plain" / name).read_bytes()


# ------------------------------------------------------------------ reading the frames


def _plain_loads(b: bytes) -> Any:
    return json.loads(b, parse_constant=lambda _s: None, parse_int=float)


@pytest.mark.parametrize(
    "payload",
    [
        b'{"a": [1, -0, 2.5e-3, NaN, -Infinity], "b": {"c": null, "d": "\\u00e9"}}',
        '{"a": [1.0, 2]}'.encode("utf-16"),
        '{"a": [1.0, 2]}'.encode("utf-16-le"),
        '{"a": [3]}'.encode("utf-32"),
        b'\xef\xbb\xbf{"bom": 1}',
        '{"s": "caf\u00e9"}'.encode(),
        b'{"a": [1, 2',
        b"\xff\xfe\x00",
        b"",
        b"[1e999, 12345678901234567890]",
    ],
)
def test_loads_is_json_loads_with_the_readers_options(payload):
    from loaders.reader import _loads

    try:
        want: Any = ("ok", _plain_loads(payload))
    except Exception as exc:  # noqa: BLE001 - the same error is wanted
        want = ("error", type(exc), str(exc))
    try:
        got: Any = ("ok", _loads(payload))
    except Exception as exc:  # noqa: BLE001
        got = ("error", type(exc), str(exc))
    assert repr(got) == repr(want)  # repr: -0.0 and NaN compare as written


@pytest.mark.parametrize("name", ["walk-push", "multi-contact"])
def test_reader_frames_equal_the_stock_mcap_readers(name):
    """Every frame, lazy and eager opening, is the frame parsed from the messages the
    ``mcap`` library's own reader decodes (json.loads with the reader's options)."""
    from mcap.reader import make_reader

    from loaders.frames import parse_frame

    path = DEMO / f"{name}.mcap"
    by_t: dict[int, dict[str, Any]] = {}
    with open(path, "rb") as f:
        for _s, ch, m in make_reader(f).iter_messages():
            by_t.setdefault(m.log_time, {})[ch.topic] = _plain_loads(m.data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with LogReader(path, lazy=True) as lazy, LogReader(path) as eager:
            assert lazy.lazy and not eager.lazy
            nj = len(lazy.meta.joint_names)
            assert len(lazy) == len(eager) > 100
            for i, t in enumerate(lazy.times_ns.tolist()):
                ref = parse_frame(path, i, t, by_t[t], nj)
                assert same_value(lazy.frame(i), ref), f"frame {i}"
                assert same_value(eager.frame(i), ref), f"frame {i}"
