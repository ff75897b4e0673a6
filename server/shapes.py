"""Pure-numpy geometry for drawing: polygon loops, fans, rings, boxes.

Nothing here imports viser; :mod:`server.scene` feeds these arrays to it.
Conventions: world frame z up, metres; 2D polygons are (K, 2) CCW arrays as
produced by :func:`ecmp_viz.geometry.sets.compute_sets`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ecmp_viz.geometry import polygon as poly
from ecmp_viz.spatial import quat_wxyz_from_matrix

#: Half-width of the square around the view centre that unbounded (or very
#: large) sets are clipped to for display [m].
VIEW_HALF_WIDTH = 0.8


@dataclass(frozen=True)
class ClippedPolygon:
    """A polygon clipped to the display square.

    Attributes:
        vertices: (K, 2) CCW vertices of the clipped polygon [m].
        drawn: (K,) bool, whether edge i (vertex i -> i+1) is a real boundary
            edge of the set (False for edges on the display square).
    """

    vertices: np.ndarray
    drawn: np.ndarray


def clip_to_square(
    vertices: np.ndarray, center: np.ndarray, half_width: float = VIEW_HALF_WIDTH
) -> ClippedPolygon:
    """Clip a convex CCW polygon to the square ``center ± half_width``.

    Edges that lie on the square (they are artefacts of the clipping, not
    boundaries of the set) are flagged so they can be left undrawn.

    Args:
        vertices: (K, 2) CCW polygon [m].
        center: (2,) centre of the display square [m].
        half_width: half the side of the square [m].
    """
    out = np.asarray(vertices, dtype=float).reshape(-1, 2)
    c = np.asarray(center, dtype=float)[:2]
    for axis in range(2):
        for sign in (1.0, -1.0):
            n = np.zeros(2)
            n[axis] = -sign  # keep {sign * (p - c)[axis] <= half}
            out = poly.clip_halfplane(out, n, float(n @ c) - half_width)
    k = len(out)
    drawn = np.ones(k, dtype=bool)
    tol = 1e-9 * max(1.0, half_width)
    for i in range(k):
        a, b = out[i] - c, out[(i + 1) % k] - c
        for axis in range(2):
            for s in (1.0, -1.0):
                if abs(s * a[axis] - half_width) < tol and abs(s * b[axis] - half_width) < tol:
                    drawn[i] = False
    return ClippedPolygon(vertices=out, drawn=drawn)


def loop_segments(vertices: np.ndarray, z: float, drawn: np.ndarray | None = None) -> np.ndarray:
    """Line segments (N, 2, 3) of a closed polygon loop at height ``z``.

    Args:
        vertices: (K, 2) polygon [m].
        z: height of the section [m].
        drawn: optional (K,) mask of the edges to keep (see :func:`clip_to_square`).

    Returns:
        (N, 2, 3) float32 segment end points; (0, 2, 3) when nothing is drawn.
    """
    v = np.asarray(vertices, dtype=float).reshape(-1, 2)
    k = len(v)
    if k < 2:
        return np.zeros((0, 2, 3), dtype=np.float32)
    p = np.column_stack([v, np.full(k, z)])
    seg = np.stack([p, np.roll(p, -1, axis=0)], axis=1)
    if k == 2:
        seg = seg[:1]
    elif drawn is not None:
        seg = seg[np.asarray(drawn, dtype=bool)]
    return seg.astype(np.float32)


def dashed(segments: np.ndarray, dash: float = 0.02, gap: float = 0.014) -> np.ndarray:
    """Split line segments (N, 2, 3) into dashes of ``dash`` metres with ``gap`` between.

    The pattern runs continuously along consecutive segments (a polygon loop
    stays evenly dashed across its corners).
    """
    segs = np.asarray(segments, dtype=float).reshape(-1, 2, 3)
    out: list[np.ndarray] = []
    period = dash + gap
    phase = 0.0  # distance along the pattern at the start of the current segment
    for a, b in segs:
        d = b - a
        length = float(np.linalg.norm(d))
        if length < 1e-12:
            continue
        u = d / length
        s = -(phase % period)
        while s < length:
            s0, s1 = max(s, 0.0), min(s + dash, length)
            if s1 > s0:
                out.append(np.stack([a + s0 * u, a + s1 * u]))
            s += period
        phase += length
    if not out:
        return np.zeros((0, 2, 3), np.float32)
    return np.asarray(out, dtype=np.float32)


def fan_mesh(vertices: np.ndarray, z: float) -> tuple[np.ndarray, np.ndarray]:
    """A flat triangle fan of a convex CCW polygon at height ``z``.

    Returns:
        (vertices (K, 3) float32, faces (K-2, 3) uint32); empty arrays for fewer
        than three vertices.
    """
    v = np.asarray(vertices, dtype=float).reshape(-1, 2)
    k = len(v)
    if k < 3:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32)
    verts = np.column_stack([v, np.full(k, z)]).astype(np.float32)
    faces = np.array([[0, i, i + 1] for i in range(1, k - 1)], dtype=np.uint32)
    return verts, faces


def ring_segments(center: np.ndarray, radius: float, n: int = 32) -> np.ndarray:
    """A horizontal circle around ``center`` as (n, 2, 3) segments [m]."""
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    v = np.column_stack([np.cos(t), np.sin(t)]) * radius + np.asarray(center, float)[:2]
    return loop_segments(v, float(center[2]))


def line_through(
    point: np.ndarray, normal: np.ndarray, z: float, half_length: float = VIEW_HALF_WIDTH
) -> np.ndarray:
    """The horizontal line through ``point`` orthogonal to ``normal``, (1, 2, 3)."""
    n = np.asarray(normal, dtype=float)[:2]
    d = np.array([-n[1], n[0]]) / max(float(np.linalg.norm(n)), 1e-300)
    p = np.asarray(point, dtype=float)[:2]
    a, b = p - half_length * d, p + half_length * d
    return np.array([[[a[0], a[1], z], [b[0], b[1], z]]], dtype=np.float32)


def rotation_to_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix."""
    return quat_wxyz_from_matrix(R)
