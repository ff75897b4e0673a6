"""Capture margin and limiting constraint (issue 11) against computations written here from
the paper: the contact-wrench rows of eqs. (2)-(9) on LOCAL wrench variables (f_l, τ_l) of
each sole, mapped to the world in the equalities (58)-(59) — a parametrisation other than
the code's world-aligned one — solved with scipy's linprog (support function) and a cvxpy
QP (nearest point)."""

from __future__ import annotations

import math

import cvxpy as cp
import numpy as np
import pytest
from conftest import foot, frame
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

from ecmp_viz.analysis.capture import capture_margin
from ecmp_viz.analysis.frame_analysis import FrameInput, analyze_frame
from ecmp_viz.analysis.limiting import limiting_constraint

N_DIR = 720  # support directions (every vertex of these sets is found)


def _rows(c):
    """{group: (A, b)} on one sole's local (f_l, τ_l), A x <= b (eqs. 2-9, pyramid μ~)."""
    hx, hy = c.half_length_x, c.half_length_y
    x0, x1, y0, y1 = c.cop_box
    mt = c.mu / math.sqrt(2.0)
    g = {
        "unilateral": ([[0, 0, -1, 0, 0, 0]], [-c.f_min]),
        # p_x = -τy/fz in [x0, x1], p_y = τx/fz in [y0, y1]  (eq. 4)
        "cop": (
            [
                [0, 0, -x1, 0, -1, 0],
                [0, 0, x0, 0, 1, 0],
                [0, 0, -y1, 1, 0, 0],
                [0, 0, y0, -1, 0, 0],
            ],
            [0] * 4,
        ),
        "friction": (
            [
                [1, 0, -mt, 0, 0, 0],
                [-1, 0, -mt, 0, 0, 0],
                [0, 1, -mt, 0, 0, 0],
                [0, -1, -mt, 0, 0, 0],
            ],
            [0] * 4,
        ),
    }
    up, lo = [], []
    for s1 in (1, -1):
        for s2 in (1, -1):
            k1 = [s1 * hy, s2 * hx, -mt * (hx + hy)]  # eq. (8)
            k2 = [s1 * mt, s2 * mt, 1.0]  # eq. (9)
            up.append(k1 + k2)  # eq. (6)
            lo.append(k1 + [-v for v in k2])  # eq. (7)
    g["torsion_upper"] = (up, [0] * 4)
    g["torsion_lower"] = (lo, [0] * 4)
    return {k: (np.array(a, float), np.array(b, float)) for k, (a, b) in g.items()}


def _problem(fr):
    """Stacked rows per (group, contact), equalities and the map e_xy = e0 + E x."""
    n = 6 * len(fr.contacts)
    k = fr.b**2 / fr.mass
    groups = {}
    Ceq = np.zeros((4, n))
    E = np.zeros((2, n))
    for i, c in enumerate(fr.contacts):
        sl = slice(6 * i, 6 * i + 6)
        for name, (A, b) in _rows(c).items():
            Af = np.zeros((len(b), n))
            Af[:, sl] = A
            groups[(name, c.name)] = (Af, b)
        R = c.R_world_contact
        r = fr.com - c.position
        # world f = R f_l; torque about the CoM: f × r + R τ_l (eq. 59)
        cross = np.array([[0, r[2], -r[1]], [-r[2], 0, r[0]], [r[1], -r[0], 0]])  # f × r = X f
        Ceq[0, sl][:3] = R[2]
        Ceq[1:, sl] = np.hstack([cross @ R, R])
        E[:, sl][:, :3] = -k * R[:2]
    deq = np.concatenate([[(fr.com[2] - fr.e_z) / k], fr.tau_c])
    return groups, Ceq, deq, E, fr.com[:2].copy()


def _stack(groups, relax=None, eps=0.0):
    A = np.vstack([a for a, _ in groups.values()])
    b = np.concatenate([bb + (eps if g == relax else 0.0) for g, (_, bb) in groups.items()])
    return A, b


