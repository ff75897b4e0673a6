"""Linear contact constraints on one contact's wrench (paper eqs. 2-9, Appendix B).

Every constraint is a set of rows ``A @ w <= b`` on the contact's wrench ``w``
expressed at the contact position with world-aligned axes (the paper's
convention, sec. 2.1): ``w = [f, τ]`` (6) for a surface contact, ``w = f`` (3)
for a point contact. Rows are written in contact coordinates
(f_l = Rᵀ f, τ_l = Rᵀ τ) and mapped to the world by ``a_world = R a_local``.
"""

from __future__ import annotations

from collections.abc import Iterable
from functools import lru_cache

import numpy as np

from ecmp_viz.errors import EcmpVizError
from ecmp_viz.geometry.contacts import Contact, PointContact, SurfaceContact

#: The four constraint kinds whose eCMP sets the paper draws (figs. 9-10).
KINDS: tuple[str, ...] = ("cop", "friction", "torsion_upper", "torsion_lower")
_ALIASES = {"torsion": ("torsion_upper", "torsion_lower")}


class UnknownConstraintError(EcmpVizError, ValueError):
    """A constraint kind that is not one of :data:`KINDS` (or ``torsion``)."""


def normalize_kinds(kinds: Iterable[str] | None) -> tuple[str, ...]:
    """Expand ``"torsion"`` and check names; ``None`` means all four kinds.

    Returns the kinds in the canonical order of :data:`KINDS`.
    """
    if kinds is None:
        return KINDS
    out: set[str] = set()
    for k in kinds:
        if k in _ALIASES:
            out.update(_ALIASES[k])
        elif k in KINDS:
            out.add(k)
        else:
            raise UnknownConstraintError(
                f"unknown constraint {k!r}; valid: {', '.join(KINDS + tuple(_ALIASES))}"
            )
    return tuple(k for k in KINDS if k in out)


def torsion_kappas(contact: SurfaceContact) -> tuple[np.ndarray, np.ndarray]:
    """κ₁ and κ₂ in contact coordinates for the four sign pairs. Implements eqs. (8), (9).

    Returns:
        (K1, K2), each of shape (4, 3); row j has (σ₁, σ₂) =
        (+,+), (+,−), (−,−), (−,+) (the order of the cone rays in eq. 43).
    """
    px, py, mt = contact.half_length_x, contact.half_length_y, contact.mu_tilde
    signs = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, -1.0], [-1.0, 1.0]])
    K1 = np.column_stack([signs[:, 0] * py, signs[:, 1] * px, np.full(4, -mt * (px + py))])
    K2 = np.column_stack([signs[:, 0] * mt, signs[:, 1] * mt, np.ones(4)])
    return K1, K2


