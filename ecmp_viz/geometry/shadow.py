"""Fast exact projection by the shadow-vertex (parametric) simplex (paper sec. 4.3).

Same problem as :func:`ecmp_viz.geometry.projection.project`, a
:class:`~ecmp_viz.geometry.section.Section`: the image of ``{w : A w <= b, C w = d}``
under ``e = e0 + E w`` (eq. 58), clipped to the square ``|e - center|_inf <= box``.
Instead of one LP per support query, one dense simplex tableau is rotated once
around the polygon:

1. *Reduction.* The equalities are eliminated (``w = w_p + N y``, N an orthonormal
   null-space basis of C; an inconsistent ``C w = d`` gives the empty set), the box
   is added as four rows, and the lineality space of the rows (directions that no
   row constrains, which the box rows' presence forces into ker E) is quotiented
   out, so ``P = {x : G x <= h}`` is pointed and ``e = m0 + M x``.
2. *Phase 1 (dual simplex).* The box rows give a dual-feasible basis for the
   objective ``Mᵀ a(θ0)`` at once; the dual simplex then finds an optimal vertex,
   or a Farkas certificate of emptiness.
3. *Rotation.* At a basis B the duals ``λ(θ) = G_B^{-T} Mᵀ a(θ)`` are linear in
   ``a(θ) = (cos θ, sin θ)``, so the angle at which the first one turns negative is
   ``atan2(λ_i, -λ_i')``. That row leaves, a ratio test along the edge picks the one
   that enters; one full turn visits every polygon vertex with one pivot per edge
   plus degenerate pivots. Ties (primal degeneracy at the apex-like vertices of
   the force cones, dual degeneracy at edges that project to a point) are broken
   by Bland's rule on the problem at ``θ + ε`` (no cycling in exact arithmetic;
   a pivot cap guards the rest).
4. The image ``P = M x`` of the vertex rides along in the tableau. Every
   refactorisation (each ``_REFACTOR`` pivots and after the last one) recomputes
   it and the slacks from the basis and checks primal feasibility and drift; the
   vertex walk must turn counter-clockwise; pivots below a tolerance or with a
   large growth are refused. Any such inconsistency raises
   :class:`ShadowVertexError` (``project_auto`` then runs the fallback chain of
   :mod:`ecmp_viz.geometry.fallback`).

The tableau ``T = G G_B^{-1}`` (m × k) and ``Λ = G_B^{-T} Mᵀ`` (k × 2) get one
rank-1 update per pivot (numpy only, no compiled code). Vertices closer than
``tol`` to the segment of their neighbours are dropped, as in ``project``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dgeqrf as _geqrf
from scipy.linalg.lapack import dgesdd as _gesdd
from scipy.linalg.lapack import dgetrf as _getrf

from ecmp_viz.errors import SolverError
from ecmp_viz.geometry import polygon as poly
from ecmp_viz.geometry.fallback import project_fallback, unknown_polygon
from ecmp_viz.geometry.projection import ProjectedPolygon
from ecmp_viz.geometry.section import DEFAULT_TOL, Section

#: Pivots between refactorisations of the basis inverse.
_REFACTOR = 24
#: Primal feasibility tolerance on unit-norm rows, in scaled units (≈ metres of eCMP).
_TOL_FEAS = 1e-9
#: Smallest tableau entry taken as a pivot (tableau rounding is ~1e-11).
_TOL_PIV = 1e-9
#: Among tied rows, pivots smaller than this times the largest tied one are skipped.
_REL_PIV = 1e-3
#: Phase-1 ratio-test entries below this times the largest are rounding of a zero
#: (entries of ~1e-8 arise from ~1e-9 noise in real rotations: pivoting on them is
#: unstable).
_REL_CAND = 1e-7
#: A rank-1 update with a multiplier above this is followed by a refactorisation.
_REFACTOR_GROWTH = 1e3
#: Largest multiplier of a rank-1 update before the pivot counts as unstable.
_MAX_GROWTH = 1e8
#: Angles below this [rad] count as "now" (the vertex in between is lost by < box·angle).
_TOL_ANG = 1e-11
_TWO_PI = 2.0 * np.pi
#: Relative distance within which the walk's last vertex is its first one again.
_TOL_CLOSE = 1e-8
#: Duals whose crossing lies this far [rad] in the past are rounding of a zero.
_WRAP = 1e-9
#: Duals above -this at the current angle are rounded zeros (scaled units, Λ ~ 1).
_TOL_DUAL = 1e-11
#: Rows of Λ below this norm are identically zero duals (never leave the basis).
_TOL_RHO = 1e-10
#: Starting direction of the rotation [rad] (generic: not an axis, not a diagonal).
_THETA0 = 0.3141592653589793 * 0.7


class ShadowVertexError(SolverError):
    """The shadow-vertex method hit an internal inconsistency (use the reference)."""


#: The failures of :func:`project_fast` that :func:`project_auto` answers with the
#: fallback chain (any other exception is a bug and propagates).
NUMERIC_FAILURES: tuple[type[Exception], ...] = (ShadowVertexError, np.linalg.LinAlgError)

_log = logging.getLogger("ecmp_viz.geometry")


@dataclass(frozen=True)
class FastProjectedPolygon(ProjectedPolygon):
    """A :class:`ProjectedPolygon` that also says how it was computed.

    Attributes:
        method: "shadow" (this module), or the step of the fallback chain that
            answered ("reference", "reference-rescaled", "clarabel"), or "unknown".
        pivots: simplex pivots of the shadow-vertex method (phase 1 + rotation).
        fallback_reason: why :func:`project_auto` fell back (and why each failed
            step of the chain failed), or None.
    """

    method: str = "shadow"
    pivots: int = 0
    fallback_reason: str | None = None

    @property
    def fell_back(self) -> bool:
        return self.fallback_reason is not None


@dataclass(frozen=True)
class _Reduced:
    """``P = {x : G x <= h}`` (unit rows, box rows included) and ``e = m0 + M x``."""

    G: np.ndarray
    h: np.ndarray
    M: np.ndarray
    m0: np.ndarray
    box_rows: np.ndarray  # indices into G of (+Mx, +My, -Mx, -My); -1 when dropped


class _Empty(Exception):
    """The polyhedron is empty (raised inside the reduction and phase 1)."""


def _eliminate(C: np.ndarray, d: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """(u_p, N): ``C (scale u) = d`` ⇔ ``u = u_p + N y`` (SVD; N orthonormal); raises _Empty."""
    svd = _equality_svd(C, scale)
    return _particular(svd, C, d, scale), svd[3]


#: The SVD of the scaled equalities: (U, S, Vt, N) with r = S's rank, N = Vt[r:].T;
#: (None, None, None, eye) without equalities.
_Svd = tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None, np.ndarray]


def _equality_svd(C: np.ndarray, scale: float) -> _Svd:
    """The d-independent half of :func:`_eliminate`: the SVD of ``C · scale``."""
    n = C.shape[1]
    if not C.shape[0]:
        return None, None, None, np.eye(n)
    Cs = C * scale
    U, S, Vt, info = _gesdd(Cs, full_matrices=1)
    if info:
        raise ShadowVertexError("SVD of the equalities failed")
    r = int(np.count_nonzero(S > 1e-11 * S[0])) if S.size and S[0] > 0 else 0
    return U[:, :r], S[:r], Vt[:r], Vt[r:].T


def _particular(svd: _Svd, C: np.ndarray, d: np.ndarray, scale: float) -> np.ndarray:
    """u_p of :func:`_eliminate` for this d (the least-norm solution); raises _Empty."""
    U, S, Vt, N = svd
    if U is None or S is None or Vt is None:
        return np.zeros(N.shape[0])
    u_p = Vt.T @ ((U.T @ d) / S)
    if np.linalg.norm((C * scale) @ u_p - d) > 1e-9 * (1.0 + np.linalg.norm(d)):
        raise _Empty
    return u_p


Eliminate = Callable[[np.ndarray, np.ndarray, float], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class _Rows:
    """The half of the reduction that depends on neither d, b nor the box centre: the
    null space of the equalities, the unit rows G and the map M (lineality quotiented
    out). Sections that differ only in those (the sets of one frame at several
    (e_z, τ_c)) share it."""

    svd: _Svd
    Es: np.ndarray
    As: np.ndarray
    G: np.ndarray
    M: np.ndarray
    norms: np.ndarray  # of the kept rows, before normalising
    zero: np.ndarray  # rows constant on {C w = d} (dropped)
    ref: np.ndarray
    idx: np.ndarray
    error: str | None = None  # the rows' SVD failed: raised once the section is non-empty


def _reduce_rows(A: np.ndarray, C: np.ndarray, E: np.ndarray, scale: float) -> _Rows:
    svd = _equality_svd(C, scale)
    N = svd[3]
    Es = E * scale
    As = A * scale
    M = Es @ N
    G = np.vstack([M, -M, As @ N])
    norms = np.sqrt(np.einsum("ij,ij->i", G, G))
    ref = np.sqrt(np.einsum("ij,ij->i", Es, Es))
    ref = np.concatenate([ref, ref, np.sqrt(np.einsum("ij,ij->i", As, As))])
    zero = norms <= 1e-10 * ref
    idx = np.arange(len(G))
    if zero.any():
        keep = ~zero
        idx = np.full(len(G), -1)
        idx[keep] = np.arange(int(keep.sum()))
        G, norms = G[keep], norms[keep]
    G = G / norms[:, None]
    error = None
    if G.shape[0] and G.shape[1]:
        if not _full_column_rank(G):
            # Quotient out the lineality space: x = Vt[:k] y spans the row space of G.
            _, S, Vt, info = _gesdd(G, full_matrices=0)
            if info:
                error = "SVD of the rows failed"
            else:
                k = int(np.count_nonzero(S > 1e-10 * S[0])) if S[0] > 0 else 0
                G = G @ Vt[:k].T
                M = M @ Vt[:k].T
    else:
        G = np.zeros((G.shape[0], 0))
        M = np.zeros((2, 0))
    return _Rows(svd, Es, As, G, M, norms, zero, ref, idx, error)


def _reduce_rhs(rows: _Rows, sec: Section) -> _Reduced:
    """The other half of the reduction: u_p, m0 and h for this section's d, b, centre."""
    u_p = _particular(rows.svd, sec.C, sec.d, sec.scale)
    m0 = sec.e0 + rows.Es @ u_p
    center, box = sec.center, sec.box
    h = np.concatenate([center + box - m0, m0 - center + box, sec.b - rows.As @ u_p])
    zero = rows.zero
    if zero.any():  # rows constant on {C w = d}: 0 <= h, or the set is empty
        if np.any(h[zero] < -_TOL_FEAS * np.maximum(rows.ref[zero], 1e-300)):
            raise _Empty
        h = h[~zero]
    if rows.error is not None:
        raise ShadowVertexError(rows.error)
    h = h / rows.norms
    return _Reduced(G=rows.G, h=h, M=rows.M, m0=m0, box_rows=rows.idx[:4])


