"""Contact validation and the constraint rows (eqs. 2-9) against the paper's forms."""

from __future__ import annotations

import numpy as np
import pytest

from ecmp_viz.errors import InvalidContactError
from ecmp_viz.geometry.constraints import contact_inequalities, normalize_kinds
from ecmp_viz.geometry.contacts import PointContact, SurfaceContact
from ecmp_viz.spatial import rotation_from_rpy

I3 = np.eye(3)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"mu": -0.1}, "mu"),
        ({"half_length_x": 0.0}, "half_length_x"),
        ({"half_length_y": -1.0}, "half_length_y"),
        ({"R_world_contact": np.diag([1.0, 1.0, 2.0])}, "rotation"),
        ({"R_world_contact": np.diag([1.0, 1.0, -1.0])}, "rotation"),
        ({"position": [0.0, np.nan, 0.0]}, "position"),
        ({"position": [0.0, 0.0]}, "position"),
        ({"mu": float("nan")}, "mu"),
        ({"f_min": -1.0}, "f_min"),
        ({"cop_bounds": (-0.2, 0.05, -0.04, 0.04)}, "cop_bounds"),
    ],
)
def test_surface_contact_rejects_bad_fields(kwargs, field):
    args = {
        "name": "left_foot",
        "position": [0, 0, 0],
        "R_world_contact": I3,
        "half_length_x": 0.095,
        "half_length_y": 0.0475,
        "mu": 0.4,
    }
    args.update(kwargs)
    with pytest.raises(InvalidContactError) as err:
        SurfaceContact(**args)
    assert err.value.field == field
    assert err.value.contact == "left_foot"
    assert "left_foot" in str(err.value) and field in str(err.value)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"f_n_min": 40.0}, "f_n_min"),
        ({"normal": [0.0, 0.0, 0.0]}, "normal"),
        ({"mu": -1.0}, "mu"),
        ({"f_t_max": -1.0}, "f_t_max"),
        ({"normal": [np.inf, 0.0, 0.0]}, "normal"),
    ],
)
def test_point_contact_rejects_bad_fields(kwargs, field):
    args = {
        "name": "hand",
        "position": [0.3, -0.6, 1.1],
        "normal": [0, 1, 0],
        "f_n_min": -5.0,
        "f_n_max": 35.0,
    }
    args.update(kwargs)
    with pytest.raises(InvalidContactError) as err:
        PointContact(**args)
    assert err.value.field == field


def test_contacts_are_frozen():
    c = SurfaceContact("f", [0, 0, 0], I3, 0.1, 0.05, 0.4)
    with pytest.raises(ValueError):
        c.position[0] = 1.0
    with pytest.raises(AttributeError):
        c.mu = 1.0  # type: ignore[misc]


def test_point_contact_frame():
    c = PointContact("h", [0, 0, 0], [0, 2.0, 0], -5, 35)
    R = c.R_world_contact
    np.testing.assert_allclose(R[:, 2], [0, 1, 0])
    np.testing.assert_allclose(R[:, 0], np.cross([0, 0, 1], [0, 1, 0]))
    np.testing.assert_allclose(R.T @ R, I3, atol=1e-15)
    v = PointContact("v", [0, 0, 0], [0, 0, 1], 0, 10).R_world_contact
    np.testing.assert_allclose(v[:, 0], [1, 0, 0])


def test_torsion_rows_match_explicit_limits_eqs_83_84():
    """Rows (6)-(7) are equivalent to the explicit τ_z limits of eqs. (83)-(84)."""
    rng = np.random.default_rng(0)
    R = rotation_from_rpy(0.1, -0.2, 0.3)
    c = SurfaceContact("f", [0.1, 0.2, 0.0], R, 0.095, 0.0475, 0.7)
    Au, bu = contact_inequalities(c, ["torsion_upper"])
    Al, bl = contact_inequalities(c, ["torsion_lower"])
    px, py, mt = c.half_length_x, c.half_length_y, c.mu_tilde
    for _ in range(2000):
        fl = np.r_[rng.uniform(-30, 30, 2), rng.uniform(0, 400)]
        tl = rng.uniform(-15, 15, 3)
        w = np.r_[R @ fl, R @ tl]
        tmax = mt * (px + py) * fl[2] - abs(py * fl[0] + mt * tl[0]) - abs(px * fl[1] + mt * tl[1])
        tmin = -mt * (px + py) * fl[2] + abs(py * fl[0] - mt * tl[0]) + abs(px * fl[1] - mt * tl[1])
        up_ok = np.all(Au[1:] @ w <= bu[1:] + 1e-9)  # row 0 is unilaterality
        lo_ok = np.all(Al[1:] @ w <= bl[1:] + 1e-9)
        assert up_ok == (tl[2] <= tmax + 1e-9)
        assert lo_ok == (tl[2] >= tmin - 1e-9)