def _support_points(fr, dirs):
    """The LP's optimal eCMP in each direction: vertices of the set (all of them, for
    sets whose vertices' normal cones are wider than the direction spacing)."""
    groups, C, d, E, e0 = _problem(fr)
    A, b = _stack(groups)
    pts, h = [], []
    for u in dirs:
        r = linprog(-(u @ E), A_ub=A, b_ub=b, A_eq=C, b_eq=d, bounds=(None, None), method="highs")
        assert r.status == 0, r.message
        pts.append(e0 + E @ r.x)
        h.append(u @ pts[-1])
    # outer polygon: consecutive support lines u_k·e = h_k intersect at its vertices
    outer = [
        np.linalg.solve(
            np.array([dirs[k], dirs[(k + 1) % len(dirs)]]), [h[k], h[(k + 1) % len(dirs)]]
        )
        for k in range(len(dirs))
    ]
    return ConvexHull(np.array(pts)), ConvexHull(np.array(outer))


def _reference_margin(hull, p):
    """Signed distance of p to a convex hull, positive inside."""
    V = hull.points[hull.vertices]  # CCW in 2-D
    dmin = np.inf
    inside = True
    for a, b in zip(V, np.roll(V, -1, axis=0)):
        ab = b - a
        t = np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0)
        dmin = min(dmin, float(np.linalg.norm(p - (a + t * ab))))
        inside &= bool(ab[0] * (p[1] - a[1]) - ab[1] * (p[0] - a[0]) >= 0.0)
    return dmin if inside else -dmin


DIRS = np.column_stack(
    [
        np.cos(np.linspace(0, 2 * np.pi, N_DIR, endpoint=False)),
        np.sin(np.linspace(0, 2 * np.pi, N_DIR, endpoint=False)),
    ]
)

CASES = {
    "single": dict(contacts=[foot("l", (0.0, 0.1, 0.0))], com=(0.01, 0.09, 0.9)),
    "double": dict(contacts=[foot("l", (0.0, 0.1, 0.0)), foot("r", (0.0, -0.1, 0.0))]),
    "tilted": dict(
        contacts=[
            foot("l", (0.02, 0.1, 0.03), (0.0, -0.21, 0.1)),
            foot("r", (0.0, -0.1, 0.0), (0.09, 0.0, -0.05)),
        ]
    ),
    "low_mu": dict(
        contacts=[foot("l", (0.0, 0.1, 0.0), mu=0.12), foot("r", (0.0, -0.1, 0.0), mu=0.12)]
    ),
}
SECTIONS = [(0.0, (0.0, 0.0, 0.0)), (-0.1, (3.0, -6.0, 2.0))]  # ankle; modulated (e_z, τ_c)


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("section", SECTIONS)
def test_capture_margin_against_a_direct_lp(case, section):
    e_z, tau = section
    fr = frame(**CASES[case])
    h = _support_points(fr.replace(e_z=e_z, tau_c=np.array(tau)), DIRS)
    rng = np.random.default_rng(3)
    pts = [np.zeros(2), fr.com[:2] + [0.02, 0.0], np.array([0.3, 0.25]), np.array([-0.12, -0.2])]
    pts += list(rng.uniform(-0.2, 0.2, (6, 2)))
    signs = set()
    for p in pts:
        inner, outer = _reference_margin(h[0], p), _reference_margin(h[1], p)
        got = capture_margin(fr, p, e_z=e_z, tau_c=np.array(tau))
        # the true set lies between the hull of the support points and the support lines
        assert inner - 1e-9 <= got <= outer + 1e-9, (case, section, p, inner, got, outer)
        assert outer - inner < 1e-3  # and the bracket is tight (1 mm at 0.5° spacing)
        signs.add(inner > 0)
    assert signs == {True, False}  # both inside and outside points were compared


def _qp_distance(groups, C, d, E, e0, p, relax=None, eps=0.0):
    A, b = _stack(groups, relax, eps)
    x = cp.Variable(E.shape[1])
    e = e0 + E @ x
    prob = cp.Problem(cp.Minimize(cp.sum_squares(e - p)), [A @ x <= b, C @ x == d])
    prob.solve(solver=cp.CLARABEL)
    assert prob.status == "optimal"
    return float(np.sqrt(max(prob.value, 0.0))), np.asarray(e.value)


