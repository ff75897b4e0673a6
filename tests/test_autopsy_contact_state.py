"""Contact states (issue 11) on hand-built wrenches on, just inside and just outside each
family's boundary, with the boundaries written from the paper's formulas (eqs. 2-9), and
on sole pose series whose motion is known by construction."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import HX, HY, MASS, foot, frame

from ecmp_viz.analysis.contact_state import (
    LIFT_REL,
    REL_TOL,
    contact_states,
    kinematic_contact_states,
)
from ecmp_viz.spatial import rotation_from_rpy

FZ = 500.0
MU = 0.4
MT = MU / math.sqrt(2.0)  # μ~ (sec. 2.2)
TAU_MAX = MT * (HX + HY) * FZ  # eqs. (6)-(9) at a centred CoP without tangential force
# "just inside" = inside by twice the tolerance; "within tolerance" = inside by half of it
INSIDE, WITHIN, OUTSIDE = 2 * REL_TOL, 0.5 * REL_TOL, -0.02


def _local_wrench(cop=(0.0, 0.0), ft=(0.0, 0.0), tau_n=0.0, fz=FZ):
    """(f, τ) in contact coordinates for a CoP p: τ_x = p_y f_z, τ_y = −p_x f_z (eq. 4)."""
    px, py = cop
    return np.array([ft[0], ft[1], fz, py * fz, -px * fz, tau_n])


def _state(wl, rpy=(0.0, 0.0, 0.0), **kw):
    c = foot("left", (0.1, 0.2, 0.03), rpy=rpy, mu=MU, **kw)
    R = c.R_world_contact
    w = np.concatenate([R @ wl[:3], R @ wl[3:]])  # world-aligned wrench as logged
    (s,) = contact_states(frame([c]), [w])
    return s


RPYS = [(0.0, 0.0, 0.0), (0.1, -0.21, 0.7)]  # flat, and a tilted, yawed sole


@pytest.mark.parametrize("rpy", RPYS)
@pytest.mark.parametrize("axis,edge", [(0, HX), (0, -HX), (1, HY), (1, -HY)])
def test_tilting_on_each_cop_edge(rpy, axis, edge):
    half = HX if axis == 0 else HY
    sign = math.copysign(1.0, edge)
    for delta, active in ((0.0, True), (INSIDE, False), (WITHIN, True), (OUTSIDE, True)):
        cop = [0.0, 0.0]
        cop[axis] = edge - sign * delta * half  # margin = delta (relative to the half-extent)
        s = _state(_local_wrench(cop=tuple(cop)), rpy)
        assert s.tilting is active, (axis, edge, delta, s.margins)
        assert s.margins["tilting"] == pytest.approx(delta, abs=1e-9)
        assert not s.sliding and not s.lifting and s.source == "wrench"


def test_tilting_uses_the_reduced_cop_box():
    cb = (-0.05, 0.05, -HY, HY)  # experiment #2: p_x within ±5 cm
    s = _state(_local_wrench(cop=(0.05, 0.0)), cop_bounds=cb)
    assert s.tilting and s.margins["tilting"] == pytest.approx(0.0, abs=1e-9)
    assert not _state(_local_wrench(cop=(0.05, 0.0))).tilting  # the full foot: 0.095


@pytest.mark.parametrize("rpy", RPYS)
@pytest.mark.parametrize("direction_deg", [0.0, 45.0, 200.0])
def test_sliding_on_the_coulomb_cone(rpy, direction_deg):
    """Eq. (3): ‖f_t‖ <= μ f_z, in any tangential direction (the cone, not the pyramid)."""
    u = np.array([math.cos(math.radians(direction_deg)), math.sin(math.radians(direction_deg))])
    for delta, active in ((0.0, True), (INSIDE, False), (WITHIN, True), (OUTSIDE, True)):
        ft = (1.0 - delta) * MU * FZ * u
        s = _state(_local_wrench(ft=tuple(ft)), rpy)
        assert s.sliding is active, (direction_deg, delta)
        assert s.margins["sliding"] == pytest.approx(delta, abs=1e-9)
        assert not s.tilting


@pytest.mark.parametrize("rpy", RPYS)
@pytest.mark.parametrize("upper", [True, False])
def test_twisting_at_the_torsion_limits(rpy, upper):
    """τ_n limits of eqs. (6)-(9) at a centred CoP: ±μ~ (p_x + p_y) f_z."""
    sgn = 1.0 if upper else -1.0
    for delta, active in ((0.0, True), (INSIDE, False), (WITHIN, True), (OUTSIDE, True)):
        s = _state(_local_wrench(tau_n=sgn * (1.0 - delta) * TAU_MAX), rpy)
        flag, other = (
            (s.twisting_upper, s.twisting_lower)
            if upper
            else (
                s.twisting_lower,
                s.twisting_upper,
            )
        )
        assert flag is active and not other, (upper, delta, s.margins)
        fam = "twisting_upper" if upper else "twisting_lower"
        assert s.margins[fam] == pytest.approx(delta, abs=1e-9)
        assert s.twisting is active and not s.tilting and not s.sliding


def test_torsion_limit_shrinks_with_the_cop_offset():
    """Corner-force model (Appendix B): with the CoP at (p_x, 0) the upper limit is
    μ~ (p_x^max + p_y^max − |p_x|) f_z (the diamond |p_x| + |τ|/(μ~ f_z) <= p_x^max + p_y^max)."""
    px = 0.05
    lim = MT * (HX + HY - px) * FZ
    assert _state(_local_wrench(cop=(px, 0.0), tau_n=lim)).twisting_upper
    assert not _state(_local_wrench(cop=(px, 0.0), tau_n=lim * (1 - 3 * REL_TOL))).twisting_upper


def test_lifting_at_the_unilateral_limit():
    weight = MASS * 9.81
    for fz, lifting in (
        (0.0, True),
        (0.5 * LIFT_REL * weight, True),
        (2 * LIFT_REL * weight, False),
    ):
        s = _state(
            _local_wrench(fz=fz, cop=(HX, 0.0))
        )  # CoP "on the edge" is meaningless when lifting
        assert s.lifting is lifting
        if lifting:
            assert not s.saturated and math.isnan(s.margins["tilting"])
    assert _state(_local_wrench(fz=-50.0)).lifting  # pulling on the floor: beyond eq. (2)


def test_missing_wrench_is_unknown_and_json_is_finite():
    c = foot("left", (0.0, 0.1, 0.0))
    (s,) = contact_states(frame([c]), [None])
    assert s.source == "unknown" and not s.saturated
    j = _state(_local_wrench(fz=0.0)).to_json()
    assert set(j) == {
        "contact",
        "tilting",
        "sliding",
        "twisting_upper",
        "twisting_lower",
        "lifting",
        "source",
        "margins",
    }
    assert j["margins"]["tilting"] is None  # NaN is not JSON


# --- without wrenches: sole kinematics -------------------------------------------------

T = np.arange(0.0, 0.5, 0.002)


def _kin(pos, R):
    return kinematic_contact_states("foot", T, pos, R, HX, HY)


def test_kinematics_quiet_foot_is_not_saturated():
    pos = np.tile([0.0, 0.1, 0.0], (len(T), 1)) + 1e-5 * np.sin(50 * T)[:, None]
    st = _kin(pos, np.tile(np.eye(3), (len(T), 1, 1)))
    assert not any(s.saturated or s.lifting for s in st) and st[0].source == "kinematics"


def test_kinematics_sliding_foot():
    pos = np.column_stack([0.2 * T, np.full(len(T), 0.1), np.zeros(len(T))])  # 0.2 m/s slip
    st = _kin(pos, np.tile(np.eye(3), (len(T), 1, 1)))
    assert all(s.sliding and not s.tilting and not s.twisting for s in st)


def test_kinematics_tipping_about_the_toe_edge():
    """Rotation about the toe edge at 1 rad/s: the edge corners stay put (no slip)."""
    ang = 1.0 * T
    R = np.array([rotation_from_rpy(0.0, a, 0.0) for a in ang])  # heel up: pitch about +y
    toe = np.array([HX, 0.0, 0.0])
    pos = toe - np.einsum("nij,j->ni", R, toe)  # keep the toe edge's midpoint fixed
    st = _kin(pos, R)
    assert all(s.tilting and not s.sliding and not s.lifting for s in st[2:-2])


def test_kinematics_slow_tip_is_seen_by_its_angle():
    """A tip at 0.2 rad/s (below TILT_RADPS): tilting once the sole is inclined 2°, at 0.175 s."""
    from ecmp_viz.analysis.contact_state import TILT_RAD, TILT_RADPS

    rate = 0.2
    assert rate < TILT_RADPS
    R = np.array([rotation_from_rpy(0.0, rate * t, 0.0) for t in T])
    toe = np.array([HX, 0.0, 0.0])
    pos = toe - np.einsum("nij,j->ni", R, toe)
    st = _kin(pos, R)
    t_on = TILT_RAD / rate
    assert not any(s.tilting for s, t in zip(st, T) if t < t_on - 0.01)
    assert all(s.tilting and not s.sliding for s, t in zip(st, T) if t > t_on + 0.01)


@pytest.mark.parametrize("rate,upper", [(-1.0, True), (1.0, False)])
def test_kinematics_twisting_sign(rate, upper):
    R = np.array([rotation_from_rpy(0.0, 0.0, rate * t) for t in T])
    st = _kin(np.tile([0.0, 0.1, 0.0], (len(T), 1)), R)
    mid = st[5:-5]
    assert all(s.twisting_upper is upper and s.twisting_lower is not upper for s in mid)


def test_kinematics_lifted_foot():
    z = np.where(T > 0.25, 0.05, 0.0)
    pos = np.column_stack([np.zeros(len(T)), np.full(len(T), 0.1), z])
    st = _kin(pos, np.tile(np.eye(3), (len(T), 1, 1)))
    assert not st[10].lifting and st[-10].lifting and not st[-10].saturated
