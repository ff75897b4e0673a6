"""Near-coplanar surface contacts are put on their common plane (DESIGN.md contract 2).

Why: the exact per-constraint sets are sensitive to µm noise. With the CoP
constraint alone (eq. 4, no friction, eq. 3), two feet in one plane can exchange
an internal tangential force f (f_1 = f, f_2 = -f): its torque about the CoM,
f × (x_2 - x_1) (eq. 59), lies along the common normal, where only the free τ_n
of the feet acts, so the set stays bounded. Lift one foot by 1 µm or tilt it by
0.1° and the internal force gets a lever arm in the tangential torque; the CoP
rows then bound it only at ~1/lever-arm, so the set is (exactly) unbounded and
the LPs become ill-conditioned (roller-board frame at t = 0.62 s). Real logs
have such noise on every double-support frame.

So surface contacts whose normals agree within ``angle_deg`` and whose positions
lie within ``distance_m`` of their common (mean) plane are snapped onto it: each
normal is turned by the smallest rotation onto the normalised mean normal n̄
(the rectangle's edges turn with it), and each position is projected along n̄
onto the plane through the mean position. Everything else (sizes, μ, f_min,
point contacts, the CoM, e_z, τ_c) is unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ecmp_viz.errors import InvalidFrameError
from ecmp_viz.geometry.contacts import SurfaceContact
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.spatial import rotation_between


@dataclass(frozen=True)
class CoplanarTolerance:
    """When two surface contacts count as coplanar.

    Attributes:
        angle_deg: largest angle between their normals [deg] (default 1°).
        distance_m: largest distance of each position from the common mean plane
            [m] (default 1 mm).
    """

    angle_deg: float = 1.0
    distance_m: float = 1e-3

    def __post_init__(self) -> None:
        for name in ("angle_deg", "distance_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise InvalidFrameError(f"coplanar.{name}", f"must be a number >= 0, got {v!r}")
        if self.angle_deg >= 90.0:
            raise InvalidFrameError("coplanar.angle_deg", f"must be < 90, got {self.angle_deg}")


#: The default of every set computation (DESIGN.md contract 2: 1°, 1 mm).
DEFAULT_COPLANAR = CoplanarTolerance()


def _groups(surf: list[SurfaceContact], cos_tol: float, dist: float) -> list[list[int]]:
    """Connected groups of pairwise-close contacts (union-find), largest first."""
    parent = list(range(len(surf)))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i in range(len(surf)):
        for j in range(i + 1, len(surf)):
            ni, nj = surf[i].normal, surf[j].normal
            if float(ni @ nj) < cos_tol:
                continue
            nm = (ni + nj) / np.linalg.norm(ni + nj)
            if abs(float(nm @ (surf[i].position - surf[j].position))) <= 2.0 * dist:
                parent[root(i)] = root(j)
    out: dict[int, list[int]] = {}
    for i in range(len(surf)):
        out.setdefault(root(i), []).append(i)
    return [g for g in out.values() if len(g) > 1]


def snap_coplanar(
    frame: Frame, tol: CoplanarTolerance | None = DEFAULT_COPLANAR
) -> tuple[Frame, bool]:
    """Put near-coplanar surface contacts on their mean plane (see the module docstring).

    Args:
        frame: the frame.
        tol: the tolerances; None leaves the frame as it is.

    Returns:
        (frame, snapped): the frame with the snapped contacts (the same object when
        nothing moved) and whether any contact was moved. A group whose members do
        not all satisfy the tolerances against the mean plane is left alone.
    """
    if tol is None:
        return frame, False
    idx = [i for i, c in enumerate(frame.contacts) if isinstance(c, SurfaceContact)]
    if len(idx) < 2:
        return frame, False
    surf: list[SurfaceContact] = [frame.contacts[i] for i in idx]  # type: ignore[misc]
    cos_tol = math.cos(math.radians(tol.angle_deg))
    contacts = list(frame.contacts)
    moved = False
    for g in _groups(surf, cos_tol, tol.distance_m):
        n_sum = np.sum([surf[i].normal for i in g], axis=0)
        n_bar = n_sum / np.linalg.norm(n_sum)
        p_bar = np.mean([surf[i].position for i in g], axis=0)
        off = [float(n_bar @ (surf[i].position - p_bar)) for i in g]
        cos = [float(surf[i].normal @ n_bar) for i in g]
        if max(map(abs, off)) > tol.distance_m or min(cos) < cos_tol:
            continue
        for i, o in zip(g, off):
            c = surf[i]
            if o == 0.0 and np.array_equal(c.normal, n_bar):
                continue
            R = rotation_between(c.normal, n_bar) @ c.R_world_contact  # c·n > 0
            R[:, 2] = n_bar  # exactly the common normal
            contacts[idx[i]] = SurfaceContact(
                c.name,
                c.position - o * n_bar,
                R,
                c.half_length_x,
                c.half_length_y,
                c.mu,
                f_min=c.f_min,
                cop_bounds=c.cop_bounds,
            )
            moved = True
    if not moved:
        return frame, False
    return frame.replace(contacts=tuple(contacts)), True
