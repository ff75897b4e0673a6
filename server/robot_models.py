"""Which robot model a log is drawn with, and where its files are (no viser).

A log names its model in ``/ecmp/meta`` (``model_format``, ``model_path``
relative to ``assets/`` or absolute, ``model_xml`` embedded as text;
loaders/SCHEMA.md). :func:`choose_model` turns that into a
:class:`ModelChoice`:

1. ``model_format: none`` → no robot, with a note saying so;
2. ``model_path`` as an absolute path, under ``assets/``, or next to the log:
   the first existing file; our generated TORO model (``assets/toro``) is the
   ``toro`` kind (our own logs);
3. else the embedded ``model_xml`` (its relative mesh paths resolved from the
   directory ``model_path`` named, when that still exists);
4. else no robot, and a note naming what was looked for.

Mesh URIs (``package://PKG/...``, ``file://``, relative) are resolved by
:func:`resolve_uri` against installed files: an ancestor directory of the
model called PKG, ``<prefix>/share/PKG`` of this Python (cmeel packages such as
example-robot-data install there), ``ROS_PACKAGE_PATH`` and ``AMENT_PREFIX_PATH``.
"""

from __future__ import annotations

import os
import sys
import sysconfig
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from server.sources import LogModel

ASSETS = Path(__file__).resolve().parent.parent / "assets"
#: Our generated model (ecmp_viz/model): the robot of our own logs.
TORO_DIR = ASSETS / "toro"


@dataclass(frozen=True)
class ModelChoice:
    """The robot to draw for a log.

    Attributes:
        kind: ``"toro"``, ``"urdf"``, ``"mjcf"`` or ``"none"``.
        path: the model file (None: drawn from ``xml`` or not drawn).
        xml: the embedded model text, when the file was not found.
        base_dir: directory for relative mesh paths (None: unknown).
        origin: where the model comes from, in words (for the GUI).
        note: why the robot is missing or incomplete ('' when all is well).
    """

    kind: str
    path: Path | None = None
    xml: str | None = None
    base_dir: Path | None = None
    origin: str = ""
    note: str = ""


def _candidates(model_path: str, log_path: Path) -> list[Path]:
    p = Path(model_path)
    if p.is_absolute():
        return [p, log_path.parent / p.name]
    return [ASSETS / p, log_path.parent / p, log_path.parent / p.name]


def _short(p: Path, parts: int = 3) -> str:
    """The last ``parts`` components of a path (the GUI has no room for a full one)."""
    tail = Path(*p.parts[-parts:])
    return str(tail) if len(p.parts) <= parts else f"…/{tail}"


def choose_model(model: LogModel | None) -> ModelChoice:
    """The model to draw for a log (see the module docstring); None (not a log) → TORO."""
    if model is None:
        return ModelChoice("toro", TORO_DIR / "toro.urdf", origin="TORO-like model (assets/toro)")
    fmt = model.format
    if fmt not in ("urdf", "mjcf"):
        return ModelChoice(
            "none", note="the log names no robot model (meta.model_format = none): no robot drawn"
        )
    tried: list[Path] = []
    if model.path:
        for c in _candidates(model.path, model.log_path):
            tried.append(c)
            if c.is_file():
                c = c.resolve()
                if c.parent == TORO_DIR.resolve():
                    toro = TORO_DIR / "toro.urdf"
                    return ModelChoice("toro", toro, origin=f"TORO-like model ({c.name})")
                return ModelChoice(
                    fmt, path=c, base_dir=c.parent, origin=f"{fmt.upper()} {_short(c)}"
                )
    where = f"meta.model_path {model.path!r} not found" if model.path else "no meta.model_path"
    if model.xml:
        base = Path(model.path).parent if model.path else None
        return ModelChoice(
            fmt,
            xml=model.xml,
            base_dir=base if base is not None and base.is_dir() else None,
            origin=f"{fmt.upper()} embedded in the log (model_xml; {where})",
        )
    looked = ", ".join(str(t) for t in tried) if tried else "nowhere"
    return ModelChoice(
        "none",
        note=f"robot model not found: {where} (looked at {looked}) and the log embeds no "
        "model_xml; the sets and traces are shown without the robot",
    )


def _share_dirs() -> list[Path]:
    out = []
    purelib = Path(sysconfig.get_paths()["purelib"])
    for prefix in (purelib / "cmeel.prefix", Path(sys.prefix), Path(sys.base_prefix)):
        out.append(prefix / "share")
    for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if p:
            out.append(Path(p) / "share")
    return out


def package_roots(pkg: str, base_dir: Path | None) -> list[Path]:
    """Directories that may hold ROS package ``pkg`` (see the module docstring)."""
    roots: list[Path] = []
    if base_dir is not None:
        roots += [a for a in (base_dir, *base_dir.parents) if a.name == pkg]
    roots += [s / pkg for s in _share_dirs()]
    for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if p:
            roots += [Path(p) / pkg, Path(p)] if Path(p).name != pkg else [Path(p)]
    return roots


def resolve_uri(uri: str, base_dir: Path | None) -> Path | None:
    """The installed file a mesh URI of a model points at, or None when there is none."""
    if uri.startswith("package://"):
        pkg, _, rel = uri[len("package://") :].partition("/")
        for root in package_roots(pkg, base_dir):
            c = root / rel
            if c.is_file():
                return c
        return None
    p = Path(uri[len("file://") :] if uri.startswith("file://") else uri)
    if not p.is_absolute():
        if base_dir is None:
            return None
        p = base_dir / p
    return p if p.is_file() else None


def uri_handler(base_dir: Path | None) -> Callable[[str], str]:
    """A yourdfpy ``filename_handler``: the resolved file, or the URI unchanged."""

    def handler(fname: str) -> str:
        p = resolve_uri(fname, base_dir)
        return str(p) if p is not None else fname

    return handler
