"""The importers' TOML files: read safely, then check every key and type.

One place for both mapping files (``import-ros2 --mapping``, ``import-rollout
--feet``): a file that is not UTF-8, not TOML or nested too deeply is a
:class:`~loaders.errors.MappingError`; so is an unknown key (naming it, the
closest valid key, and the valid ones) and a value of the wrong type (naming
the key path, e.g. ``feet.left_foot.mu``).

A schema is a dict: key -> a checker (callable returning the cleaned value or
raising ``TypeError`` with a short reason) or a nested schema dict. The key
``"*"`` stands for any name (e.g. the contact names under ``[feet]``).
"""

from __future__ import annotations

import difflib
import math
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from ecmp_viz.nesting import MAX_NESTING, too_deep
from loaders.errors import MappingError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10 needs the tomli backport
    import tomli as tomllib

#: Mapping files larger than this are refused before parsing [bytes].
MAX_TOML_BYTES = 1 << 20

Checker = Callable[[Any], Any]
Schema = Mapping[str, Any]


def read_toml(path: str | Path, field: str = "*") -> dict[str, Any]:
    """Parse a TOML file; every failure is a one-line MappingError naming the file.

    Args:
        field: what to call the file in errors (e.g. the CLI option ``--feet``).
    """
    path = Path(path)
    try:
        if path.stat().st_size > MAX_TOML_BYTES:
            raise MappingError(
                path, field, f"larger than {MAX_TOML_BYTES} bytes: not a mapping file"
            )
        raw = path.read_bytes()
    except OSError as e:
        raise MappingError(path, field, f"cannot read: {e.strerror or e}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise MappingError(
            path, field, f"not UTF-8 text (byte {e.start}); save it as UTF-8"
        ) from None
    if too_deep(text, toml=True):
        raise MappingError(
            path, field, f"nested too deeply to be a mapping file (over {MAX_NESTING} levels)"
        )
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise MappingError(path, field, f"not valid TOML: {e}") from None
    except RecursionError:
        raise MappingError(path, field, "nested too deeply to be a mapping file") from None


def string(v: Any) -> str:
    if not isinstance(v, str) or not v:
        raise TypeError(f"must be a non-empty string, got {_show(v)}")
    return v


def number(v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise TypeError(f"must be a number, got {_show(v)}")
    try:
        x = float(v)
    except OverflowError:
        raise TypeError(f"must be a finite number, got {_show(v)}") from None
    if not math.isfinite(x):
        raise TypeError(f"must be a finite number, got {_show(v)}")
    return x


def positive(v: Any) -> float:
    x = number(v)
    if x <= 0:
        raise TypeError(f"must be > 0, got {x}")
    return x


def nonnegative(v: Any) -> float:
    x = number(v)
    if x < 0:
        raise TypeError(f"must be >= 0, got {x}")
    return x


def boolean(v: Any) -> bool:
    if not isinstance(v, bool):
        raise TypeError(f"must be true or false, got {_show(v)}")
    return v


def vector3(v: Any) -> tuple[float, float, float]:
    if not isinstance(v, list) or len(v) != 3:
        raise TypeError(f"must be a list of 3 numbers, got {_show(v)}")
    return tuple(number(x) for x in v)  # type: ignore[return-value]


def one_of(*choices: str) -> Checker:
    def check(v: Any) -> str:
        if v not in choices:
            raise TypeError(f"must be one of {', '.join(map(repr, choices))}, got {_show(v)}")
        return str(v)

    return check


def scalar(v: Any) -> Any:
    if isinstance(v, bool) or isinstance(v, str):
        return v
    if isinstance(v, (int, float)):
        return number(v) if isinstance(v, float) else v
    raise TypeError(f"must be a string, number or boolean, got {_show(v)}")


def table_of(check: Checker) -> Checker:
    """A table of any keys whose values all pass ``check`` (e.g. a rename table)."""

    def run(v: Any) -> dict[str, Any]:
        if not isinstance(v, dict):
            raise TypeError(f"must be a table, got {_show(v)}")
        out = {}
        for k, x in v.items():
            try:
                out[k] = check(x)
            except TypeError as e:
                raise TypeError(f"entry {k!r} {e}") from None
        return out

    return run


def _show(v: Any) -> str:
    r = repr(v)
    return f"{type(v).__name__} {r[:40]}{'…' if len(r) > 40 else ''}"


def check(doc: Mapping[str, Any], schema: Schema, path: str | Path, prefix: str = "") -> dict:
    """Validate ``doc`` against ``schema`` (module docstring); return the cleaned copy.

    Raises:
        MappingError: unknown key (with the valid ones), wrong type, or a section
            that should be a table and is not.
    """
    out: dict[str, Any] = {}
    for key, value in doc.items():
        where = f"{prefix}{key}"
        sub = schema.get(key, schema.get("*"))
        if sub is None:
            valid = sorted(k for k in schema if k != "*")
            close = difflib.get_close_matches(key, valid, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise MappingError(path, where, f"unknown key{hint}", valid)
        if isinstance(sub, Mapping):
            if not isinstance(value, dict):
                raise MappingError(path, where, f"must be a table, got {_show(value)}")
            out[key] = check(value, sub, path, where + ".")
        else:
            try:
                out[key] = sub(value)
            except TypeError as e:
                raise MappingError(path, where, str(e)) from None
    return out