ReduceRows = Callable[[np.ndarray, np.ndarray, np.ndarray, float], _Rows]


def _reduce(sec: Section, reduce_rows: ReduceRows = _reduce_rows) -> _Reduced:
    E, e0 = sec.E, sec.e0
    n = E.shape[1]
    if n == 0:  # no variable: the set is {e0} if 0 satisfies every row
        if np.any(np.abs(sec.d) > 1e-9) or np.any(sec.b < -_TOL_FEAS):
            raise _Empty
        if np.abs(e0 - sec.center).max() > sec.box:
            raise _Empty
        z0 = np.zeros((0, 0))
        return _Reduced(
            G=z0, h=np.zeros(0), M=np.zeros((2, 0)), m0=e0.copy(), box_rows=-np.ones(4, int)
        )
    return _reduce_rhs(reduce_rows(sec.A, sec.C, E, sec.scale), sec)


def _full_column_rank(G: np.ndarray) -> bool:
    """Cheap test (Householder QR) that G (m >= k) has no null direction.

    An exactly rank-deficient G (a lineality space) leaves a diagonal entry of R at
    rounding level; a false "full rank" only makes the basis completion fail later
    (a fallback), never a wrong polygon.
    """
    if G.shape[0] < G.shape[1]:
        return False
    qr, _, _, info = _geqrf(G)
    dg = np.abs(np.diagonal(qr))
    return bool(info == 0 and dg.min() > 1e-9 * dg.max())


