"""Ankle QP (eqs. 64-65): the DAQP hot path against the cvxpy + Clarabel reference
and against the exact feasible polygon of the set engine."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from ecmp_viz.control.ankle_qp import (
    AnkleQp,
    AnkleQpError,
    AnkleQpWeights,
    orthogonal_direction,
)
from ecmp_viz.control.ankle_qp_reference import solve_reference, wrench_residuals
from ecmp_viz.geometry import polygon as poly
from ecmp_viz.geometry.contacts import PointContact, SurfaceContact
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.sets import project_kinds
from ecmp_viz.spatial import rotation_from_rpy

MASS = 79.2
B = math.sqrt(0.9 / 9.81)
HX, HY = 0.095, 0.0475


def _foot(name, pos, rpy=(0.0, 0.0, 0.0), mu=0.4):
    return SurfaceContact(name, pos, rotation_from_rpy(*rpy), HX, HY, mu)


CONFIGS = {
    "single": (_foot("right", [0.0, -0.1, 0.0]),),
    "double": (_foot("left", [0.0, 0.1, 0.0]), _foot("right", [0.0, -0.1, 0.0], (0, 0, 0.2))),
    "tilted": (
        _foot("left", [0.05, 0.12, 0.06], (0.25, -0.1, 0.0)),
        _foot("right", [-0.05, -0.1, 0.0], (0.0, 0.15, -0.1), mu=0.6),
    ),
    "hand": (
        _foot("left", [0.0, 0.1, 0.0]),
        _foot("right", [0.0, -0.1, 0.0]),
        PointContact("right_hand", [0.3, -0.6, 1.1], [0.0, 1.0, 0.0], -5.0, 35.0, None, 35.0),
    ),
}


def _com(contacts):
    c = np.mean([ct.position for ct in contacts if isinstance(ct, SurfaceContact)], axis=0)
    return c + np.array([0.0, 0.0, 0.9])


def _cases(name, n, seed):
    rng = np.random.default_rng(seed)
    contacts = CONFIGS[name]
    com0 = _com(contacts)
    for _ in range(n):
        com = com0 + rng.normal(0, [0.01, 0.01, 0.01])
        e_d = com[:2] + rng.normal(0, 0.005, 2)
        ang = rng.uniform(0, 2 * np.pi)
        mag = rng.uniform(0.0, 0.35)
        dxi = 0.45 * mag * np.array([np.cos(ang), np.sin(ang)])
        e_nom = e_d + (1 + 4 * B) * dxi
        tau = rng.normal(0, [2.0, 2.0, 0.5])
        e_z = rng.uniform(-0.08, 0.04) + min(ct.position[2] for ct in contacts)
        yield contacts, com, e_d, dxi, e_nom, tau, e_z


def _compare_with_reference(name, n=25):
    """The hot path against the independent reference (cvxpy + Clarabel for u; eqs. 58,
    59, 65 in plain numpy for e_ankle and the residuals, see ankle_qp_reference).

    Tolerances: e_ankle 1e-6 m between the two solvers (Clarabel runs at tol 1e-12 on
    u, DAQP to its default optimality; Q_r = 1e-6 makes the optimum unique; measured
    ≤ 2e-11 m over these cases); the hot path's reported e_ankle, e_z and τ_c residuals
    and violation against the paper's equations at its own wrench: 1e-9 (m, m, N·m, N):
    the same wrench, only round-off remains (measured ≤ 3e-14); a snapped e_nom against
    e(w) of the nominal check's wrench, whose e = e_nom rows DAQP meets to ~1e-15 m."""
    qp = AnkleQp(CONFIGS[name])
    compared = 0
    for contacts, com, e_d, dxi, e_nom, tau, e_z in _cases(
        name, n, seed=list(CONFIGS).index(name) + 100
    ):
        d = orthogonal_direction(dxi)
        hot = qp.solve(com, B, MASS, e_nom, e_d, d, e_z, tau)
        ref = solve_reference(contacts, com, B, MASS, e_nom, e_d, d, e_z, tau)
        assert hot.ok
        own = wrench_residuals(contacts, com, B, MASS, e_z, tau, hot.wrench)
        e_own = e_nom if hot.nominal_feasible else own.e_ankle_xy
        assert np.abs(hot.e_ankle_xy - e_own).max() < 1e-9
        assert np.abs(own.e_ankle_xy - hot.e_ankle_xy).max() < 1e-9  # snap: e(w) = e_nom
        assert abs(hot.e_z_residual_m - own.e_z_residual_m) < 1e-9
        assert np.abs(hot.tau_c_residual_nm - own.tau_c_residual_nm).max() < 1e-9
        assert abs(hot.max_violation - own.max_violation) < 1e-9
        if not ref.ok:  # hard e_z/τ_c infeasible: the hot path must have used residuals
            assert hot.mode == "residual"
            continue
        assert hot.mode == "hard"
        assert np.abs(hot.e_ankle_xy - ref.e_ankle_xy).max() < 1e-6
        assert abs(own.e_z_residual_m) < 1e-9
        assert np.abs(own.tau_c_residual_nm).max() < 1e-6
        assert own.max_violation < 1e-6
        assert abs(ref.e_z_residual_m) < 1e-9 and np.abs(ref.tau_c_residual_nm).max() < 1e-6
        compared += 1
    return compared


