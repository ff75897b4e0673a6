"""Step strategy (eqs. 75-78): the eq. (75) identity against an independent
propagation of the measured DCM, clipping reported as saturation, the trigger."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ecmp_viz.control.planner import DcmReference, plan_from_footsteps
from ecmp_viz.control.step import (
    StepError,
    StepLimits,
    adjust_step,
    required_shifts,
    step_in_place_triggered,
)

DZ = 0.9
B = math.sqrt(DZ / 9.81)
# walking, step 0.15 m, T_SS 0.9 s, T_DS 0.3 s (experiment #3); left foot stance first
STEPS = np.array([[0.0, 0.1, 0.0], [0.15, -0.1, 0.0], [0.30, 0.1, 0.0], [0.45, -0.1, 0.0]])
REF = DcmReference.from_plan(
    plan_from_footsteps(STEPS, 0.9, 0.3, DZ, initial_ecmp_m=[0.0, 0.0, 0.0], t_initial_s=0.6)
)
# single support on step1 (right foot, index 2): [1.8, 2.7]; the left foot swings to step2
T_SS0, T_SS1 = 1.8, 2.7
WIDE = StepLimits(reach_x_m=0.6, reach_y_m=0.6, min_lateral_m=0.05, max_swing_speed_mps=100.0)


def _propagate(xi0, e, t0, t1):
    """Measured DCM under a constant eCMP e: ξ(t1) = v + (ξ0 − v) e^{(t1−t0)/b} (eq. 13)."""
    v = np.asarray(e, float) + [0, 0, DZ]
    return v + (np.asarray(xi0, float) - v) * math.exp((t1 - t0) / B)


@settings(max_examples=60, deadline=None)
@given(
    st.floats(T_SS0 + 0.01, T_SS1 - 0.05),
    st.tuples(st.floats(-0.08, 0.08), st.floats(-0.08, 0.08)),
    st.tuples(st.floats(-0.03, 0.03), st.floats(-0.02, 0.02)),
)
def test_eq75_identity_end_of_step(t, dxi, de_ankle):
    """With e_1 → e_1 + Δe_1, e_2 → e_2 + Δe_2 the updated reference predicts, at the end
    of the single support, the DCM the robot reaches by holding e_cmd = e_1 + Δe_ankle."""
    xi = REF.dcm(t) + np.array([dxi[0], dxi[1], 0.0])
    adj = adjust_step(REF, t, xi, de_ankle, STEPS[1, :2], +1, WIDE)
    assert adj.current_waypoint == 2 and adj.next_waypoint == 3
    if not any(adj.saturated):
        assert adj.phase in ("none", "step_adjusting")
        np.testing.assert_allclose(adj.residual_dcm_error_xy, 0.0, atol=1e-12)
    else:
        assert adj.phase == "step_saturated"
    res = adj.residual_dcm_error_xy
    model = adj.reference_with_ankle_shift()
    np.testing.assert_allclose(model.dcm(t)[:2], xi[:2] - res, atol=1e-12)
    e_cmd = REF.plan.waypoints_m[2].copy()
    e_cmd[:2] += adj.delta_e1_xy  # Δe_ankle, or the smaller Δe_1 if the ankle suffices
    measured_end = _propagate(xi, e_cmd, t, T_SS1)
    # what the adjusted reference does not absorb diverges with e^{Δt/b}, nothing else
    growth = math.exp((T_SS1 - t) / B)
    np.testing.assert_allclose(measured_end[:2] - model.dcm(T_SS1)[:2], res * growth, atol=1e-9)
    # the tracked reference moves only the touchdown, by C_ξ,2 Δp_T at this instant
    shift = adj.reference.dcm(t)[:2] - REF.dcm(t)[:2]
    np.testing.assert_allclose(shift, adj.c2 * adj.delta_touchdown_xy, atol=1e-12)
    np.testing.assert_allclose(adj.touchdown_xy, STEPS[2, :2] + adj.delta_touchdown_xy)


def test_ankle_alone_suffices_means_no_step():
    t = 2.0
    c1 = REF.step_coefficients(t)[0]
    dxi = np.array([0.01, -0.004])
    de1, de2 = required_shifts(dxi, dxi / c1 * 1.5, c1, 0.3)
    np.testing.assert_allclose(de1, dxi / c1)  # eq. (76)
    np.testing.assert_array_equal(de2, 0.0)
    # opposite-sign ankle offset: the step takes it all
    de1, de2 = required_shifts(dxi, -dxi, c1, 0.3)
    np.testing.assert_allclose(de2, (dxi + c1 * dxi) / 0.3)  # eq. (77)


def test_clipping_is_reported_as_saturation():
    t = 2.2
    limits = StepLimits(reach_x_m=0.35, reach_y_m=0.4, min_lateral_m=0.12, max_swing_speed_mps=1.5)
    stance = STEPS[1, :2]  # right foot; the left foot lands on +y
    # a large push to the right (−y) asks for a touchdown crossing into the stance foot
    xi = REF.dcm(t) + np.array([0.0, -0.12, 0.0])
    adj = adjust_step(REF, t, xi, [0.0, -0.01], stance, +1, limits)
    assert adj.phase == "step_saturated" and adj.saturated == (False, True)
    assert adj.touchdown_xy[1] == pytest.approx(stance[1] + 0.12)  # self-collision margin
    assert np.linalg.norm(adj.residual_dcm_error_xy) > 0.01
    # a large forward push is clipped by the leg reach
    xi = REF.dcm(t) + np.array([0.2, 0.0, 0.0])
    adj = adjust_step(REF, t, xi, [0.01, 0.0], stance, +1, limits)
    assert adj.saturated[0] and adj.touchdown_xy[0] == pytest.approx(stance[0] + 0.35)
    # swing speed: 0.05 s before touchdown the foot can move 7.5 cm at most
    t = T_SS1 - 0.05
    xi = REF.dcm(t) + np.array([0.06, 0.0, 0.0])
    adj = adjust_step(REF, t, xi, [0.0, 0.0], stance, +1, limits, swing_foot_xy=STEPS[2, :2])
    assert adj.saturated[0] and adj.delta_touchdown_xy[0] == pytest.approx(1.5 * 0.05)
    # a small push needs no clipping
    adj = adjust_step(REF, 2.2, REF.dcm(2.2) + [0.01, 0, 0], [0.002, 0], stance, +1, limits)
    assert adj.phase == "step_adjusting" and not any(adj.saturated)


def test_reach_disc_and_swing_box_clip_the_touchdown():
    """A touchdown inside the box but out of the leg's reach moves onto the reach disc
    (saturation); a swing box (where the foot can still get to) wins over the box."""
    t = 2.2
    stance = STEPS[1, :2]
    xi = REF.dcm(t) + np.array([-0.15, 0.08, 0.0])  # back and out: far from the hip
    free = adjust_step(REF, t, xi, [0.0, 0.0], stance, +1, WIDE)
    hip = STEPS[2, :2] + np.array([0.0, -0.02])
    adj = adjust_step(REF, t, xi, [0.0, 0.0], stance, +1, WIDE, reach_disc=(hip, 0.15))
    assert np.linalg.norm(free.touchdown_xy - hip) > 0.15
    assert np.linalg.norm(adj.touchdown_xy - hip) == pytest.approx(0.15, abs=1e-6)
    assert adj.phase == "step_saturated" and any(adj.saturated)
    d_free, d_adj = free.touchdown_xy - hip, adj.touchdown_xy - hip
    assert float(d_free @ d_adj) / (np.linalg.norm(d_free) * 0.15) > 0.999  # radially
    box = np.array([[0.25, 0.28], [0.2, 0.3]])  # the foot is heading forward
    adj = adjust_step(REF, t, xi, [0.0, 0.0], stance, +1, WIDE, swing_box_xy=box)
    assert adj.touchdown_xy[0] == pytest.approx(0.25) and adj.saturated[0]
    assert box[1, 0] <= adj.touchdown_xy[1] <= box[1, 1]


def test_no_next_waypoint_raises():
    with pytest.raises(StepError):
        adjust_step(REF, REF.t_end_s - 0.01, REF.dcm(REF.t_end_s), [0, 0], [0.45, -0.1], 1)


def test_step_in_place_trigger():
    d = np.array([0.05, 0.0])
    k_step, k_hhv = 2.0, 1.0
    v_step = -k_step * d @ d
    assert step_in_place_triggered(d, v_step + 1e-6, k_step, k_hhv)
    assert not step_in_place_triggered(d, v_step - 1e-6, k_step, k_hhv)
    assert not step_in_place_triggered(np.zeros(2), 1.0, k_step, k_hhv)
    with pytest.raises(StepError):
        step_in_place_triggered(d, 0.0, 0.5, k_hhv)  # k_step must exceed k_hhv


def test_followers_move_the_rest_point_with_the_touchdown():
    """Step in place (sec. 5.2.2): the rest point between the feet moves with the
    touchdown (fraction 0.5), so eq. (75)'s C_ξ,2 includes it and eq. (77) asks for a
    smaller touchdown shift; the moved reference still reproduces the measured DCM."""
    from ecmp_viz.control.gait import Footstep, reference_for

    feet = {"left": np.array([0.02, 0.09, 0.0]), "right": np.array([0.02, -0.09, 0.0])}
    steps = [Footstep("left", feet["left"]), Footstep("right", feet["right"])]
    ref = reference_for(steps, feet, DZ, 0.4, 0.1, 1e-3, 1.0, 0.0)
    t = 0.15  # single support on the left foot (waypoint 1); the right foot lands on 2
    xi = ref.dcm(t) + np.array([-0.03, -0.01, 0.0])
    plain = adjust_step(ref, t, xi, [0.0, 0.0], feet["left"][:2], -1, WIDE)
    moved = adjust_step(ref, t, xi, [0.0, 0.0], feet["left"][:2], -1, WIDE, followers={3: 0.5})
    assert not any(plain.saturated) and not any(moved.saturated)
    assert moved.c2 > plain.c2 and moved.c1 == plain.c1
    np.testing.assert_allclose(moved.delta_e2_xy, plain.delta_e2_xy * plain.c2 / moved.c2)
    np.testing.assert_allclose(moved.residual_dcm_error_xy, 0.0, atol=1e-12)
    np.testing.assert_allclose(moved.reference_with_ankle_shift().dcm(t)[:2], xi[:2], atol=1e-12)
    wp0, wp1 = ref.plan.waypoints_m, moved.reference.plan.waypoints_m
    np.testing.assert_allclose(wp1[3, :2] - wp0[3, :2], 0.5 * moved.delta_touchdown_xy)
    np.testing.assert_allclose(
        moved.reference.plan.final_dcm_m[:2] - ref.plan.final_dcm_m[:2],
        0.5 * moved.delta_touchdown_xy,
    )
    # without followers the walking behaviour is unchanged (only e_2 moves)
    np.testing.assert_array_equal(plain.reference.plan.waypoints_m[3], wp0[3])