LIMIT_CASES = [
    # (frame kwargs, probe outside, expected family)
    (CASES["single"], (0.3, 0.1), "cop"),  # beyond the toe
    (CASES["double"], (0.0, -0.4), "cop"),  # sideways beyond the right foot
    (CASES["low_mu"], (0.0, 0.3), "friction"),  # μ~ Δz = 0.076 m < the feet's reach in y
    (
        dict(CASES["single"], com=(0.0, 0.1, 0.9), tau_c=(0.0, 0.0, 10.0)),
        (0.3, 0.1),
        "torsion_upper",
    ),
    (CASES["tilted"], (0.35, 0.0), None),  # whatever it is, it must pass the relaxation check
]


@pytest.mark.parametrize("kw,probe,family", LIMIT_CASES)
def test_limiting_constraint_against_a_nearest_point_qp(kw, probe, family):
    fr = frame(**kw)
    p = np.array(probe)
    lim = limiting_constraint(fr, p)
    groups, C, d, E, e0 = _problem(fr)
    dist, q = _qp_distance(groups, C, d, E, e0, p)
    assert lim.margin_m == pytest.approx(-dist, abs=1e-5)
    np.testing.assert_allclose(lim.nearest_xy, q, atol=1e-4)
    if family is not None:
        assert lim.constraint == family
    # the named rows are tight at q: relaxing them (by 0.1 % of m g in row units) brings
    # the set closer to the probe, and no other single group brings it closer by more
    eps = 1e-3 * fr.mass * 9.81 * 0.1
    gain = {}
    for g in groups:
        gain[g] = dist - _qp_distance(groups, C, d, E, e0, p, relax=g, eps=eps)[0]
    named = gain[(lim.constraint, lim.contact)]
    assert named > 1e-7, gain
    fam_gains = {g: v for g, v in gain.items() if g[0] != "unilateral"}
    assert named >= max(fam_gains.values()) * 0.5 - 1e-9, (lim, gain)


def test_analysis_and_limiting_use_the_same_definition(double_support):
    fr = double_support.replace(
        dcm=np.array([0.25, 0.02, 0.9]), dcm_desired=np.array([0.0, 0.0, 0.9])
    )
    res = analyze_frame(FrameInput(t_ns=0, frame=fr))
    lim = limiting_constraint(fr, res.probe)
    assert (res.limiting, res.limiting_info.contact) == (lim.constraint, lim.contact)
    assert res.limiting_distance == pytest.approx(-lim.margin_m, abs=1e-12)


def test_analysis_capture_margins_without_a_desired_dcm(double_support):
    xi = np.array([0.05, 0.03, 0.9])
    res = analyze_frame(FrameInput(t_ns=0, frame=double_support, dcm=xi))
    assert res.capture_margin_ankle == pytest.approx(
        capture_margin(double_support, xi[:2]), abs=1e-12
    )
    np.testing.assert_allclose(res.probe, xi[:2])  # no controller: the probe is ξ
    assert res.limiting == "cop"


def test_nearest_on_boundary_against_per_edge_distances():
    """The vectorised nearest-boundary point vs a loop over the edges with
    ``point_segment_distance`` and an orientation test, on random polygons (points,
    segments, repeated vertices)."""
    import numpy as np

    from ecmp_viz.analysis.capture import margin_in_polygon, nearest_on_boundary
    from ecmp_viz.geometry.polygon import point_segment_distance

    rng = np.random.default_rng(7)
    for k in range(400):
        m = int(rng.integers(1, 10))
        a = np.sort(rng.uniform(0.0, 2.0 * np.pi, m))
        P = np.c_[np.cos(a), np.sin(a)] * rng.choice([1e-3, 0.1, 2.0])
        if k % 5 == 0:
            P[-1] = P[0]
        p = rng.normal(size=2) * 0.1
        d, i, t, inside = nearest_on_boundary(P, p)
        ds = [point_segment_distance(p, P[j], P[(j + 1) % m]) for j in range(m)]
        assert abs(d - min(ds)) <= 1e-12 * (1.0 + d) and abs(ds[i] - d) <= 1e-12 * (1.0 + d)
        e = P[(i + 1) % m] - P[i]
        assert np.linalg.norm(P[i] + t * e - p) == pytest.approx(d, abs=1e-12)
        left = [
            (P[(j + 1) % m] - P[j])[0] * (p - P[j])[1] - (P[(j + 1) % m] - P[j])[1] * (p - P[j])[0]
            >= 0.0
            for j in range(m)
        ]
        assert inside == (m >= 3 and all(left))
        assert margin_in_polygon(P, p) == (d if inside else -d)
