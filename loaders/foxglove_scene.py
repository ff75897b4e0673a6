"""Foxglove scene primitives and the scenes of one frame (``foxglove.SceneUpdate`` messages).

Every message is complete (each field Foxglove's schema requires is present)
and starts by deleting all earlier entities of its topic, so scrubbing never
leaves stale shapes. Positions in the world frame [m]; colours are the paper's
(:mod:`ecmp_viz.colors`), RGB 0-255 scaled to 0-1.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from ecmp_viz import colors
from ecmp_viz.geometry.analytic import AnalyticSetError, cone_of, cone_triangles
from ecmp_viz.geometry.constraints import KINDS
from ecmp_viz.geometry.contacts import SurfaceContact
from ecmp_viz.geometry.frame import Frame as GeometryFrame
from ecmp_viz.spatial import quat_wxyz_from_matrix
from loaders.frames import LogFrame

#: The fixed frame every entity and the robot's root transform refer to.
WORLD = "world"
#: Push arrow length per newton, as the viewer draws it [m/N].
PUSH_M_PER_N = 0.004
#: How far below the contact (or the section plane) the cones are cut [m], as the viewer.
CONE_DEPTH_M = 0.25
_LINE_M = 0.006
#: A point or vector: a sequence or a numpy array of 3 floats.
Vec = Sequence[float] | np.ndarray


def stamp(t_ns: int) -> dict[str, int]:
    """Foxglove ``time`` of an integer nanosecond time: ``{sec, nsec}``, nsec in [0, 1e9)."""
    t = int(t_ns)
    return {"sec": t // 1_000_000_000, "nsec": t % 1_000_000_000}


#: Decimals kept in Foxglove messages: 1 µm for positions, 1e-9 for quaternion parts
#: (|q| stays 1 within 1e-8). Shorter numbers compress 3-4x better.
POS_DECIMALS, QUAT_DECIMALS = 6, 9


def xyz(p: Vec) -> dict[str, float]:
    """A Foxglove Vector3 / Point3 [m]."""
    return {k: round(float(v), POS_DECIMALS) for k, v in zip("xyz", p[:3])}


def points_xyz(points: Iterable[Vec] | np.ndarray) -> list[dict[str, float]]:
    """``[xyz(p) for p in points]`` of many points at once (rows of an (N, ≥3) array)."""
    a = np.asarray(points if isinstance(points, np.ndarray) else list(points), float)
    if not a.size:
        return []
    d = POS_DECIMALS
    return [
        {"x": round(x, d), "y": round(y, d), "z": round(z, d)}
        for x, y, z in a.reshape(len(a), -1)[:, :3].tolist()
    ]


def quat_xyzw(R: np.ndarray) -> dict[str, float]:
    """A Foxglove Quaternion (x, y, z, w order) of a rotation matrix."""
    w, x, y, z = quat_wxyz_from_matrix(R).tolist()
    d = QUAT_DECIMALS
    return {"x": round(x, d), "y": round(y, d), "z": round(z, d), "w": round(w, d)}


def _color(rgb: tuple[int, int, int], a: float = 1.0) -> dict[str, float]:
    return {"r": rgb[0] / 255.0, "g": rgb[1] / 255.0, "b": rgb[2] / 255.0, "a": float(a)}


def _pose(p: Vec = (0.0, 0.0, 0.0), q: Mapping[str, float] | None = None) -> dict:
    return {"position": xyz(p), "orientation": dict(q or {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0})}


_PRIMITIVES = ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models")


def _entity(t_ns: int, eid: str, **prims: list[dict[str, Any]]) -> dict[str, Any]:
    """A complete ``foxglove.SceneEntity`` in the world frame (every field present)."""
    e: dict[str, Any] = {
        "timestamp": stamp(t_ns),
        "frame_id": WORLD,
        "id": eid,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False,
        "metadata": [],
    }
    for k in _PRIMITIVES:
        e[k] = prims.pop(k, [])
    if prims:
        raise TypeError(f"unknown primitive kinds {sorted(prims)}")
    return e


def _line(points: Iterable[Vec], rgb, kind: int = 0, a: float = 1.0) -> dict:
    """LINE_STRIP (0) or LINE_LIST (2) through world points [m]."""
    return {
        "type": kind,
        "pose": _pose(),
        "thickness": _LINE_M,
        "scale_invariant": False,
        "points": points_xyz(points),
        "color": _color(rgb, a),
        "colors": [],
        "indices": [],
    }


def _triangles(points: np.ndarray, faces: np.ndarray, rgb, a: float) -> dict:
    return {
        "pose": _pose(),
        "points": points_xyz(points),
        "color": _color(rgb, a),
        "colors": [],
        "indices": np.asarray(faces).reshape(-1).astype(int).tolist(),
    }


def _sphere(p: Vec, d: float, rgb, a: float = 1.0) -> dict:
    return {"pose": _pose(p), "size": xyz((d, d, d)), "color": _color(rgb, a)}


def _lifted(poly: np.ndarray, z: float) -> np.ndarray:
    p = np.asarray(poly, float).reshape(-1, 2)
    return np.column_stack([p, np.full(len(p), z)])


def polygon_outline(poly: np.ndarray, z: float, rgb, dashed: bool = False) -> dict:
    """A CCW polygon (K, 2) at height z [m]: a closed LINE_STRIP, or LINE_LIST dashes."""
    p = _lifted(poly, z)
    closed = np.vstack([p, p[:1]])
    if not dashed:
        return _line(closed, rgb)
    a, d = closed[:-1], np.diff(closed, axis=0)
    n = np.array([max(1, int(np.linalg.norm(v) / 0.02)) for v in d])  # 2 cm pieces per side
    side = np.repeat(np.arange(len(d)), n)
    i = (np.arange(len(side)) - np.repeat(np.cumsum(n) - n, n)).astype(float)
    # a dash over the first 60 % of each piece: a + (b - a) * i / n … a + (b - a) * (i + 0.6) / n
    f = np.column_stack([i, i + 0.6]).reshape(-1)
    k = np.repeat(side, 2)
    return _line(a[k] + d[k] * f[:, None] / n[k][:, None], rgb, kind=2)


def polygon_fill(poly: np.ndarray, z: float, rgb, a: float) -> dict:
    """A convex CCW polygon at height z as a triangle fan."""
    p = _lifted(poly, z)
    faces = np.array([(0, i, i + 1) for i in range(1, len(p) - 1)], int).reshape(-1, 3)
    return _triangles(p, faces, rgb, a)


def ring(center: Vec, radius: float, rgb) -> dict:
    """A horizontal circle (the paper circles desired values in black)."""
    a = np.linspace(0.0, 2 * math.pi, 25)
    c = np.asarray(center, float)
    return _line(
        np.column_stack([c[0] + radius * np.cos(a), c[1] + radius * np.sin(a), np.full(25, c[2])]),
        rgb,
    )


def arrow(tip: Vec, vector: Vec, rgb) -> dict | None:
    """An arrow ending at ``tip`` along ``vector`` [m] (None when the vector is zero)."""
    v = np.asarray(vector, float)
    L = float(np.linalg.norm(v))
    if L < 1e-9:
        return None
    u = v / L
    w, axis = 1.0 + u[0], np.cross([1.0, 0.0, 0.0], u)  # shortest arc taking +x onto u
    q = np.r_[axis, w] if w > 1e-9 else np.array([0.0, 0.0, 1.0, 0.0])
    q /= np.linalg.norm(q)
    return {
        "pose": _pose(np.asarray(tip, float) - v, dict(zip("xyzw", map(float, q)))),
        "shaft_length": 0.8 * L,
        "shaft_diameter": 0.024,
        "head_length": 0.2 * L,
        "head_diameter": 0.06,
        "color": _color(rgb),
    }


def scene_update(t_ns: int, entities: list[dict[str, Any]]) -> dict[str, Any]:
    """A ``foxglove.SceneUpdate`` that clears the topic's earlier entities, then adds these."""
    return {"deletions": [{"timestamp": stamp(t_ns), "type": 1, "id": ""}], "entities": entities}


