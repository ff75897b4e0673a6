"""Capture margin: how far the DCM is inside the feasible eCMP set (paper secs. 3.5, 5.1.1).

With the eCMP held anywhere in the feasible set F (eq. 13: ξ̇ = (ξ − e)/b), a DCM
ξ_xy inside F can be brought to rest on the ankle strategy alone (put e = ξ);
outside it, ξ diverges from every feasible eCMP. The **capture margin** is the
signed distance of ξ_xy to F, POSITIVE inside (the margin left), negative
outside (the distance a step or a larger set must cover):

- the **ankle** margin uses F at e_z = 0, τ_c = 0 (sec. 5.1.1, no hip or height
  strategy);
- the **modulated** margin uses F at the realised e_z and τ_c (what the robot's
  own hip and height modulation made available).

F is the exact projection of the contact-wrench polyhedron (eqs. 58-59) onto
the horizontal plane (``geometry.sets.project_kinds``).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from ecmp_viz.geometry import polygon as poly
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.sets import project_kinds


def margin_in_polygon(polygon: np.ndarray | None, xi_xy: np.ndarray) -> float | None:
    """Signed distance of ``xi_xy`` to a CCW polygon, positive inside [m]; None if empty."""
    if polygon is None or len(polygon) == 0:
        return None
    return -float(poly.signed_distance(np.asarray(xi_xy, float)[:2], polygon))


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