class _Tableau:
    """Dense simplex data of a basis B (k row indices) of {x : G x <= h}.

    ``W`` ((k+1) × (m+2)) stacks ``[Tᵀ | Λ₀ | -Λ₁]`` (T = G G_B^{-1},
    Λ = G_B^{-T} Mᵀ) over ``[s | -P₀ | P₁]`` (slacks s = h - G x_B and the image
    P = M x_B of the vertex), so one rank-1 update pivots all of it. ``W`` is only
    updated in place: views of it stay valid.
    """

    def __init__(self, G: np.ndarray, h: np.ndarray, M: np.ndarray, basis: np.ndarray) -> None:
        self.G, self.h, self.M = G, h, M
        self.m, self.k = G.shape
        self.GM = np.hstack([G.T, M[0][:, None], -M[1][:, None]])  # k × (m+2)
        self.B = np.array(basis, dtype=np.intp)
        self.W = np.empty((self.k + 1, self.m + 2))
        self._v = np.empty(self.k + 1)
        self._eye = np.eye(self.k)
        self.pivots = 0
        self.since = 0
        self.feasible = False  # set once phase 1 is done: refactors then check s >= 0
        self.refactor()

    def point(self) -> np.ndarray:
        """P = M x_B (without the offset m0)."""
        return np.array([-self.W[self.k, self.m], self.W[self.k, self.m + 1]])

    def refactor(self) -> None:
        B, k, m = self.B, self.k, self.m
        try:
            Binv = np.linalg.inv(self.G[B])
        except np.linalg.LinAlgError:
            raise ShadowVertexError("basis matrix is singular") from None
        if np.abs(Binv).max() > 1e10:
            raise ShadowVertexError("basis matrix is ill-conditioned")
        W = self.W
        if self.feasible:
            old = self.point()
        np.matmul(Binv.T, self.GM, out=W[:k])
        W[:k, B] = self._eye
        z = Binv @ self.h[B]
        W[k, :m] = self.h - self.G @ z
        W[k, B] = 0.0
        P = self.M @ z
        W[k, m] = -P[0]
        W[k, m + 1] = P[1]
        self.since = 0
        if self.feasible:
            if W[k, :m].min() < -1e-7:
                raise ShadowVertexError("vertex lost primal feasibility")
            if np.abs(P - old).max() > 1e-8:
                raise ShadowVertexError("vertex drifted between refactorisations")

    def pivot(self, p: int, q: int, t: float) -> None:
        """Row q enters at basis position p; the vertex moves t along -G_B^{-1} e_p."""
        W, v = self.W, self._v
        up = W[p, q]
        if -_TOL_PIV < up < _TOL_PIV:
            raise ShadowVertexError(f"pivot too small ({up:.1e})")
        np.divide(W[:, q], up, out=v)
        v[p] = 1.0 - 1.0 / up
        v[-1] = 0.0
        growth = np.abs(v).max()
        if growth > _MAX_GROWTH:
            raise ShadowVertexError(f"unstable pivot ({up:.1e})")
        v[-1] = -t
        W -= v[:, None] * W[p]
        W[:, q] = 0.0
        W[p, q] = 1.0
        self.B[p] = q
        self.pivots += 1
        self.since += 1
        if self.since >= _REFACTOR or growth > _REFACTOR_GROWTH:
            self.refactor()  # a large multiplier: recompute (and check) at once


