"""Exact projection of a polyhedron onto the horizontal eCMP plane (paper sec. 4.3).

The feasible horizontal eCMP set is the image of ``{w : A w <= b, C w = d}``
under the affine map ``e = e0 + E w`` (eq. 58). It is a convex polygon, and
this module computes it exactly by *iterative expansion* of support points:

1. Support points in a few directions give an inner polygon (their hull).
2. For each unverified edge of the inner polygon, the support point in the
   direction of the edge's outward normal is computed by an LP. If it lies no
   more than ``tol`` beyond the edge, the edge is a true edge of the set (the
   inner and outer approximations meet there); otherwise the point is added.
3. Repeat until every edge is verified. The result is exact to ``tol``, with
   about two LPs per vertex.

Unbounded sets are clipped to a square of half-width ``box`` around
``center`` (DESIGN.md: ±10 m around the CoM) by adding its four rows to the
LP; the result is flagged unbounded when it touches the square.
"""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass

import highspy
import numpy as np
from scipy.sparse import csc_matrix

from ecmp_viz.errors import SolverError
from ecmp_viz.geometry import polygon as poly
from ecmp_viz.geometry.section import DEFAULT_TOL, Section

#: Largest row violation of a support LP's answer on the unit rows [≈ m]
#: (HiGHS' primal tolerance is 1e-7; larger means a broken "optimal" answer).
_TOL_CHECK = 1e-6


@functools.cache
def _silence_highs_banner() -> None:
    """HiGHS prints a banner to fd 1 on its first construction; keep stdout clean.

    The banner is silenced by pointing fd 1 at /dev/null for that construction, which
    silences every thread of the process meanwhile: it runs once, at this module's
    import (below), before any thread of ours exists. Run from a worker thread it lost
    ``ecmp-viz serve``'s "serving on" line printed by the main thread at that moment
    (seen under a loaded test run). Without an fd 1 (closed stdout) nothing is silenced.
    """
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):
        highspy.Highs()
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)


_silence_highs_banner()  # at import, in the importing (main) thread: see above


def new_highs() -> highspy.Highs:
    """A silent HiGHS instance."""
    _silence_highs_banner()
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    return h


def new_simplex_highs() -> highspy.Highs:
    """A silent HiGHS instance set up for the limiting constraint's support LP
    (:class:`ecmp_viz.analysis.limiting.SupportLP`: the simplex, warm-started from the
    basis of the LP it solved before). Feasibility tolerances 1e-10 (HiGHS: 1e-7), so
    that its optimal bases are optimal to rounding on these small degenerate LPs."""
    h = new_highs()
    h.setOptionValue("solver", "simplex")
    h.setOptionValue("primal_feasibility_tolerance", 1e-10)
    h.setOptionValue("dual_feasibility_tolerance", 1e-10)
    return h


def new_ipm_highs() -> highspy.Highs:
    """A silent HiGHS instance with the interior point and no crossover (what the
    limiting-constraint LP used before :func:`new_simplex_highs`; the benchmarks and
    tests that compare solver paths use it).

    Do not reuse one for another model without ``clearSolver()``: HiGHS then starts
    from the old solution and the interior point's answer differs.
    """
    h = new_highs()
    h.setOptionValue("solver", "ipm")
    h.setOptionValue("run_crossover", "off")
    return h


@dataclass(frozen=True)
class ProjectedPolygon:
    """A projected set: CCW vertices (K, 2) [m] and whether the box clipped it.

    ``unknown`` is True when no method could compute the set (its ``vertices`` are
    then (0, 2) but it is *not* empty: see :mod:`ecmp_viz.geometry.fallback`).
    """

    vertices: np.ndarray
    unbounded: bool
    lp_count: int = 0
    unknown: bool = False

    @property
    def is_empty(self) -> bool:
        return len(self.vertices) == 0 and not self.unknown


