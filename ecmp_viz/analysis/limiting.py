"""The limiting constraint of a frame: ONE definition for summary, report, mcap and viewer.

DESIGN.md contract 3: the limiting constraint is the constraint family and
the contact whose rows are active at the point q of the feasible set F (all
constraints, eqs. 2-9 with the e_z/τ_c equalities 58-59) nearest the probe p
(e_nom of eq. 63 when a controller is logged, else the DCM ξ).

- p outside F: q is the nearest point, and the nearest-point QP
  min ½‖e0 + E w − p‖² s.t. A w <= b, C w = d has the same KKT multipliers (up
  to the factor ‖p − q‖) as the support LP max n·(E w) with n = (p − q)/‖p − q‖.
- p inside F: the nearest point of F is p itself and nothing is active; the
  constraint that limits is the one at the nearest *boundary* point, whose
  outward normal n is the nearest edge's.

So one LP in direction n, solved with HiGHS, gives the dual multipliers y_i
of the rows. Rows are compared by the support's sensitivity to relaxing them
by the same *relative* amount ε as the contact-state margins
(:mod:`ecmp_viz.analysis.contact_state`): row i of family F of contact c is
relaxed to a_i·w <= ε s_i with s_i = (half-extent | μ~ | μ~(p_x + p_y)) · f_z,c
for (cop | friction | torsion), and to n·f >= f_min − ε m g for unilaterality;
the weight is y_i s_i. The limiting (family, contact) is the one of largest
summed weight among the constraint families (when the two heaviest families are
within a factor CLOSE_SHARE, e.g. at a degenerate vertex, the family whose
relaxation alone moves the support the most, by one LP each); only when no
family row is active is it "unilateral" (a surface contact at f_min) or "point_limits" (a
point contact's own force limits). The per-constraint sets are not used: in
multi-contact they are unbounded and say nothing about the combination.
"""