def test_cop_rows_bound_the_centre_of_pressure():
    """A wrench passes the CoP rows iff p = x_i + n×τ/(n·f) (eq. 4) lies in the rectangle."""
    rng = np.random.default_rng(1)
    R = rotation_from_rpy(0.2, 0.1, -0.4)
    c = SurfaceContact(
        "f", [0.0, 0.1, 0.05], R, 0.095, 0.0475, 0.4, cop_bounds=(-0.05, 0.05, -0.04, 0.0475)
    )
    A, b = contact_inequalities(c, ["cop"])
    n = c.normal
    for _ in range(2000):
        f = R @ np.r_[rng.uniform(-20, 20, 2), rng.uniform(1, 300)]
        tau = rng.uniform(-20, 20, 3)
        p_local = R.T @ (np.cross(n, tau) / (n @ f))
        x0, x1, y0, y1 = c.cop_box
        inside = x0 <= p_local[0] <= x1 and y0 <= p_local[1] <= y1
        assert np.all(A @ np.r_[f, tau] <= b + 1e-9) == inside


def test_normalize_kinds():
    assert normalize_kinds(["torsion"]) == ("torsion_upper", "torsion_lower")
    assert normalize_kinds(None) == ("cop", "friction", "torsion_upper", "torsion_lower")
    with pytest.raises(ValueError, match="unknown constraint 'slip'"):
        normalize_kinds(["slip"])


def test_restricted_polyhedron_rows_equal_the_per_kind_rows(hand_contact):
    """Row labels: restricting the full polyhedron gives exactly each kind's own rows."""
    from scipy.linalg import block_diag

    from ecmp_viz.geometry.wrench import build_wrench_polyhedron

    full = build_wrench_polyhedron(hand_contact, None)
    for kinds in (["cop"], ["friction"], ["torsion_upper"], ["torsion_lower"], ["cop", "torsion"]):
        P = full.restricted(kinds)
        rows = [contact_inequalities(c, kinds) for c in hand_contact.contacts]
        np.testing.assert_array_equal(P.A, block_diag(*[a for a, _ in rows]))
        np.testing.assert_array_equal(P.b, np.concatenate([b for _, b in rows]))


def test_transformed_equals_a_validated_construction_and_checks_the_motion():
    R0 = rotation_from_rpy(0.1, -0.2, 0.3)
    c = SurfaceContact(
        "f", [0.1, 0.2, 0.0], R0, 0.095, 0.0475, 0.4, 2.0, (-0.05, 0.05, -0.04, 0.04)
    )
    R, t = rotation_from_rpy(0.3, 0.2, -1.0), np.array([0.5, -0.1, 0.2])
    moved = c.transformed(R, t)
    ref = SurfaceContact("f", R @ c.position + t, R @ R0, 0.095, 0.0475, 0.4, 2.0, c.cop_bounds)
    for f in ("position", "R_world_contact"):
        np.testing.assert_allclose(getattr(moved, f), getattr(ref, f), atol=1e-15)
        assert not getattr(moved, f).flags.writeable
    assert (moved.half_length_x, moved.mu, moved.f_min, moved.cop_bounds, moved.kind) == (
        0.095,
        0.4,
        2.0,
        c.cop_bounds,
        "surface",
    )
    with pytest.raises(InvalidContactError, match="rotation"):
        c.transformed(np.diag([1.0, 1.0, 2.0]), t)
    with pytest.raises(InvalidContactError, match="rotation"):
        c.transformed(R, [0.0, np.nan, 0.0])
    p = PointContact("h", [0.3, -0.6, 1.1], [-1.0, 0, 0], -5, 35).transformed(R, t)
    np.testing.assert_allclose(p.normal, R @ [-1.0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(p.position, R @ [0.3, -0.6, 1.1] + t, atol=1e-15)