@pytest.mark.parametrize("name", list(CONFIGS))
def test_hot_path_matches_cvxpy_reference(name):
    assert _compare_with_reference(name) >= 15


def test_wrench_residuals_by_hand():
    """The reference's eqs. (58), (59), (65) on a wrench worked out by hand: one foot at
    x_i = (0.1, −0.1, 0) under x = (0.1, −0.1, 0.9) with f = (20, −10, m g) N and
    τ = (1, 2, 3) N·m: e = x − (b²/m) f, τ_c = f × (x − x_i) + τ = (−9 + 1, −18 + 2, 3)."""
    foot = CONFIGS["single"][0]
    x = foot.position + np.array([0.0, 0.0, 0.9])
    f = np.array([20.0, -10.0, MASS * 9.81])
    w = np.r_[f, 1.0, 2.0, 3.0]
    r = wrench_residuals((foot,), x, B, MASS, 0.0, [0.0, 0.0, 0.0], w)
    k = B**2 / MASS
    np.testing.assert_allclose(r.e_ankle_xy, x[:2] - k * f[:2], rtol=0, atol=1e-15)
    assert abs(r.e_z_residual_m - (0.9 - B**2 * 9.81)) < 1e-12  # = 0: Δz = 0.9 m
    np.testing.assert_allclose(r.tau_c_residual_nm, [-8.0, -16.0, 3.0], rtol=0, atol=1e-12)
    assert r.max_violation == 0.0  # f_xy within μ̃ f_z, CoP and torsion inside the foot


def _sign_error_in_result_e(monkeypatch):
    """_result's eq. (65) with the wrong sign, e = x_xy + S u (a snapped result still
    reports e_nom itself)."""
    orig = AnkleQp._result

    def bad(self, u, p, *args, **kwargs):
        res = orig(self, u, p, *args, **kwargs)
        if res.nominal_feasible:
            return res
        return replace(res, e_ankle_xy=p.com[:2] + self.S.dot(u))

    monkeypatch.setattr(AnkleQp, "_result", bad)


def _sign_error_in_fill_common_tau_rows(monkeypatch):
    """_fill_common writes the τ_c rows with x_i − x for x − x_i (eq. 59's x_ic)."""
    orig = AnkleQp._fill_common

    def bad(self, p):
        out = orig(self, p)
        self._Ceq[self._tau_rows_c, self._tau_cols_c] *= -1.0
        self._last_rows = None  # rewritten (unflipped) next tick, flipped again here
        return out

    monkeypatch.setattr(AnkleQp, "_fill_common", bad)


def _sign_error_in_fill_common_ez_rhs(monkeypatch):
    """_fill_common's e_z row right-hand side as e_z_cmd − x_z (eq. 58 turned round)."""
    orig = AnkleQp._fill_common

    def bad(self, p):
        fu, rhs = orig(self, p)
        v = p.e_z_cmd - p.com[2]
        self._hard.bu[self.m] = self._hard.bl[self.m] = v
        self._last_rows = None
        return fu, rhs

    monkeypatch.setattr(AnkleQp, "_fill_common", bad)


