"""Friction and torsion of a tilted sole are read on the surface it stands on (issue: G1
slide), the CoP on the sole; the wrenches are built analytically in the surface's frame.

A sole stands flat on a support (the floor, or exp. #1's 12° wedge), then pivots by a
known angle about its heel edge, which stays on the support. The wrench is a force
through the heel edge's midpoint, |f_t| = (1 − δ) μ f_n in the support's frame (plus a
torsion τ_n about the support normal there): Coulomb (eq. 3) gives the sliding margin
δ exactly, the CoP is on the heel edge (tilting margin 0), and the edge's torsion limit
(eqs. 6-9 with the CoP on the edge, tests/test_autopsy_contact_state.py's diamond) is
μ~ p_y^max f_n.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import HX, HY, MASS, foot

from ecmp_viz.analysis.contact_series import ContactTrack, track_states
from ecmp_viz.analysis.contact_state import REL_TOL, support_rotations, surface_margins
from ecmp_viz.spatial import GRAVITY_MPS2, rotation_from_rpy

MU = 0.1
FN = 300.0
N_FLAT, N_TILT = 20, 20
T = np.arange(N_FLAT + N_TILT) * 0.002
WEDGE = (math.radians(12.0), 0.0, 0.4)  # roll 12° (exp. #1's wedge), yawed
FLOOR = (0.0, 0.0, 0.4)


def _series(support_rpy, tilt_deg, delta, tau_rel=0.0, slide_dir_deg=210.0):
    """Sole poses and world wrenches: N_FLAT flat samples, then N_TILT pivoted by tilt_deg
    (toe up) about the heel edge; the tilted samples carry |f_t| = (1 − delta) μ f_n and
    τ_n = tau_rel μ~ HY f_n about the support normal through the heel edge's midpoint."""
    S0 = rotation_from_rpy(*support_rpy)
    n = S0[:, 2]
    a = math.radians(slide_dir_deg)
    # a tangent of the support; 210°: friction opposing a forward slide, as in the G1 case
    u = math.cos(a) * S0[:, 0] + math.sin(a) * S0[:, 1]
    heel = np.array([0.2, 0.1, 0.05])  # the heel edge's midpoint, on the support
    c = foot("left", heel, mu=MU)
    pos, R, w = [], [], []
    for k in range(len(T)):
        tilted = k >= N_FLAT
        Rk = S0 @ rotation_from_rpy(0.0, -math.radians(tilt_deg) if tilted else 0.0, 0.0)
        pk = heel + Rk @ np.array([HX, 0.0, 0.0])
        ratio = (1.0 - delta) * MU if tilted else 0.5 * MU
        f = FN * (n + ratio * u)
        tau_n = tau_rel * c.mu_tilde * HY * FN if tilted else 0.0
        at = heel if tilted else pk  # flat: through the sole centre (CoP centred)
        tau = tau_n * n + np.cross(at - pk, f)  # about the sole centre pk
        pos.append(pk)
        R.append(Rk)
        w.append(np.concatenate([f, tau]))
    return c, np.array(pos), np.array(R), np.array(w)


def _states(c, pos, R, w):
    n = len(T)
    tr = ContactTrack(c, np.ones(n, bool), np.ones(n, bool), pos, R, w)
    return track_states(T, tr, MASS)


@pytest.mark.parametrize("support", [FLOOR, WEDGE], ids=["floor", "wedge"])
@pytest.mark.parametrize("tilt_deg", [0.73, 5.0, 20.0])
def test_a_tilted_sole_at_the_surface_friction_limit_slides(support, tilt_deg):
    c, pos, R, w = _series(support, tilt_deg, delta=0.0)
    st = _states(c, pos, R, w)
    for s in st[N_FLAT:]:
        assert s.tilting and s.margins["tilting"] == pytest.approx(0.0, abs=1e-9)  # sole
        assert s.sliding and s.margins["sliding"] == pytest.approx(0.0, abs=1e-9)  # surface
    for s in st[:N_FLAT]:  # flat, CoP centred, half the cone
        assert not s.saturated and s.margins["sliding"] == pytest.approx(0.5, abs=1e-9)
    _sole_frame_reads_otherwise(c, R, w, 0.0)


