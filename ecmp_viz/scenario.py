"""Scenario JSON (DESIGN.md contract 2) -> :class:`~ecmp_viz.geometry.frame.Frame`.

Every error is a :class:`~ecmp_viz.errors.ScenarioError` naming the file and the
JSON path of the offending field (``contacts[1].mu``).

This module is the one place where scenario input is checked before anything
computes with it: besides types and shapes, every number must lie in a
physical range (:data:`LIMITS`: a length beyond 1 km, a force beyond 10 MN or
b outside [3 ms, 3.2 s] is a typo, and it would make the sets overflow), a file
holds at most :data:`MAX_SCENARIOS` scenarios of at most :data:`MAX_CONTACTS`
contacts (the exact sets' cost grows about with the cube of the contacts), and
the file at most :data:`MAX_FILE_BYTES`.
Integers of any length, ``NaN``/``Infinity`` literals and nesting deeper than
Python's recursion limit are refused with the same one-line error.
"""

from __future__ import annotations

import json
import math
import reprlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ecmp_viz.errors import InvalidContactError, InvalidFrameError, ScenarioError
from ecmp_viz.geometry.constraints import UnknownConstraintError, normalize_kinds
from ecmp_viz.geometry.contacts import Contact, PointContact, SurfaceContact
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.nesting import MAX_NESTING, too_deep
from ecmp_viz.spatial import GRAVITY_MPS2, rotation_from_rpy

_FRAME_KEYS = {
    "name",
    "description",
    "mass",
    "com",
    "delta_z",
    "b",
    "e_z",
    "tau_c",
    "constraints",
    "dcm",
    "dcm_desired",
    "ecmp_desired",
    "contacts",
    "k_nom",
    "k_hhv",
    "k_step",
    "t",
    "time_s",
}
_SURFACE_KEYS = {
    "type",
    "name",
    "position",
    "rotation",
    "rpy",
    "half_length_x",
    "half_length_y",
    "mu",
    "f_min",
    "cop_bounds",
}
_POINT_KEYS = {"type", "name", "position", "normal", "f_n_min", "f_n_max", "mu", "f_t_max"}

#: Most contacts per scenario: ``sets`` takes up to about 5 s at 16 tilted or
#: duplicated contacts, and its cost grows about with the cube (32 duplicated
#: contacts: 36 s; 128 tilted ones: 76 s; 500: over 500 s at 1.5 GB).
MAX_CONTACTS = 16
#: Most scenarios in one file (a JSON list).
MAX_SCENARIOS = 100
#: Largest scenario file [bytes].
MAX_FILE_BYTES = 16 << 20
#: Longest contact / scenario name [characters].
MAX_NAME_CHARS = 200
_LEN_M = 1e3  # |coordinate| [m]
_FORCE_N = 1e7  # |force| [N]
#: Allowed closed range of each kind of number (name -> (lo, hi)); SI units.
LIMITS: dict[str, tuple[float, float]] = {
    "mass": (1e-3, 1e5),  # kg
    "b": (
        math.sqrt(1e-4 / GRAVITY_MPS2),
        math.sqrt(100.0 / GRAVITY_MPS2),
    ),  # s: Δz in [0.1 mm, 100 m]
    "delta_z": (1e-4, 100.0),  # m
    "length": (-_LEN_M, _LEN_M),  # positions, CoM, DCM, e_z [m]
    "half_length": (0.0, 10.0),  # rectangle half sizes [m] (> 0 checked by the contact)
    "direction": (-1e3, 1e3),  # normals, rotation entries, rpy [rad] (unitless)
    "mu": (0.0, 100.0),
    "force": (-_FORCE_N, _FORCE_N),  # N
    "torque": (-1e7, 1e7),  # N·m
    "gain": (0.0, 1e4),  # 1/s
    "time": (-1e9, 1e9),  # s
    "half_length_signed": (-10.0, 10.0),  # CoP bounds in the contact frame [m]
}
_short = reprlib.Repr()
_short.maxstring, _short.maxother, _short.maxlist, _short.maxlevel = 40, 40, 4, 2


@dataclass(frozen=True)
class Scenario:
    """A parsed scenario: the frame plus what ``sets``/``recover`` read besides it."""

    frame: Frame
    constraints: tuple[str, ...]
    name: str = ""
    k_nom: float | None = None
    k_hhv: float | None = None
    k_step: float | None = None