@pytest.mark.parametrize(
    "perturb",
    [
        _sign_error_in_result_e,
        _sign_error_in_fill_common_tau_rows,
        _sign_error_in_fill_common_ez_rhs,
    ],
)
def test_reference_comparison_catches_a_bug_in_the_shared_helpers(monkeypatch, perturb):
    """The reference shares none of the hot path's helpers: a sign error in one of them
    makes the comparison above fail (before the reference was made independent, the
    first of these passed it: the reference's e_ankle came from the same _result)."""
    perturb(monkeypatch)
    with pytest.raises(AssertionError):
        _compare_with_reference("double", n=8)


@pytest.mark.parametrize("name", ["double", "hand"])
def test_residual_layout_matches_reference_weighting(name):
    """The residual form (the paper's Q2/Q3 weighting) against the cvxpy penalty form."""
    w = AnkleQpWeights()
    qp = AnkleQp(CONFIGS[name], weights=w, equalities="residual")
    for contacts, com, e_d, dxi, e_nom, tau, e_z in _cases(name, 10, seed=7):
        d = orthogonal_direction(dxi)
        hot = qp.solve(com, B, MASS, e_nom, e_d, d, e_z, tau)
        ref = solve_reference(
            contacts, com, B, MASS, e_nom, e_d, d, e_z, tau, weights=w, equalities="residual"
        )
        assert hot.ok and ref.ok and hot.mode == "residual"
        assert np.abs(hot.e_ankle_xy - ref.e_ankle_xy).max() < 1e-6


@pytest.mark.parametrize("name", list(CONFIGS))
def test_ankle_ecmp_lies_in_exact_feasible_polygon(name):
    qp = AnkleQp(CONFIGS[name])
    checked = 0
    for contacts, com, e_d, dxi, e_nom, tau, e_z in _cases(name, 12, seed=11):
        frame = Frame(MASS, com, B, e_z, tau, contacts)
        pg = project_kinds(
            frame, ("cop", "friction", "torsion_upper", "torsion_lower"), backend="reference"
        ).vertices
        res = qp.solve(com, B, MASS, e_nom, e_d, orthogonal_direction(dxi), e_z, tau)
        if len(pg) < 3:
            assert res.mode == "residual"  # nothing is feasible at this (e_z, τ_c)
            continue
        sd = poly.signed_distance(res.e_ankle_xy, pg)
        assert sd <= 1e-6, f"e_ankle {sd} m outside the feasible polygon"
        if poly.signed_distance(e_nom, pg) > 1e-4:  # saturated: on the boundary
            assert sd >= -1e-6
        checked += 1
    assert checked >= 6


def test_infeasible_torque_falls_back_to_residual_layout():
    contacts = CONFIGS["double"]
    qp = AnkleQp(contacts)
    com = _com(contacts)
    res = qp.solve(com, B, MASS, [0.0, 0.0], [0.0, 0.0], None, 0.0, [0.0, 0.0, 5e3])
    assert res.ok and res.mode == "residual"
    assert abs(res.tau_c_residual_nm[2]) > 100.0  # the torque cannot be produced
    assert res.max_violation < 1e-6
    assert qp.residual_solves == 1 and qp.failures == 0


def test_bad_input_raises_typed_error():
    qp = AnkleQp(CONFIGS["single"])
    with pytest.raises(AnkleQpError):  # the reference validates its inputs itself
        solve_reference(CONFIGS["single"], [0, 0], B, MASS, [0, 0], [0, 0], None, 0.0, [0, 0, 0])
    with pytest.raises(AnkleQpError):
        solve_reference(CONFIGS["single"], [0, 0, 0.9], B, -1.0, [0, 0], [0, 0], None, 0.0, [0] * 3)
    with pytest.raises(AnkleQpError):
        qp.solve([0, 0], B, MASS, [0, 0], [0, 0], None, 0.0, [0, 0, 0])
    with pytest.raises(AnkleQpError):
        qp.solve([0, 0, 0.9], B, MASS, [np.nan, 0], [0, 0], None, 0.0, [0, 0, 0])
    with pytest.raises(AnkleQpError):
        AnkleQp(())
    with pytest.raises(AnkleQpError):
        AnkleQpWeights(ecmp=0.0)


