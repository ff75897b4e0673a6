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
the support's **gain** when only G is relaxed by the same *relative* amount ε as
the contact-state margins (:mod:`ecmp_viz.analysis.contact_state`):
g_G = (h_G(ε) − h(0))/ε, with the relaxation written homogeneously, so that it
does not depend on a point of the optimal face: the rows a_i·w <= 0 of the cop
(eq. 4), friction (eq. 3) and torsion (eqs. 6-9) families of contact c become
(a_i − ε ext_i e_c)·w <= 0, e_c·w = f_z,c the contact's normal force and ext_i
its half-extent | μ~ | μ~(p_x + p_y) (the CoP box grows by ε half-extents, μ~
by ε μ~, the torsion bound by ε μ~(p_x + p_y) f_z,c); unilaterality (eq. 2) and
a point contact's own limits by ε m g on the right-hand side. The gains are LP
*optimal values*, so they and the label are the same whatever solver or path
finds them (the optimal point is not: in double stance the load split is
usually free). As ε → 0, g_G → max_{w ∈ X*} f_z,c(w) · min_{y ∈ Y*} Σ_G y_i ext_i
(the directional derivative of an LP's value under a change of its matrix, X*
and Y* the primal and dual optimal faces), so only a group with a nonzero dual
in *every* optimal dual solution gains: one simplex solve gives h(0) and the
candidates (its dual's nonzero groups), each candidate one warm-started
re-solve. ε = RELAX_EPS keeps h_G(ε) on its first linear-like piece (the
gains at ε and ε/2 agree to 1 % on real frames: tests/test_limiting_gains.py).

The limiting (family, contact) is the constraint-family group of largest gain;
unilaterality / point limits only when no family group gains. Groups within
TIE_REL of the largest are tied, and a tie goes to the first in PRIORITY order,
then in the frame's contact order (symmetric double stance: the first foot).
Where no group gains alone (rows of several groups meet, e.g. the cop and torsion
rows at a foot corner: the torsion rows of eqs. 6-9 contain the CoP diamond),
each candidate is weighed by its loss when it alone is left unrelaxed with all
the others relaxed, and if that is nothing either, the PRIORITY rule decides.
``active`` lists the gaining groups with their shares of the summed gains. The
per-constraint sets are not used: in multi-contact they are unbounded and say
nothing about the combination.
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
    """max n·(E w) s.t. A w <= b, C w = d, and its relaxations, on one HiGHS instance.

    Rows are normalised for the solver and the duals mapped back to the original
    rows (y_i = y'_i / ‖row_i‖); w = scale · u. The model is built once; when the
    instance last held a model of the same size, the solve starts from that basis
    (the previous frame's: consecutive frames of a log share their optimal basis
    almost always). :meth:`relaxed` changes some rows, solves from the current
    basis and puts the rows back.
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
        inf = highspy.kHighsInf
        h: Any = highs if highs is not None else new_simplex_highs()
        N = E.shape[1]
        m = len(P.b)
        basis = h.getBasis() if highs is not None else None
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
            (n @ E) * self.scale,
            np.full(N, -inf),
            np.full(N, inf),
            np.concatenate([np.full(m, -inf), d]),
            np.concatenate([P.b / nu, d]),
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
        self._h, self._P, self._n, self._m = h, P, n, m
        self._A = A  # scaled rows (before the row normalisation)
        self._M, self._c = M, (n @ E) * self.scale
        self._rhs = np.concatenate([P.b / nu, d])
        self._inf = inf

    def _run(self) -> bool:
        self._h.run()
        return bool(self._h.getModelStatus() == highspy.HighsModelStatus.kOptimal)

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
        h = self._h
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
#: Gains within this fraction of the largest are a tie (decided by PRIORITY, contacts).
TIE_REL = 0.01
#: Tie order of the families (the primary family first).
PRIORITY = ("cop", "friction", "torsion_upper", "torsion_lower", "unilateral", "point_limits")
_NOT_FAMILY = ("unilateral", "point_limits")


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
    sol = lp.solve()
    if sol is None:
        return Limiting(margin_m=margin, nearest_xy=q)
    h0, _w, y = sol
    y = np.abs(y)
    if not np.any(y > 0):
        return Limiting(margin_m=margin, nearest_xy=q)
    groups, of_row = _groups(frame, P)
    live = sorted({int(of_row[i]) for i in np.flatnonzero(y > DUAL_REL * float(y.max()))})
    cands = [groups[k] for k in live]
    fams = [g for g in cands if g.key[0] not in _NOT_FAMILY]
    gains = {g: v for g, v in group_gains(lp, h0, fams).items() if v > GAIN_MIN_M}
    if not gains:  # unilaterality / point limits, only when no family group gains
        rest = [g for g in cands if g.key[0] in _NOT_FAMILY]
        gains = {g: v for g, v in group_gains(lp, h0, rest).items() if v > GAIN_MIN_M}
    if not gains and len(cands) > 1:  # limiting only jointly: each one's loss when kept
        h_all = lp.relaxed(cands, RELAX_EPS)
        if h_all is not None and h_all - h0 > GAIN_MIN_M:
            for g in cands:
                v = lp.relaxed([o for o in cands if o is not g], RELAX_EPS)
                if v is not None and h_all - v > GAIN_MIN_M:
                    gains[g.key] = h_all - v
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