def _independent_rows(X: np.ndarray, r: int) -> np.ndarray:
    """r rows of X (full column rank r) forming a nonsingular block (LU, partial pivoting)."""
    lu, piv, info = _getrf(X)
    if info < 0 or np.abs(np.diagonal(lu)[:r]).min() < 1e-9:
        raise ShadowVertexError("cannot complete a starting basis")
    perm = list(range(X.shape[0]))
    for i in range(r):
        j = int(piv[i])
        perm[i], perm[j] = perm[j], perm[i]
    return np.array(perm[:r], dtype=np.intp)


def _initial_basis(R: _Reduced, a: np.ndarray) -> np.ndarray:
    """A basis dual-feasible for max (Mᵀa)·x: box rows carrying Mᵀa, completed by LU."""
    G, M = R.G, R.M
    m, k = G.shape
    px, py = int(R.box_rows[0]), int(R.box_rows[1])
    chosen: list[int] = []
    if px >= 0 and py >= 0 and abs(float(G[px] @ G[py])) < 1.0 - 1e-12:
        chosen = [px, py]  # a has positive components: both multipliers >= 0
    elif px >= 0 or py >= 0:
        # Parallel (or single) box rows: Mᵀa = α g for the unit row g.
        i = px if px >= 0 else py
        c = M.T @ a
        alpha = float(G[i] @ c)
        if abs(alpha) > 1e-12 * max(1.0, float(np.linalg.norm(c))):
            chosen = [i if alpha > 0 else _neg_row(R, i)]
    nc = len(chosen)
    if nc == k:
        return np.array(chosen, dtype=np.intp)
    mask = np.ones(m, dtype=bool)
    if nc:  # the other box rows are parallel to the chosen ones
        mask[R.box_rows[R.box_rows >= 0]] = False
    rest = mask.nonzero()[0]
    X = G[rest]
    if nc:
        # Schur complement: eliminate nc pivot columns J of the chosen rows.
        Gc = G[chosen]
        J = _independent_rows(Gc.T.copy(), nc)
        inK = np.ones(k, dtype=bool)
        inK[J] = False
        GJ = Gc[:, J]
        if nc == 1:
            X = X[:, inK] - X[:, J] @ (Gc[:, inK] / GJ[0, 0])
        else:
            det = GJ[0, 0] * GJ[1, 1] - GJ[0, 1] * GJ[1, 0]
            inv = np.array([[GJ[1, 1], -GJ[0, 1]], [-GJ[1, 0], GJ[0, 0]]]) / det
            X = X[:, inK] - X[:, J] @ (inv @ Gc[:, inK])
    sel = _independent_rows(np.ascontiguousarray(X), k - nc)
    return np.concatenate([np.array(chosen, dtype=np.intp), rest[sel]])


