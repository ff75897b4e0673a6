"""Small exact 2D convex-polygon utilities (vertices as (K, 2) arrays, CCW).

An empty polygon is an array of shape (0, 2); a degenerate one may have one
(a point) or two (a segment) vertices.
"""

from __future__ import annotations

import numpy as np

EMPTY = np.zeros((0, 2))


def empty() -> np.ndarray:
    """A fresh empty polygon, shape (0, 2)."""
    return np.zeros((0, 2))


def convex_hull(points: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """Convex hull, CCW, without collinear points (Andrew's monotone chain).

    Args:
        points: (N, 2) array.
        tol: a vertex is dropped when the turn it makes is below ``tol`` (in m², a
            cross product), which also removes near-duplicates.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(pts) == 0:
        return empty()
    pts = _unique_rows(pts)
    if len(pts) <= 2:
        if len(pts) == 2 and np.linalg.norm(pts[1] - pts[0]) <= np.sqrt(tol):
            return pts[:1].copy()
        return pts.copy()
    xy = pts.tolist()  # Python floats: the same IEEE operations as on numpy scalars
    lower = _chain(xy, tol)
    upper = _chain(xy[::-1], tol)
    hull = np.array(lower[:-1] + upper[:-1], dtype=float).reshape(-1, 2)
    if len(hull) == 0:
        return pts[:1].copy()
    return hull


def _unique_rows(pts: np.ndarray) -> np.ndarray:
    """``np.unique(pts, axis=0)`` for (N, 2) floats: the distinct rows sorted by x, then
    y (a lexsort, without unique's structured-array machinery)."""
    s = pts[np.lexsort((pts[:, 1], pts[:, 0]))]
    keep = np.ones(len(s), dtype=bool)
    keep[1:] = (s[1:] != s[:-1]).any(axis=1)
    return s[keep]


def _chain(xy: list[list[float]], tol: float) -> list[list[float]]:
    """One monotone chain of Andrew's algorithm (turns <= tol popped)."""
    out: list[list[float]] = []
    for p in xy:
        while len(out) >= 2:
            o, a = out[-2], out[-1]
            if not (a[0] - o[0]) * (p[1] - o[1]) - (a[1] - o[1]) * (p[0] - o[0]) <= tol:
                break  # (written as "not <=": a NaN turn keeps the point, as before)
            out.pop()
        out.append(p)
    return out


def area(poly: np.ndarray) -> float:
    """Signed area (positive for CCW)."""
    if len(poly) < 3:
        return 0.0
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def clip_halfplane(poly: np.ndarray, normal: np.ndarray, offset: float) -> np.ndarray:
    """Intersection of a convex polygon with {p : normal · p >= offset}."""
    if len(poly) == 0:
        return empty()
    s = poly @ normal - offset
    if np.all(s >= 0):
        return poly.copy()
    if np.all(s < 0):
        return empty()
    out: list[list[float]] = []
    k = len(poly)
    P, S = poly.tolist(), s.tolist()  # Python floats: the same IEEE operations
    for i in range(k):
        j = (i + 1) % k
        if S[i] >= 0:
            out.append(P[i])
        if (S[i] >= 0) != (S[j] >= 0) and k > 1:
            t = S[i] / (S[i] - S[j])
            out.append([P[i][0] + t * (P[j][0] - P[i][0]), P[i][1] + t * (P[j][1] - P[i][1])])
    if not out:
        return empty()
    return convex_hull(np.array(out))


def intersect(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Intersection of two convex polygons (b must have >= 3 CCW vertices)."""
    out = np.asarray(a, dtype=float)
    for i in range(len(b)):
        p, q = b[i], b[(i + 1) % len(b)]
        edge = q - p
        inward = np.array([-edge[1], edge[0]])
        out = clip_halfplane(out, inward, float(inward @ p))
        if len(out) == 0:
            break
    return out


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    denom = float(ab @ ab)
    t = 0.0 if denom == 0.0 else float(np.clip((p - a) @ ab / denom, 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


def boundary_distance(p: np.ndarray, poly: np.ndarray) -> float:
    """Distance from p to the polygon's boundary (its vertex for a point)."""
    if len(poly) == 0:
        return float("inf")
    if len(poly) == 1:
        return float(np.linalg.norm(p - poly[0]))
    k = len(poly)
    return min(point_segment_distance(p, poly[i], poly[(i + 1) % k]) for i in range(k))


def contains(poly: np.ndarray, p: np.ndarray, tol: float = 0.0) -> bool:
    """Whether p lies in the convex CCW polygon (within ``tol`` of it)."""
    if len(poly) < 3:
        return len(poly) > 0 and boundary_distance(p, poly) <= tol
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        e = b - a
        if (e[0] * (p[1] - a[1]) - e[1] * (p[0] - a[0])) / max(np.hypot(*e), 1e-300) < -tol:
            return False
    return True


def region_distance(p: np.ndarray, poly: np.ndarray) -> float:
    """Distance from p to the polygon as a region (0 inside)."""
    if len(poly) >= 3 and contains(poly, p):
        return 0.0
    return boundary_distance(p, poly)


def hausdorff(a: np.ndarray, b: np.ndarray) -> float:
    """Hausdorff distance between two convex polygons as regions [m].

    For convex sets the supremum is attained at a vertex, so this is exact.
    Two empty polygons are at distance 0; an empty and a non-empty one at inf.
    """
    if len(a) == 0 and len(b) == 0:
        return 0.0
    if len(a) == 0 or len(b) == 0:
        return float("inf")
    da = max(region_distance(p, b) for p in a)
    db = max(region_distance(p, a) for p in b)
    return max(da, db)


def signed_distance(p: np.ndarray, poly: np.ndarray) -> float:
    """Signed distance to the boundary: negative inside, positive outside [m]."""
    d = boundary_distance(p, poly)
    return -d if len(poly) >= 3 and contains(poly, p) else d
