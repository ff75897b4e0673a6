"""An independent LP of the horizontal eCMP set, written from the paper (eqs. 2-9, 58-59).

Not built from ``ecmp_viz.geometry.wrench`` or ``constraints``: the variables
are the raw *local* contact wrenches (surface: f_l, τ_l in the contact frame;
point: f_l in [t1, t2, n]), the rows are written here from the paper's
equations, and the world wrench is R·(f_l, τ_l). Forces are in units of m/b²
(so eCMP offsets come out in metres) and torques in units of m/b² · 1 m.

    e_xy = x_xy − Σ u_xy                   (eq. 58, u = (b²/m) f)
    Σ u_z = x_z − e_z                      (eq. 58, z row)
    Σ (u_i × (x − x_i) + t_i) = (b²/m) τ_c (eq. 59)

Solved with scipy's ``linprog`` (HiGHS), tolerances 1e-10.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

_OPTS = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}
#: Tried in turn when HiGHS returns no status (ill-conditioned raw frames).
_RETRIES = (
    ("highs", {}),
    ("highs-ds", {"presolve": False}),
    ("highs-ipm", {}),
    ("highs-ds", {"primal_feasibility_tolerance": 1e-9, "dual_feasibility_tolerance": 1e-9}),
)


def _linprog(c, **kw):
    for method, extra in _RETRIES:
        res = linprog(c, method=method, options={**_OPTS, **extra}, **kw)
        if res.status in (0, 2):
            return res
    return res


def _skew(r):
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


class IndependentSetLP:
    """{e_xy} of a frame under ``kinds`` (+ unilaterality and the point limits), ∩ box."""

    def __init__(self, frame, kinds, box: float = 10.0) -> None:
        k = frame.b**2 / frame.mass
        dims = [6 if c.kind == "surface" else 3 for c in frame.contacts]
        n = sum(dims)
        A_ub: list[np.ndarray] = []
        b_ub: list[float] = []
        Sf = np.zeros((3, n))  # Σ u (world)
        St = np.zeros((3, n))  # Σ (u × (x − x_i) + t_i) (world)
        j = 0
        for c, dim in zip(frame.contacts, dims):
            R = c.R_world_contact
            r = frame.com - c.position
            Sf[:, j : j + 3] += R
            St[:, j : j + 3] += -_skew(r) @ R  # u × r = −[r]× u
            if dim == 6:
                St[:, j + 3 : j + 6] += R
                loc = self._surface_rows(c, kinds, k)
            else:
                loc = self._point_rows(c, k)
            for a, bb in loc:
                row = np.zeros(n)
                row[j : j + dim] = a
                A_ub.append(row)
                b_ub.append(bb)
            j += dim
        ex = frame.com[:2]
        # box: |e − x_xy| <= box  ⇔  |Σ u_xy| <= box
        for i in range(2):
            A_ub += [Sf[i].copy(), -Sf[i].copy()]
            b_ub += [box, box]
        self.A_ub = np.array(A_ub) if A_ub else np.zeros((0, n))
        self.b_ub = np.array(b_ub)
        self.A_eq = np.vstack([Sf[2:3], St])
        self.b_eq = np.concatenate([[frame.com[2] - frame.e_z], k * frame.tau_c])
        self.Sxy = Sf[:2]
        self.x_xy = ex
        self.n = n

    @staticmethod
    def _surface_rows(c, kinds, k):
        """Rows a·(f_l, τ_l) <= b on the local wrench, from eqs. (2)-(9)."""
        mt = c.mu / np.sqrt(2.0)
        out = [(np.array([0, 0, -1.0, 0, 0, 0]), -k * c.f_min)]  # eq. 2: f_z >= f_min
        if "cop" in kinds:  # eq. 4: p = (−τ_y, τ_x)/f_z inside the CoP box
            x0, x1, y0, y1 = c.cop_box
            out += [
                (np.array([0, 0, -x1, 0, -1.0, 0]), 0.0),  # −τ_y <= x1 f_z
                (np.array([0, 0, x0, 0, 1.0, 0]), 0.0),  # −τ_y >= x0 f_z
                (np.array([0, 0, -y1, 1.0, 0, 0]), 0.0),  # τ_x <= y1 f_z
                (np.array([0, 0, y0, -1.0, 0, 0]), 0.0),  # τ_x >= y0 f_z
            ]
        if "friction" in kinds:  # eq. 3, pyramid μ~ = μ/√2
            for sx, sy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                out.append((np.array([sx, sy, -mt, 0, 0, 0], float), 0.0))
        px, py = c.half_length_x, c.half_length_y
        for kind, sign in (("torsion_upper", 1.0), ("torsion_lower", -1.0)):
            if kind not in kinds:
                continue
            for s1, s2 in ((1, 1), (1, -1), (-1, -1), (-1, 1)):  # eqs. 6-9 (local κ)
                k1 = np.array([s1 * py, s2 * px, -mt * (px + py)])
                k2 = np.array([s1 * mt, s2 * mt, 1.0])
                out.append((np.concatenate([k1, sign * k2]), 0.0))
        return out

    @staticmethod
    def _point_rows(c, k):
        out = [
            (np.array([0, 0, 1.0]), k * c.f_n_max),
            (np.array([0, 0, -1.0]), -k * c.f_n_min),
        ]
        for a in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0)):
            out.append((np.array(a, float), k * c.f_t_max))
        if c.mu is not None:
            mt = c.mu / np.sqrt(2.0)
            for sx, sy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                out.append((np.array([sx, sy, -mt], float), 0.0))
            out.append((np.array([0, 0, -1.0]), 0.0))
        return out

    def support(self, a: np.ndarray) -> float | None:
        """max a·e over the set, or None when the set is empty."""
        # a·e = a·x − a·Σu_xy: minimise a·Σu_xy.
        res = _linprog(
            a @ self.Sxy,
            A_ub=self.A_ub,
            b_ub=self.b_ub,
            A_eq=self.A_eq,
            b_eq=self.b_eq,
            bounds=[(None, None)] * self.n,
        )
        if res.status == 2:
            return None
        assert res.status == 0, res.message
        return float(a @ self.x_xy - res.fun)

    def distance_inf(self, p: np.ndarray) -> float:
        """min ‖e − p‖∞ over the set (0 when p is in it), or inf when it is empty."""
        n = self.n
        c = np.zeros(n + 1)
        c[-1] = 1.0
        # e − p = x − Σu − p; |x_i − p_i − Σu_i| <= t
        rows, rhs = [], []
        for i in range(2):
            d = self.x_xy[i] - p[i]
            rows.append(np.r_[-self.Sxy[i], -1.0])
            rhs.append(-d)
            rows.append(np.r_[self.Sxy[i], -1.0])
            rhs.append(d)
        A = np.vstack([np.hstack([self.A_ub, np.zeros((len(self.A_ub), 1))]), rows])
        b = np.concatenate([self.b_ub, rhs])
        Aeq = np.hstack([self.A_eq, np.zeros((len(self.A_eq), 1))])
        res = _linprog(
            c,
            A_ub=A,
            b_ub=b,
            A_eq=Aeq,
            b_eq=self.b_eq,
            bounds=[(None, None)] * n + [(0, None)],
        )
        if res.status == 2:
            return float("inf")
        assert res.status == 0, res.message
        return float(res.fun)


def check_polygon(lp: IndependentSetLP, verts: np.ndarray, tol: float, n_dirs: int = 12) -> None:
    """Assert that ``verts`` is the LP's set to ``tol`` [m].

    Emptiness must agree; every vertex must be in the set (∞-distance <= tol);
    the support values must agree in ``n_dirs`` directions and in every edge
    normal (so the set lies inside the polygon, up to tol).
    """
    probe = lp.support(np.array([1.0, 0.0]))
    if len(verts) == 0:
        assert probe is None, "polygon empty, independent LP feasible"
        return
    assert probe is not None, "polygon non-empty, independent LP infeasible"
    for v in verts:
        d = lp.distance_inf(v)
        assert d <= tol, f"vertex {v} lies {d:.2e} m outside the set"
    dirs = [np.array([np.cos(t), np.sin(t)]) for t in np.linspace(0, 2 * np.pi, n_dirs, False)]
    if len(verts) >= 3:
        for i in range(len(verts)):
            e = verts[(i + 1) % len(verts)] - verts[i]
            if np.linalg.norm(e) > 1e-9:
                dirs.append(np.array([e[1], -e[0]]) / np.linalg.norm(e))
    for a in dirs:
        h_lp = lp.support(a)
        assert h_lp is not None
        h_poly = float(np.max(verts @ a))
        assert abs(h_lp - h_poly) <= tol, (a, h_lp, h_poly)