def _neg_row(R: _Reduced, i: int) -> int:
    """Index of the opposite box row of box row i."""
    pos = int((R.box_rows == i).nonzero()[0][0])
    j = int(R.box_rows[(pos + 2) % 4])
    if j < 0:
        raise ShadowVertexError("missing opposite box row")
    return j


def _phase1(tab: _Tableau, a: np.ndarray, max_iter: int) -> None:
    """Dual simplex to an optimal vertex for direction a; raises _Empty if infeasible."""
    k, m = tab.k, tab.m
    W, B = tab.W, tab.B
    s = W[k, :m]
    L = W[:k, m:]  # (Λ₀, -Λ₁)
    a_neg = np.array([a[0], -a[1]])
    T = W[:k, :m]
    viol = np.empty(m)
    for it in range(max_iter):
        if it < max_iter // 2:
            # Dual steepest edge (approx.): the largest violation per norm of the row's
            # coordinates in the basis, ||T_q||.
            q = int(s.argmin())
            if s[q] >= -_TOL_FEAS:
                return
            wq = np.einsum("ij,ij->j", T, T)
            np.minimum(s, 0.0, out=viol)
            viol *= viol
            viol /= wq + 1.0
            q = int(viol.argmax())
        else:  # Bland's rule: cannot cycle
            bad = (s < -_TOL_FEAS).nonzero()[0]
            if not len(bad):
                return
            q = int(bad[0])
        Tq = W[:k, q]
        cand = (Tq > 1e-9).nonzero()[0]
        if not len(cand):
            raise _Empty  # Farkas: g_q = Σ T_ql g_Bl with T_ql <= 0
        big = Tq[cand] > _REL_CAND * float(np.abs(Tq).max())
        if big.any() and not big.all():
            cand = cand[big]  # never an emptiness verdict from dropping small entries
        lam = L[cand] @ a_neg
        np.maximum(lam, 0.0, out=lam)
        ratios = lam / Tq[cand]
        j = int(ratios.argmin())
        rmin = ratios[j]
        ties = (ratios <= rmin + 1e-12 * (1.0 + rmin)).nonzero()[0]
        if len(ties) > 1:
            tq = Tq[cand[ties]]
            ties = ties[tq >= _REL_PIV * tq.max()]
            j = int(ties[B[cand[ties]].argmin()])
        p = int(cand[j])
        tab.pivot(p, q, -s[q] / Tq[p])
    raise ShadowVertexError("phase 1 did not converge")


