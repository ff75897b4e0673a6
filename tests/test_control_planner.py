"""DCM relations (eqs. 12-18, 22, 49-51) and the closed-form DCM planner (eq. 19).

Independent references: finite differences, scipy's ODE integrator run
backward (DCM, eq. 13) and forward (CoM, eq. 15), and analytic identities.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from ecmp_viz.control import dcm
from ecmp_viz.control.planner import (
    DcmPlan,
    DcmReference,
    PlanError,
    Segment,
    plan_from_footsteps,
)

G = 9.81
STEPS = np.array(
    [[0.0, 0.1, 0.0], [0.15, -0.1, 0.0], [0.30, 0.1, 0.05], [0.45, -0.1, 0.05], [0.6, 0.1, 0.0]]
)


def _walk(dz=0.9) -> DcmReference:
    plan = plan_from_footsteps(
        STEPS, 0.9, 0.3, dz, initial_ecmp_m=[0.0, 0.0, 0.0], t_initial_s=0.6, t_final_hold_s=1.5
    )
    return DcmReference.from_plan(plan)


VARIABLE_DZ = [0.9, 0.85, 0.95, 0.8, 0.9]


def _ecmp_independent(ref: DcmReference, t: float) -> np.ndarray:
    """e^d(t) from the plan by plain piecewise-linear interpolation."""
    tb = [ref.plan.t_start_s]
    for s in ref.plan.segments:
        tb.append(tb[-1] + s.duration_s)
    j = min(max(np.searchsorted(tb, t, side="right") - 1, 0), len(ref.plan.segments) - 1)
    s = ref.plan.segments[j]
    a = (t - tb[j]) / s.duration_s
    w = ref.plan.waypoints_m
    return (1 - a) * w[s.start_waypoint] + a * w[s.end_waypoint], s.delta_z_m


def _interior_times(ref: DcmReference, n: int, seed: int, margin: float = 1e-4) -> np.ndarray:
    rng = np.random.default_rng(seed)
    tb = ref.segment_start_times_s
    out = []
    while len(out) < n:
        t = rng.uniform(ref.t_start_s, ref.t_end_s)
        if np.min(np.abs(tb - t)) > margin:
            out.append(t)
    return np.array(out)


# -- point relations -------------------------------------------------------------------
@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.floats(-1, 1), min_size=9, max_size=9),
    st.floats(0.3, 1.2),
    st.floats(20.0, 120.0),
)
def test_point_relations_are_consistent(vals, dz, mass):
    x, xd, xdd = np.array(vals[:3]), np.array(vals[3:6]), np.array(vals[6:9])
    b = dcm.time_constant_s(dz)
    assert math.isclose(b * b * G, dz, rel_tol=1e-12)
    xi = dcm.dcm(x, xd, b)
    v = dcm.vrp(x, xdd, b)
    e = dcm.ecmp_from_acceleration(x, xdd, b)
    np.testing.assert_allclose(dcm.vrp_from_ecmp(e, dz), v, atol=1e-12)  # eq. (18)
    f = mass * (xdd - np.array([0, 0, -G]))  # Newton (eq. 10)
    np.testing.assert_allclose(dcm.ecmp_from_force(x, f, mass, b), e, atol=1e-12)
    np.testing.assert_allclose(dcm.force_from_ecmp(x, e, mass, b), f, atol=1e-9)
    # ξ̇ = ẋ + b ẍ must equal (ξ − v)/b (eq. 13); ẋ = (ξ − x)/b (eq. 15)
    np.testing.assert_allclose(dcm.dcm_velocity(xi, v, b), xd + b * xdd, atol=1e-12)
    np.testing.assert_allclose(dcm.com_velocity(x, xi, b), xd, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.floats(-0.3, 0.3), min_size=9, max_size=9),
    st.floats(0.1, 8.0),
    st.floats(0.2, 0.4),
)
def test_tracking_law_gives_exponential_convergence(vals, k, b):
    """Eq. (22) in eq. (49) gives V̇ = −k Δξ·Δξ (eq. 51), and Δξ̇ = −k Δξ (eq. 20)."""
    e_d, xi, xi_d = np.array(vals[:3]), np.array(vals[3:6]), np.array(vals[6:9])
    e_cmd = dcm.dcm_tracking_ecmp(e_d, xi, xi_d, k, b)
    d = xi - xi_d
    vdot = dcm.lyapunov_rate(d, e_cmd - e_d, b)
    assert abs(vdot - (-k * d @ d)) <= 1e-12 + 1e-10 * abs(vdot)
    # closed loop: ξ̇ − ξ̇^d with the same Δz
    dxi_dot = dcm.dcm_velocity(xi, e_cmd, b) - dcm.dcm_velocity(xi_d, e_d, b)
    np.testing.assert_allclose(dxi_dot, -k * d, atol=1e-12)


def test_bad_parameters_raise():
    with pytest.raises(dcm.DcmParameterError):
        dcm.time_constant_s(-0.1)
    with pytest.raises(PlanError):
        Segment(0.0, 0, 0, 0.9)
    with pytest.raises(PlanError):
        DcmPlan(np.zeros((2, 3)), (Segment(1.0, 0, 1, 0.9), Segment(1.0, 0, 0, 0.9)))


# -- planner ------------------------------------------------------------------------
@pytest.mark.parametrize("dz", [0.9, VARIABLE_DZ])
def test_reference_satisfies_dcm_dynamics_by_finite_differences(dz):
    """ξ̇ = (ξ − v)/b (eq. 13): central differences, h = 1e-6 s, tolerance 1e-6 m/s."""
    ref = _walk(dz)
    h = 1e-6
    for t in _interior_times(ref, 60, seed=1):
        fd = (ref.dcm(t + h) - ref.dcm(t - h)) / (2 * h)
        e, dzj = _ecmp_independent(ref, t)
        v = e + np.array([0, 0, dzj])
        expected = (ref.dcm(t) - v) / math.sqrt(dzj / G)
        np.testing.assert_allclose(fd, expected, atol=1e-6)


@pytest.mark.parametrize("dz", [0.9, VARIABLE_DZ])
def test_reference_is_continuous_and_ends_at_final_dcm(dz):
    ref = _walk(dz)
    eps = 1e-9
    for tb in ref.segment_start_times_s[1:-1]:
        jump = np.abs(ref.dcm(tb + eps) - ref.dcm(tb - eps)).max()
        assert jump < 1e-7, f"DCM jumps by {jump} m at t = {tb}"
        jump_e = np.abs(ref.ecmp(tb + eps) - ref.ecmp(tb - eps)).max()
        assert jump_e < 1e-6
    np.testing.assert_allclose(ref.dcm(ref.t_end_s), ref.plan.final_dcm_m, atol=1e-12)


def _dcm_backward_ode(ref: DcmReference, waypoints: np.ndarray, t_query: np.ndarray) -> np.ndarray:
    """ξ(t) by integrating eq. (13) backward from ξ_k with scipy (rtol 1e-11)."""
    plan = ref.plan

    def vrp(t):
        tb = ref.plan.t_start_s + np.concatenate(
            [[0], np.cumsum([s.duration_s for s in plan.segments])]
        )
        j = min(max(np.searchsorted(tb, t, side="right") - 1, 0), len(plan.segments) - 1)
        s = plan.segments[j]
        a = (t - tb[j]) / s.duration_s
        e = (1 - a) * waypoints[s.start_waypoint] + a * waypoints[s.end_waypoint]
        return e + np.array([0, 0, s.delta_z_m]), math.sqrt(s.delta_z_m / G)

    def rhs(t, xi):
        v, b = vrp(t)
        return (xi - v) / b

    # integrate segment by segment (the VRP has kinks at the boundaries)
    tb = ref.segment_start_times_s
    xi = np.array(plan.final_dcm_m)
    out = np.zeros((len(t_query), 3))
    for j in range(len(tb) - 2, -1, -1):
        sol = solve_ivp(rhs, (tb[j + 1], tb[j]), xi, dense_output=True, rtol=1e-11, atol=1e-13)
        mask = (t_query >= tb[j]) & (t_query <= tb[j + 1])
        if mask.any():
            out[mask] = sol.sol(t_query[mask]).T
        xi = sol.y[:, -1]
    return out


@pytest.mark.parametrize("dz", [0.9, VARIABLE_DZ])
def test_closed_form_and_coefficients_match_backward_integration(dz):
    """ξ^d (eq. 19) equals a numerical backward integration of eq. (13), and each
    column of C_ξ equals the response of that integration to a unit waypoint shift."""
    ref = _walk(dz)
    t_q = _interior_times(ref, 12, seed=2, margin=1e-3)
    w0 = np.array(ref.plan.waypoints_m)
    base = _dcm_backward_ode(ref, w0, t_q)
    np.testing.assert_allclose(ref.dcm(t_q), base, atol=1e-8)
    C = ref.coefficients(t_q)
    for i in (1, 2, 3):
        w = w0.copy()
        w[i, 0] += 1.0  # unit x shift of waypoint i
        col = _dcm_backward_ode(ref, w, t_q)[:, 0] - base[:, 0]
        np.testing.assert_allclose(C[:, i], col, atol=1e-7)
    # eq. (19) with the row: C_ξ · [e_1..e_k, ξ_k] + o ẑ
    rows = np.vstack([w0, ref.plan.final_dcm_m])
    recon = C @ rows
    recon[:, 2] += ref.z_offset_m(t_q)
    np.testing.assert_allclose(recon, ref.dcm(t_q), atol=1e-12)


def test_step_coefficients_are_in_open_unit_interval():
    ref = _walk(VARIABLE_DZ)
    for t in np.linspace(ref.t_start_s, ref.t_end_s, 400):
        c1, c2, i1, i2 = ref.step_coefficients(float(t))
        if i2 is None:
            continue
        assert 0.0 < c1 < 1.0 and 0.0 < c2 < 1.0, (t, c1, c2)
        assert c1 + c2 < 1.0 + 1e-12


def test_com_follows_eq15_and_converges_to_dcm():
    ref = _walk(VARIABLE_DZ)
    x0 = np.array([0.02, -0.01, 0.88])
    h = 1e-6
    for t in _interior_times(ref, 30, seed=3):
        fd = (ref.com(t + h, x0) - ref.com(t - h, x0)) / (2 * h)
        b = math.sqrt(_ecmp_independent(ref, t)[1] / G)
        np.testing.assert_allclose(fd, (ref.dcm(t) - ref.com(t, x0)) / b, atol=1e-6)
    # forward integration of eq. (15) with scipy as an independent reference
    tb = ref.segment_start_times_s
    x = x0.copy()
    for j in range(len(tb) - 1):
        b = ref.plan.segments[j].b_s
        sol = solve_ivp(
            lambda t, x, b=b: (ref.dcm(t) - x) / b, (tb[j], tb[j + 1]), x, rtol=1e-11, atol=1e-13
        )
        x = sol.y[:, -1]
        np.testing.assert_allclose(ref.com(tb[j + 1], x0), x, atol=1e-7)
    late = ref.t_end_s + 5.0
    assert np.linalg.norm(ref.com(late, x0) - ref.plan.final_dcm_m) < 1e-6
    assert np.linalg.norm(ref.com(ref.t_end_s, x0) - ref.dcm(ref.t_end_s)) < 0.05


def test_moving_a_waypoint_reuses_tables_and_matches_a_fresh_plan():
    ref = _walk(VARIABLE_DZ)
    moved = ref.with_waypoint(3, [0.33, -0.05, 0.05])
    assert moved._tables is ref._tables  # no recomputation of the coefficients
    w = np.array(ref.plan.waypoints_m)
    w[3] = [0.33, -0.05, 0.05]
    fresh = DcmReference.from_plan(
        DcmPlan(w, ref.plan.segments, None, ref.plan.t_start_s, ref.plan.names)
    )
    t = np.linspace(ref.t_start_s, ref.t_end_s, 50)
    np.testing.assert_allclose(moved.dcm(t), fresh.dcm(t), atol=1e-12)
    # the shift of ξ^d is the waypoint's column of C_ξ times the displacement (eq. 75)
    dshift = moved.dcm(t) - ref.dcm(t)
    c3 = ref.coefficients(t)[:, 3]
    np.testing.assert_allclose(dshift[:, 0], c3 * (0.33 - 0.30), atol=1e-12)
