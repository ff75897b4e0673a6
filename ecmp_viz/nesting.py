"""Bracket nesting depth of a JSON or TOML text, measured before it is parsed.

Deeply nested input must be refused by a rule of ours, not by whatever recursion
limit the process happens to run under: ``json`` and ``tomllib`` raise
``RecursionError`` only at ``sys.getrecursionlimit()``, which libraries raise (mypy
sets 2**14; so do notebooks and test runners), and then a hostile 5000-deep file parses
(JSON) or recurses until the interpreter's limit. :func:`nesting_depth` counts ``[``/``{``
against ``]``/``}`` outside strings (and TOML comments) in linear time, with regular
expressions and numpy, no recursion.
"""

from __future__ import annotations

import re

import numpy as np

#: Deepest bracket nesting accepted in scenario JSON and mapping TOML files (the
#: deepest legitimate one is the scenario's contacts: 4 levels).
MAX_NESTING = 64

_JSON_STRINGS = re.compile(r'"(?:[^"\\]|\\.)*"', re.S)
# TOML: multi-line basic/literal strings first, then one-line ones, then comments.
_TOML_STRINGS = re.compile(
    r'"""[\s\S]*?"""|\'\'\'[\s\S]*?\'\'\'|"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\'|#[^\n]*'
)
_BRACKETS = re.compile(r"[\[\]{}]")


def nesting_depth(text: str, *, toml: bool = False) -> int:
    """The deepest bracket nesting of ``text`` outside its strings (and comments).

    Unbalanced text is measured all the same (the parser reports it after this);
    a TOML table header ``[[a.b]]`` counts as 2, like an array of arrays.
    """
    bare = (_TOML_STRINGS if toml else _JSON_STRINGS).sub("", text)
    found = _BRACKETS.findall(bare)
    if not found:
        return 0
    step = np.fromiter((1 if c in "[{" else -1 for c in found), dtype=np.int64, count=len(found))
    return int(max(np.cumsum(step).max(), 0))


def too_deep(text: str, *, toml: bool = False, limit: int = MAX_NESTING) -> bool:
    """Whether ``text`` nests brackets deeper than ``limit``."""
    return nesting_depth(text, toml=toml) > limit
