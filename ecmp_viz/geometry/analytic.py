"""Analytic single-contact eCMP sets: the 3D cones and their horizontal sections.

A second, independent computation of the sets of one surface contact (paper
sec. 3.1-3.3 and 4.1), used to check the numeric projection and to draw the
cones in the viewer. Each cone is ``{apex + Σ λ_k r_k | λ_k >= 0}``:

- CoP (eq. 30): apex x − (b²/m)(n × τ_c)/h_x, rays p_k − x to the corners of the
  (reduced) CoP rectangle, h_x = n·(x − x_i) the CoM height above the contact.
- Translational friction (eq. 35): apex x, rays −n ± μ~ t_x ± μ~ t_y.
- Rotational friction upper/lower (eqs. 43-44): apex x + (b²/m) N⁻¹ K₂ τ_c
  (eq. 42), rays the cross products of neighbouring plane normals
  n_u = κ₁ + κ₂ × (x − x_i) (eq. 36; n_l = κ₁ − κ₂ × (x − x_i), eq. 37).

For a contact away from the world origin every formula uses x − x_i where the
paper (which puts the world frame at the contact) writes x.

Sections at height e_z (eqs. 52-55) are the convex hulls of the rays' piercing
points, intersected with the unilaterality half-plane n·f >= f_min.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ecmp_viz.errors import EcmpVizError
from ecmp_viz.geometry import polygon as poly
from ecmp_viz.geometry.constraints import torsion_kappas
from ecmp_viz.geometry.contacts import SurfaceContact
from ecmp_viz.geometry.frame import Frame


class AnalyticSetError(EcmpVizError, ValueError):
    """The analytic form does not apply (e.g. friction too low for a pointed torsion cone)."""


@dataclass(frozen=True)
class Cone:
    """A polyhedral cone {apex + Σ λ_k rays[k], λ >= 0} of eCMP positions.

    Attributes:
        apex: (3,) [m], world.
        rays: (k, 3) spanning directions (unit length), in cyclic order.
        kind: "cop", "friction", "torsion_upper" or "torsion_lower".
    """

    apex: np.ndarray
    rays: np.ndarray
    kind: str

    def section(self, e_z: float) -> np.ndarray:
        """The horizontal section at height e_z as a CCW polygon (K, 2).

        Raises:
            AnalyticSetError: a ray does not point downwards (the section would be
                unbounded).
        """
        rz = self.rays[:, 2]
        if np.any(rz >= -1e-12):
            raise AnalyticSetError(f"{self.kind} cone has a ray that does not point down")
        dz = e_z - self.apex[2]
        if dz > 0:
            return poly.empty()
        pts = self.apex[None, :2] + (dz / rz)[:, None] * self.rays[:, :2]
        return poly.convex_hull(pts, tol=1e-18)

    def truncated(self, z_bottom: float) -> np.ndarray:
        """Vertices [apex, base_1..base_k] of the cone cut at z_bottom (for drawing)."""
        dz = min(z_bottom - self.apex[2], 0.0)
        base = self.apex[None, :] + (dz / self.rays[:, 2])[:, None] * self.rays
        return np.vstack([self.apex, base])


def cone_triangles(apex_and_base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of a truncated cone: [apex, b_1..b_k] → sides (0, i, i+1) and the base fan.

    Args:
        apex_and_base: (k + 1, 3) vertices as :meth:`Cone.truncated` returns them.

    Returns:
        (vertices (k + 1, 3), faces (2k − 2, 3) vertex indices).
    """
    v = np.asarray(apex_and_base, dtype=float)
    k = len(v) - 1
    sides = [(0, 1 + i, 1 + (i + 1) % k) for i in range(k)]
    base = [(1, 1 + i, 2 + i) for i in range(1, k - 1)]
    return v, np.asarray(sides + base, dtype=np.int64).reshape(-1, 3)


