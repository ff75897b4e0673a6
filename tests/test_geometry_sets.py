"""The exact eCMP sets against independent computations (DESIGN.md, issue 2).

Tolerances: the exact projection meets its outer approximation within 1e-9 m;
comparisons with the analytic cones and the corner-force model use 1e-6 m
(Hausdorff distance between regions); QP boundary points 1e-5 m.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import foot, frame, random_single_frame
from scipy.optimize import linprog

from ecmp_viz.geometry import polygon as P
from ecmp_viz.geometry.analytic import AnalyticSetError, analytic_section
from ecmp_viz.geometry.contacts import SurfaceContact
from ecmp_viz.geometry.projection import expand_polygon
from ecmp_viz.geometry.qp import boundary_points
from ecmp_viz.geometry.sets import compute_sets, dcm_halfplane, project_kinds
from ecmp_viz.spatial import skew

KIND_LIST = ["cop", "friction", "torsion_upper", "torsion_lower", "torsion", "feasible"]


@pytest.mark.parametrize("kind", KIND_LIST)
def test_analytic_sections_match_exact_projection(kind):
    """Eqs. (30), (35), (43)-(44) sectioned (52)-(55) vs the LP projection, random frames."""
    rng = np.random.default_rng(42)
    compared = unbounded = 0
    for _ in range(40):
        f = random_single_frame(rng)
        kinds = None if kind == "feasible" else [kind]
        exact = project_kinds(f, kinds)
        try:
            ana = analytic_section(f, kind)
        except AnalyticSetError:
            # The analytic cone has a ray that misses the plane: the set must be unbounded.
            assert exact.unbounded
            unbounded += 1
            continue
        assert not exact.unbounded
        assert P.hausdorff(ana, exact.vertices) < 1e-6
        compared += 1
    assert compared >= 30


def _corner_model_polygon(fr, box=10.0):
    """Independent oracle: each foot as 4 corner forces in friction pyramids (Appendix B).

    Variables: 12 corner-force components per foot (world axes); support LPs by
    scipy's linprog. The wrench at the CoM follows from each corner's position
    directly (no contact-wrench parametrisation involved).
    """
    k = fr.b**2 / fr.mass
    cols_f, rows_ub, rhs_ub = [], [], []
    nvar = 12 * len(fr.contacts)
    A_eq = np.zeros((4, nvar))
    E = np.zeros((2, nvar))
    for ci, c in enumerate(fr.contacts):
        assert isinstance(c, SurfaceContact) and c.f_min == 0
        R, mt = c.R_world_contact, c.mu_tilde
        for j, corner in enumerate(c.corners_world):
            s = slice(12 * ci + 3 * j, 12 * ci + 3 * j + 3)
            for a in ([1, 0, -mt], [-1, 0, -mt], [0, 1, -mt], [0, -1, -mt], [0, 0, -1]):
                row = np.zeros(nvar)
                row[s] = np.array(a, float) @ R.T
                rows_ub.append(row)
                rhs_ub.append(0.0)
            A_eq[0, s] = [0, 0, 1]
            A_eq[1:, s] = -skew(fr.com - corner)  # torque of a corner force about the CoM
            E[:, s] = -k * np.eye(3)[:2]
        cols_f.append(ci)
    b_eq = np.r_[(fr.com[2] - fr.e_z) / k, fr.tau_c]
    A_ub = np.vstack(rows_ub + [E, -E])
    c0 = fr.com[:2]
    b_ub = np.r_[rhs_ub, c0 + box - c0, -(c0 - box - c0)]

    def support(u):
        r = linprog(
            -(u @ E),
            A_ub=A_ub,
            b_ub=b_ub,
            A_eq=A_eq,
            b_eq=b_eq,
            bounds=(None, None),
            method="highs",
        )
        return None if r.status == 2 else c0 + E @ r.x

    return expand_polygon(support, tol=1e-10)


def test_wrench_parametrisation_equals_corner_force_model(tilted_feet):
    """The combined set (2)-(7) equals the 4-corner-force model's set (Appendix B)."""
    rng = np.random.default_rng(7)
    frames = [tilted_feet]
    for _ in range(5):
        feet = [
            foot(
                "l",
                (rng.uniform(-0.1, 0.1), 0.1, rng.uniform(0, 0.05)),
                rng.uniform(-0.25, 0.25, 3),
                mu=rng.uniform(0.3, 0.9),
            ),
            foot(
                "r",
                (rng.uniform(-0.1, 0.1), -0.1, rng.uniform(0, 0.05)),
                rng.uniform(-0.25, 0.25, 3),
                mu=rng.uniform(0.3, 0.9),
            ),
        ]
        frames.append(
            frame(
                feet,
                com=(0.0, 0.0, rng.uniform(0.8, 1.0)),
                e_z=rng.uniform(-0.3, 0.05),
                tau_c=rng.uniform(-15, 15, 3),
            )
        )
    for fr in frames:
        exact = project_kinds(fr, None).vertices
        corner = _corner_model_polygon(fr)
        assert len(exact) >= 3
        assert P.hausdorff(exact, corner) < 1e-6


