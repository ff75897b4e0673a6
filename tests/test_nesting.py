"""Deep nesting is refused by our own limit, whatever the process's recursion limit.

The depth scan (:mod:`ecmp_viz.nesting`) is held against the depth of the object the
parser builds (an independent measure, on generated JSON and TOML); the scenario and
mapping readers refuse 5000-deep files with their one-line error both at the default
recursion limit and at the 2**14 that mypy (run in-process by tests/test_typing.py) and
notebooks set — under which the parsers alone would accept the file.
"""

from __future__ import annotations

import json
import sys
from contextlib import contextmanager

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ecmp_viz.errors import ScenarioError
from ecmp_viz.nesting import MAX_NESTING, nesting_depth
from ecmp_viz.scenario import parse_json
from loaders._toml import read_toml, tomllib  # tomli on Python 3.10
from loaders.errors import MappingError


def depth(obj) -> int:
    """Brackets the object needs: a list or dict is one more than its deepest item."""
    if isinstance(obj, dict):
        return 1 + max((depth(v) for v in obj.values()), default=0)
    if isinstance(obj, list):
        return 1 + max((depth(v) for v in obj), default=0)
    return 0


_text = st.text(alphabet="ab[]{}\"\\#'\n =,", max_size=8)
_json = st.recursive(
    st.none() | st.booleans() | st.integers() | _text,
    lambda kids: st.lists(kids, max_size=3) | st.dictionaries(_text, kids, max_size=3),
    max_leaves=20,
)


@settings(max_examples=300, deadline=None)
@given(_json)
def test_json_depth_equals_the_parsed_objects(obj):
    text = json.dumps(obj)
    assert nesting_depth(text) == depth(json.loads(text))


def _toml_value(v) -> str:
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    return json.dumps(v)  # ints, and strings as TOML basic strings


_toml = st.recursive(
    st.booleans() | st.integers(-(10**6), 10**6) | _text,
    lambda kids: st.lists(kids, max_size=3) | st.dictionaries(_text, kids, max_size=3),
    max_leaves=20,
)


@settings(max_examples=300, deadline=None)
@given(_toml, _text)
def test_toml_depth_equals_the_parsed_objects(v, comment):
    comment = comment.replace("\n", " ")
    text = f"# {comment}\nx = {_toml_value(v)} # {comment}\ny = '''\n[[{{ #\n'''\n"
    parsed = tomllib.loads(text)
    assert nesting_depth(text, toml=True) == depth(parsed["x"])


def test_table_headers_count_their_brackets():
    assert nesting_depth("[a]\nx = 1\n[[b.c]]\ny = [[1]]\n", toml=True) == 2


@contextmanager
def recursion_limit(n: int):
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(n)
    try:
        yield
    finally:
        sys.setrecursionlimit(old)


@pytest.mark.parametrize("limit", [None, 2**14])
def test_deep_scenario_json_is_refused_at_any_recursion_limit(limit):
    text = '{"com": ' + "[" * 5000 + "]" * 5000 + "}"
    with recursion_limit(limit or sys.getrecursionlimit()):
        with pytest.raises(ScenarioError, match="nested too deeply"):
            parse_json("deep.json", text)
    ok = '{"com": ' + "[" * MAX_NESTING + "]" * MAX_NESTING + "}"
    assert nesting_depth(ok) == MAX_NESTING + 1  # the object itself is a level
    parse_json("ok.json", "[" * MAX_NESTING + "]" * MAX_NESTING)  # at the limit: parsed


@pytest.mark.parametrize("limit", [None, 2**14])
def test_deep_mapping_toml_is_refused_at_any_recursion_limit(tmp_path, limit):
    p = tmp_path / "map.toml"
    p.write_text("a = " + "{b = " * 3000 + "1" + "}" * 3000 + "\n")
    with recursion_limit(limit or sys.getrecursionlimit()):
        with pytest.raises(MappingError, match="nested too deeply"):
            read_toml(p, "--mapping")
