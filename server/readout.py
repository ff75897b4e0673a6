"""Hover read-out: which eCMP sets contain the point under the pointer, their area and margin.

viser 1.1.1 has click events on scene nodes but no hover. The page script
(:mod:`server.bridge`) sends the pointer position over the 3D canvas as
fractions (u right, v down) of the canvas; the server knows the tab's camera
(position, orientation, vertical field of view, aspect), casts the ray
through that pixel (:func:`camera_ray`, OpenCV camera axes as viser uses
them: +z forward, +y down) and intersects it with the horizontal section
plane z = e_z on which every set is drawn (:func:`section_point`).

:func:`readout` then lists, for every set of the frame, whether the point is
inside, the set's area and the margin: the signed distance from the point to
the set's boundary (> 0 inside, as the limiting-constraint margin is signed
in :mod:`ecmp_viz.analysis.limiting`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import viser
import viser.transforms as vtf

from ecmp_viz.geometry import polygon
from ecmp_viz.geometry.sets import FrameSets
from server.legend import SHORT_LABELS
from server.md import md_text


def camera_ray(
    position: np.ndarray, wxyz: np.ndarray, fov_rad: float, aspect: float, u: float, v: float
) -> tuple[np.ndarray, np.ndarray]:
    """Origin and unit direction (world) of the ray through canvas point (u, v).

    Args:
        position: camera position, world [m].
        wxyz: R_world_camera as a quaternion (w, x, y, z), OpenCV camera axes.
        fov_rad: vertical field of view [rad].
        aspect: canvas width / height.
        u: fraction of the canvas width from the left (0..1).
        v: fraction of the canvas height from the top (0..1).
    """
    t = math.tan(0.5 * fov_rad)
    d_cam = np.array([(2.0 * u - 1.0) * t * aspect, (2.0 * v - 1.0) * t, 1.0])
    R_world_camera = vtf.SO3(np.asarray(wxyz, float)).as_matrix()
    d = R_world_camera @ d_cam
    return np.asarray(position, float), d / np.linalg.norm(d)


def section_point(origin: np.ndarray, direction: np.ndarray, z: float) -> np.ndarray | None:
    """Where the ray meets the plane at height ``z`` (None: parallel, or behind the camera)."""
    dz = float(direction[2])
    if abs(dz) < 1e-9:
        return None
    s = (z - float(origin[2])) / dz
    if s <= 0.0:
        return None
    return origin + s * direction


@dataclass(frozen=True)
class SetReadout:
    """One set at the probed point.

    Attributes:
        name: polygon name of :class:`FrameSets` ("cop", "feasible", ...).
        area_m2: its area [m²] (clipped sets: of the clipped polygon).
        margin_m: signed distance from the point to its boundary, > 0 inside [m].
        unbounded: the set was clipped to the display box.
    """

    name: str
    area_m2: float
    margin_m: float
    unbounded: bool

    @property
    def inside(self) -> bool:
        return self.margin_m >= 0.0


def readout(p_xy: np.ndarray, sets: FrameSets) -> list[SetReadout]:
    """Every non-empty set of ``sets`` at point ``p_xy`` [m], smallest area first."""
    out = []
    for name, poly in sets.polygons.items():
        if poly is None or len(poly) < 3:
            continue
        out.append(
            SetReadout(
                name=name,
                area_m2=abs(float(polygon.area(poly))),
                margin_m=-float(polygon.signed_distance(np.asarray(p_xy, float), poly)),
                unbounded=bool(sets.unbounded.get(name, False)),
            )
        )
    return sorted(out, key=lambda r: r.area_m2)


def readout_markdown(p_xy: np.ndarray, rows: list[SetReadout]) -> str:
    """The read-out as markdown: the point, then one line per set (inside first)."""
    head = f"**under the pointer** ({p_xy[0]:+.3f}, {p_xy[1]:+.3f}) m"
    lines = []
    for r in sorted(rows, key=lambda r: (r.unbounded, not r.inside, r.area_m2)):
        label = md_text(SHORT_LABELS.get(r.name, r.name))
        if r.unbounded:  # clipped to the display box: its margin would be the box's
            lines.append(f"{label}: unbounded")
            continue
        where = "inside" if r.inside else "outside"
        lines.append(
            f"{label}: {where}, margin {r.margin_m * 100:+.1f} cm, area {r.area_m2 * 1e4:.0f} cm²"
        )
    return head + "  \n" + ("  \n".join(lines) if lines else "no set here")


def label_text(rows: list[SetReadout]) -> str:
    """A short 3D label: the smallest set containing the point (or the nearest one)."""
    rows = [r for r in rows if not r.unbounded]
    inside = [r for r in rows if r.inside]
    if inside:
        r = inside[0]
    elif rows:
        r = max(rows, key=lambda r: r.margin_m)
    else:
        return "no set"
    area = "unbounded" if r.unbounded else f"{r.area_m2 * 1e4:.0f} cm²"
    name = SHORT_LABELS.get(r.name, r.name)
    return f"{name}: margin {r.margin_m * 100:+.1f} cm, area {area}"


def parse_pointer(arg: str) -> tuple[float, float, float] | None:
    """``"u,v,aspect"`` from the page (None for ``"off"``).

    Raises:
        ValueError: not three finite numbers with u, v in [0, 1] and aspect > 0.
    """
    if arg == "off":
        return None
    parts = arg.split(",")
    if len(parts) != 3:
        raise ValueError(f"pointer {arg!r}: expected 'u,v,aspect'")
    u, v, a = (float(x) for x in parts)
    if not all(math.isfinite(x) for x in (u, v, a)) or not (0 <= u <= 1 and 0 <= v <= 1 and a > 0):
        raise ValueError(f"pointer {arg!r} out of range")
    return u, v, a


class HoverReadout:
    """The read-out of one scene: a label at the probed point and the legend's text.

    Args:
        scene: where the label goes (``/readout``).
        show_text: called with the markdown for the legend ('' hides it).
    """

    def __init__(self, scene: viser.SceneApi, show_text: Callable[[str], None]) -> None:
        self._scene = scene
        self._show = show_text
        self._label: viser.LabelHandle | None = None

    def hover(self, camera: viser.CameraHandle | None, arg: str, sets: FrameSets | None) -> None:
        """Probe at the pointer ``arg`` (see :func:`parse_pointer`) seen by ``camera``."""
        ptr = parse_pointer(arg)
        if ptr is None or camera is None or sets is None:
            self.clear()
            return
        u, v, aspect = ptr
        o, d = camera_ray(camera.position, camera.wxyz, camera.fov, aspect, u, v)
        p = section_point(o, d, sets.e_z)
        if p is None or np.abs(p[:2]).max() > 10.0:
            self.clear()
            return
        rows = readout(p[:2], sets)
        self._show(readout_markdown(p[:2], rows))
        text = label_text(rows)
        if self._label is None:
            self._label = self._scene.add_label("/readout", text, position=tuple(p))
        else:
            self._label.text = text
            self._label.position = tuple(p)
            self._label.visible = True

    def clear(self) -> None:
        """Hide the label and the text."""
        if self._label is not None:
            self._label.visible = False
        self._show("")
