"""Push-recovery law (eqs. 63-74): Fig. 16 of the paper as properties, the contract-1
``recover`` output, and the safe fallback when the ankle QP fails."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ecmp_viz.control.dcm import lyapunov_rate
from ecmp_viz.control.recovery import (
    RecoveryGains,
    RecoveryLaw,
    clip_into_polygon,
    hip_height_offset,
    recover_from_dict,
    support_polygon,
)
from ecmp_viz.errors import ScenarioError
from ecmp_viz.geometry import polygon as poly
from ecmp_viz.geometry.contacts import SurfaceContact
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.sets import project_kinds
from ecmp_viz.spatial import rotation_from_rpy

MASS = 79.2
DZ = 0.9
B = math.sqrt(DZ / 9.81)
ALL = ("cop", "friction", "torsion_upper", "torsion_lower")


def _feet(dx, dy, yaw, mu):
    return (
        SurfaceContact(
            "left", [dx, 0.1 + dy, 0.0], rotation_from_rpy(0, 0, yaw), 0.095, 0.0475, mu
        ),
        SurfaceContact(
            "right", [-dx, -0.1 - dy, 0.0], rotation_from_rpy(0, 0, -yaw), 0.095, 0.0475, mu
        ),
    )


def _setup(dx, dy, yaw, mu, single, tau, e_z):
    contacts = _feet(dx, dy, yaw, mu)
    if single:
        contacts = contacts[1:]
    com = np.mean([c.position for c in contacts], axis=0) + np.array([0.0, 0.0, 0.9])
    frame = Frame(MASS, com, B, e_z, tau, contacts)
    pg = project_kinds(frame, ALL, backend="reference").vertices
    return contacts, com, pg


frames = st.tuples(
    st.floats(-0.05, 0.05),  # dx
    st.floats(-0.03, 0.05),  # dy
    st.floats(-0.3, 0.3),  # yaw
    st.floats(0.2, 0.8),  # mu
    st.booleans(),  # single support
    st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-1, 1)),  # tau_c
    st.floats(-0.1, 0.03),  # e_z
)


@settings(max_examples=60, deadline=None)
@given(
    frames,
    st.floats(0, 2 * np.pi),
    st.floats(1e-4, 0.4),
    st.floats(2.0, 6.0),
    st.floats(0.1, 2.0),
)
def test_figure16_properties(fr, ang, mag, k_nom, k_hhv):
    contacts, com, pg = _setup(*fr[:5], np.array(fr[5]), fr[6])
    if len(pg) < 3 or abs(poly.area(pg)) < 1e-4:
        return  # no feasible set at this (e_z, τ_c)
    e_d = np.append(pg.mean(axis=0), 0.0)  # the planned eCMP, inside the set
    dxi = mag * np.array([np.cos(ang), np.sin(ang), 0.0])
    xi_d = e_d + [0, 0, DZ]
    law = RecoveryLaw.for_contacts(contacts, RecoveryGains(k_nom, k_hhv))
    cmd = law.step(com, B, MASS, xi_d + dxi, xi_d, e_d, fr[5], e_z_cmd_m=fr[6])
    assert not cmd.fallback
    e_nom = e_d[:2] + (1 + B * k_nom) * dxi[:2]  # eq. (63), recomputed here
    np.testing.assert_allclose(cmd.e_nom[:2], e_nom, atol=1e-12)
    sd_nom = poly.signed_distance(e_nom, pg)
    if sd_nom < -1e-4:  # e_nom feasible (with margin): commanded as is
        assert cmd.phase == "nominal"
        np.testing.assert_array_equal(cmd.e_cmd, cmd.e_nom)
    elif sd_nom > 1e-4:
        assert cmd.phase in ("ankle_saturated", "hip_height")
        assert abs(poly.signed_distance(cmd.e_ankle_xy, pg)) < 1e-6  # ankle-set boundary
        if cmd.phase == "ankle_saturated":
            np.testing.assert_array_equal(cmd.e_cmd[:2], cmd.e_ankle_xy)
    # V̇ recomputed from eq. (49) for the commanded eCMP; always converging
    d = dxi[:2]
    v_cmd = (d @ d - d @ (cmd.e_cmd[:2] - e_d[:2])) / B
    assert abs(v_cmd - cmd.vdot_cmd) <= 1e-9 * max(1.0, abs(v_cmd))
    assert cmd.vdot_cmd < 0.0
    assert cmd.vdot_cmd <= -k_hhv * (d @ d) * (1 - 1e-9) or cmd.phase == "nominal"
    assert cmd.vdot_cmd <= -min(k_nom, k_hhv) * (d @ d) * (1 - 1e-9)
    assert cmd.e_cmd[2] == fr[6]  # e_z_cmd as commanded


@settings(max_examples=100, deadline=None)
@given(
    st.tuples(st.floats(-1, 1), st.floats(-1, 1)).filter(lambda v: np.hypot(*v) > 1e-3),
    st.floats(-1, 1),
    st.floats(0.0, 3.0),
    st.floats(0.2, 0.4),
)
def test_hhv_offset_vanishes_at_the_switching_rate(dxi, perp, k_hhv, b):
    """Δe_hhv = 0 when V̇_ankle = V̇_hhv (eq. 72), and V̇(e_ankle + Δe_hhv) = V̇_hhv (eq. 71)."""
    d = np.array(dxi)
    n = np.array([-d[1], d[0]])
    de_ankle = (1 + b * k_hhv) * d + perp * n  # any e_ankle with V̇_ankle = V̇_hhv
    assert abs(lyapunov_rate(d, de_ankle, b) + k_hhv * d @ d) < 1e-9
    np.testing.assert_allclose(hip_height_offset(d, de_ankle, b, k_hhv), 0.0, atol=1e-12)
    other = 0.3 * d + perp * n
    off = hip_height_offset(d, other, b, k_hhv)
    assert abs(lyapunov_rate(d, other + off, b) + k_hhv * d @ d) < 1e-9
    np.testing.assert_allclose(off[0] * d[1] - off[1] * d[0], 0.0, atol=1e-12)  # along Δξ


@pytest.mark.parametrize("ang", [0.0, 0.7, np.pi / 2, 2.5, 4.0])
def test_commanded_ecmp_is_continuous_in_dcm_error(ang):
    contacts, com, pg = _setup(0.0, 0.0, 0.1, 0.4, False, np.array([1.0, -1.0, 0.2]), -0.02)
    e_d = np.append(pg.mean(axis=0), 0.0)
    xi_d = e_d + [0, 0, DZ]
    law = RecoveryLaw.for_contacts(contacts, RecoveryGains(4.0, 1.0))
    u = np.array([np.cos(ang), np.sin(ang), 0.0])
    step = 1e-3
    mags = np.arange(0.0, 0.35, step)
    cmds = [law.step(com, B, MASS, xi_d + m * u, xi_d, e_d, [1.0, -1.0, 0.2], -0.02) for m in mags]
    phases = [c.phase for c in cmds]
    assert {"nominal", "ankle_saturated", "hip_height"} <= set(phases)
    e = np.array([c.e_cmd[:2] for c in cmds])
    jumps = np.linalg.norm(np.diff(e, axis=0), axis=1)
    # slope at most (1 + b k_nom) along the ray, plus the ankle point sliding on the boundary
    assert jumps.max() < 3 * (1 + B * 4.0) * step, jumps.max()
    first_hhv = phases.index("hip_height")
    assert np.linalg.norm(cmds[first_hhv].delta_e_hhv_xy) < 3 * (1 + B * 4.0) * step
    assert all(c.vdot_cmd < 0 for c in cmds[1:])
    assert cmds[0].phase == "nominal" and cmds[0].vdot_cmd == 0.0  # Δξ = 0: the limit


def test_hhv_disabled_keeps_ankle_ecmp():
    contacts, com, pg = _setup(0.0, 0.0, 0.0, 0.4, True, np.zeros(3), 0.0)
    e_d = np.append(pg.mean(axis=0), 0.0)
    xi_d = e_d + [0, 0, DZ]
    law = RecoveryLaw.for_contacts(contacts, RecoveryGains(4.0, 1.0, hhv_enabled=False))
    cmd = law.step(com, B, MASS, xi_d + [0.3, 0, 0], xi_d, e_d, np.zeros(3), 0.0)
    assert cmd.phase == "ankle_saturated"
    np.testing.assert_array_equal(cmd.e_cmd[:2], cmd.e_ankle_xy)
    assert cmd.vdot_ankle > cmd.vdot_hhv  # would have switched on the hip/height strategies
    assert cmd.vdot_cmd == cmd.vdot_ankle


def test_failed_qp_falls_back_to_clipped_nominal(monkeypatch):
    contacts, com, _ = _setup(0.0, 0.0, 0.0, 0.4, False, np.zeros(3), 0.0)
    law = RecoveryLaw.for_contacts(contacts)
    monkeypatch.setattr(law.ankle_qp, "_solve_layout", lambda *a, **k: (None, -1, 0))
    e_d = np.array([0.0, 0.0, 0.0])
    xi_d = e_d + [0, 0, DZ]
    cmd = law.step(com, B, MASS, xi_d + [0.5, 0.1, 0], xi_d, e_d, np.zeros(3))
    assert cmd.fallback and cmd.ankle.status == "failed"
    sp = support_polygon(contacts)
    assert abs(poly.signed_distance(cmd.e_ankle_xy, sp)) < 1e-9  # clipped onto the boundary
    assert np.all(np.isfinite(cmd.e_cmd)) and cmd.vdot_cmd < 0
    assert law.ankle_qp.failures == 1


def test_clip_into_polygon():
    sq = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    np.testing.assert_allclose(clip_into_polygon([0.5, 0.2], sq, [0, 0]), [0.5, 0.2])
    np.testing.assert_allclose(clip_into_polygon([4.0, 2.0], sq, [0, 0]), [1.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(clip_into_polygon([4.0, 0.5], sq, [5, 5]), [1.0, 0.5], atol=1e-12)


SCENARIO = {
    "mass": 79.2,
    "com": [0.0, 0.0, 0.9],
    "delta_z": 0.9,
    "e_z": 0.0,
    "tau_c": [0.0, 0.0, 0.0],
    "dcm": [0.05, 0.0, 0.9],
    "dcm_desired": [0.0, 0.0, 0.9],
    "ecmp_desired": [0.0, 0.0, 0.0],
    "k_nom": 4.0,
    "k_hhv": 1.0,
    "contacts": [
        {
            "type": "surface",
            "name": "left_foot",
            "position": [0.0, 0.1, 0.0],
            "rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
            "half_length_x": 0.095,
            "half_length_y": 0.0475,
            "mu": 0.4,
            "f_min": 0.0,
        },
        {
            "type": "surface",
            "name": "right_foot",
            "position": [0.0, -0.1, 0.0],
            "rpy": [0, 0, 0],
            "half_length_x": 0.095,
            "half_length_y": 0.0475,
            "mu": 0.4,
        },
    ],
}


@pytest.mark.parametrize(
    "dcm_x, phase", [(0.01, "nominal"), (0.05, "ankle_saturated"), (0.15, "hip_height")]
)
def test_recover_from_dict_contract(dcm_x, phase):
    d = json.loads(json.dumps(SCENARIO))
    d["dcm"][0] = dcm_x
    out = recover_from_dict(d)
    assert set(out) == {"e_nom", "e_ankle", "e_cmd", "vdot", "phase"}
    assert set(out["vdot"]) == {"nom", "ankle", "hhv", "cmd"}
    assert out["phase"] == phase
    json.dumps(out)
    e_nom_x = (1 + B * 4.0) * dcm_x  # eq. (63)
    assert abs(out["e_nom"][0] - e_nom_x) < 1e-12 and out["e_nom"][1] == 0.0
    # feet 0.19 m long, e_z = 0, τ_c = 0: the ankle set's front edge is x = 0.095
    assert abs(out["e_ankle"][0] - min(e_nom_x, 0.095)) < 1e-5
    assert abs(out["vdot"]["hhv"] + 1.0 * dcm_x**2) < 1e-12
    if phase == "hip_height":
        assert abs(out["vdot"]["cmd"] - out["vdot"]["hhv"]) < 1e-12
        assert abs(out["e_cmd"][0] - (1 + B * 1.0) * dcm_x) < 1e-9  # eq. (73)


def test_recover_requires_gains_and_dcm():
    d = dict(SCENARIO)
    del d["k_nom"]
    with pytest.raises(ScenarioError, match="k_nom"):
        recover_from_dict(d)
    d = dict(SCENARIO)
    del d["dcm"], d["dcm_desired"]
    with pytest.raises(ScenarioError, match="dcm"):
        recover_from_dict(d)