class SupportOracle:
    """Support points of a :class:`~ecmp_viz.geometry.section.Section` (clipped to its box).

    Keeps one HiGHS model; each query only changes the objective, so the simplex
    warm-starts from the previous basis.

    Variables are scaled by ``scale`` (w = scale · u) so that forces [N] and eCMP
    offsets [m] are of comparable size for the solver. ``options`` are extra HiGHS
    options (name → value), set after the defaults.
    """

    def __init__(
        self, sec: Section, options: dict[str, bool | float | str | int] | None = None
    ) -> None:
        n = sec.E.shape[1]
        self.n = n
        self.sec, self.E = sec, sec.E
        self.scale, A_ub, b_ub = sec.scaled_inequalities()  # u = w / scale: metres of eCMP
        # Normalise inequality rows (solver tolerances are absolute).
        norms = np.linalg.norm(A_ub, axis=1)
        norms[norms == 0] = 1.0
        A_ub, b_ub = A_ub / norms[:, None], b_ub / norms
        A_eq = sec.C * self.scale
        en = np.linalg.norm(A_eq, axis=1)
        en[en == 0] = 1.0
        A_eq, d_eq = A_eq / en[:, None], sec.d / en
        self._check = (A_ub, b_ub, A_eq, d_eq)
        self._violation = 0.0
        M = np.vstack([A_ub, A_eq])
        inf = highspy.kHighsInf
        lower = np.concatenate([np.full(len(b_ub), -inf), d_eq])
        upper = np.concatenate([b_ub, d_eq])
        h = new_highs()
        h.setOptionValue("presolve", "off")
        h.setOptionValue("simplex_strategy", 4)  # primal simplex: warm start stays feasible
        for key, value in (options or {}).items():  # e.g. the fallback chain's retry
            h.setOptionValue(key, value)
        lp = highspy.HighsLp()
        lp.num_col_ = n
        lp.num_row_ = M.shape[0]
        lp.col_cost_ = np.zeros(n)
        lp.col_lower_ = np.full(n, -inf)
        lp.col_upper_ = np.full(n, inf)
        lp.row_lower_ = lower
        lp.row_upper_ = upper
        S = csc_matrix(M)
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = S.indptr
        lp.a_matrix_.index_ = S.indices
        lp.a_matrix_.value_ = S.data
        lp.a_matrix_.num_col_ = n
        lp.a_matrix_.num_row_ = M.shape[0]
        lp.sense_ = highspy.ObjSense.kMaximize
        h.passModel(lp)
        self._h = h
        self._idx = np.arange(n, dtype=np.int32)
        self.count = 0

    def __call__(self, direction: np.ndarray) -> np.ndarray | None:
        """The support point in ``direction`` (2,), or None when the set is empty."""
        c = (direction @ self.E) * self.scale
        self._h.changeColsCost(self.n, self._idx, c)
        self._h.run()
        self.count += 1
        status = self._h.getModelStatus()
        if status == highspy.HighsModelStatus.kInfeasible:
            return None
        u = self._solution() if status == highspy.HighsModelStatus.kOptimal else None
        if u is None:
            # Retry once from scratch (a stale basis can stall the warm start, or
            # leave an "optimal" point that violates the rows on ill-posed frames).
            self._h.clearSolver()
            self._h.run()
            status = self._h.getModelStatus()
            if status == highspy.HighsModelStatus.kInfeasible:
                return None
            if status != highspy.HighsModelStatus.kOptimal:
                raise SolverError(f"support LP failed: {self._h.modelStatusToString(status)}")
            u = self._solution()
            if u is None:
                raise SolverError(
                    f"support LP returned a point that violates its rows by {self._violation:.1e}"
                )
        return self.sec.image(u * self.scale)

    def _solution(self) -> np.ndarray | None:
        """HiGHS' primal solution, or None when it violates the (unit) rows by > 1e-6."""
        u = np.asarray(self._h.getSolution().col_value)
        A_ub, b_ub, A_eq, d_eq = self._check
        viol = max(
            float((A_ub @ u - b_ub).max(initial=0.0)),
            float(np.abs(A_eq @ u - d_eq).max(initial=0.0)),
        )
        self._violation = viol
        return u if viol <= _TOL_CHECK else None


def expand_polygon(
    support: Callable[[np.ndarray], np.ndarray | None],
    tol: float = DEFAULT_TOL,
    max_iter: int = 400,
) -> np.ndarray:
    """Exact convex polygon from a support-point oracle by iterative expansion.

    Args:
        support: maps a unit direction (2,) to a maximiser of direction·e over the
            set, or None when the set is empty.
        tol: an edge is accepted when the support value in its outward normal
            exceeds the edge's own by at most ``tol`` [m].
        max_iter: safety bound on LP calls.

    Returns:
        CCW vertices (K, 2); (0, 2) when empty; 1 or 2 rows when degenerate.
    """
    dirs = [np.array([np.cos(t), np.sin(t)]) for t in np.arange(4) * (np.pi / 2)]
    pts = []
    for u in dirs:
        p = support(u)
        if p is None:
            return poly.empty()
        pts.append(p)
    # tol=0: the chain pops only exact non-left turns. With a tolerance it can pop
    # the far end of a near-vertical run (x rounded 1e-17 the wrong way) and lose a
    # true corner for good; near-collinear vertices go in _clean at the end.
    hull = poly.convex_hull(np.array(pts), tol=0.0)
    verified: set[tuple[float, float, float, float]] = set()
    calls = 4
    while calls < max_iter:
        if len(hull) == 1:
            return hull
        if len(hull) == 2:
            # A segment (or points on a line): test both normals.
            a, b = hull
            e = b - a
            normal = np.array([e[1], -e[0]]) / np.linalg.norm(e)
            grown = False
            for nrm in (normal, -normal):
                p = support(nrm)
                calls += 1
                if p is not None and nrm @ (p - a) > tol:
                    pts.append(p)
                    grown = True
            if not grown:
                return hull
            hull = poly.convex_hull(np.array(pts), tol=0.0)
            continue
        new = False
        k = len(hull)
        for i in range(k):
            a, b = hull[i], hull[(i + 1) % k]
            key = (float(a[0]), float(a[1]), float(b[0]), float(b[1]))
            if key in verified:
                continue
            e = b - a
            length = float(np.linalg.norm(e))
            if length <= tol:
                verified.add(key)
                continue
            normal = np.array([e[1], -e[0]]) / length  # outward for CCW
            p = support(normal)
            calls += 1
            if p is None:
                raise SolverError("support LP became infeasible during expansion")
            if normal @ (p - a) > tol:
                pts.append(p)
                new = True
            else:
                verified.add(key)
        if not new:
            break
        hull = poly.convex_hull(np.array(pts), tol=0.0)
    return _clean(hull, tol)


def _clean(hull: np.ndarray, tol: float) -> np.ndarray:
    """Drop vertices closer than ``tol`` to the line through their neighbours."""
    if len(hull) < 4:
        return hull
    changed = True
    h = hull
    while changed and len(h) > 3:
        changed = False
        for i in range(len(h)):
            a, p, b = h[i - 1], h[i], h[(i + 1) % len(h)]
            if poly.point_segment_distance(p, a, b) <= tol:
                h = np.delete(h, i, axis=0)
                changed = True
                break
    return h


def project(sec: Section, tol: float = DEFAULT_TOL) -> ProjectedPolygon:
    """Exact horizontal section: the image of the polyhedron under e = e0 + E w."""
    oracle = SupportOracle(sec)
    verts = expand_polygon(oracle, tol=tol)
    return ProjectedPolygon(vertices=verts, unbounded=sec.unbounded(verts), lp_count=oracle.count)
