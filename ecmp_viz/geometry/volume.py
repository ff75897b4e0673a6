"""3D feasible eCMP volumes for rendering: horizontal sections stacked over e_z.

For fixed τ_c the set of feasible eCMPs (e_xy, e_z) is the image of a convex
polyhedron under a linear map, hence convex (sec. 3). Its exact horizontal
sections at a few heights therefore span a closed convex mesh (their convex
hull) that is exact at every sampled height and an inner approximation in
between. Used for several contacts, where no analytic cone exists.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import trimesh
from scipy.spatial import ConvexHull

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
        The mesh, or None when fewer than two sections are non-degenerate polygons.
    """
    if e_z_range is None:
        z_contacts = min((c.position[2] for c in frame.contacts), default=0.0)
        e_z_range = (z_contacts - 0.5, frame.com[2] - 0.05)
    zs = np.linspace(e_z_range[0], e_z_range[1], levels)
    pts = [
        np.column_stack([v, np.full(len(v), z)])
        for z, v in stacked_sections(frame, kinds, zs)
        if len(v) >= 3
    ]
    if len(pts) < 2:
        return None
    pts_all = np.vstack(pts)
    hull = ConvexHull(pts_all)
    mesh = trimesh.Trimesh(pts_all, hull.simplices, process=True)
    mesh.remove_unreferenced_vertices()
    mesh.fix_normals()
    return mesh