def _surface_rows_local(c: SurfaceContact, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """Rows on the local wrench (fx, fy, fz, τx, τy, τz)."""
    mt = c.mu_tilde
    if kind == "unilateral":  # eq. (2): n·f >= f_min
        return np.array([[0, 0, -1.0, 0, 0, 0]]), np.array([-c.f_min])
    if kind == "cop":  # eq. (4): p = (-τy/fz, τx/fz) in the (reduced) rectangle
        x0, x1, y0, y1 = c.cop_box
        A = np.array(
            [
                [0, 0, -x1, 0, -1.0, 0],  # -τy <= x1 fz
                [0, 0, x0, 0, 1.0, 0],  # -τy >= x0 fz
                [0, 0, -y1, 1.0, 0, 0],  # τx <= y1 fz
                [0, 0, y0, -1.0, 0, 0],  # τx >= y0 fz
            ]
        )
        return A, np.zeros(4)
    if kind == "friction":  # eq. (3) linearised: |fx|, |fy| <= μ~ fz
        A = np.array(
            [
                [1.0, 0, -mt, 0, 0, 0],
                [-1.0, 0, -mt, 0, 0, 0],
                [0, 1.0, -mt, 0, 0, 0],
                [0, -1.0, -mt, 0, 0, 0],
            ]
        )
        return A, np.zeros(4)
    if kind in ("torsion_upper", "torsion_lower"):  # eqs. (6), (7)
        K1, K2 = torsion_kappas(c)
        sign = 1.0 if kind == "torsion_upper" else -1.0
        return np.hstack([K1, sign * K2]), np.zeros(4)
    raise ValueError(f"unknown constraint kind {kind!r}")


def _point_rows_local(c: PointContact) -> tuple[np.ndarray, np.ndarray]:
    """All rows of a point contact on the local force (f_t1, f_t2, f_n)."""
    rows = [[0, 0, 1.0], [0, 0, -1.0], [1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]]
    rhs = [c.f_n_max, -c.f_n_min, c.f_t_max, c.f_t_max, c.f_t_max, c.f_t_max]
    if c.mu is not None:
        mt = c.mu / np.sqrt(2.0)
        rows += [[1.0, 0, -mt], [-1.0, 0, -mt], [0, 1.0, -mt], [0, -1.0, -mt], [0, 0, -1.0]]
        rhs += [0.0, 0.0, 0.0, 0.0, 0.0]
    return np.array(rows), np.array(rhs)


def labelled_inequalities(contact: Contact) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """All rows of one contact with the kind of each row.

    Returns:
        (A, b, labels): labels[i] is one of :data:`KINDS`, or ``"always"`` for
        unilaterality and a point contact's own limits.
    """
    A, b = contact_inequalities(contact, KINDS)
    if isinstance(contact, PointContact):
        return A, b, ("always",) * len(b)
    labels = ("always",) + tuple(k for k in KINDS for _ in range(4))
    return A, b, labels


def contact_inequalities(
    contact: Contact, kinds: Iterable[str] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Constraint rows ``A @ w <= b`` of one contact. Implements eqs. (2)–(4), (6), (7).

    Eq. (3) linearised (μ̃ = μ/√2 pyramid); eq. (5) is not used: eqs. (6)–(7) bound
    the torsion instead.

    Args:
        contact: the contact.
        kinds: subset of :data:`KINDS` (``"torsion"`` = both limits; None = all).
            Unilaterality (eq. 2) and a point contact's own limits are always included;
            ``kinds`` does not apply to point contacts.

    Returns:
        (A, b) with A of shape (m, contact.wrench_dim), world-aligned wrench axes.
    """
    R = contact.R_world_contact
    if isinstance(contact, PointContact):
        A_l, b = _point_rows_local(contact)
        return A_l @ R.T, b
    c = contact
    A_l, b = _surface_rows_cached(
        c.half_length_x, c.half_length_y, c.mu, c.f_min, c.cop_bounds, normalize_kinds(kinds)
    )
    # a_local · (Rᵀ f) = (R a_local) · f, i.e. A_world = A_local @ blockdiag(Rᵀ, Rᵀ).
    A = np.hstack([A_l[:, :3] @ R.T, A_l[:, 3:] @ R.T])
    return A, b.copy()


@lru_cache(maxsize=256)
def _surface_rows_cached(
    hx: float,
    hy: float,
    mu: float,
    f_min: float,
    cop_bounds: tuple[float, float, float, float] | None,
    kinds: tuple[str, ...],
) -> tuple[np.ndarray, np.ndarray]:
    """The local rows of a surface contact of these parameters (unilateral, then
    ``kinds``), read-only: they do not depend on the contact's pose, and the frames
    of a log repeat the same few soles."""
    c = SurfaceContact("rows", np.zeros(3), np.eye(3), hx, hy, mu, f_min, cop_bounds)
    blocks = [_surface_rows_local(c, "unilateral")]
    blocks += [_surface_rows_local(c, k) for k in kinds]
    A_l = np.vstack([a for a, _ in blocks])
    b = np.concatenate([bb for _, bb in blocks])
    A_l.flags.writeable = False
    b.flags.writeable = False
    return A_l, b
