"""The paper's QP for boundary points of the feasible eCMP set (eqs. 60-62).

For a direction a, the unconstrained eCMP e^u = e^d + β a (eq. 60) lies
outside the set; the QP

    min  Q1 ||e^u − e^c||² + Q2 r_z² + Q3 ||r_τ||² + Qr ||k w||²      (eq. 61)
    s.t. contact constraints (2)-(7),  e^c = e0 + E w                  (eq. 62)

with the e_z and τ_c tasks as explicit residual variables (r_z, r_τ, scaled to
metres by k = b²/m) returns the projection e^c of e^u onto the boundary. The
problem is built once per constraint-matrix shape with cvxpy parameters (DPP)
and solved with Clarabel; only the parameters change between directions and
frames.

The polygon returned is the convex hull of the boundary points: an inner
approximation that converges to the exact set as the number of directions grows.
"""

from __future__ import annotations

import functools

import cvxpy as cp
import numpy as np

from ecmp_viz.errors import SolverError
from ecmp_viz.geometry import polygon as poly
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.projection import ProjectedPolygon
from ecmp_viz.geometry.section import DEFAULT_BOX
from ecmp_viz.geometry.wrench import build_wrench_polyhedron

#: Task weights (Q2, Q3 ≫ Q1 ≫ Qr as in the paper).
Q1, Q2, Q3, QR = 1.0, 1e7, 1e7, 1e-10
#: Distance of the unconstrained eCMP from the origin [m] (β of eq. 60). Larger values
#: make the e_z/τ_c residuals grow; for an unbounded set, e^u may lie inside the set.
BETA = 2.0
#: Residual above which the e_z/τ_c tasks count as not realised (set empty) [m].
RESIDUAL_TOL = 1e-4
_CLARABEL_OPTS = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}


class _BoundaryQP:
    """A DPP-compiled instance of eq. (61) for one (m, n) shape."""

    def __init__(self, m: int, n: int) -> None:
        self.w = cp.Variable(n)
        self.r = cp.Variable(4)  # residuals of the e_z row and the τ_c rows [m]
        self.A = cp.Parameter((m, n))
        self.b = cp.Parameter(m)
        self.Ck = cp.Parameter((4, n))  # k·C
        self.dk = cp.Parameter(4)  # k·d
        self.E = cp.Parameter((2, n))
        self.e0 = cp.Parameter(2)
        self.eu = cp.Parameter(2)
        self.kscale = cp.Parameter(nonneg=True)
        e_c = self.e0 + self.E @ self.w
        obj = (
            Q1 * cp.sum_squares(self.eu - e_c)
            + Q2 * cp.square(self.r[0])
            + Q3 * cp.sum_squares(self.r[1:])
            + QR * cp.sum_squares(self.kscale * self.w)
        )
        cons = [self.A @ self.w <= self.b, self.r == self.Ck @ self.w - self.dk]
        self.problem = cp.Problem(cp.Minimize(obj), cons)
        self.e_c = e_c


def _solve(qp: _BoundaryQP, kinds: tuple[str, ...], t: float) -> None:
    """Solve eq. (61) with the tight options, then Clarabel's defaults.

    Raises:
        SolverError: (ours, one line) when both fail.
    """
    try:
        qp.problem.solve(solver=cp.CLARABEL, **_CLARABEL_OPTS)
        return
    except cp.error.SolverError:
        pass
    try:
        qp.problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        msg = " ".join(str(exc).split())
        raise SolverError(
            f"paper's QP (eq. 61) failed for constraints {','.join(kinds)} "
            f"at direction {np.degrees(t):.1f} deg: {msg}"
        ) from None


@functools.lru_cache(maxsize=16)
def _qp_for_shape(m: int, n: int) -> _BoundaryQP:
    return _BoundaryQP(m, n)


def boundary_points(
    frame: Frame,
    kinds: tuple[str, ...],
    directions: int = 72,
    box: float = DEFAULT_BOX,
    origin: np.ndarray | None = None,
) -> np.ndarray | None:
    """Boundary points of the set, one per direction, by a QP. Implements eq. (61).

    Args:
        frame: the frame.
        kinds: constraint kinds.
        directions: number of directions a, evenly spaced on the circle.
        box: the same clipping square as the exact method (±box around the CoM).
        origin: e^d_xy of eq. (60); defaults to the frame's desired eCMP, else the
            CoM's ground projection.

    Returns:
        (directions, 2) boundary points, or None when the set is empty.
    """
    P = build_wrench_polyhedron(frame, kinds)
    k = frame.b**2 / frame.mass
    center = frame.com[:2]
    # The clipping square, as rows on w: |e0 + E w − center| <= box.
    A = np.vstack([P.A, P.E, -P.E])
    b = np.concatenate([P.b, center + box - P.e0, -(center - box - P.e0)])
    # Scale the rows: forces in N against eCMP in m.
    scale = np.linalg.norm(A, axis=1)
    scale[scale == 0] = 1.0
    qp = _qp_for_shape(A.shape[0], P.n)
    qp.A.value = A / scale[:, None]
    qp.b.value = b / scale
    qp.Ck.value = k * P.C
    qp.dk.value = k * P.d
    qp.E.value = P.E
    qp.e0.value = P.e0
    qp.kscale.value = k
    if origin is None:
        e_d = frame.ecmp_desired_or_default
        origin = e_d[:2] if e_d is not None else center
    pts = []
    for t in np.linspace(0.0, 2 * np.pi, directions, endpoint=False):
        qp.eu.value = origin + BETA * np.array([np.cos(t), np.sin(t)])
        _solve(qp, kinds, t)
        if qp.problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            return None
        r_val = qp.r.value
        if r_val is None or np.abs(r_val).max() > RESIDUAL_TOL:
            return None  # the e_z / τ_c equalities cannot be met: the set is empty
        pts.append(np.asarray(qp.e_c.value, dtype=float).copy())
    return np.array(pts)


def qp_polygon(
    frame: Frame, kinds: tuple[str, ...], directions: int = 72, box: float = DEFAULT_BOX
) -> ProjectedPolygon:
    """The paper's sampled set: the hull of the QP boundary points (sec. 4.3)."""
    if not frame.contacts:
        return ProjectedPolygon(vertices=poly.empty(), unbounded=False)
    pts = boundary_points(frame, kinds, directions=directions, box=box)
    if pts is None:
        return ProjectedPolygon(vertices=poly.empty(), unbounded=False, lp_count=directions)
    verts = poly.convex_hull(pts, tol=1e-14)
    unbounded = bool(np.abs(verts - frame.com[:2]).max() >= box - 1e-4)
    return ProjectedPolygon(vertices=verts, unbounded=unbounded, lp_count=directions)
