"""Per-contact state of one instant: tilting, sliding, twisting, lifting (paper eqs. 2-9).

From a **measured wrench** (world-aligned, about the contact position, as in
the log) the state is read off the contact's own constraints, in contact
coordinates f_l = Rᵀ f, τ_l = Rᵀ τ (sec. 2.2). Every margin is dimensionless,
relative to the normal force f_z = n·f, and is 1 for an unloaded-tangential,
centred wrench, 0 on the boundary and negative beyond it:

- **lifting** (eq. 2, unilaterality n·f >= f_min): margin (f_z − f_min)/(m g);
  lifting when below ``lift_rel`` (default 1 % of the weight). A lifting
  contact has no meaningful CoP, friction or torsion ratio: those flags are off
  and their margins NaN.
- **tilting** (eq. 4, CoP in the rectangle): with the CoP p = (−τ_y, τ_x)/f_z,
  margin = min over the four edges of (edge − p)/half-extent, e.g.
  (x_max − p_x)/((x_max − x_min)/2); 0 = the CoP on the edge (the
  ``cop_bounds`` box when the contact has one).
- **sliding** (eq. 3, the Coulomb cone itself, not its inscribed pyramid
  μ~ = μ/√2 used for the sets, which would report sliding at 71 % of the
  cone): margin 1 − ‖f_t‖/(μ f_z).
- **twisting** (eqs. 6-9, upper and lower torsion limit): the four rows
  κ₁·f_l ± κ₂·τ_l <= 0 of each limit, margin = min_j (−row_j)/(μ~ (p_x + p_y) f_z)
  (the f_z term of κ₁ is the scale, so a wrench without tangential force and
  CoP offset has margin 1 − |τ_n|/(μ~ (p_x + p_y) f_z)).

A family is *active* (the flag is set) when its margin is <= ``rel_tol``
(default 0.05): on the boundary within 5 % of its range, or beyond it.

**Which frame.** Lifting and the CoP (tilting) are read in the *sole's* frame:
the CoP lies on the sole. Friction and torsion act where the sole meets the
*surface it stands on*, so once the sole tilts about an edge they are read in
the surface's frame, not the sole's (a foot sliding forward at ‖f_t‖ = μ f_n on
the floor, pitched θ onto its heel, has (μ cos θ − sin θ)/(cos θ + μ sin θ) in
the sole's frame: 0.087 at 0.73°, 0.012 at 5° for μ = 0.1). A log carries no
surface normal, so over a series (:func:`series_surface_margins`, used for whole
logs) it is taken from the sole while it lay flat on the surface: per run of
loaded samples (not lifting), the median sole normal over the run's *flat*
samples (loaded, CoP inside by more than ``rel_tol``), held over the run; a run
without one (a bounce that lands tilted) takes the nearest earlier run's normal,
else a later one's, else the world vertical (:func:`support_rotations`). The
support frame is the sole's, turned by the least rotation onto that normal (its
yaw kept, so a twisting foot keeps its axes). Friction is eq. (3) on the
support-frame force, exact for any set of contact points on the surface. Torsion
(eqs. 6-9) is taken on the sole's footprint in the support plane: the wrench
about the point a depth h below the sole centre along the normal (h: the lowest
sole corner's depth, so the edge the sole pivots on lies in the plane), in the
support's axes, with the sole's half-lengths foreshortened by the projection of
its axes (p_x' = p_x^max cos θ for a pitch θ): on its heel edge the limit is
that edge's μ~ p_y^max f_n. A flat sole has h = 0 and its own frame, so its
margins are the sole-frame ones. A single frame (:func:`contact_states`) has no
history and reads everything in the sole's frame.

Without a measured wrench the limits cannot be seen before they are reached:
:func:`kinematic_contact_states` reads the sole's motion instead (a foot that
slides, tips or twists *moves*), see its docstring for what that can and
cannot tell.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ecmp_viz.geometry.constraints import torsion_kappas
from ecmp_viz.geometry.contacts import PointContact, SurfaceContact
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.spatial import GRAVITY_MPS2, rotation_between

#: A family is active when its relative margin is at most this (see module docstring).
REL_TOL = 0.05
#: A contact lifts when its normal force is below this fraction of the weight m g.
LIFT_REL = 0.01
FAMILIES = ("tilting", "sliding", "twisting_upper", "twisting_lower", "lifting")
SOURCES = ("wrench", "kinematics", "unknown")
#: The constraint kind (:data:`ecmp_viz.geometry.constraints.KINDS`) of each saturation.
KIND_OF = {
    "tilting": "cop",
    "sliding": "friction",
    "twisting_upper": "torsion_upper",
    "twisting_lower": "torsion_lower",
}


@dataclass(frozen=True)
class ContactState:
    """What one contact was doing at one instant.

    Attributes:
        contact: the contact's name.
        tilting, sliding, twisting_upper, twisting_lower, lifting: the active families.
        source: "wrench" (measured wrench), "kinematics" (sole motion) or "unknown".
        margins: family -> relative margin (>= 0 inside, 0 on the boundary; NaN when
            undefined; empty for kinematic states).
    """

    contact: str
    tilting: bool = False
    sliding: bool = False
    twisting_upper: bool = False
    twisting_lower: bool = False
    lifting: bool = False
    source: str = "unknown"
    margins: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise ValueError(f"source must be one of {SOURCES}, got {self.source!r}")

    @property
    def twisting(self) -> bool:
        return self.twisting_upper or self.twisting_lower

    @property
    def saturated(self) -> bool:
        """At a CoP, friction or torsion limit (tilting, sliding or twisting)."""
        return self.tilting or self.sliding or self.twisting

    def to_json(self) -> dict[str, object]:
        return {
            "contact": self.contact,
            "tilting": self.tilting,
            "sliding": self.sliding,
            "twisting_upper": self.twisting_upper,
            "twisting_lower": self.twisting_lower,
            "lifting": self.lifting,
            "source": self.source,
            "margins": {k: (v if math.isfinite(v) else None) for k, v in self.margins.items()},
        }


def _on_support(
    R: np.ndarray, w: np.ndarray, S: np.ndarray, X: float, Y: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The wrench on the sole's footprint in the support plane (module docstring).

    The support plane (normal n = S e_z) passes through the sole's lowest corner,
    a depth h below the sole centre p along n; the wrench is taken about
    p' = p − h n (τ' = τ + h n × f), in S's axes, and the sole's half-lengths are
    foreshortened by the projection of its axes onto the plane. A flat sole
    (S = R) gives h = 0 and the sole's own coordinates.

    Returns:
        (f, τ) (N, 3) each in support coordinates, and the (N,) half-lengths X', Y'.
    """
    S = np.broadcast_to(S.reshape(-1, 3, 3), R.shape)
    n = S[:, :, 2]
    loc = np.array([[X, Y, 0.0], [-X, Y, 0.0], [-X, -Y, 0.0], [X, -Y, 0.0]])
    h = -np.min(np.einsum("nij,kj,ni->nk", R, loc, n), axis=1)
    tau = w[:, 3:6] + h[:, None] * np.cross(n, w[:, :3])
    f = np.einsum("nji,nj->ni", S, w[:, :3])
    t = np.einsum("nji,nj->ni", S, tau)
    ex = np.einsum("nji,nj->ni", S, R[:, :, 0])  # sole axes in support coordinates
    ey = np.einsum("nji,nj->ni", S, R[:, :, 1])
    return f, t, X * np.hypot(ex[:, 0], ex[:, 1]), Y * np.hypot(ey[:, 0], ey[:, 1])