def _rotate(
    tab: _Tableau, theta0: float, max_pivots: int, bases: list[np.ndarray] | None = None
) -> np.ndarray:
    """One full turn of the objective from θ0; the images M x of the vertices, CCW.

    ``bases``, when given, receives the basis of each recorded vertex (optimal on the
    arc that starts at the recording; :mod:`~ecmp_viz.geometry.coherent` replays them).
    """
    k, m = tab.k, tab.m
    W, B = tab.W, tab.B
    L0, nL1 = W[:k, m], W[:k, m + 1]  # λ(θ) = Λ₀ cos θ + Λ₁ sin θ
    s = W[k, :m]
    P = W[k, m:]  # (-P₀, P₁)
    theta = theta0
    end = theta0 + _TWO_PI
    records: list[np.ndarray] = []
    r = np.empty(m)
    delta = np.empty(k)
    rho = np.empty(k)
    below = np.empty(m, dtype=bool)
    tab.feasible = True
    while True:
        if tab.pivots > max_pivots:
            raise ShadowVertexError("pivot cap reached")
        # λ_i turns negative at ψ_i = atan2(Λ₀, -Λ₁) (= its phase + π/2); Δ_i = ψ_i - θ
        # lies in [0, π] while λ_i >= 0; just below 2π is a rounded zero: wrapped to ~0.
        np.arctan2(L0, nL1, out=delta)
        delta -= theta - _WRAP
        np.remainder(delta, _TWO_PI, out=delta)
        delta -= _WRAP
        np.hypot(L0, nL1, out=rho)
        delta[rho <= _TOL_RHO] = np.inf  # identically zero duals
        if tab.since == 0:
            # λ_i(θ) < 0 beyond rounding (the angle alone is not enough: a dual of
            # small ρ that is a rounded zero can have any angle).
            past = np.isfinite(delta) & (delta > np.pi + 1e-6)
            if past.any():
                lam = L0[past] * np.cos(theta) - nL1[past] * np.sin(theta)
                if lam.min() < -_TOL_DUAL:
                    raise ShadowVertexError("lost dual feasibility")
        p = int(delta.argmin())
        dmin = delta[p]
        if dmin == np.inf:  # the objective vanishes on P: its image is a point
            records.append(P.copy())
            break
        if dmin <= _TOL_ANG:  # degenerate pivot at θ: Bland's rule on P at θ + ε
            ties = (delta <= _TOL_ANG).nonzero()[0]
            if len(ties) > 1:
                p = int(ties[B[ties].argmin()])
        else:
            records.append(P.copy())  # optimal on [θ, θ + Δ]: a polygon vertex
            if bases is not None:
                bases.append(B.copy())
            if theta + dmin >= end:
                break
            theta += dmin
        col = W[p, :m]  # slack change per unit step along the edge
        r.fill(-np.inf)
        np.less(col, -_TOL_PIV, out=below)
        np.divide(s, col, out=r, where=below)  # -(step to the row), <= 0
        q = int(r.argmax())
        rmax = r[q]
        if rmax == -np.inf:
            raise ShadowVertexError("unbounded edge")
        # Bland's rule (first index) among the ties whose pivot is not tiny next to the
        # largest tied one (a tiny pivot is rounding noise of an edge inside a face).
        ct = np.where(r >= rmax - 1e-12 * (1.0 - rmax), col, 0.0)
        q = int((ct <= _REL_PIV * ct.min()).argmax())
        tab.pivot(p, q, max(-rmax, 0.0))
    tab.refactor()  # checks the last vertex: feasible and not drifted
    pts = np.array(records)
    pts[:, 0] = -pts[:, 0]
    return pts


