"""Hostile scenario JSON: ``sets`` and ``recover`` exit 0 or 2, never traceback or hang.

Inputs are the bundled scenarios mutated by hypothesis (a field replaced by
any JSON value, including huge and tiny numbers, deep nesting and long
lists; fields dropped or added; contacts duplicated), plus raw text (NaN
literals, 5000-digit integers, nesting beyond the recursion limit, bytes that
are not UTF-8). Contract 1: exit 0 with one line of strict JSON on stdout, or
exit 2 with exactly one line on stderr; each run within a time bound.
"""

from __future__ import annotations

import copy
import json
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ecmp_viz.cli import main
from ecmp_viz.scenario import MAX_CONTACTS

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((ROOT / "assets" / "scenarios").glob("*.json"))
BASES = [json.loads(p.read_text()) for p in SCENARIOS]
#: Wall time one command may take [s] (the largest allowed scenarios take ~4 s alone).
TIME_BOUND_S = 30.0

_numbers = st.one_of(
    st.integers(min_value=-(10**30), max_value=10**30),
    st.sampled_from([10**400, -(10**400), 0, -1, 1, 2**63, 2**64 + 1]),
    st.floats(allow_nan=False, allow_infinity=False),
    st.sampled_from([1e308, -1e308, 1e-308, 5e-324, -0.0, 1e-320, 1e30, 1e-30, 0.9, -0.5]),
)
_leaf = st.one_of(st.none(), st.booleans(), _numbers, st.text(max_size=30))
_json = st.recursive(
    _leaf,
    lambda inner: st.one_of(
        st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=12,
)
_FIELDS = [
    "mass", "com", "delta_z", "b", "e_z", "tau_c", "constraints", "dcm", "dcm_desired",
    "ecmp_desired", "k_nom", "k_hhv", "contacts", "name", "unknown_field",
]  # fmt: skip
_CONTACT_FIELDS = [
    "type", "name", "position", "rotation", "rpy", "half_length_x", "half_length_y", "mu",
    "f_min", "cop_bounds", "normal", "f_n_min", "f_n_max", "f_t_max", "bogus",
]  # fmt: skip


def _strict(text: str) -> object:
    def no_constant(c: str) -> None:
        raise AssertionError(f"non-strict JSON constant {c} in output")

    return json.loads(text, parse_constant=no_constant)


def _run(tmp_path: Path, capsys, argv: list[str]) -> tuple[int, str, str]:  # noqa: ANN001
    capsys.readouterr()
    t0 = time.perf_counter()
    code = main(argv)
    wall = time.perf_counter() - t0
    out, err = capsys.readouterr()
    assert wall < TIME_BOUND_S, f"{argv}: {wall:.1f} s"
    assert code in (0, 2), (code, err)
    assert "Traceback" not in err
    if code == 2:
        lines = err.splitlines()
        assert len(lines) == 1 and lines[0].startswith("ecmp-viz: error: "), err
        assert out == ""
    else:
        lines = out.splitlines()
        assert len(lines) == 1
        _strict(lines[0])
    return code, out, err


def _check_file(tmp_path: Path, capsys, text: str | bytes) -> None:  # noqa: ANN001
    p = tmp_path / "fuzz.json"
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text, encoding="utf-8")
    # (``--method qp``'s solver failures are handled on branch sets-robust, not here)
    for cmd in (["sets", str(p)], ["recover", str(p)]):
        _run(tmp_path, capsys, cmd)


#: Plausible-looking numbers inside the allowed ranges, to probe the numerics behind them.
_in_range = st.one_of(
    st.floats(-1e3, 1e3),
    st.sampled_from([0.0, 1e-12, -1e-12, 1e-6, 999.9, -999.9, 1e-3, 100.0, 3.19, 0.0032]),
)


def _numeric_paths(x, path=()):  # noqa: ANN001, ANN202
    if isinstance(x, bool):
        return
    if isinstance(x, (int, float)):
        yield path
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _numeric_paths(v, (*path, i))
    elif isinstance(x, dict):
        for k, v in x.items():
            yield from _numeric_paths(v, (*path, k))


