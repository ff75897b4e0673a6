"""Messages between the server and its live-simulation child: tagged JSON, never pickle.

The pipe carries plain data (numbers, strings, lists, dicts), numpy arrays,
tuples, paths, the project's dataclasses (snapshots, statistics, strategies,
contacts) and its typed errors. Each non-JSON value is an object with one
tag key. A message names classes as ``"module:Qualname"``; decoding only looks
them up in modules of this project that are **already imported** (never imports
a module a message names), accepts only dataclasses and :class:`EcmpVizError`
subclasses, and fills their fields without running code of the message's
choosing. Anything else is a :class:`MessageError`.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import sys
from pathlib import Path, PurePath
from typing import Any

import numpy as np

from ecmp_viz.errors import EcmpVizError, _rebuild

#: Top-level packages whose (already imported) classes a message may name.
_PACKAGES = ("ecmp_viz", "server", "loaders")
#: numpy dtype kinds an array may have (bool, integers, floats).
_DTYPE_KINDS = frozenset("biuf")


class MessageError(ValueError):
    """A message that cannot be encoded or decoded (names what is wrong)."""


def _name(cls: type) -> str:
    return f"{cls.__module__}:{cls.__qualname__}"


def _lookup(name: Any) -> type:
    if not isinstance(name, str) or ":" not in name:
        raise MessageError(f"bad class name {name!r}")
    mod, _, qual = name.partition(":")
    if mod.split(".")[0] not in _PACKAGES or mod not in sys.modules:
        raise MessageError(f"class {name!r} is not of an imported module of this project")
    obj: Any = sys.modules[mod]
    for part in qual.split("."):
        obj = getattr(obj, part, None)
    if not isinstance(obj, type):
        raise MessageError(f"no class {name!r}")
    return obj


def _enc(v: Any) -> Any:
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        if v.dtype.kind not in _DTYPE_KINDS:
            raise MessageError(f"array of dtype {v.dtype} cannot be sent")
        return {"__nd__": v.tolist(), "dtype": v.dtype.str, "shape": list(v.shape)}
    if isinstance(v, tuple):
        return {"__tuple__": [_enc(x) for x in v]}
    if isinstance(v, list):
        return [_enc(x) for x in v]
    if isinstance(v, dict):
        if all(isinstance(k, str) and not k.startswith("__") for k in v):
            return {k: _enc(x) for k, x in v.items()}
        return {"__map__": [[_enc(k), _enc(x)] for k, x in v.items()]}
    if isinstance(v, (set, frozenset)):
        return {"__fset__": [_enc(x) for x in v]}
    if isinstance(v, PurePath):
        return {"__path__": str(v)}
    if isinstance(v, bytes):
        return {"__bytes__": base64.b64encode(v).decode()}
    if isinstance(v, EcmpVizError):
        return {"__error__": _name(type(v)), "args": _enc(v.args), "state": _enc(v.__dict__)}
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        fields = {f.name: _enc(getattr(v, f.name)) for f in dataclasses.fields(v)}
        return {"__dc__": _name(type(v)), "fields": fields}
    raise MessageError(f"a {type(v).__name__} cannot be sent")


def _dec(v: Any) -> Any:
    if isinstance(v, list):
        return [_dec(x) for x in v]
    if not isinstance(v, dict):
        return v
    if "__nd__" in v:
        dt = np.dtype(str(v.get("dtype")))
        if dt.kind not in _DTYPE_KINDS:
            raise MessageError(f"array of dtype {dt} refused")
        return np.array(v["__nd__"], dtype=dt).reshape([int(n) for n in v["shape"]])
    if "__tuple__" in v:
        return tuple(_dec(x) for x in v["__tuple__"])
    if "__map__" in v:
        return {_freeze(_dec(k)): _dec(x) for k, x in v["__map__"]}
    if "__fset__" in v:
        return frozenset(_freeze(_dec(x)) for x in v["__fset__"])
    if "__path__" in v:
        return Path(str(v["__path__"]))
    if "__bytes__" in v:
        return base64.b64decode(str(v["__bytes__"]), validate=True)
    if "__error__" in v:
        cls = _lookup(v["__error__"])
        if not issubclass(cls, EcmpVizError):
            raise MessageError(f"{v['__error__']!r} is not an ecmp-viz error")
        args, state = _dec(v.get("args", ())), _dec(v.get("state", {}))
        if not isinstance(args, tuple) or not isinstance(state, dict):
            raise MessageError("bad error record")
        return _rebuild(cls, args, state)
    if "__dc__" in v:
        cls = _lookup(v["__dc__"])
        if not dataclasses.is_dataclass(cls):
            raise MessageError(f"{v['__dc__']!r} is not a dataclass")
        given = v.get("fields")
        names = [f.name for f in dataclasses.fields(cls)]
        if not isinstance(given, dict) or set(given) != set(names):
            raise MessageError(f"{v['__dc__']!r}: fields must be {names}")
        obj = object.__new__(cls)
        for k in names:  # frozen dataclasses too; no __init__/__post_init__ of the sender's
            object.__setattr__(obj, k, _dec(given[k]))
        return obj
    return {k: _dec(x) for k, x in v.items()}


def _freeze(v: Any) -> Any:
    return tuple(_freeze(x) for x in v) if isinstance(v, list) else v


def encode(msg: Any) -> bytes:
    """One message as UTF-8 JSON (raises :class:`MessageError` on a value it cannot send)."""
    return json.dumps(_enc(msg), separators=(",", ":")).encode()


def decode(data: bytes) -> Any:
    """The message of :func:`encode` (raises :class:`MessageError` on a bad message)."""
    try:
        raw = json.loads(data.decode())
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise MessageError(f"not a message: {exc}") from None
    try:
        return _dec(raw)
    except MessageError:
        raise
    except (
        TypeError,
        ValueError,
        KeyError,
        AttributeError,
        RecursionError,
    ) as exc:  # binascii.Error is a ValueError
        raise MessageError(f"bad message: {type(exc).__name__}: {exc}") from None


def send(conn: Any, msg: Any) -> None:
    """Send ``msg`` on a ``multiprocessing.connection.Connection`` as bytes (no pickle)."""
    conn.send_bytes(encode(msg))


def recv(conn: Any) -> Any:
    """Receive one message sent by :func:`send`."""
    return decode(conn.recv_bytes())