def _number(src: str, path: str, v: Any, kind: str = "length") -> float:
    """A finite number in ``LIMITS[kind]`` (ints of any size are refused, not overflowed)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ScenarioError(src, path, f"expected a number, got {_short.repr(v)}")
    try:
        x = float(v)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise ScenarioError(src, path, "is NaN or infinite (or too large)")
    lo, hi = LIMITS[kind]
    if not lo <= x <= hi:
        raise ScenarioError(src, path, f"{x:.6g} is outside the allowed range [{lo:g}, {hi:g}]")
    return x


def _vector(src: str, path: str, v: Any, n: int = 3, kind: str = "length") -> np.ndarray:
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise ScenarioError(src, path, f"expected a list of {n} numbers, got {_short.repr(v)}")
    return np.array([_number(src, f"{path}[{i}]", x, kind) for i, x in enumerate(v)])


def _name(src: str, path: str, v: Any) -> str:
    if not isinstance(v, str):
        raise ScenarioError(src, path, f"expected a string, got {_short.repr(v)}")
    if len(v) > MAX_NAME_CHARS:
        raise ScenarioError(src, path, f"longer than {MAX_NAME_CHARS} characters")
    return v


def _constraints(src: str, path: str, v: Any) -> tuple[str, ...]:
    """The ``constraints`` field: null/absent (all) or a list of constraint names."""
    if v is None:
        return normalize_kinds(None)
    if not isinstance(v, list) or not all(isinstance(k, str) for k in v):
        raise ScenarioError(src, path, f"expected a list of constraint names, got {_short.repr(v)}")
    try:
        return normalize_kinds(v)
    except UnknownConstraintError as exc:
        raise ScenarioError(src, path, str(exc)) from None


def _contact(src: str, path: str, d: Any, index: int) -> Contact:
    if not isinstance(d, Mapping):
        raise ScenarioError(src, path, "expected an object")
    kind = d.get("type", "surface")
    name = _name(src, f"{path}.name", d.get("name", f"contact{index}"))
    if kind not in ("surface", "point"):
        raise ScenarioError(
            src, f"{path}.type", f"expected 'surface' or 'point', got {_short.repr(kind)}"
        )
    keys = _SURFACE_KEYS if kind == "surface" else _POINT_KEYS
    unknown = set(d) - keys
    if unknown:
        raise ScenarioError(src, f"{path}.{sorted(unknown)[0]}", "unknown field")
    if "position" not in d:
        raise ScenarioError(src, f"{path}.position", "is required")
    pos = _vector(src, f"{path}.position", d["position"])
    try:
        if kind == "surface":
            if "rotation" in d and "rpy" in d:
                raise ScenarioError(src, f"{path}.rpy", "give either rotation or rpy, not both")
            if "rotation" in d:
                rot = d["rotation"]
                if not isinstance(rot, list) or len(rot) != 3:
                    raise ScenarioError(src, f"{path}.rotation", "expected a 3x3 list")
                R = np.array(
                    [
                        _vector(src, f"{path}.rotation[{i}]", r, kind="direction")
                        for i, r in enumerate(rot)
                    ]
                )
            elif "rpy" in d:
                R = rotation_from_rpy(*_vector(src, f"{path}.rpy", d["rpy"], kind="direction"))
            else:
                R = np.eye(3)
            for k in ("half_length_x", "half_length_y", "mu"):
                if k not in d:
                    raise ScenarioError(src, f"{path}.{k}", "is required")
            cb = d.get("cop_bounds")
            if cb is not None:
                cb = tuple(_vector(src, f"{path}.cop_bounds", cb, 4, kind="half_length_signed"))
            return SurfaceContact(
                name=name,
                position=pos,
                R_world_contact=R,
                half_length_x=_number(
                    src, f"{path}.half_length_x", d["half_length_x"], "half_length"
                ),
                half_length_y=_number(
                    src, f"{path}.half_length_y", d["half_length_y"], "half_length"
                ),
                mu=_number(src, f"{path}.mu", d["mu"], "mu"),
                f_min=_number(src, f"{path}.f_min", d.get("f_min", 0.0), "force"),
                cop_bounds=cb,
            )
        for k in ("normal", "f_n_min", "f_n_max"):
            if k not in d:
                raise ScenarioError(src, f"{path}.{k}", "is required")
        mu = d.get("mu")
        return PointContact(
            name=name,
            position=pos,
            normal=_vector(src, f"{path}.normal", d["normal"], kind="direction"),
            f_n_min=_number(src, f"{path}.f_n_min", d["f_n_min"], "force"),
            f_n_max=_number(src, f"{path}.f_n_max", d["f_n_max"], "force"),
            mu=None if mu is None else _number(src, f"{path}.mu", mu, "mu"),
            f_t_max=_number(src, f"{path}.f_t_max", d.get("f_t_max", 35.0), "force"),
        )
    except InvalidContactError as exc:
        field = "rotation" if exc.field == "rotation" else exc.field
        raise ScenarioError(src, f"{path}.{field}", str(exc).split(": ", 2)[-1]) from None


def scenario_from_dict(d: Any, source: str = "<dict>", where: str = "") -> Scenario:
    """Parse one scenario object (contract 2).

    Args:
        d: the decoded JSON object.
        source: file name for error messages.
        where: JSON path prefix (``[3]`` for the 4th scenario of a list).
    """
    p = lambda k: f"{where}.{k}" if where else k  # noqa: E731
    if not isinstance(d, Mapping):
        raise ScenarioError(source, where or None, "expected a JSON object")
    unknown = set(d) - _FRAME_KEYS
    if unknown:
        raise ScenarioError(source, p(sorted(unknown)[0]), "unknown field")
    for k in ("mass", "com", "contacts"):
        if k not in d:
            raise ScenarioError(source, p(k), "is required")
    if ("b" in d) == ("delta_z" in d):
        raise ScenarioError(source, p("delta_z"), "give exactly one of delta_z and b")
    mass = _number(source, p("mass"), d["mass"], "mass")
    if "b" in d:
        b = _number(source, p("b"), d["b"], "b")
    else:
        dz = _number(source, p("delta_z"), d["delta_z"], "delta_z")
        b = math.sqrt(dz / GRAVITY_MPS2)
    contacts_raw = d["contacts"]
    if not isinstance(contacts_raw, list):
        raise ScenarioError(source, p("contacts"), "expected a list")
    if len(contacts_raw) > MAX_CONTACTS:
        raise ScenarioError(
            source, p("contacts"), f"{len(contacts_raw)} contacts; at most {MAX_CONTACTS} allowed"
        )
    contacts = tuple(
        _contact(source, p(f"contacts[{i}]"), c, i) for i, c in enumerate(contacts_raw)
    )
    opt = {}
    for k in ("dcm", "dcm_desired", "ecmp_desired"):
        if d.get(k) is not None:
            opt[k] = _vector(source, p(k), d[k])
    if "dcm_desired" in opt and "dcm" not in opt:
        raise ScenarioError(source, p("dcm"), "is required when dcm_desired is given")
    kinds = _constraints(source, p("constraints"), d.get("constraints"))
    try:
        frame = Frame(
            mass=mass,
            com=_vector(source, p("com"), d["com"]),
            b=b,
            e_z=_number(source, p("e_z"), d.get("e_z", 0.0)),
            tau_c=_vector(source, p("tau_c"), d.get("tau_c", [0.0, 0.0, 0.0]), kind="torque"),
            contacts=contacts,
            **opt,
        )
    except InvalidFrameError as exc:
        raise ScenarioError(source, p(exc.field), str(exc).split(": ", 1)[-1]) from None
    gains = {}
    for k in ("k_nom", "k_hhv", "k_step"):
        if d.get(k) is not None:
            gains[k] = _number(source, p(k), d[k], "gain")
    for k in ("t", "time_s"):
        if d.get(k) is not None:
            _number(source, p(k), d[k], "time")
    for k in ("name", "description"):
        if d.get(k) is not None and not isinstance(d[k], str):
            raise ScenarioError(source, p(k), f"expected a string, got {_short.repr(d[k])}")
    name = d.get("name") or ""
    if len(name) > MAX_NAME_CHARS:
        raise ScenarioError(source, p("name"), f"longer than {MAX_NAME_CHARS} characters")
    return Scenario(frame=frame, constraints=kinds, name=name, **gains)


def frame_from_dict(d: Any, source: str = "<dict>") -> Frame:
    """The :class:`Frame` of a contract-2 scenario dict."""
    return scenario_from_dict(d, source).frame


def load_scenarios(path: str | Path) -> tuple[list[Scenario], bool]:
    """Read a scenario file: one object or a list of them.

    Returns:
        (scenarios, is_list): ``is_list`` tells whether the file held a list.

    Raises:
        ScenarioError: the file is missing or unreadable, is not JSON, or a field is wrong.
    """
    src = str(path)
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise ScenarioError(src, None, "no such file") from None
    except OSError as exc:
        raise ScenarioError(src, None, f"cannot read: {exc.strerror or exc}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioError(src, None, f"larger than {MAX_FILE_BYTES >> 20} MB")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(src, None, f"not UTF-8 text (byte {exc.start})") from None
    data = parse_json(src, text)
    if isinstance(data, list):
        if not data:
            raise ScenarioError(src, None, "empty list of scenarios")
        if len(data) > MAX_SCENARIOS:
            raise ScenarioError(
                src, None, f"{len(data)} scenarios; at most {MAX_SCENARIOS} per file"
            )
        return [scenario_from_dict(x, src, f"[{i}]") for i, x in enumerate(data)], True
    return [scenario_from_dict(data, src)], False


def _refuse_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number in strict JSON")


def _int_or_inf(text: str) -> float:
    # an int literal longer than any float: never build a huge int (slow, and
    # str -> int conversion is capped at 4300 digits)
    return math.inf if len(text.lstrip("-")) > 400 else float(int(text))


def parse_json(src: str, text: str) -> Any:
    """Strict JSON (no NaN/Infinity), ints as floats, bounded nesting.

    Raises:
        ScenarioError: naming ``src`` for malformed, non-strict or too deeply nested JSON.
    """
    if too_deep(text):
        raise ScenarioError(
            src, None, f"invalid JSON: nested too deeply (over {MAX_NESTING} levels)"
        )
    try:
        return json.loads(text, parse_constant=_refuse_constant, parse_int=_int_or_inf)
    except json.JSONDecodeError as exc:
        raise ScenarioError(src, None, f"invalid JSON at line {exc.lineno}: {exc.msg}") from None
    except ValueError as exc:
        raise ScenarioError(src, None, f"invalid JSON: {exc}") from None
    except RecursionError:
        raise ScenarioError(src, None, "invalid JSON: nested too deeply") from None
