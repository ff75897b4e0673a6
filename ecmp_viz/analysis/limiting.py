"""The limiting constraint of a frame: ONE definition for summary, report, mcap and viewer.

DESIGN.md contract 3: the limiting constraint is the constraint family and
the contact whose rows are active at the point q of the feasible set F (all
constraints, eqs. 2-9 with the e_z/τ_c equalities 58-59) nearest the probe p
(e_nom of eq. 63 when a controller is logged, else the DCM ξ).

- p outside F: q is the nearest point, and the nearest-point QP
  min ½‖e0 + E w − p‖² s.t. A w <= b, C w = d has the same KKT multipliers (up
  to the factor ‖p − q‖) as the support LP h = max n·(E w) with n = (p − q)/‖p − q‖.
- p inside F: the nearest point of F is p itself and nothing is active; the
  constraint that limits is the one at the nearest *boundary* point, whose
  outward normal n is the nearest edge's (the support LP's optimal face is then
  the whole edge).

Among the active rows, grouped by (family, contact), each group G is weighed by
the support's **gain** g_G = h_G(ε) − h(0) when only G is relaxed by the same
*relative* amount ε = RELAX_EPS as the contact-state margins
(:mod:`ecmp_viz.analysis.contact_state`), the relaxation written homogeneously so
that it does not depend on a point of the optimal face: the rows a_i·w <= 0 of the
cop (eq. 4), friction (eq. 3) and torsion (eqs. 6-9) families of contact c become
(a_i − ε ext_i e_c)·w <= 0, with e_c·w = f_z,c the contact's normal force and ext_i
its half-extent | μ~ | μ~(p_x + p_y) (the CoP box grows by ε half-extents, μ~ by
ε μ~, the torsion bound by ε μ~(p_x + p_y) f_z,c); unilaterality (eq. 2) and a point
contact's own limits by ε m g on the right-hand side. F only grows with ε (f_z,c >=
f_min >= 0), so g_G >= 0 and is monotone in ε. The gains are LP *optimal values*:
they and the label are the same whatever solver or path finds them (the optimal
point is not: in double stance the load split is usually free, and the interior
point's analytic centre, which the weights y_i s_i of the previous definition read
f_z,c from, moved with presolve by up to 100 N).

ε is finite on purpose. A group with a zero dual in *some* optimal dual solution
cannot gain for any ε (F without G's rows already has the value h(0)), and as ε → 0
g_G/ε tends to max_{X*} f_z,c · min_{Y*} Σ_G y_i ext_i (X*, Y* the primal and dual
optimal faces), but on the degenerate faces of real frames that limit is reached
only for ε <= 1e-6…1e-7 (the value is not piecewise linear in ε under a change of
the matrix; below HiGHS' tolerances) and jumps when a row's slack crosses zero; at
ε = 1e-3 the secant gains differ from it by up to ×4, and from ε to ε/2 only 65 %
of them halve within 1 % (4681 of 7192 gains, 8 demo logs and 8 Talos rollouts at
100 Hz). The label mostly does not care: at ε/2 it is the same in 3523 of 3561
calls (on the two logs the tests hold it on, the family never changes, the contact
only at near-ties of the two feet on the same edge: tests/test_limiting_gains.py;
benchmarks/limiting_warmstart.py for the rest).

The limiting (family, contact) is the constraint-family group of largest gain
(gains below GAIN_MIN_M or GAIN_REL of the largest do not count); unilaterality /
point limits only when no family group gains. Gains within TIE_REL of the largest
are tied, and a tie goes to the first in PRIORITY order, then in the frame's contact
order (symmetric double stance: the first foot). Where no group gains alone (rows
of several groups meet, e.g. the cop and torsion rows at a foot corner: the torsion
rows of eqs. 6-9 contain the CoP diamond), each group with a nonzero dual is
weighed by its loss when it alone is kept unrelaxed with the others relaxed, and if
that is nothing either, the PRIORITY rule decides among them. ``active`` lists the
gaining groups with their shares of the summed gains.

Cost: h(0) and every family group's relaxation are one block-diagonal LP (the
blocks are independent, so each block's optimum is its own LP's). The last optimal
basis of an LP of that shape is tried first, exactly (a batched 12 x 12 solve per
block for the vertex and its multipliers, then the feasibility checks): on
consecutive frames of a log it is almost always still optimal and no solver runs.
Otherwise HiGHS' simplex solves it (1e-10 tolerances), warm-started, and its final
basis is evaluated the same way. The per-constraint sets are not used: in
multi-contact they are unbounded and say nothing about the combination.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import highspy
import numpy as np

from ecmp_viz.analysis.capture import margin_in_polygon, nearest_on_boundary
from ecmp_viz.errors import SolverError
from ecmp_viz.geometry.contacts import SurfaceContact
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.projection import new_simplex_highs
from ecmp_viz.geometry.sets import project_polyhedron
from ecmp_viz.geometry.wrench import WrenchPolyhedron, build_wrench_polyhedron
from ecmp_viz.spatial import GRAVITY_MPS2

#: Dual weights below this fraction of the largest are not "active".
ACTIVE_REL = 1e-3


@dataclass(frozen=True)
class Limiting:
    """The limiting constraint of one frame for one probe.

    Attributes:
        constraint: "cop" | "friction" | "torsion_upper" | "torsion_lower" (or, when no
            family row is active, "unilateral" | "point_limits"); None without a set.
        contact: the contact whose rows these are.
        margin_m: signed distance of the probe to F [m], positive = inside.
        nearest_xy: q, the point of F's boundary nearest the probe [m], (2,).
        active: every active (constraint, contact, weight share), largest first.
    """

    constraint: str | None = None
    contact: str | None = None
    margin_m: float | None = None
    nearest_xy: np.ndarray | None = None
    active: tuple[tuple[str, str, float], ...] = ()

    def to_json(self) -> dict[str, object]:
        return {"constraint": self.constraint, "contact": self.contact, "margin_m": self.margin_m}

    @property
    def label(self) -> str:
        """ "cop of left_sole", or "—"."""
        if self.constraint is None:
            return "—"
        return f"{self.constraint} of {self.contact}"


def _nearest_and_normal(polygon: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """Nearest boundary point q of a CCW polygon to p and the outward direction there."""
    d, i, t, inside = nearest_on_boundary(polygon, p)
    k = len(polygon)
    a, b = polygon[i], polygon[(i + 1) % k]
    ab = b - a
    den = float(ab @ ab)
    q = a + t * ab
    edge_n = None if den == 0.0 or k < 3 else np.array([ab[1], -ab[0]]) / np.sqrt(den)
    interior = 1e-9 < t < 1.0 - 1e-9
    if not inside and d > 1e-12 and not (interior and edge_n is not None):
        return q, (p - q) / d  # at a vertex: a direction of its normal cone
    return q, edge_n  # on an edge: its outward normal (the whole edge is the support)


class SupportLP:
    """max n·(E w) s.t. A w <= b, C w = d: its rows normalised for the solver.

    w = scale · u, row i divided by ‖row_i‖ (duals map back as y_i = y'_i / ‖row_i‖).
    :func:`block_values` solves it with its relaxations; :meth:`solve` and
    :meth:`relaxed` solve it alone on HiGHS (the model is passed on first use,
    warm-started from the basis the instance last held when the size matches).
    """

    def __init__(self, P: WrenchPolyhedron, n: np.ndarray, highs: Any = None) -> None:
        E = P.E
        nE = float(np.abs(E).max()) if E.size else 1.0
        self.scale = 1.0 / nE if nE > 0 else 1.0  # w = scale · u
        A = P.A * self.scale
        nu = np.linalg.norm(A, axis=1)
        nu[nu == 0] = 1.0
        self.nu = nu
        C = P.C * self.scale
        en = np.linalg.norm(C, axis=1)
        en[en == 0] = 1.0
        C, d = C / en[:, None], P.d / en
        M = np.vstack([A / nu[:, None], C])
        self._P, self._n, self._m = P, n, len(P.b)
        self._M, self._c = M, (n @ E) * self.scale
        self._rhs = np.concatenate([P.b / nu, d])
        self._inf = highspy.kHighsInf
        self._highs = highs
        self._h: Any = None  # the model is passed to HiGHS on the first solve

    def _model(self) -> Any:
        """The HiGHS instance holding this LP (passed on first use, warm-started from
        the basis the instance last held when its size matches)."""
        if self._h is not None:
            return self._h
        h: Any = self._highs if self._highs is not None else new_simplex_highs()
        M, inf, m = self._M, self._inf, self._m
        N = M.shape[1]
        basis = h.getBasis() if self._highs is not None else None
        cols, rows = np.nonzero(M.T)  # column-major non-zeros (CSC without scipy.sparse)
        # The model passed as arrays (highspy's array overload of passModel): the same
        # model as a HighsLp with these fields, without its per-field conversions.
        status = h.passModel(
            N,
            M.shape[0],
            len(rows),
            int(highspy.MatrixFormat.kColwise),
            int(highspy.ObjSense.kMaximize),
            0.0,
            self._c,
            np.full(N, -inf),
            np.full(N, inf),
            np.concatenate([np.full(m, -inf), self._rhs[m:]]),
            self._rhs,
            np.searchsorted(cols, np.arange(N + 1)).astype(np.int32),
            rows.astype(np.int32),
            M[rows, cols],
            np.zeros(N, dtype=np.int32),  # continuous columns (an empty array is misread)
        )
        if status == highspy.HighsStatus.kError:
            raise SolverError(f"HiGHS refused the support LP ({status})")
        if (
            basis is not None
            and basis.valid
            and len(basis.col_status) == N
            and len(basis.row_status) == M.shape[0]
        ):
            h.setBasis(basis)
        self._h = h
        return h

    def _run(self) -> bool:
        h = self._model()
        h.run()
        return bool(h.getModelStatus() == highspy.HighsModelStatus.kOptimal)

    def solve(self) -> tuple[float, np.ndarray, np.ndarray] | None:
        """(optimal value, w, duals of A's rows), or None when not solved."""
        if not self._run():
            return None
        sol = self._h.getSolution()
        w = np.asarray(sol.col_value, float) * self.scale
        y = np.asarray(sol.row_dual, float)[: self._m] / self.nu
        # the solver's objective, as :meth:`relaxed` returns it (gains are differences)
        return float(self._h.getInfo().objective_function_value), w, y

    def relaxed(self, groups: Iterable[_Group], eps: float) -> float | None:
        """The optimal value with every group of ``groups`` relaxed by ``eps`` (module
        doc), solved from the current basis; None when not solved (inf: unbounded).
        The model is put back as it was."""
        h = self._model()
        coef: list[tuple[int, int, float, float]] = []  # row, col, relaxed, original
        bounds: list[tuple[int, float, float]] = []
        for g in groups:
            if g.ext is None:  # right-hand side rows: b_i + ε m g
                for i in g.rows:
                    ub = float(self._rhs[i])
                    bounds.append((int(i), ub + eps * g.rhs_scale / float(self.nu[i]), ub))
                continue
            for i, ext in zip(g.rows, g.ext):  # (a_i − ε ext_i e_c)·w <= 0
                k = eps * float(ext) * self.scale / float(self.nu[i])
                for j, e in zip(g.cols, g.e):
                    a0 = float(self._M[i, j])
                    coef.append((int(i), int(j), a0 - k * float(e), a0))
        for i, j, v, _ in coef:
            h.changeCoeff(i, j, v)
        for i, v, _ in bounds:
            h.changeRowBounds(i, -self._inf, v)
        ok = self._run()
        status = h.getModelStatus()
        value = h.getInfo().objective_function_value if ok else None
        for i, j, _, v in coef:
            h.changeCoeff(i, j, v)
        for i, _, v in bounds:
            h.changeRowBounds(i, -self._inf, v)
        if status == highspy.HighsModelStatus.kUnbounded:
            return float("inf")
        return None if value is None else float(value)


def _relax_blocks(
    lp: SupportLP, blocks: list[list[_Group]], eps: float
) -> tuple[np.ndarray, np.ndarray]:
    """``lp``'s normalised rows and right-hand side once per block, (nb, R, N) and
    (nb, R), with each block's groups relaxed by ε (module doc)."""
    nb = len(blocks)
    Ms = np.tile(lp._M, (nb, 1, 1))
    rhs = np.tile(lp._rhs, (nb, 1))
    for b, groups in enumerate(blocks):
        for g in groups:
            if g.ext is None:  # right-hand side rows: b_i + ε m g
                rhs[b, g.rows] += eps * g.rhs_scale / lp.nu[g.rows]
            else:  # (a_i − ε ext_i e_c)·w <= 0
                k = eps * g.ext * lp.scale / lp.nu[g.rows]
                Ms[b, g.rows[:, None], g.cols[None, :]] -= k[:, None] * g.e[None, :]
    return Ms, rhs


#: The last optimal basis (active rows per block) of each block-LP shape: a guess for
#: the next frame's LP, which :func:`_on_bases` verifies (so any guess is safe).
_LAST_BASIS: dict[tuple[int, int, int], np.ndarray] = {}


def _on_bases(
    lp: SupportLP, Ms: np.ndarray, rhs: np.ndarray, K: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray] | None:
    """The blocks' optimal values and the first block's duals of A's rows if the basis
    whose active rows are ``K`` (nb, N) is optimal for every block (primal and dual
    feasible to BASIS_TOL), computed exactly (a batched N x N solve per block: the
    vertex and its multipliers); else None."""
    if K is None or K.shape[0] != Ms.shape[0]:
        return None
    nb, _R, N = Ms.shape
    m = lp._m
    MK = np.take_along_axis(Ms, K[:, :, None], axis=1)
    try:
        u = np.linalg.solve(MK, np.take_along_axis(rhs, K, axis=1)[:, :, None])[:, :, 0]
        lam = np.linalg.solve(MK.transpose(0, 2, 1), np.tile(lp._c, (nb, 1))[:, :, None])
    except np.linalg.LinAlgError:
        return None
    lam = lam[:, :, 0]
    ineq = K < m
    tol = BASIS_TOL * max(1.0, float(np.abs(lam).max()))
    if np.any(lam[ineq] < -tol):
        return None
    res = np.einsum("brn,bn->br", Ms, u) - rhs
    ptol = BASIS_TOL * max(1.0, float(np.abs(u).max()))
    if np.any(res[:, :m] > ptol) or np.any(np.abs(res[:, m:]) > ptol):
        return None
    y = np.zeros(m)
    y[K[0][ineq[0]]] = lam[0][ineq[0]]
    return u @ lp._c, y / lp.nu


def _active_rows(basis: Any, nb: int, R: int, N: int) -> np.ndarray | None:
    """Each block's nonbasic rows (nb, N) of a HiGHS basis of the block LP, or None
    when it is not of that form (a nonbasic column, another count)."""
    basic = int(highspy.HighsBasisStatus.kBasic)
    if not basis.valid or len(basis.row_status) != nb * R or len(basis.col_status) != nb * N:
        return None
    if any(int(x) != basic for x in basis.col_status):
        return None
    rs = np.fromiter((int(x) for x in basis.row_status), np.int64, nb * R).reshape(nb, R)
    act = rs != basic
    if np.any(act.sum(axis=1) != N):
        return None
    return np.argsort(~act, axis=1, kind="stable")[:, :N]


def block_values(
    lp: SupportLP, blocks: list[list[_Group]], eps: float, highs: Any = None
) -> tuple[np.ndarray, np.ndarray] | None:
    """The optimal values of ``lp`` with each block's groups relaxed by ε, and the
    duals of the first block's rows of A.

    All blocks are ONE block-diagonal LP (max Σ_b c·u_b: the blocks are independent,
    so each u_b is its own LP's optimum). The last optimal basis of an LP of this
    shape is tried first (:func:`_on_bases`: consecutive frames of a log almost
    always keep their optimal bases, and then no solver run is needed); else HiGHS'
    simplex solves it (warm-started from the basis ``highs`` holds when its size
    matches) and the values are those of its final basis, computed exactly when it
    passes the same check (so both paths agree to rounding). The values are LP
    optima, the same whichever basis gives them; the duals are one optimal dual.
    None when not solved; a block's value is inf when unbounded.
    """
    R, N = lp._M.shape
    m, nb = lp._m, len(blocks)
    Ms, rhs = _relax_blocks(lp, blocks, eps)
    shape = (nb, R, N)
    got = _on_bases(lp, Ms, rhs, _LAST_BASIS.get(shape))
    if got is not None:
        return got
    h: Any = highs if highs is not None else new_simplex_highs()
    basis = h.getBasis() if highs is not None else None
    cols, rows = np.nonzero(Ms.transpose(0, 2, 1).reshape(nb * N, R))
    # block b's column j is column b N + j; its rows are b R + i
    rows = rows + (cols // N) * R
    vals = Ms[cols // N, rows % R, cols % N]
    inf = highspy.kHighsInf
    lower = np.concatenate([np.full(m, -inf), lp._rhs[m:]])
    model = (
        nb * N,
        nb * R,
        len(rows),
        int(highspy.MatrixFormat.kColwise),
        int(highspy.ObjSense.kMaximize),
        0.0,
        np.tile(lp._c, nb),
        np.full(nb * N, -inf),
        np.full(nb * N, inf),
        np.tile(lower, nb),
        rhs.ravel(),
        np.searchsorted(cols, np.arange(nb * N + 1)).astype(np.int32),
        rows.astype(np.int32),
        vals,
        np.zeros(nb * N, dtype=np.int32),
    )
    status = h.passModel(*model)
    if status == highspy.HighsStatus.kError:
        raise SolverError(f"HiGHS refused the relaxation LP ({status})")
    if (
        basis is not None
        and basis.valid
        and len(basis.col_status) == nb * N
        and len(basis.row_status) == nb * R
    ):
        h.setBasis(basis)
    h.run()
    ms = h.getModelStatus()
    if ms == highspy.HighsModelStatus.kUnbounded:  # some block: each one alone then
        out = [lp.relaxed(g, eps) for g in blocks]
        if any(v is None for v in out):
            return None
        return np.array(out, float), np.zeros(m)
    solved = h if ms == highspy.HighsModelStatus.kOptimal else None
    K = None if solved is None else _active_rows(h.getBasis(), nb, R, N)
    exact = _on_bases(lp, Ms, rhs, K)
    # Not an exactly optimal basis (an interior point's crossover), or no answer at
    # 1e-10 tolerances (measured: 1 frame of 400): the simplex again, at 1e-10 from
    # that basis, then at HiGHS' default tolerances.
    for tight in (True, False):
        if exact is not None:
            break
        fin: Any = new_simplex_highs()
        if not tight:
            fin.setOptionValue("primal_feasibility_tolerance", 1e-7)
            fin.setOptionValue("dual_feasibility_tolerance", 1e-7)
        fin.passModel(*model)
        if solved is not None:
            fin.setBasis(solved.getBasis())
        fin.run()
        if fin.getModelStatus() == highspy.HighsModelStatus.kOptimal:
            solved = fin
            K = _active_rows(fin.getBasis(), nb, R, N)
            exact = _on_bases(lp, Ms, rhs, K)
    if exact is not None and K is not None:
        _LAST_BASIS[shape] = K
        return exact
    if solved is None:
        return None
    sol = solved.getSolution()
    u = np.asarray(sol.col_value, float).reshape(nb, N)
    y = np.asarray(sol.row_dual, float)[:m] / lp.nu
    return u @ lp._c, y


@dataclass(frozen=True)
class _Group:
    """The rows of one (family, contact) group and how they relax (module doc).

    ext: per row, ext_i (cop | friction | torsion rows), or None for the right-hand-side
    rows (unilaterality, a point contact's limits: b_i + ε rhs_scale). cols, e: the
    contact's force columns and e_c there (f_z,c = e_c · w).
    """

    key: tuple[str, str]
    rows: np.ndarray
    ext: np.ndarray | None
    cols: np.ndarray
    e: np.ndarray
    rhs_scale: float


@lru_cache(maxsize=256)
def _surface_extents(
    cop_box: tuple[float, float, float, float],
    mu_tilde: float,
    tors: float,
    labels: tuple[str, ...],
) -> np.ndarray:
    """Per row of a surface contact: its half-extent | μ~ | μ~(p_x + p_y) (0 for the
    "always" rows). The cop rows come as x_max, x_min, y_max, y_min (constraints.py).
    Read-only (cached: a log repeats the same soles)."""
    x0, x1, y0, y1 = cop_box
    ext = np.zeros(len(labels))
    n_cop = 0
    for j, lab in enumerate(labels):
        if lab == "cop":
            ext[j] = (x1 - x0) / 2.0 if n_cop < 2 else (y1 - y0) / 2.0
            n_cop += 1
        elif lab == "friction":
            ext[j] = mu_tilde
        elif lab != "always":
            ext[j] = tors
    ext.flags.writeable = False
    return ext


@lru_cache(maxsize=256)
def _surface_layout(
    cop_box: tuple[float, float, float, float],
    mu_tilde: float,
    tors: float,
    labels: tuple[str, ...],
) -> tuple[tuple[str, np.ndarray, np.ndarray | None], ...]:
    """Per group of a surface contact's rows: (kind, row offsets, ext_i or None)."""
    ext = _surface_extents(cop_box, mu_tilde, tors, labels)
    lab = np.array(labels)
    out = []
    for k in dict.fromkeys(labels):
        rows = np.flatnonzero(lab == k)
        rows.flags.writeable = False
        out.append(
            ("unilateral" if k == "always" else k, rows, None if k == "always" else ext[rows])
        )
    return tuple(out)


def _groups(frame: Frame, P: WrenchPolyhedron) -> tuple[list[_Group], np.ndarray]:
    """Every (family, contact) group of P's rows, and each row's group index."""
    weight = frame.mass * GRAVITY_MPS2
    out: list[_Group] = []
    of_row = np.full(len(P.b), -1, dtype=np.int64)
    row = 0
    for c, sl in zip(frame.contacts, P.slices):
        nrows = int(np.count_nonzero(np.any(P.A[:, sl] != 0.0, axis=1)))
        cols = np.arange(sl.start, sl.start + 3)
        if isinstance(c, SurfaceContact):
            tors = c.mu_tilde * (c.half_length_x + c.half_length_y)
            labels = P.labels[row : row + nrows]
            e = c.R_world_contact[:, 2]
            for kind, rel, ext in _surface_layout(c.cop_box, c.mu_tilde, tors, labels):
                of_row[row + rel] = len(out)
                out.append(_Group((kind, c.name), row + rel, ext, cols, e, weight))
        else:
            rows = np.arange(row, row + nrows)
            of_row[rows] = len(out)
            out.append(_Group(("point_limits", c.name), rows, None, cols, np.zeros(3), weight))
        row += nrows
    return out, of_row


#: The relative relaxation ε of each group (module doc).
RELAX_EPS = 1e-3
#: Gains below this [m] (at ε) are not gains: the simplex's accuracy on these LPs is
#: ~1e-12 m (tests/test_limiting_gains.py), a group that limits gains ≥ ~1e-7 m.
GAIN_MIN_M = 1e-10
#: A row's dual is nonzero (its group a candidate) above this fraction of the largest.
DUAL_REL = 1e-9
#: Primal and dual feasibility tolerance of a basis tried exactly (:func:`_on_bases`).
BASIS_TOL = 1e-9
#: Gains below this fraction of the largest are not gains (see :func:`_gaining`).
GAIN_REL = 1e-5
#: Gains within this fraction of the largest are a tie (decided by PRIORITY, contacts).
TIE_REL = 0.01
#: Tie order of the families (the primary family first).
PRIORITY = ("cop", "friction", "torsion_upper", "torsion_lower", "unilateral", "point_limits")
_NOT_FAMILY = ("unilateral", "point_limits")


def _gaining(gains: dict[tuple[str, str], float]) -> dict[tuple[str, str], float]:
    """The gains above GAIN_MIN_M [m] and GAIN_REL of the largest (a solver that ends
    off a vertex leaves ~1e-11 m on groups that do not gain)."""
    top = max(gains.values(), default=0.0)
    return {g: v for g, v in gains.items() if v > GAIN_MIN_M and v >= GAIN_REL * top}


def _rank(gains: dict[tuple[str, str], float], order: dict[str, int]) -> list[tuple[str, str]]:
    """Groups by gain, largest first; within TIE_REL of the one before: PRIORITY, then
    the frame's contact order."""
    if not gains:
        return []
    top = max(gains.values())
    tied = [g for g, v in gains.items() if v >= (1.0 - TIE_REL) * top]
    first = min(tied, key=lambda g: (PRIORITY.index(g[0]), order[g[1]]))
    rest = {g: v for g, v in gains.items() if g != first}
    return [first, *_rank(rest, order)]


def group_gains(
    lp: SupportLP, h0: float, groups: list[_Group], eps: float = RELAX_EPS
) -> dict[tuple[str, str], float]:
    """Per group: h_G(ε) − h(0) [m], the support's gain when only G is relaxed by ε."""
    out: dict[tuple[str, str], float] = {}
    for g in groups:
        v = lp.relaxed([g], eps)
        if v is not None:
            out[g.key] = max(v - h0, 0.0)
    return out


def limiting_constraint(
    frame: Frame,
    probe_xy: np.ndarray,
    *,
    constraints: Iterable[str] | None = None,
    polygon: np.ndarray | None = None,
    polyhedron: WrenchPolyhedron | None = None,
    highs: Any = None,
) -> Limiting:
    """The family and contact active at the point of F nearest ``probe_xy`` (module doc).

    Args:
        frame: the frame; F is its feasible set at its own (e_z, τ_c).
        probe_xy: the probe [m] (e_nom, else ξ).
        constraints: the kinds in F (None: all four).
        polygon: F if already computed (saves a projection), CCW (K, 2).
        polyhedron: ``build_wrench_polyhedron(frame, constraints)`` if already built.
        highs: a :func:`new_simplex_highs` instance to reuse, warm-started from the LP
            it solved last (None: a new one). The answer does not depend on it.

    Returns:
        a :class:`Limiting`; all None when the frame has no contact or F is empty.
    """
    if not frame.contacts:
        return Limiting()
    P = build_wrench_polyhedron(frame, constraints) if polyhedron is None else polyhedron
    if polygon is None:
        polygon = project_polyhedron(frame, P).vertices
    if len(polygon) == 0:
        return Limiting()
    p = np.asarray(probe_xy, float)[:2]
    margin = margin_in_polygon(polygon, p)
    assert margin is not None  # polygon is not empty
    q, n = _nearest_and_normal(polygon, p)
    if n is None:
        return Limiting(margin_m=margin, nearest_xy=q)
    lp = SupportLP(P, n, highs)
    groups, of_row = _groups(frame, P)
    fams = [g for g in groups if g.key[0] not in _NOT_FAMILY]
    sol = block_values(lp, [[]] + [[g] for g in fams], RELAX_EPS, highs)
    if sol is None:
        return Limiting(margin_m=margin, nearest_xy=q)
    values, y = sol
    h0 = float(values[0])
    gains = _gaining({g.key: float(v) - h0 for g, v in zip(fams, values[1:])})
    y = np.abs(y)
    live = sorted({int(of_row[i]) for i in np.flatnonzero(y > DUAL_REL * float(y.max()))})
    cands = [groups[k] for k in live] if np.any(y > 0) else []
    if not gains:  # unilaterality / point limits, only when no family group gains
        rest = [g for g in cands if g.key[0] in _NOT_FAMILY]
        got = block_values(lp, [[g] for g in rest], RELAX_EPS, highs) if rest else None
        if got is not None:
            gains = _gaining({g.key: float(v) - h0 for g, v in zip(rest, got[0])})
    if not gains and len(cands) > 1:  # limiting only jointly: each one's loss when kept
        blocks = [cands] + [[o for o in cands if o is not g] for g in cands]
        got = block_values(lp, blocks, RELAX_EPS, highs)
        if got is not None and got[0][0] - h0 > GAIN_MIN_M:
            h_all = float(got[0][0])
            gains = _gaining({g.key: h_all - float(v) for g, v in zip(cands, got[0][1:])})
    if not cands and not gains:
        return Limiting(margin_m=margin, nearest_xy=q)
    order = {c.name: i for i, c in enumerate(frame.contacts)}
    ranked = _rank(gains, order)
    total = sum(gains.values())
    if math.isinf(total):  # a relaxation that opens the set: those groups share it
        gains = {g: float(math.isinf(v)) for g, v in gains.items()}
        total = sum(gains.values())
    active = tuple((k, c, gains[(k, c)] / total) for k, c in ranked)
    family = [g for g in ranked if g[0] not in _NOT_FAMILY]
    if family or ranked:
        top = (family or ranked)[0]
    else:  # nothing moves the support (not even jointly): the primary family first
        keys = [g.key for g in cands]
        fam = [g for g in keys if g[0] not in _NOT_FAMILY] or keys
        top = min(fam, key=lambda g: (PRIORITY.index(g[0]), order[g[1]]))
    return Limiting(constraint=top[0], contact=top[1], margin_m=margin, nearest_xy=q, active=active)
