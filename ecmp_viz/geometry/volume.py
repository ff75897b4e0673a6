"""3D feasible eCMP volumes for rendering: horizontal sections stacked over e_z.

For fixed τ_c the set of feasible eCMPs (e_xy, e_z) is the image of a convex
polyhedron under a linear map, hence convex (sec. 3). Its exact horizontal
sections at a few heights, lofted (each pair of neighbouring sections joined by
their convex hull), give a closed convex-by-parts mesh that is exact at every
sampled height and an inner approximation in between. Used for several
contacts, where no analytic cone exists.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import trimesh

from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.sets import project_kinds


def stacked_sections(
    frame: Frame, kinds: Iterable[str] | None, e_z_values: Iterable[float]
) -> list[tuple[float, np.ndarray]]:
    """Exact sections (e_z, polygon (K, 2)) of the set at each requested height."""
    kinds = tuple(kinds) if kinds is not None else None
    out = []
    for z in e_z_values:
        verts = project_kinds(frame.replace(e_z=float(z)), kinds).vertices
        out.append((float(z), verts))
    return out


def _loft(levels: list[tuple[float, np.ndarray]]) -> trimesh.Trimesh:
    """Closed mesh through CCW polygons at increasing heights.

    Between two parallel convex polygons the convex hull's side faces join the
    support points of both in the same direction. Using as directions one per
    vertex normal cone of every level (mid-angles between the sorted edge
    normals of all levels), every ring visits every vertex of its polygon, so
    each level's section is exact and the mesh is the hull of consecutive levels.
    """
    angles = []
    for _, v in levels:
        e = np.roll(v, -1, axis=0) - v
        angles.append(np.arctan2(-e[:, 0], e[:, 1]))  # outward normals (e_y, -e_x)
    a = np.unique(np.mod(np.concatenate(angles), 2 * np.pi))
    mids = (a + np.diff(np.r_[a, a[0] + 2 * np.pi]) / 2) if len(a) > 1 else a + np.pi
    dirs = np.column_stack([np.cos(mids), np.sin(mids)])
    m = len(dirs)
    verts, faces = [], []
    for k, (z, v) in enumerate(levels):
        ring = v[np.argmax(dirs @ v.T, axis=1)]
        verts.append(np.column_stack([ring, np.full(m, z)]))
        if k:
            lo, hi = (k - 1) * m, k * m
            for j in range(m):
                j1 = (j + 1) % m
                faces.append([lo + j, lo + j1, hi + j1])
                faces.append([lo + j, hi + j1, hi + j])
    n = len(levels) * m
    bottom, top = n, n + 1
    centers = [
        np.r_[levels[0][1].mean(axis=0), levels[0][0]],
        np.r_[levels[-1][1].mean(axis=0), levels[-1][0]],
    ]
    for j in range(m):
        j1 = (j + 1) % m
        faces.append([bottom, j1, j])
        faces.append([top, (len(levels) - 1) * m + j, (len(levels) - 1) * m + j1])
    return trimesh.Trimesh(np.vstack(verts + [np.array(centers)]), np.array(faces), process=False)


def feasible_volume(
    frame: Frame,
    kinds: Iterable[str] | None = None,
    e_z_range: tuple[float, float] | None = None,
    levels: int = 8,
) -> trimesh.Trimesh | None:
    """A closed (watertight) mesh of the 3D eCMP set between two heights.

    Args:
        frame: the frame (its e_z is ignored; τ_c is kept).
        kinds: constraint kinds (None: all four).
        e_z_range: (bottom, top) heights [m]; default from 0.5 m below the lowest
            contact to 5 cm below the CoM.
        levels: number of sections.

    Returns:
        The mesh (exact at the sampled heights), or None when fewer than two
        consecutive sections are non-degenerate polygons.
    """
    if e_z_range is None:
        z_contacts = min((c.position[2] for c in frame.contacts), default=0.0)
        e_z_range = (z_contacts - 0.5, frame.com[2] - 0.05)
    zs = np.linspace(e_z_range[0], e_z_range[1], levels)
    secs = [(z, v) for z, v in stacked_sections(frame, kinds, zs) if len(v) >= 3]
    if len(secs) < 2:
        return None
    return _loft(secs)