def _unit_rows(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def cop_cone(frame: Frame, contact: SurfaceContact) -> Cone:
    """CoP-constraint cone (tilted contacts included). Implements eq. (30)."""
    n = contact.normal
    h_x = float(n @ (frame.com - contact.position))
    if h_x <= 0:
        raise AnalyticSetError("the CoM is not above the contact surface (h_x <= 0)")
    k = frame.b**2 / frame.mass
    apex = frame.com - k * np.cross(n, frame.tau_c) / h_x
    rays = _unit_rows(contact.cop_corners_world - frame.com)
    return Cone(apex=apex, rays=rays, kind="cop")


def friction_cone(frame: Frame, contact: SurfaceContact) -> Cone:
    """Translational-friction cone. Implements eq. (35)."""
    R = contact.R_world_contact
    tx, ty, n = R[:, 0], R[:, 1], R[:, 2]
    mt = contact.mu_tilde
    signs = ((1, 1), (-1, 1), (-1, -1), (1, -1))
    rays = np.array([-n + sx * mt * tx + sy * mt * ty for sx, sy in signs])
    return Cone(apex=frame.com.copy(), rays=_unit_rows(rays), kind="friction")


def torsion_plane_normals(
    frame: Frame, contact: SurfaceContact, upper: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """Plane normals n_u or n_l and the world κ₂ rows, each (4, 3). Implements eqs. (36), (37)."""
    K1l, K2l = torsion_kappas(contact)
    R = contact.R_world_contact
    K1, K2 = K1l @ R.T, K2l @ R.T
    r = frame.com - contact.position
    sign = 1.0 if upper else -1.0
    N = K1 + sign * np.cross(K2, r)
    return N, sign * K2


def torsion_cone(frame: Frame, contact: SurfaceContact, upper: bool = True) -> Cone:
    """Rotational-friction cone, upper or lower. Implements eqs. (43), (44).

    Raises:
        AnalyticSetError: the four planes do not bound a cone with a quadrilateral
            base (friction too low, paper footnote 3).
    """
    N, K2 = torsion_plane_normals(frame, contact, upper)
    k = frame.b**2 / frame.mass
    # Planes n_j · e = n_j · x + k τ_c · κ2_j (eqs. 36-37); all four meet at the apex.
    rhs = N @ frame.com + k * (K2 @ frame.tau_c)
    x_dis_ls, *_ = np.linalg.lstsq(N, rhs - N @ frame.com, rcond=None)
    apex = frame.com + x_dis_ls  # = x + k N⁻¹ K₂ τ_c (eq. 42) using all four planes
    if np.abs(N @ apex - rhs).max() > 1e-9 * max(1.0, np.abs(rhs).max()):
        raise AnalyticSetError("the four torsion planes do not meet in one point")
    rays = []
    for j in range(4):
        r = np.cross(N[j], N[(j + 1) % 4])
        if N[(j + 2) % 4] @ r < 0:
            r = -r
        rays.append(r)
    rays_arr = _unit_rows(np.array(rays))
    if np.any(N @ rays_arr.T < -1e-9):
        raise AnalyticSetError("torsion planes do not form a pointed quadrilateral cone")
    return Cone(apex=apex, rays=rays_arr, kind="torsion_upper" if upper else "torsion_lower")


def cone_of(frame: Frame, contact: SurfaceContact, kind: str) -> Cone:
    """The analytic cone of one kind."""
    if kind == "cop":
        return cop_cone(frame, contact)
    if kind == "friction":
        return friction_cone(frame, contact)
    if kind == "torsion_upper":
        return torsion_cone(frame, contact, upper=True)
    if kind == "torsion_lower":
        return torsion_cone(frame, contact, upper=False)
    raise ValueError(f"unknown kind {kind!r}")


def unilateral_clip(frame: Frame, contact: SurfaceContact, polygon: np.ndarray) -> np.ndarray:
    """Intersect a section with n·f >= f_min, i.e. n·(x − e) >= f_min b²/m. Implements eq. (27)."""
    n = contact.normal
    k = frame.b**2 / frame.mass
    # n_xy · e_xy <= n·x − n_z e_z − k f_min  ⇔  (−n_xy) · e_xy >= −(...)
    rhs = float(n @ frame.com - n[2] * frame.e_z - k * contact.f_min)
    if np.linalg.norm(n[:2]) < 1e-15:
        return polygon.copy() if rhs >= 0 else poly.empty()
    return poly.clip_halfplane(polygon, -n[:2], -rhs)


def analytic_section(frame: Frame, kind: str) -> np.ndarray:
    """Horizontal section at frame.e_z of one surface contact's set. Implements eqs. (52)–(56).

    ``kind`` is one of the four constraint kinds, "torsion" (both limits) or
    "feasible" (all four intersected).
    """
    if len(frame.contacts) != 1 or not isinstance(frame.contacts[0], SurfaceContact):
        raise AnalyticSetError("analytic sets need exactly one surface contact")
    c = frame.contacts[0]
    kinds = {
        "torsion": ("torsion_upper", "torsion_lower"),
        "feasible": ("cop", "friction", "torsion_upper", "torsion_lower"),
    }.get(kind, (kind,))
    out: np.ndarray | None = None
    for k in kinds:
        s = cone_of(frame, c, k).section(frame.e_z)
        out = s if out is None else (poly.intersect(out, s) if len(s) >= 3 else poly.empty())
        if len(out) == 0:
            return poly.empty()
    assert out is not None
    return unilateral_clip(frame, c, out)