@pytest.mark.parametrize("name", ["double", "tilted", "hand"])
def test_warm_hot_path_and_nominal_check_agree_with_fresh_solves_and_exact_set(name):
    """One AnkleQp reused over random frames (warm starts, the nominal check's constant H, f
    not re-sent, the contact bounds rewritten only when k changes) answers as a fresh
    AnkleQp per frame; its nominal check says "e_nom feasible" exactly when e_nom lies in
    the exact feasible polygon (away from its boundary)."""
    qp = AnkleQp(CONFIGS[name])
    rng = np.random.default_rng(5)
    seen = {True: 0, False: 0}
    for i, (contacts, com, e_d, dxi, _e_nom, tau, e_z) in enumerate(_cases(name, 30, seed=3)):
        mass = MASS if i % 3 else MASS * 1.1  # k = b²/m changes now and then
        dxi = dxi * rng.uniform(0.0, 1.2)  # e_nom inside and outside the set
        e_nom = e_d + (1 + 4 * B) * dxi
        d = orthogonal_direction(dxi)
        hot = qp.solve(com, B, mass, e_nom, e_d, d, e_z, tau)
        fresh = AnkleQp(contacts).solve(com, B, mass, e_nom, e_d, d, e_z, tau)
        assert hot.ok and fresh.ok and hot.mode == fresh.mode
        assert hot.nominal_feasible == fresh.nominal_feasible
        np.testing.assert_allclose(hot.e_ankle_xy, fresh.e_ankle_xy, rtol=0, atol=1e-8)
        if hot.mode != "hard":
            continue
        frame = Frame(mass, com, B, e_z, tau, contacts)
        pg = project_kinds(
            frame, ("cop", "friction", "torsion_upper", "torsion_lower"), backend="reference"
        ).vertices
        sd = poly.signed_distance(e_nom, pg) if len(pg) >= 3 else math.inf
        if sd < -1e-4:
            assert hot.nominal_feasible and np.array_equal(hot.e_ankle_xy, e_nom)
            seen[True] += 1
        elif sd > 1e-4:
            assert not hot.nominal_feasible
            seen[False] += 1
    assert seen[True] >= 5 and seen[False] >= 1


@pytest.mark.parametrize("name", list(CONFIGS))
def test_hot_build_equals_the_plain_reference_matrices(name):
    """AnkleQp.build (in place, gathers/scatters) against build_reference (the cost
    expanded term by term, cross products column by column), matrix by matrix, to
    1e-12 of each matrix's scale (solutions: test_hot_path_matches_cvxpy_reference)."""
    from ecmp_viz.control.ankle_qp_reference import build_reference

    qp = AnkleQp(CONFIGS[name])
    compared = 0
    for contacts, com, e_d, dxi, e_nom, tau, e_z in _cases(name, 12, seed=31):
        for d in (orthogonal_direction(dxi), None):
            hot = [a.copy() for a in qp.build(com, B, MASS, e_nom, e_d, d, e_z, tau)]
            ref = build_reference(contacts, com, B, MASS, e_nom, e_d, d, e_z, tau)
            for label, h, r in zip(("H", "f", "A", "bu"), hot[:4], ref[:4], strict=True):
                scale = max(1.0, float(np.abs(r).max()))
                dev = float(np.abs(h - r).max())
                assert dev <= 1e-12 * scale, f"{label}: {dev:.3g}"
            m = qp.m
            np.testing.assert_allclose(hot[4][m:], ref[4][m:], rtol=0, atol=1e-12)
            assert np.all(hot[4][:m] <= -1e29) and np.all(np.isinf(ref[4][:m]))
            np.testing.assert_array_equal(hot[5], ref[5])
            compared += 1
    assert compared == 24