def _ccw_clean(pts: np.ndarray, tol: float) -> np.ndarray:
    """Vertices of the CCW vertex walk ``pts`` without repeats and collinear points.

    Raises:
        ShadowVertexError: when the walk turns clockwise (it cannot, exactly).
    """
    if len(pts) > 1 and np.abs(pts[-1] - pts[0]).max() <= _TOL_CLOSE * (1.0 + np.abs(pts).max()):
        pts = pts[:-1]  # the walk ends on its first vertex again (up to rounding)
    d = pts - pts[np.arange(-1, len(pts) - 1)]
    keep = np.hypot(d[:, 0], d[:, 1]) > tol
    if keep.sum() <= 1:
        return pts[:1].copy()
    h = pts[keep]
    while len(h) >= 3:
        i = np.arange(len(h))
        a = h[i - 1]
        ab = h[(i + 1) % len(h)] - a
        ap = h - a
        nab = np.hypot(ab[:, 0], ab[:, 1])
        # > 0: p lies right of a→b, i.e. a convex (CCW) corner; its distance to a→b
        turn = (ab[:, 1] * ap[:, 0] - ab[:, 0] * ap[:, 1]) / np.maximum(nab, 1e-300)
        if turn.min() < -1e-7:
            raise ShadowVertexError("vertex walk is not convex")
        flat = turn <= tol
        if not flat.any():
            break
        if flat.all():  # all on a line: keep the two extreme points
            t = h @ ab[int(nab.argmax())]
            return np.array([h[int(t.argmin())], h[int(t.argmax())]])
        # Drop flat vertices, never two neighbours in one pass: of two near-coincident
        # vertices each is "flat" on the other's edge, and only one may go.
        drop = np.zeros(len(h), dtype=bool)
        for i in flat.nonzero()[0]:
            if not drop[i - 1] and not (i == len(h) - 1 and drop[0]):
                drop[i] = True
        h = h[~drop]
    if len(h) == 2 and np.linalg.norm(h[1] - h[0]) <= tol:
        h = h[:1]
    return h


def _shadow(sec: Section, tol: float) -> tuple[np.ndarray, int]:
    """Polygon vertices (CCW) and the pivot count; raises ShadowVertexError."""
    try:
        R = _reduce(sec)
    except _Empty:
        return poly.empty(), 0
    verts, pivots, _ = _walk(R, tol)
    return verts, pivots


