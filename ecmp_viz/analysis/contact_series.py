"""Contact states over a whole log, from wrenches where measured, else from sole poses.

Per contact, the frames with a measured wrench get the wrench states of
:mod:`ecmp_viz.analysis.contact_state` (eqs. 2-9, vectorised over frames; friction
and torsion in the held frame of the surface the sole stands on,
:func:`~ecmp_viz.analysis.contact_state.series_surface_margins`); the
frames without one get :func:`~ecmp_viz.analysis.contact_state.kinematic_contact_states`
from the sole pose series (``source`` says which). Frames where the contact is not
in the log at all are "unknown" and never saturated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ecmp_viz.analysis.contact_state import (
    LIFT_REL,
    REL_TOL,
    ContactState,
    kinematic_contact_states,
    point_margins,
    series_surface_margins,
    state_from_margins,
)
from ecmp_viz.geometry.contacts import PointContact, SurfaceContact
from ecmp_viz.spatial import GRAVITY_MPS2


@dataclass(frozen=True)
class ContactTrack:
    """One contact's records over N frames (NaN rows where it is absent).

    Attributes:
        contact: the contact's geometry and limits (sizes, μ; the pose is per frame).
        present: (N,) listed in the frame; active: (N,) the log's active flag.
        position: (N, 3) [m]; R: (N, 3, 3) R_world_contact; wrench: (N, 6), NaN rows
            where not measured.
    """

    contact: SurfaceContact | PointContact
    present: np.ndarray
    active: np.ndarray
    position: np.ndarray
    R: np.ndarray
    wrench: np.ndarray


def track_states(
    t_s: np.ndarray, tr: ContactTrack, mass_kg: float, rel_tol: float = REL_TOL
) -> tuple[ContactState, ...]:
    """The N states of one contact (module docstring)."""
    n = len(t_s)
    name = tr.contact.name
    out: list[ContactState] = [ContactState(name, source="unknown")] * n
    weight = mass_kg * GRAVITY_MPS2
    has_w = tr.present & np.all(np.isfinite(tr.wrench), axis=1)
    c = tr.contact
    idx = np.flatnonzero(has_w)
    if len(idx):
        if isinstance(c, SurfaceContact):
            m = series_surface_margins(c, tr.R[idx], tr.wrench[idx], weight, rel_tol)
            for j, k in enumerate(idx):
                mk = {f: float(v[j]) for f, v in m.items()}
                out[k] = state_from_margins(name, mk, rel_tol, LIFT_REL)
        else:
            for k in idx:
                out[k] = state_from_margins(name, point_margins(c, tr.wrench[k], weight), rel_tol)
    rest = tr.present & ~has_w
    if rest.any() and isinstance(c, SurfaceContact):
        sel = np.flatnonzero(tr.present)
        ground = None
        act = tr.active[sel]
        kin = kinematic_contact_states(
            name,
            np.asarray(t_s, float)[sel],
            tr.position[sel],
            tr.R[sel],
            c.half_length_x,
            c.half_length_y,
            ground_z=ground,
            active=act,
        )
        for j, k in enumerate(sel):
            if rest[k]:
                out[k] = kin[j]
    return tuple(out)
