"""One function per equation: the ``Implements eq. (N)`` tags of ecmp_viz, server, loaders.

The rule, over every function, method and class docstring of the three packages:

1. A *tag* is ``Implements eq. (N)`` or ``Implements eqs. (N), (M), …`` with ranges written
   ``(N)–(M)`` (both ends included), e.g. ``Implements eqs. (2)–(4), (6), (7).``. The
   docstring it stands in is the one definition of those equations; everywhere else
   calls it.
2. Each equation number is tagged at most once, and only numbers the paper has (1–107).
3. Every equation that a docstring's *summary* (its first paragraph: what the
   function/class is or returns) cites — ``eq. N``, ``eq. (N)``, ``eqs. N–M``,
   ``eqs. (N), (M)`` — is tagged somewhere (the summary names what is computed, so the
   equation it names must have its one implementation), unless it is in
   :data:`NOT_ONE_FUNCTION` with the reason it has none.

Citations in the body of a docstring or in comments ("derived from", "see") do not
count: they explain, they do not claim to compute.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER_EQUATIONS = range(1, 108)

#: Equations cited in a summary that have no function of their own, and why.
NOT_ONE_FUNCTION = {
    5: "the τ⊥ bounds; the constraints bound the torsion by eqs. (6)–(7) instead",
    66: "Δe_ankle = e_ankle − e^d, a difference written where it is used",
}

_TAG = re.compile(r"Implements eqs?\. (\(\d+\)(?:(?:, | and |–|-)\(\d+\))*)")
_CITE = re.compile(r"\beqs?\.\s*((?:\(?\d+\)?(?:\s*(?:,|and|–|-)\s*(?=\(?\d))?)+)")


def _numbers(spec: str) -> list[int]:
    """``(2)–(4), (6)`` / ``2-9`` / ``51, 68`` → the equation numbers, ranges expanded."""
    out: list[int] = []
    pending_range = False
    for tok in re.findall(r"\d+|[–-]", spec):
        if tok in "–-":
            pending_range = True
            continue
        n = int(tok)
        if pending_range and out:
            out += range(out[-1] + 1, n + 1)
        else:
            out.append(n)
        pending_range = False
    return out


def _docstrings():
    for pkg in ("ecmp_viz", "server", "loaders"):
        for f in sorted((ROOT / pkg).rglob("*.py")):
            tree = ast.parse(f.read_text(encoding="utf-8"))
            for node in ast.walk(tree):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                    doc = ast.get_docstring(node)
                    if doc:
                        yield f"{f.relative_to(ROOT)}:{node.lineno} {node.name}", doc


def tags_and_citations() -> tuple[dict[int, list[str]], dict[int, list[str]]]:
    tags: dict[int, list[str]] = {}
    cited: dict[int, list[str]] = {}
    for where, doc in _docstrings():
        flat = " ".join(doc.split())
        for m in _TAG.finditer(flat):
            for n in _numbers(m.group(1)):
                tags.setdefault(n, []).append(where)
        summary = " ".join(doc.strip().split("\n\n")[0].split())
        for m in _CITE.finditer(summary):
            for n in _numbers(m.group(1)):
                cited.setdefault(n, []).append(where)
    return tags, cited


def test_the_parsers():
    assert _numbers("(2)–(4), (6), (7)") == [2, 3, 4, 6, 7]
    assert _numbers("2-9") == list(range(2, 10))
    assert _numbers("(51), (68)") == [51, 68]
    assert _TAG.search("x. Implements eqs. (49), (67).").group(1) == "(49), (67)"
    assert _TAG.search("Implements eq. (22) (eq. (21) shifted)").group(1) == "(22)"
    s = "The push: from the momentum balance (eq. 10), else eqs. (75)–(77) and eq. 3."
    assert [_numbers(m.group(1)) for m in _CITE.finditer(s)] == [[10], [75, 76, 77], [3]]


def test_each_equation_has_at_most_one_tagged_function():
    tags, _ = tags_and_citations()
    assert len(tags) >= 40  # the parser found the tags at all
    assert {n: w for n, w in tags.items() if len(w) > 1} == {}
    assert set(tags) <= set(PAPER_EQUATIONS)


def test_every_equation_a_summary_names_is_tagged():
    tags, cited = tags_and_citations()
    assert len(cited) >= 40
    missing = {n: w for n, w in cited.items() if n not in tags and n not in NOT_ONE_FUNCTION}
    assert missing == {}
    assert set(NOT_ONE_FUNCTION) & set(tags) == set()  # no stale exemption