@st.composite
def mutated(draw):  # noqa: ANN001, ANN201
    """A bundled scenario with a few fields replaced, dropped or added."""
    d = copy.deepcopy(draw(st.sampled_from(BASES)))
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["frame", "contact", "drop", "contacts", "number", "number"]))
        paths = list(_numeric_paths(d))
        if kind == "number" and paths:
            *head, last = draw(st.sampled_from(paths))
            node = d
            for k in head:
                node = node[k]
            node[last] = draw(_in_range)
        elif kind == "frame":
            d[draw(st.sampled_from(_FIELDS))] = draw(_json)
        elif kind == "drop" and d:
            d.pop(draw(st.sampled_from(sorted(d))), None)
        elif kind == "contacts" and isinstance(d.get("contacts"), list) and d["contacts"]:
            n = draw(st.integers(0, MAX_CONTACTS + 3))
            d["contacts"] = [
                dict(d["contacts"][i % len(d["contacts"])], name=f"c{i}") for i in range(n)
            ]
        elif isinstance(d.get("contacts"), list) and d["contacts"]:
            c = d["contacts"][draw(st.integers(0, len(d["contacts"]) - 1))]
            if isinstance(c, dict):
                c[draw(st.sampled_from(_CONTACT_FIELDS))] = draw(_json)
    return d


@settings(
    max_examples=50,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(d=mutated())
def test_mutated_scenarios_exit_0_or_2(tmp_path, capsys, d):
    # json.dumps writes non-finite floats as NaN/Infinity: those inputs must be refused too
    _check_file(tmp_path, capsys, json.dumps(d))


@settings(
    max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(text=st.one_of(st.text(max_size=200), st.binary(max_size=200).map(bytes)))
def test_arbitrary_text_exits_2(tmp_path, capsys, text):
    _check_file(tmp_path, capsys, text)


BASE = json.dumps(BASES[0])


@pytest.mark.parametrize(
    "text",
    [
        BASE.replace('"mass": 79.2', '"mass": ' + "9" * 5000),  # > Python's 4300 digits
        BASE.replace('"mass": 79.2', '"mass": ' + "1" + "0" * 400),  # OverflowError
        BASE.replace('"mass": 79.2', '"mass": NaN'),
        BASE.replace('"mass": 79.2', '"mass": Infinity'),
        "[" * 100_000 + "]" * 100_000,  # RecursionError
        '{"mass": ' + "[" * 50_000 + "]" * 50_000 + "}",
        BASE.replace('"delta_z": 0.9', '"b": 1e308'),
        BASE.replace('"delta_z": 0.9', '"b": 1e-308'),
        BASE.replace('"constraints": ["cop", "friction", "torsion"]', '"constraints": {"cop": 1}'),
        BASE.replace('"constraints": ["cop", "friction", "torsion"]', '"constraints": [["cop"]]'),
        BASE.replace('"constraints": ["cop", "friction", "torsion"]', '"constraints": "cop"'),
        BASE.replace('"com": [0.0, 0.0, 0.9]', '"com": [1e300, 0.0, 0.9]'),
        b"\xff\xfe{}",
    ],
)
def test_known_hostile_inputs_exit_2_with_one_line(tmp_path, capsys, text):
    p = tmp_path / "bad.json"
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    code, _out, err = _run(tmp_path, capsys, ["sets", str(p)])
    assert code == 2 and "bad.json" in err


def test_too_many_contacts_are_refused_quickly(tmp_path, capsys):
    d = copy.deepcopy(BASES[0])
    c0 = d["contacts"][0]
    d["contacts"] = [dict(c0, name=f"c{i}", position=[0.3 * i, 0.0, 0.0]) for i in range(500)]
    p = tmp_path / "many.json"
    p.write_text(json.dumps(d))
    t0 = time.perf_counter()
    code, _out, err = _run(tmp_path, capsys, ["sets", str(p)])
    assert code == 2 and "500 contacts" in err and f"at most {MAX_CONTACTS}" in err
    assert time.perf_counter() - t0 < 2.0


def test_recover_on_a_list_names_the_wrong_frame(tmp_path, capsys):
    good = copy.deepcopy(BASES[0])
    bad = copy.deepcopy(good)
    bad.pop("k_nom", None)
    p = tmp_path / "list.json"
    p.write_text(json.dumps([good, good, bad]))
    code, _out, err = _run(tmp_path, capsys, ["recover", str(p)])
    assert code == 2 and "[2]" in err and "k_nom" in err