def _walk(
    R: _Reduced, tol: float, bases: list[np.ndarray] | None = None
) -> tuple[np.ndarray, int, np.ndarray | None]:
    """Phase 1 and the rotation on a reduced problem: (vertices CCW, pivots, raw walk).

    The raw walk is the recorded vertex images ``M x`` (without m0), one per entry
    of ``bases`` (filled when given), or None when no rotation ran.
    """
    G, h, M = R.G, R.h, R.M
    m, k = G.shape
    if k == 0:  # a single point x = 0 (no free direction left)
        if m and np.min(h) < -_TOL_FEAS:
            return poly.empty(), 0, None
        return R.m0[None, :].copy(), 0, None
    a0 = np.array([np.cos(_THETA0), np.sin(_THETA0)])
    tab = _Tableau(G, h, M, _initial_basis(R, a0))
    try:
        _phase1(tab, a0, max_iter=20 * (m + k))
    except _Empty:
        return poly.empty(), tab.pivots, None
    raw = _rotate(tab, _THETA0, max_pivots=tab.pivots + 40 * m + 200, bases=bases)
    return _ccw_clean(R.m0 + raw, tol), tab.pivots, raw


def project_fast(sec: Section, tol: float = DEFAULT_TOL) -> FastProjectedPolygon:
    """Exact horizontal section by the shadow-vertex simplex (same contract as ``project``).

    Raises:
        ShadowVertexError: on an internal numerical inconsistency (rare; see
            :func:`project_auto`).
    """
    verts, pivots = _shadow(sec, float(tol))
    return shadow_polygon(verts, pivots, sec)


def shadow_polygon(verts: np.ndarray, pivots: int, sec: Section) -> FastProjectedPolygon:
    """The polygon of a finished shadow-vertex walk, flagged unbounded where it reaches the
    clip box. Raises ShadowVertexError on a non-finite vertex."""
    if not np.all(np.isfinite(verts)):
        raise ShadowVertexError("non-finite vertex")
    return FastProjectedPolygon(
        vertices=verts, unbounded=sec.unbounded(verts), lp_count=0, method="shadow", pivots=pivots
    )


def project_auto(sec: Section, tol: float = DEFAULT_TOL) -> FastProjectedPolygon:
    """:func:`project_fast`, or the fallback chain when it fails numerically.

    Only the named numeric failures (:data:`NUMERIC_FAILURES`) fall back; any other
    exception is a programming error and propagates. The chain
    (:func:`~ecmp_viz.geometry.fallback.project_fallback`) tries the reference
    expansion, a re-scaled one with another HiGHS simplex, then Clarabel; if all
    fail, the result is flagged ``unknown`` (``method == "unknown"``), never empty.
    The result's ``method`` / ``fallback_reason`` say which one answered and why;
    each fallback is logged at DEBUG level on ``ecmp_viz.geometry``.
    """
    try:
        return project_fast(sec, tol=tol)
    except NUMERIC_FAILURES as exc:
        reason = f"{type(exc).__name__}: {exc}"
    return fallback_polygon(sec, tol, reason)


def fallback_polygon(sec: Section, tol: float, reason: str) -> FastProjectedPolygon:
    """The fallback chain's answer after the walk failed for ``reason`` (logged at DEBUG)."""
    _log.debug("shadow-vertex walk failed (%s); falling back", reason)
    r, method, failures = project_fallback(sec, tol=tol)
    why = "; ".join([reason, *failures])
    if r is None:
        r = unknown_polygon()
    return FastProjectedPolygon(
        vertices=r.vertices,
        unbounded=r.unbounded,
        lp_count=r.lp_count,
        unknown=r.unknown,
        method=method,
        pivots=0,
        fallback_reason=why,
    )
