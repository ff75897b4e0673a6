"""The fallback chain of the exact projection: every frame gets a set or an "unknown".

Same problem as :func:`ecmp_viz.geometry.projection.project` (the image of
``{w : A w <= b, C w = d}`` under ``e = e0 + E w``, eq. 58, clipped to the box).
When the shadow-vertex walk (:mod:`~ecmp_viz.geometry.shadow`) reports a named
numeric failure, the support-LP expansion is tried in this order, each on the
same polyhedron:

1. ``reference``: HiGHS primal simplex, warm-started (the reference method).
2. ``reference-rescaled``: the variables equilibrated (w = D v, D the inverse
   column norms of [A; C; E], which leaves the image unchanged) and HiGHS' dual
   simplex with presolve, from scratch.
3. ``clarabel``: the support LPs by an interior-point solver (Clarabel), accepted
   to ``CLARABEL_TOL`` [m].

Only when all of them fail is the result flagged ``unknown`` (never returned as
an empty set, which means infeasible). Each failure is kept in the result's
``fallback_reason`` and logged at DEBUG level on ``ecmp_viz.geometry``.
"""

from __future__ import annotations

import logging

import clarabel
import numpy as np
from scipy import sparse

from ecmp_viz.errors import SolverError
from ecmp_viz.geometry import polygon as poly
from ecmp_viz.geometry.projection import ProjectedPolygon, SupportOracle, expand_polygon
from ecmp_viz.geometry.section import DEFAULT_TOL, Section

_log = logging.getLogger("ecmp_viz.geometry")

#: Exactness accepted from the interior-point fallback [m] (its gap tolerance is 1e-10).
CLARABEL_TOL = 1e-7
#: HiGHS options of the rescaled retry: dual simplex with presolve, from scratch.
_RESCALED_OPTIONS: dict[str, bool | float | str | int] = {"simplex_strategy": 1, "presolve": "on"}


class ClarabelSupport:
    """Support points of the same set as :class:`SupportOracle`, by Clarabel (an IPM).

    Each call solves ``max a·(e0 + E w)`` over the rows, the equalities and the box
    from scratch; the answer is a point of the optimal face (not a vertex), which
    is all :func:`expand_polygon` needs.
    """

    def __init__(self, sec: Section) -> None:
        n = sec.E.shape[1]
        self.scale, G_ub, h_ub = sec.scaled_inequalities()
        G = np.vstack([sec.C * self.scale, G_ub])
        h = np.concatenate([sec.d, h_ub])
        nrm = np.linalg.norm(G, axis=1)
        nrm[nrm == 0] = 1.0
        self.G = sparse.csc_matrix(G / nrm[:, None])
        self.h = h / nrm
        self.cones = [clarabel.ZeroConeT(sec.C.shape[0]), clarabel.NonnegativeConeT(len(h_ub))]
        self.P = sparse.csc_matrix((n, n))
        self.sec, self.E, self.n = sec, sec.E, n
        s = clarabel.DefaultSettings()
        s.verbose = False
        s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = 1e-10
        self.settings = s
        self.count = 0

    def __call__(self, direction: np.ndarray) -> np.ndarray | None:
        q = -(direction @ self.E) * self.scale
        sol = clarabel.DefaultSolver(self.P, q, self.G, self.h, self.cones, self.settings).solve()
        self.count += 1
        st = str(sol.status)
        if "Infeasible" in st and "Almost" not in st and "Dual" not in st:
            return None
        if st not in ("Solved", "AlmostSolved"):
            raise SolverError(f"clarabel support LP failed: {st}")
        return self.sec.image(np.asarray(sol.x) * self.scale)


def _equilibrated(sec: Section) -> Section:
    """The same set in v = w / D, D (n,) the inverse column norms of [A; C; E] (1 for
    empty columns): the image is unchanged."""
    A, C, E = sec.A, sec.C, sec.E
    cols = np.sqrt(np.sum(A * A, axis=0) + np.sum(C * C, axis=0) + np.sum(E * E, axis=0))
    cols[cols == 0] = 1.0
    return sec.columns_scaled(1.0 / cols)


def project_fallback(
    sec: Section, tol: float = DEFAULT_TOL
) -> tuple[ProjectedPolygon | None, str, list[str]]:
    """Run the chain of the module docstring.

    Returns:
        (polygon, method, failures): the first polygon found and the name of the
        step that found it, or (None, "unknown", failures) when every step failed;
        ``failures`` has one "step: reason" entry per failed step.
    """
    failures: list[str] = []
    steps = (
        ("reference", lambda: SupportOracle(sec), tol),
        (
            "reference-rescaled",
            lambda: SupportOracle(_equilibrated(sec), options=_RESCALED_OPTIONS),
            tol,
        ),
        ("clarabel", lambda: ClarabelSupport(_equilibrated(sec)), max(tol, CLARABEL_TOL)),
    )
    for name, make, step_tol in steps:
        try:
            oracle = make()
            verts = expand_polygon(oracle, tol=step_tol)
        except (SolverError, np.linalg.LinAlgError) as exc:
            failures.append(f"{name}: {type(exc).__name__}: {exc}")
            _log.debug("exact projection: %s failed (%s)", name, exc)
            continue
        if len(verts) and not np.all(np.isfinite(verts)):
            failures.append(f"{name}: non-finite vertices")
            continue
        return ProjectedPolygon(verts, sec.unbounded(verts), oracle.count), name, failures
    _log.warning("exact projection failed in every method: %s", "; ".join(failures))
    return None, "unknown", failures


def unknown_polygon() -> ProjectedPolygon:
    """The result when no method could compute the set (flagged, not empty)."""
    return ProjectedPolygon(vertices=poly.empty(), unbounded=False, unknown=True)