def _torsion_margins(
    c: SurfaceContact, f: np.ndarray, t: np.ndarray, X: np.ndarray, Y: np.ndarray, fzs: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Upper and lower torsion margins (eqs. 6-9) on a rectangle of half-lengths X, Y (N,).

    κ₁ = (σ₁ Y, σ₂ X, −μ~ (X + Y)) of :func:`torsion_kappas` is scaled column-wise
    from the contact's half-lengths to X, Y; κ₂ does not depend on them.
    Margin = min_j (−row_j)/(μ~ (X + Y) f_z).
    """
    K1, K2 = torsion_kappas(c)
    X0, Y0 = c.half_length_x, c.half_length_y
    fk = f * np.column_stack([Y / Y0, X / X0, (X + Y) / (X0 + Y0)])
    scale = max(c.mu_tilde, 1e-12) * (X + Y) * fzs
    up = np.min(-(fk @ K1.T + t @ K2.T), axis=1) / scale
    lo = np.min(-(fk @ K1.T - t @ K2.T), axis=1) / scale
    return up, lo


def surface_margins(
    c: SurfaceContact,
    R_world_contact: np.ndarray,
    wrench: np.ndarray,
    weight_N: float,
    R_world_support: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Relative margins of N wrenches of one surface contact (module docstring).

    Args:
        c: the contact (sizes, μ, f_min, cop_bounds).
        R_world_contact: (N, 3, 3) or (3, 3) sole orientations (lifting, tilting).
        wrench: (N, 6) or (6,) world-aligned wrenches about the contact position.
        weight_N: m g [N], the scale of the lifting margin.
        R_world_support: (N, 3, 3) or (3, 3) frames of the surface the sole stands
            on, for sliding and twisting (:func:`support_rotations`); default the
            sole's own (exact while the sole lies flat).

    Returns:
        family -> (N,) margins (NaN where f_z is too small for a ratio).
    """
    R = np.asarray(R_world_contact, float).reshape(-1, 3, 3)
    w = np.asarray(wrench, float).reshape(-1, 6)
    f = np.einsum("nji,nj->ni", R, w[:, :3])  # f_l = Rᵀ f
    t = np.einsum("nji,nj->ni", R, w[:, 3:6])
    fz = f[:, 2]
    lift = (fz - c.f_min) / weight_N
    ok = fz > 1e-9
    fzs = np.where(ok, fz, np.nan)
    x0, x1, y0, y1 = c.cop_box
    px, py = -t[:, 1] / fzs, t[:, 0] / fzs
    hx, hy = (x1 - x0) / 2.0, (y1 - y0) / 2.0
    cop = np.minimum.reduce([(x1 - px) / hx, (px - x0) / hx, (y1 - py) / hy, (py - y0) / hy])
    X = np.full(len(R), c.half_length_x)
    Y = np.full(len(R), c.half_length_y)
    if R_world_support is not None:
        f, t, X, Y = _on_support(R, w, np.asarray(R_world_support, float), X[0], Y[0])
        fz = f[:, 2]
        fzs = np.where(fz > 1e-9, fz, np.nan)
    ft = np.hypot(f[:, 0], f[:, 1])
    if c.mu > 0:
        fric = 1.0 - ft / (c.mu * fzs)
    else:
        fric = np.where(ft <= 1e-9 * np.abs(fz), 0.0, -np.inf)
    up, lo = _torsion_margins(c, f, t, X, Y, fzs)
    return {
        "tilting": cop,
        "sliding": fric,
        "twisting_upper": up,
        "twisting_lower": lo,
        "lifting": lift,
    }


def _tilted_onto(R: np.ndarray, n_to: np.ndarray) -> np.ndarray:
    """Each frame of R (N, 3, 3) turned by the least rotation taking its z axis onto ``n_to``
    (:func:`ecmp_viz.spatial.rotation_between`); the in-plane axes follow the sole's yaw.
    A frame turned more than 90° away is kept.
    """
    n = R[:, :, 2]
    c = n @ n_to
    away = c <= 0.0
    Q = rotation_between(np.where(away[:, None], n_to, n), np.broadcast_to(n_to, n.shape))
    return np.where(away[:, None, None], R, Q @ R)


def support_rotations(R_sole: np.ndarray, loaded: np.ndarray, flat: np.ndarray) -> np.ndarray:
    """Frames of the surface each sole sample stands on (module docstring, "support").

    Per run of consecutive ``loaded`` samples, the support normal is the median of
    the sole normals over the run's ``flat`` samples (loaded, CoP strictly inside:
    the sole lies on the surface), held over the whole run; a run without one takes
    the nearest earlier run's normal, else the nearest later one's, else the world
    vertical. The frame is the sole's, tilted onto that normal (its yaw kept).
    Unloaded samples keep the sole's frame.

    Args:
        R_sole: (N, 3, 3) R_world_contact; loaded, flat: (N,) bool.
    """
    R = np.asarray(R_sole, float).reshape(-1, 3, 3)
    load = np.asarray(loaded, bool)
    flt = np.asarray(flat, bool) & load
    edges = np.flatnonzero(np.diff(np.concatenate([[0], load.astype(int), [0]])))
    runs = list(zip(edges[::2], edges[1::2], strict=True))
    normals: list[np.ndarray | None] = []
    for a, b in runs:
        sel = flt[a:b]
        nm = np.median(R[a:b, :, 2][sel], axis=0) if sel.any() else None
        ok = nm is not None and float(np.linalg.norm(nm)) > 1e-6
        normals.append(nm / np.linalg.norm(nm) if ok and nm is not None else None)
    held = next((nm for nm in normals if nm is not None), np.array([0.0, 0.0, 1.0]))
    out = R.copy()
    for (a, b), nm in zip(runs, normals, strict=True):
        held = held if nm is None else nm  # the nearest earlier run's, else the first one's
        out[a:b] = _tilted_onto(R[a:b], held)
    return out


def series_surface_margins(
    c: SurfaceContact,
    R_world_contact: np.ndarray,
    wrench: np.ndarray,
    weight_N: float,
    rel_tol: float = REL_TOL,
    lift_rel: float = LIFT_REL,
) -> dict[str, np.ndarray]:
    """:func:`surface_margins` of a time series, friction and torsion in the held support.

    Lifting and the CoP come from the sole; their flags give the loaded and flat
    samples of :func:`support_rotations`, whose frames carry sliding and twisting.
    """
    R = np.asarray(R_world_contact, float).reshape(-1, 3, 3)
    sole = surface_margins(c, R, wrench, weight_N)
    loaded = ~(sole["lifting"] <= lift_rel)
    flat = loaded & (sole["tilting"] > rel_tol)
    return surface_margins(c, R, wrench, weight_N, support_rotations(R, loaded, flat))


def point_margins(c: PointContact, wrench: np.ndarray, weight_N: float) -> dict[str, float]:
    """Margins of a point contact: lifting (n·f − f_n_min)/(m g) and, with μ, sliding (eq. 3)."""
    f = np.asarray(wrench, float)[:3]
    fn = float(c.normal @ f)
    out = {"lifting": (fn - c.f_n_min) / weight_N}
    if c.mu is not None:
        ft = float(np.linalg.norm(f - fn * c.normal))
        out["sliding"] = 1.0 - ft / (c.mu * fn) if c.mu > 0 and fn > 1e-9 else math.nan
    return out


def state_from_margins(
    name: str,
    margins: dict[str, float],
    rel_tol: float = REL_TOL,
    lift_rel: float = LIFT_REL,
    source: str = "wrench",
) -> ContactState:
    """Flags from margins: lifting below ``lift_rel``, else each family at <= ``rel_tol``."""
    lifting = bool(margins.get("lifting", math.inf) <= lift_rel)
    flags = {}
    for fam in ("tilting", "sliding", "twisting_upper", "twisting_lower"):
        m = margins.get(fam, math.nan)
        flags[fam] = (not lifting) and bool(m <= rel_tol)  # NaN -> False
    shown = {k: float(v) for k, v in margins.items()}
    if lifting:
        shown = {k: (v if k == "lifting" else math.nan) for k, v in shown.items()}
    return ContactState(name, lifting=lifting, source=source, margins=shown, **flags)


def contact_states(
    frame: Frame,
    wrenches: Sequence[np.ndarray | None],
    *,
    rel_tol: float = REL_TOL,
    lift_rel: float = LIFT_REL,
) -> tuple[ContactState, ...]:
    """State of each contact of ``frame.contacts`` from its measured wrench (eqs. 2-9).

    Args:
        frame: the frame (contacts with their geometry; ``mass`` scales lifting).
        wrenches: per contact, the measured wrench (6, or 3 for a point contact;
            world-aligned, about the contact position) or None (state "unknown").
        rel_tol: active-family tolerance on the relative margins.
        lift_rel: lifting threshold as a fraction of the weight.
    """
    weight = frame.mass * GRAVITY_MPS2
    out = []
    for i, c in enumerate(frame.contacts):
        w = wrenches[i] if i < len(wrenches) else None
        if w is None:
            out.append(ContactState(c.name, source="unknown"))
            continue
        w = np.asarray(w, float)
        if isinstance(c, SurfaceContact):
            if w.shape[0] < 6:
                w = np.concatenate([w[:3], np.zeros(3)])
            m = {
                k: float(v[0])
                for k, v in surface_margins(c, c.R_world_contact, w[:6], weight).items()
            }
        else:
            m = point_margins(c, w, weight)
        out.append(state_from_margins(c.name, m, rel_tol, lift_rel))
    return tuple(out)


#: Kinematic thresholds: slip speed of the lowest sole corner [m/s], tilt rate about
#: the sole plane [rad/s], yaw rate about the normal [rad/s], sole height above its
#: ground reference [m].
SLIP_MPS = 0.03
TILT_RADPS = 0.3
#: ... or its sole normal inclined this much [rad] from where the grounded run began
#: (a slow tip accumulates an angle while its rate stays below TILT_RADPS).
TILT_RAD = math.radians(2.0)
TWIST_RADPS = 0.3
LIFT_M = 0.01


def _rates(R: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """World angular velocity (N, 3) of a rotation series by central differences."""
    n = len(R)
    w = np.zeros((n, 3))
    if n < 2:
        return w
    i0 = np.clip(np.arange(n) - 1, 0, n - 1)
    i1 = np.clip(np.arange(n) + 1, 0, n - 1)
    dR = np.einsum("nij,nkj->nik", R[i1], R[i0])  # R1 R0ᵀ
    dt = (t_s[i1] - t_s[i0])[:, None]
    skew = 0.5 * np.stack(
        [dR[:, 2, 1] - dR[:, 1, 2], dR[:, 0, 2] - dR[:, 2, 0], dR[:, 1, 0] - dR[:, 0, 1]], 1
    )
    return skew / np.where(dt > 0, dt, np.inf)


def kinematic_contact_states(
    name: str,
    t_s: np.ndarray,
    position: np.ndarray,
    R_world_contact: np.ndarray,
    half_length_x: float,
    half_length_y: float,
    *,
    ground_z: float | None = None,
    active: np.ndarray | None = None,
) -> tuple[ContactState, ...]:
    """States of one surface contact from its sole pose series (no wrench measured).

    What the sole's motion tells: **lifting** (the lowest corner more than LIFT_M
    above ``ground_z``, default the lowest corner height of the series); with a
    corner on the ground, **sliding** (the slowest grounded corner moves faster
    than SLIP_MPS horizontally), **tilting** (rotation rate about the sole plane
    above TILT_RADPS, or the sole normal inclined more than TILT_RAD from its
    direction at the start of the grounded run: the foot pivots on an edge) and
    **twisting** (yaw rate about the normal above TWIST_RADPS; kinetic friction
    opposes the motion, so a foot turning about −n is held at the upper torsion
    limit, about +n at the lower).
    What it cannot tell: how close a contact is to a limit before it breaks (the
    margins are empty), nor a saturation that produces no motion in the log's
    resolution (a CoP on the edge of a foot that has not yet rotated).

    Args:
        t_s: (N,) times [s]; position: (N, 3) sole centre [m]; R_world_contact: (N, 3, 3).
        ground_z: the ground height under the sole [m]; default the lowest corner
            height over the frames the log marks ``active`` (all frames if none).
    """
    t = np.asarray(t_s, float)
    p = np.asarray(position, float).reshape(-1, 3)
    R = np.asarray(R_world_contact, float).reshape(-1, 3, 3)
    hx, hy = half_length_x, half_length_y
    loc = np.array([[hx, hy, 0.0], [-hx, hy, 0.0], [-hx, -hy, 0.0], [hx, -hy, 0.0]])
    corners = p[:, None, :] + np.einsum("nij,kj->nki", R, loc)  # (N, 4, 3)
    zmin = corners[:, :, 2].min(axis=1)
    if ground_z is None:
        act = np.ones(len(zmin), bool) if active is None else np.asarray(active, bool)
        g = float(zmin[act].min() if act.any() else zmin.min())
    else:
        g = float(ground_z)
    lifting = zmin - g > LIFT_M
    if len(t) > 1:
        v = np.gradient(corners, t, axis=0)
    else:
        v = np.zeros_like(corners)
    grounded = corners[:, :, 2] - zmin[:, None] < 0.002  # corners within 2 mm of the lowest
    speed = np.where(grounded, np.hypot(v[:, :, 0], v[:, :, 1]), np.inf).min(axis=1)
    w = _rates(R, t)
    n = R[:, :, 2]
    w_n = np.einsum("ni,ni->n", w, n)
    w_t = np.linalg.norm(w - w_n[:, None] * n, axis=1)
    incl = np.zeros(len(t))
    n0 = n[0] if len(t) else None
    for k in range(len(t)):
        if lifting[k] or (k > 0 and lifting[k - 1]):
            n0 = n[k]  # a new grounded run: the sole normal at its start is the reference
        incl[k] = math.acos(min(1.0, max(-1.0, float(n[k] @ n0))))
    out = []
    for k in range(len(t)):
        on = not lifting[k]
        out.append(
            ContactState(
                name,
                tilting=bool(on and (w_t[k] > TILT_RADPS or incl[k] > TILT_RAD)),
                sliding=bool(on and speed[k] > SLIP_MPS),
                twisting_upper=bool(on and w_n[k] < -TWIST_RADPS),
                twisting_lower=bool(on and w_n[k] > TWIST_RADPS),
                lifting=bool(lifting[k]),
                source="kinematics",
            )
        )
    return tuple(out)