# --------------------------------------------------------------------------- scenes


def markers(t_ns: int, lf: LogFrame, record: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """CoM, DCM, desired DCM and eCMPs (ringed in black), contacts, push, label."""
    ce, ctl = lf.centroidal, lf.controller
    ents = [
        _entity(t_ns, "com", spheres=[_sphere(ce.com_m, 0.05, colors.COM)]),
        _entity(t_ns, "dcm", spheres=[_sphere(ce.dcm_m, 0.04, colors.DCM)]),
    ]
    if ctl is not None:
        e_cmd = (*ctl.ecmp_cmd_xy_m, ctl.e_z_cmd_m)
        ents += [
            _entity(
                t_ns, "dcm_desired", lines=[ring(ctl.dcm_desired_m, 0.03, colors.DESIRED_RING)]
            ),
            _entity(t_ns, "ecmp_cmd", spheres=[_sphere(e_cmd, 0.035, colors.ECMP)]),
            _entity(
                t_ns, "ecmp_desired", lines=[ring(ctl.ecmp_desired_m, 0.03, colors.DESIRED_RING)]
            ),
        ]
    if record is not None and record.get("e_real") is not None:
        ents.append(
            _entity(t_ns, "ecmp_real", spheres=[_sphere(record["e_real"], 0.03, colors.ECMP_REAL)])
        )
    cubes, spheres = [], []
    for c in lf.contacts:
        a = 0.7 if c.active else 0.2
        if c.type == "surface" and c.half_length_x_m and c.half_length_y_m:
            R = c.R_world_contact
            size = (2 * c.half_length_x_m, 2 * c.half_length_y_m, 0.004)
            cubes.append(
                {
                    "pose": _pose(c.position_m - 0.002 * R[:, 2], quat_xyzw(R)),
                    "size": xyz(size),
                    "color": _color(colors.CONTACT_FILL, a),
                }
            )
        else:
            spheres.append(_sphere(c.position_m, 0.03, colors.CONTACT_EDGE, a))
    if cubes or spheres:  # none in flight
        ents.append(_entity(t_ns, "contacts", cubes=cubes, spheres=spheres))
    d = lf.disturbance
    if (
        d is not None
        and (ar := arrow(d.point_m, PUSH_M_PER_N * d.force_N, colors.PUSH)) is not None
    ):
        ents.append(_entity(t_ns, "push", arrows=[ar]))
    phase = record.get("phase") if record is not None else (ctl.phase if ctl is not None else None)
    label = [f"phase: {phase}"] if phase else []
    if record is not None and record.get("limiting"):
        label.append(f"limiting: {record['limiting']}")
    if label:
        text = {
            "pose": _pose(ce.com_m + np.array([0.0, 0.0, 0.45])),
            "billboard": True,
            "font_size": 14.0,
            "scale_invariant": True,
            "color": _color(colors.BLACK),
            "text": " | ".join(label),
        }
        ents.append(_entity(t_ns, "label", texts=[text]))
    return scene_update(t_ns, ents)


def sets_scene(t_ns: int, record: Mapping[str, Any], z_cmd: float | None) -> dict[str, Any]:
    """The analysis' sets at their section heights (``record``: an /ecmp/analysis message).

    The modulated feasible and recovering sets lie at the realised e_z (``e_real[2]``);
    the ankle set at ``z_cmd``, the ankle set's e_z (the law's when logged, else the
    commanded: ``ControllerState.ankle_section``); the per-constraint sets there too
    when the controller is logged (they are the ankle set's), else at the realised one.
    """
    e_real = record.get("e_real")
    z_real = float(e_real[2]) if e_real is not None else (z_cmd if z_cmd is not None else 0.0)
    z_kinds = z_cmd if (z_cmd is not None and record.get("ankle") is not None) else z_real
    ents = []
    for kind in KINDS:
        p = (record.get("per_kind") or {}).get(kind)
        if p is not None and len(p) >= 2:
            ents.append(
                _entity(
                    t_ns,
                    f"set/{kind}",
                    lines=[polygon_outline(p, z_kinds, colors.SET_COLORS[kind])],
                )
            )
    for name, z in (("feasible", z_real), ("ankle", z_cmd), ("recovering", z_real)):
        p = record.get(name)
        if p is None or len(p) < 2 or z is None:
            continue
        rgb = colors.SET_COLORS[name]
        prims: dict[str, list] = {"lines": [polygon_outline(p, z, rgb, dashed=name == "ankle")]}
        if name == "recovering" and len(p) >= 3:
            prims["triangles"] = [polygon_fill(p, z, rgb, 0.35)]
        ents.append(_entity(t_ns, f"set/{name}", **prims))
    return scene_update(t_ns, ents)


def cones_scene(t_ns: int, frame: GeometryFrame | None) -> dict[str, Any]:
    """The analytic cones (eqs. 30, 35, 43, 44) of a frame with exactly one surface contact.

    Other frames get an empty update (no single-contact cone exists there).
    """
    ents = []
    if (
        frame is not None
        and len(frame.contacts) == 1
        and isinstance(frame.contacts[0], SurfaceContact)
    ):
        c = frame.contacts[0]
        z_bottom = min(float(c.position[2]), frame.e_z) - CONE_DEPTH_M
        for kind in KINDS:
            try:
                v, f = cone_triangles(cone_of(frame, c, kind).truncated(z_bottom))
            except AnalyticSetError:
                continue
            ents.append(
                _entity(
                    t_ns, f"cone/{kind}", triangles=[_triangles(v, f, colors.SET_COLORS[kind], 0.2)]
                )
            )
    return scene_update(t_ns, ents)
