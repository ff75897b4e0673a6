"""Capture margin: how far the DCM is inside the feasible eCMP set (paper secs. 3.5, 5.1.1).

With the eCMP held anywhere in the feasible set F (eq. 13: ξ̇ = (ξ − e)/b), a DCM
ξ_xy inside F can be brought to rest on the ankle strategy alone (put e = ξ);
outside it, ξ diverges from every feasible eCMP. The **capture margin** is the
signed distance of ξ_xy to F, POSITIVE inside (the margin left), negative
outside (the distance a step or a larger set must cover):

- the **ankle** margin uses F at e_z = 0 above the ground (:func:`ankle_height`)
  and τ_c = 0 (sec. 5.1.1, no hip or height strategy);
- the **modulated** margin uses F at the realised e_z and τ_c (what the robot's
  own hip and height modulation made available).

F is the exact projection of the contact-wrench polyhedron (eqs. 58-59) onto
the horizontal plane (``geometry.sets.project_kinds``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable

import numpy as np

from ecmp_viz.geometry import polygon as poly
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.sets import project_kinds
from ecmp_viz.geometry.wrench import WrenchPolyhedron


def nearest_on_boundary(polygon: np.ndarray, p: np.ndarray) -> tuple[float, int, float, bool]:
    """(distance, edge index i, parameter t on edge i→i+1, p inside) for a CCW polygon.

    Vectorised over the edges, by columns (the same floating-point operations as the
    row-wise ``einsum``/``norm`` form it replaces, without their per-call overhead); a
    polygon of one vertex is a point, of two a segment.
    """
    V = np.asarray(polygon, float)
    ab = np.concatenate((V[1:], V[:1])) - V  # edge i -> i + 1
    ax, ay = ab[:, 0], ab[:, 1]
    px, py = p[0] - V[:, 0], p[1] - V[:, 1]
    den = ax * ax + ay * ay
    pos = den > 0
    t = np.clip((px * ax + py * ay) / np.where(pos, den, 1.0), 0.0, 1.0)
    t = np.where(pos, t, 0.0)
    dx, dy = px - t * ax, py - t * ay
    d = np.sqrt(dx * dx + dy * dy)
    i = int(np.argmin(d))
    inside = len(V) >= 3 and bool(np.all(ax * py - ay * px >= 0.0))
    return float(d[i]), i, float(t[i]), inside


def margin_in_polygon(polygon: np.ndarray | None, xi_xy: np.ndarray) -> float | None:
    """Signed distance of ``xi_xy`` to a CCW polygon, positive inside [m]; None if empty."""
    if polygon is None or len(polygon) == 0:
        return None
    d, _i, _t, inside = nearest_on_boundary(polygon, np.asarray(xi_xy, float)[:2])
    return d if inside else -d


def ankle_height(frame: Frame) -> float:
    """The section height of the ankle set: the mean height of the surface contacts [m].

    This is e_z = 0 above the ground under the feet (0 on flat ground at z = 0; the
    controller's nominal e_z on a wedge); point contacts (hands) do not count.
    """
    zs = [float(c.position[2]) for c in frame.contacts if c.kind == "surface"]
    return float(np.mean(zs)) if zs else 0.0


def at_section(
    P: WrenchPolyhedron, frame: Frame, e_z: float, tau_c: np.ndarray
) -> WrenchPolyhedron:
    """The polyhedron of ``frame`` at another (e_z, τ_c): only d of eqs. (58)-(59) changes."""
    k = frame.b**2 / frame.mass
    d = np.concatenate([[(frame.com[2] - e_z) / k], np.asarray(tau_c, float)])
    return dataclasses.replace(P, d=d)


def capture_set(
    frame: Frame,
    *,
    e_z: float = 0.0,
    tau_c: np.ndarray | None = None,
    constraints: Iterable[str] | None = None,
) -> np.ndarray:
    """The feasible set of ``frame`` at (e_z, τ_c) (τ_c None: zero), CCW (K, 2) [m]."""
    tau = np.zeros(3) if tau_c is None else np.asarray(tau_c, float)
    if not frame.contacts:
        return poly.empty()
    fr = frame.replace(e_z=float(e_z), tau_c=tau)
    return project_kinds(fr, constraints).vertices


def capture_margin(
    frame: Frame,
    xi_xy: np.ndarray,
    *,
    e_z: float = 0.0,
    tau_c: np.ndarray | None = None,
    constraints: Iterable[str] | None = None,
) -> float | None:
    """Signed distance of the DCM ξ_xy to the feasible set at (e_z, τ_c) [m].

    Positive = inside (margin), negative = outside; None when the frame has no
    contact or the set is empty. Defaults are the ankle set (e_z = 0, τ_c = 0).
    """
    return margin_in_polygon(
        capture_set(frame, e_z=e_z, tau_c=tau_c, constraints=constraints), xi_xy
    )