from __future__ import annotations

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
from ecmp_viz.geometry.projection import new_ipm_highs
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
    """max n·(E w) s.t. A w <= b, C w = d with HiGHS' interior point (no crossover).

    The interior-point solution lies in the relative interior of the optimal faces
    (strict complementarity), so every row that limits the support along a whole
    edge carries a dual, not just the ones of one vertex. Rows are normalised for the
    solver and the duals mapped back to the original rows (y_i = y'_i / ‖row_i‖).
    The model is built once; :meth:`solve` may change the right-hand side b.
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
        h: Any = highs if highs is not None else new_ipm_highs()
        N = E.shape[1]
        m = len(P.b)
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
        self._h, self._P, self._n, self._m = h, P, n, m
        self._idx = np.arange(m, dtype=np.int32)
        self._lower = np.full(m, -inf)

    def solve(self, b: np.ndarray | None = None) -> tuple[float, np.ndarray, np.ndarray] | None:
        """(optimal value, w, duals of A's rows), or None when not solved."""
        if b is not None:
            self._h.changeRowsBounds(  # type: ignore[attr-defined]  # not in highspy's stubs
                self._m, self._idx, self._lower, b / self.nu
            )
        self._h.run()
        if self._h.getModelStatus() not in (
            highspy.HighsModelStatus.kOptimal,
            highspy.HighsModelStatus.kUnknown,  # IPM without crossover may not certify
        ):
            return None
        sol = self._h.getSolution()
        w = np.asarray(sol.col_value, float) * self.scale
        y = np.asarray(sol.row_dual, float)[: self._m] / self.nu
        return float(self._n @ (self._P.E @ w)), w, y


@lru_cache(maxsize=256)
def _surface_extents(
    cop_box: tuple[float, float, float, float],
    mu_tilde: float,
    tors: float,
    labels: tuple[str, ...],
) -> tuple[np.ndarray, np.ndarray]:
    """Per row of a surface contact: its half-extent | μ~ | μ~(p_x + p_y) (0 for the
    "always" rows), and which rows are "always". The cop rows come as x_max, x_min,
    y_max, y_min (constraints.py). Read-only (cached: a log repeats the same soles)."""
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
    always = np.array([lab == "always" for lab in labels], dtype=bool)
    ext.flags.writeable = False
    always.flags.writeable = False
    return ext, always


def _row_scales(frame: Frame, P: WrenchPolyhedron, w: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """Per row of P.A: the relative-relaxation scale s_i and the contact index.

    s_i = (half-extent | μ~ | μ~(p_x + p_y)) · f_z,c for the homogeneous family rows
    (f_z,c the contact's normal force in ``w``, the interior-point solution: the
    analytic centre of the optimal face, so a load split that the optimum leaves
    free is shared), m g for unilaterality and point limits.
    """
    weight = frame.mass * GRAVITY_MPS2
    scales = np.zeros(len(P.b))
    owner: list[int] = []
    row = 0
    for ci, (c, sl) in enumerate(zip(frame.contacts, P.slices)):
        nrows = int(np.count_nonzero(np.any(P.A[:, sl] != 0.0, axis=1)))
        fz = max(float(c.R_world_contact[:, 2] @ w[sl][:3]), 0.0)
        if isinstance(c, SurfaceContact):
            tors = c.mu_tilde * (c.half_length_x + c.half_length_y)
            ext, always = _surface_extents(c.cop_box, c.mu_tilde, tors, P.labels[row : row + nrows])
            sc = ext * fz
            sc[always] = weight
            scales[row : row + nrows] = sc
        else:
            scales[row : row + nrows] = weight
        owner.extend([ci] * nrows)
        row += nrows
    return scales, owner


#: Groups carrying at least this share of the largest weight are compared.
MAJOR_SHARE = 0.1
#: The dual weights decide unless the two heaviest families are within this factor;
#: then each one's relaxation (one LP each) does.
CLOSE_SHARE = 0.5
#: Where families limit only jointly (their rows meet at a foot corner: the torsion
#: rows of eqs. 6-9 contain the CoP diamond |p_x| + |p_y| <= p_x^max + p_y^max that
#: touches the rectangle at its corners), the first of this order is reported.
PRIORITY = ("cop", "friction", "torsion_upper", "torsion_lower", "unilateral", "point_limits")
#: Relative relaxation used to measure each active group's sensitivity.
RELAX_EPS = 1e-3
#: A relaxed group "gains" when the support moves by more than this [m] (IPM accuracy).
GAIN_MIN_M = 1e-7


def _group_of(frame: Frame, P: WrenchPolyhedron, owner: list[int], i: int) -> tuple[str, str]:
    c = frame.contacts[owner[i]]
    lab = P.labels[i]
    if lab == "always":
        lab = "unilateral" if isinstance(c, SurfaceContact) else "point_limits"
    return lab, c.name


def _sensitivities(
    frame: Frame,
    P: WrenchPolyhedron,
    lp: SupportLP,
    h0: float,
    scales: np.ndarray,
    owner: list[int],
    groups: dict[tuple[str, str], float],
) -> dict[tuple[str, str], float]:
    """Per active group: (h(b + ε s_G) − h(b))/ε, the support's gain when only that group
    is relaxed by the relative amount ε (one LP each). Empty when none gains."""
    out: dict[tuple[str, str], float] = {}
    rows = [_group_of(frame, P, owner, i) for i in range(len(P.b))]
    for g in groups:
        mask = np.array([r == g for r in rows])
        sol = lp.solve(P.b + RELAX_EPS * scales * mask)
        if sol is not None and sol[0] - h0 > GAIN_MIN_M:
            out[g] = (sol[0] - h0) / RELAX_EPS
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
        highs: a :func:`new_ipm_highs` instance to reuse (None: a new one).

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
    h0, w, y = sol
    y = np.abs(y)
    scales, owner = _row_scales(frame, P, w)
    weight = y * scales
    if not np.any(weight > 0):
        return Limiting(margin_m=margin, nearest_xy=q)
    tol = ACTIVE_REL * float(weight.max())
    sums: dict[tuple[str, str], float] = {}
    for i in np.flatnonzero(weight > tol):
        g = _group_of(frame, P, owner, int(i))
        sums[g] = sums.get(g, 0.0) + float(weight[i])
    big = {g: v for g, v in sums.items() if v >= MAJOR_SHARE * max(sums.values())}
    pick = big
    fams = {g[0] for g in big}
    fam_w = sorted((sum(v for g, v in big.items() if g[0] == f) for f in fams), reverse=True)
    if len(fams) > 1 and fam_w[1] >= CLOSE_SHARE * fam_w[0]:  # close: measure each family
        # one group per family (its largest) suffices; the two heaviest families are compared
        best: dict[str, tuple[str, str]] = {}
        for g, _v in sorted(big.items(), key=lambda kv: -kv[1]):
            if len(best) < 2 or g[0] in best:
                best.setdefault(g[0], g)
        gains = _sensitivities(frame, P, lp, h0, scales, owner, {g: big[g] for g in best.values()})
        real = {g: v for g, v in gains.items() if g[0] not in ("unilateral", "point_limits")}
        if real or gains:
            fam = max(real or gains, key=lambda g: (real or gains)[g])[0]
        else:  # jointly limiting only (a foot corner): the primary family first
            fam = min(fams, key=PRIORITY.index)
        pick = {g: v for g, v in big.items() if g[0] == fam} or big
    order = {c.name: i for i, c in enumerate(frame.contacts)}

    def ranked(d: dict[tuple[str, str], float]) -> list[tuple[tuple[str, str], float]]:
        # largest first; within 1 % (symmetric double stance) the frame's contact order
        vmax = max(d.values())
        return sorted(
            d.items(),
            key=lambda kv: (-round(kv[1] / vmax, 2), PRIORITY.index(kv[0][0]), order[kv[0][1]]),
        )

    total = sum(sums.values())
    active = tuple((k, c, v / total) for (k, c), v in ranked(sums))
    cands = [g for g, _v in ranked(pick)]
    family = [g for g in cands if g[0] not in ("unilateral", "point_limits")]
    if not family and pick is big:
        family = [g for g, _v in ranked(sums) if g[0] not in ("unilateral", "point_limits")]
    top = family[0] if family else cands[0]
    return Limiting(constraint=top[0], contact=top[1], margin_m=margin, nearest_xy=q, active=active)