def _sole_frame_reads_otherwise(c, R, w, delta):
    """The tilted sole's own frame (the former reading) misses the surface's margin by more
    than the tolerance: inside the cone when the heel-rocking foot slides (small tilts),
    beyond it at 20°."""
    sole = surface_margins(c, R[N_FLAT:], w[N_FLAT:], MASS * GRAVITY_MPS2)["sliding"]
    assert np.all(np.abs(sole - delta) > REL_TOL), sole[:3]


@pytest.mark.parametrize("support", [FLOOR, WEDGE], ids=["floor", "wedge"])
@pytest.mark.parametrize("tilt_deg", [0.73, 5.0, 20.0])
def test_a_tilted_sole_inside_the_surface_cone_does_not_slide(support, tilt_deg):
    c, pos, R, w = _series(support, tilt_deg, delta=2 * REL_TOL)
    for s in _states(c, pos, R, w)[N_FLAT:]:
        assert s.tilting and not s.sliding
        assert s.margins["sliding"] == pytest.approx(2 * REL_TOL, abs=1e-9)
    _sole_frame_reads_otherwise(c, R, w, 2 * REL_TOL)


@pytest.mark.parametrize("tilt_deg", [5.0, 20.0])
@pytest.mark.parametrize("upper", [True, False])
def test_a_sole_on_its_heel_edge_twists_at_the_edge_torsion_limit(tilt_deg, upper):
    """τ_n about the surface normal through the edge: limit μ~ p_y^max f_n (a line contact
    of half-length p_y^max), margin 1 − |τ_n|/(μ~ p_y^max f_n) relative to μ~ p_y^max f_n
    scaled by the footprint's μ~ (p_x' + p_y') f_n, p_x' = p_x^max cos(tilt)."""
    sgn = 1.0 if upper else -1.0
    fam, other = (
        ("twisting_upper", "twisting_lower") if upper else ("twisting_lower", "twisting_upper")
    )
    xp = HX * math.cos(math.radians(tilt_deg))
    for rel, active in ((1.0, True), (1.0 - 3 * REL_TOL * (xp + HY) / HY, False)):
        c, pos, R, w = _series(FLOOR, tilt_deg, delta=1.0, tau_rel=sgn * rel)  # f_t = 0
        for s in _states(c, pos, R, w)[N_FLAT:]:
            expect = (1.0 - rel) * HY / (xp + HY)
            assert s.margins[fam] == pytest.approx(expect, abs=1e-9), (rel, s.margins)
            assert getattr(s, fam) is active and not getattr(s, other)


def test_untilted_soles_read_as_before():
    """A flat sole (any support): the held support frame is the sole's own, so every
    margin equals the sole-frame one (the demo logs' feet)."""
    rng = np.random.default_rng(3)
    for support in (FLOOR, WEDGE):
        c, pos, R, w = _series(support, 0.0, delta=0.0)
        w = w + rng.normal(0.0, 5.0, w.shape)
        st = _states(c, pos, R, w)
        ref = surface_margins(c, R, w, MASS * GRAVITY_MPS2)
        for k, s in enumerate(st):
            for fam, v in ref.items():
                assert s.margins[fam] == pytest.approx(float(v[k]), abs=1e-12), (fam, k)


def test_the_support_is_held_across_a_bounce_and_vertical_only_without_a_flat_sample():
    S0 = rotation_from_rpy(*WEDGE)
    tilted = S0 @ rotation_from_rpy(0.0, -0.3, 0.0)
    R = np.array([S0] * 5 + [tilted] * 3 + [tilted] * 4)
    loaded = np.array([True] * 8 + [False] + [True] * 3)  # run 2 starts tilted
    flat = np.array([True] * 5 + [False] * 7)
    out = support_rotations(R, loaded, flat)
    for k in (0, 6, 10, 11):  # run 1's flat samples, its tilt, the bounce after the lift
        np.testing.assert_allclose(out[k][:, 2], S0[:, 2], atol=1e-12)
    np.testing.assert_allclose(out[8], R[8], atol=0)  # unloaded: the sole's
    # the in-plane axes follow the sole's yaw: x stays in the sole's x-z plane
    assert abs(float(out[6][:, 0] @ tilted[:, 1])) < 1e-12
    none = support_rotations(R, loaded, np.zeros(len(R), bool))
    for k in (0, 6, 10):
        np.testing.assert_allclose(none[k][:, 2], [0.0, 0.0, 1.0], atol=1e-12)