@pytest.mark.parametrize(
    "case", ["double_support", "tilted_feet", "hand_contact", "single_support"]
)
def test_qp_boundary_points_lie_on_exact_boundary(case, request):
    fr = request.getfixturevalue(case)
    for kinds in [("cop", "friction", "torsion_upper", "torsion_lower"), ("friction",)]:
        exact = project_kinds(fr, kinds)
        pts = boundary_points(fr, kinds, directions=24)
        assert pts is not None
        for p in pts:
            assert P.boundary_distance(p, exact.vertices) < 1e-5


def test_qp_and_exact_agree_on_empty_sets(single_support):
    too_high = single_support.replace(e_z=1.5)  # e_z above the CoM: no upward force
    assert len(compute_sets(too_high).polygons["feasible"]) == 0
    assert len(compute_sets(too_high, method="qp", directions=8).polygons["feasible"]) == 0


def _rotz(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _moved(fr, R, t):
    return fr.replace(
        com=R @ fr.com + t,
        e_z=fr.e_z + t[2],
        tau_c=R @ fr.tau_c,
        contacts=tuple(c.transformed(R, t) for c in fr.contacts),
    )


@pytest.mark.parametrize("case", ["double_support", "tilted_feet", "hand_contact"])
def test_translation_and_rotation_about_z_move_every_set(case, request):
    fr = request.getfixturevalue(case)
    base = compute_sets(fr)
    R, t = _rotz(0.7), np.array([0.4, -1.3, 0.25])
    moved = compute_sets(_moved(fr, R, t))
    for k in ("cop", "friction", "feasible"):
        if base.unbounded[k]:
            continue  # the clipping square does not rotate with the scene
        expect = base.polygons[k] @ R[:2, :2].T + t[:2]
        assert P.hausdorff(expect, moved.polygons[k]) < 1e-7, k


def test_raising_mu_never_shrinks_a_set(tilted_feet):
    rng = np.random.default_rng(3)
    for _ in range(4):
        mu0 = rng.uniform(0.2, 0.6)
        f0 = tilted_feet.replace(contacts=tuple(c.with_mu(mu0) for c in tilted_feet.contacts))
        f1 = tilted_feet.replace(
            contacts=tuple(c.with_mu(mu0 * rng.uniform(1.05, 2.0)) for c in tilted_feet.contacts)
        )
        s0, s1 = compute_sets(f0), compute_sets(f1)
        for k in ("friction", "torsion_upper", "torsion_lower", "feasible"):
            for v in s0.polygons[k]:
                assert P.contains(s1.polygons[k], v, tol=1e-8), k


def test_pure_torque_shifts_the_cop_set_eq_52(single_support):
    """Flat single contact: τ_c shifts the CoP set by −b²/(m x_z)(−τ_y, τ_x) (eq. 52)."""
    fr = single_support
    tau = np.array([12.0, -7.0, 3.0])
    s0 = project_kinds(fr, ["cop"]).vertices
    s1 = project_kinds(fr.replace(tau_c=tau), ["cop"]).vertices
    shift = -(fr.b**2) / (fr.mass * fr.com[2]) * np.array([-tau[1], tau[0]])
    assert np.linalg.norm(shift) > 0.005
    assert P.hausdorff(s0 + shift, s1) < 1e-9


def test_lowering_e_z_lengthens_friction_edges_eq_53(single_support):
    """Each edge of the friction square grows by 2 μ~ Δ when e_z drops by Δ (eq. 53)."""
    mt = single_support.contacts[0].mu_tilde
    delta = 0.3
    edge = lambda p: np.ptp(p[:, 0])  # noqa: E731  (axis-aligned square)
    s0 = project_kinds(single_support, ["friction"]).vertices
    s1 = project_kinds(single_support.replace(e_z=-delta), ["friction"]).vertices
    assert len(s0) == len(s1) == 4
    assert edge(s0) == pytest.approx(2 * mt * single_support.com[2], abs=1e-9)
    assert edge(s1) - edge(s0) == pytest.approx(2 * mt * delta, abs=1e-9)


def test_torsion_set_at_zero_torque_is_an_octagon(single_support):
    f = single_support.replace(contacts=(single_support.contacts[0].with_mu(0.8),))
    assert len(project_kinds(f, ["torsion"]).vertices) == 8
    assert len(project_kinds(f, ["torsion_upper"]).vertices) == 4


def test_flat_double_support_cop_set_is_the_feet_hull(double_support):
    """Coplanar feet, τ_c = 0, e_z = 0: the CoP set is conv(feet) (eq. 52 for two feet)."""
    s = compute_sets(double_support)
    corners = np.vstack([c.corners_world[:, :2] for c in double_support.contacts])
    assert P.hausdorff(s.polygons["cop"], P.convex_hull(corners)) < 1e-9
    assert not any(s.unbounded[k] for k in ("cop", "friction", "feasible"))


def test_non_coplanar_cop_set_is_unbounded_and_clipped(tilted_feet):
    s = compute_sets(tilted_feet)
    assert s.unbounded["cop"]
    assert np.abs(s.polygons["cop"] - tilted_feet.com[:2]).max() == pytest.approx(10.0, abs=1e-6)
    assert not s.unbounded["feasible"]


def test_roller_board_friction_limits_and_height_variation_helps():
    """Exp. #2: μ = 0.09, CoP x within ±0.05 m; lowering e_z scales the feasible set."""
    cb = (-0.05, 0.05, -0.0475, 0.0475)
    fr = frame(
        [
            foot("l", (0, 0.1, 0), mu=0.09, cop_bounds=cb),
            foot("r", (0, -0.1, 0), mu=0.09, cop_bounds=cb),
        ]
    )
    s = compute_sets(fr)
    mt = 0.09 / np.sqrt(2)
    feas, cop, fric = (s.polygons[k] for k in ("feasible", "cop", "friction"))
    assert np.ptp(feas[:, 1]) == pytest.approx(2 * mt * 0.9, abs=1e-9)  # friction bounds y
    assert np.ptp(cop[:, 1]) > 2 * np.ptp(fric[:, 1])
    assert np.ptp(feas[:, 0]) == pytest.approx(0.1, abs=1e-9)  # reduced CoP bounds x
    low = compute_sets(fr.replace(e_z=-0.46))  # the paper lowered e_z to −0.46 m
    scale = 1 + 0.46 / 0.9
    assert P.area(low.polygons["feasible"]) == pytest.approx(scale**2 * P.area(feas), rel=1e-9)


def test_hand_contact_extends_the_set_more_towards_plus_x(hand_contact):
    """Exp. #4 / fig. 38: beyond the feet's hull, more towards +x (push 35 N > pull 5 N)."""
    s = compute_sets(hand_contact).polygons["feasible"]
    feet = compute_sets(hand_contact.replace(contacts=hand_contact.contacts[:2])).polygons[
        "feasible"
    ]
    assert s[:, 0].max() > feet[:, 0].max() + 0.02
    assert s[:, 0].min() < feet[:, 0].min()
    assert s[:, 0].max() - feet[:, 0].max() > feet[:, 0].min() - s[:, 0].min()


def test_recovering_set_is_feasible_cut_by_the_dcm_halfplane(double_support):
    fr = double_support.replace(
        dcm=np.array([0.05, 0.02, 0.9]), dcm_desired=np.array([0.0, 0.0, 0.9])
    )
    s = compute_sets(fr)
    hp = dcm_halfplane(fr)
    assert hp is not None
    np.testing.assert_allclose(hp.point, [0.05, 0.02])  # e^d = ξ^d − (0,0,Δz) = 0
    rec, feas = s.polygons["recovering"], s.polygons["feasible"]
    assert 0 < P.area(rec) < P.area(feas)
    # Every recovering vertex is feasible and makes V̇ <= 0 (eq. 49 with Δe = e − e^d).
    dxi = np.array([0.05, 0.02])
    for v in rec:
        assert P.contains(feas, v, tol=1e-9)
        assert dxi @ dxi - dxi @ v <= 1e-12
    # A large DCM error leaves nothing that converges.
    far = fr.replace(dcm=np.array([0.5, 0.0, 0.9]))
    assert len(compute_sets(far).polygons["recovering"]) == 0


def test_no_contact_gives_empty_sets(double_support):
    s = compute_sets(double_support.replace(contacts=()))
    assert all(len(s.polygons[k]) == 0 for k in ("cop", "friction", "feasible"))
