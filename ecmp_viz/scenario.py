"""Scenario JSON (DESIGN.md contract 2) -> :class:`~ecmp_viz.geometry.frame.Frame`.

Every error is a :class:`~ecmp_viz.errors.ScenarioError` naming the file and the
JSON path of the offending field (``contacts[1].mu``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ecmp_viz.errors import InvalidContactError, InvalidFrameError, ScenarioError
from ecmp_viz.geometry.constraints import UnknownConstraintError, normalize_kinds
from ecmp_viz.geometry.contacts import Contact, PointContact, SurfaceContact, rotation_from_rpy
from ecmp_viz.geometry.frame import GRAVITY, Frame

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


@dataclass(frozen=True)
class Scenario:
    """A parsed scenario: the frame plus what ``sets``/``recover`` read besides it."""

    frame: Frame
    constraints: tuple[str, ...]
    name: str = ""
    k_nom: float | None = None
    k_hhv: float | None = None
    k_step: float | None = None


def _number(src: str, path: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ScenarioError(src, path, f"expected a number, got {v!r}")
    x = float(v)
    if not math.isfinite(x):
        raise ScenarioError(src, path, "is NaN or infinite")
    return x


def _vector(src: str, path: str, v: Any, n: int = 3) -> np.ndarray:
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise ScenarioError(src, path, f"expected a list of {n} numbers, got {v!r}")
    return np.array([_number(src, f"{path}[{i}]", x) for i, x in enumerate(v)])


def _contact(src: str, path: str, d: Any, index: int) -> Contact:
    if not isinstance(d, Mapping):
        raise ScenarioError(src, path, "expected an object")
    kind = d.get("type", "surface")
    name = str(d.get("name", f"contact{index}"))
    keys = _SURFACE_KEYS if kind == "surface" else _POINT_KEYS
    if kind not in ("surface", "point"):
        raise ScenarioError(src, f"{path}.type", f"expected 'surface' or 'point', got {kind!r}")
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
                R = np.array([_vector(src, f"{path}.rotation[{i}]", r) for i, r in enumerate(rot)])
            elif "rpy" in d:
                R = rotation_from_rpy(*_vector(src, f"{path}.rpy", d["rpy"]))
            else:
                R = np.eye(3)
            for k in ("half_length_x", "half_length_y", "mu"):
                if k not in d:
                    raise ScenarioError(src, f"{path}.{k}", "is required")
            cb = d.get("cop_bounds")
            if cb is not None:
                cb = tuple(_vector(src, f"{path}.cop_bounds", cb, 4))
            return SurfaceContact(
                name=name,
                position=pos,
                R_world_contact=R,
                half_length_x=_number(src, f"{path}.half_length_x", d["half_length_x"]),
                half_length_y=_number(src, f"{path}.half_length_y", d["half_length_y"]),
                mu=_number(src, f"{path}.mu", d["mu"]),
                f_min=_number(src, f"{path}.f_min", d.get("f_min", 0.0)),
                cop_bounds=cb,
            )
        for k in ("normal", "f_n_min", "f_n_max"):
            if k not in d:
                raise ScenarioError(src, f"{path}.{k}", "is required")
        mu = d.get("mu")
        return PointContact(
            name=name,
            position=pos,
            normal=_vector(src, f"{path}.normal", d["normal"]),
            f_n_min=_number(src, f"{path}.f_n_min", d["f_n_min"]),
            f_n_max=_number(src, f"{path}.f_n_max", d["f_n_max"]),
            mu=None if mu is None else _number(src, f"{path}.mu", mu),
            f_t_max=_number(src, f"{path}.f_t_max", d.get("f_t_max", 35.0)),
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
    mass = _number(source, p("mass"), d["mass"])
    if "b" in d:
        b = _number(source, p("b"), d["b"])
        if b <= 0:
            raise ScenarioError(source, p("b"), f"must be > 0, got {b}")
    else:
        dz = _number(source, p("delta_z"), d["delta_z"])
        if dz <= 0:
            raise ScenarioError(source, p("delta_z"), f"must be > 0, got {dz}")
        b = math.sqrt(dz / GRAVITY)
    contacts_raw = d["contacts"]
    if not isinstance(contacts_raw, list):
        raise ScenarioError(source, p("contacts"), "expected a list")
    contacts = tuple(
        _contact(source, p(f"contacts[{i}]"), c, i) for i, c in enumerate(contacts_raw)
    )
    opt = {}
    for k in ("dcm", "dcm_desired", "ecmp_desired"):
        if d.get(k) is not None:
            opt[k] = _vector(source, p(k), d[k])
    if "dcm_desired" in opt and "dcm" not in opt:
        raise ScenarioError(source, p("dcm"), "is required when dcm_desired is given")
    try:
        kinds = normalize_kinds(d.get("constraints"))
    except UnknownConstraintError as exc:
        raise ScenarioError(source, p("constraints"), str(exc)) from None
    try:
        frame = Frame(
            mass=mass,
            com=_vector(source, p("com"), d["com"]),
            b=b,
            e_z=_number(source, p("e_z"), d.get("e_z", 0.0)),
            tau_c=_vector(source, p("tau_c"), d.get("tau_c", [0.0, 0.0, 0.0])),
            contacts=contacts,
            **opt,
        )
    except InvalidFrameError as exc:
        raise ScenarioError(source, p(exc.field), str(exc).split(": ", 1)[-1]) from None
    gains = {}
    for k in ("k_nom", "k_hhv", "k_step"):
        if d.get(k) is not None:
            gains[k] = _number(source, p(k), d[k])
    return Scenario(frame=frame, constraints=kinds, name=str(d.get("name", "")), **gains)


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
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(src, None, "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(src, None, f"cannot read: {exc}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ScenarioError(src, None, f"invalid JSON at line {exc.lineno}: {exc.msg}") from None
    if isinstance(data, list):
        if not data:
            raise ScenarioError(src, None, "empty list of scenarios")
        return [scenario_from_dict(x, src, f"[{i}]") for i, x in enumerate(data)], True
    return [scenario_from_dict(data, src)], False
