"""One fall rule for a simulated run, the log autopsy and the live session.

A run "fell" when a body other than the end effectors touched the world
(only a simulation sees that) or when the CoM/trunk pass the autopsy's pose
rule (``ecmp_viz.analysis.autopsy.fall_rule_mask``). Synthetic records with a
known crossing time check each branch; the times are computed here from the
geometry of the records, not read from the code.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecmp_viz.analysis.autopsy import FALL_COM_FRAC, FALL_TILT_COM_FRAC, FALL_TILT_DEG
from ecmp_viz.sim.metrics import fall, outcome

DT = 1e-3
Z0 = 0.9


def _record(n: int = 2000, com_z=None, pitch_rad=None, touched_from: int | None = None) -> dict:
    t = np.arange(n) * DT
    com = np.zeros((n, 3))
    com[:, 2] = Z0 if com_z is None else com_z(t)
    pitch = np.zeros(n) if pitch_rad is None else pitch_rad(t)
    quat = np.stack([np.cos(pitch / 2), 0 * pitch, np.sin(pitch / 2), 0 * pitch], 1)
    other = np.zeros(n, int)
    if touched_from is not None:
        other[touched_from:] = 1
    sole = np.zeros((n, 3))
    return {
        "time_ns": (t * 1e9).astype(np.int64),
        "com": com,
        "base_quat_wxyz": quat,
        "other_contacts": other,
        "dcm": com.copy(),
        "dcm_desired": com.copy(),
        "left_sole_pos": sole,
        "right_sole_pos": sole,
        "left_sole_tilt": np.zeros(n),
        "right_sole_tilt": np.zeros(n),
        "qp_status": np.ones(n, int),
        "meta": {"push": None},
    }


def test_upright_run_did_not_fall():
    rec = _record()
    assert fall(rec) == (None, None)
    out = outcome(rec)
    assert not out.fell and out.fall_time_s is None and out.fall_rule is None and out.recovered


def test_com_drop_without_body_contact_is_a_fall():
    # the CoM sinks linearly from t = 0.5 s at 0.3 m/s: it crosses FALL_COM_FRAC·z0 at
    # t = 0.5 + (1 - FALL_COM_FRAC)·z0 / 0.3 (the arm hanging on a bar never touches)
    rec = _record(com_z=lambda t: Z0 - 0.3 * np.clip(t - 0.5, 0, None))
    t_cross = 0.5 + (1 - FALL_COM_FRAC) * Z0 / 0.3
    t_fall, rule = fall(rec)
    assert rule == "com_height" and t_fall == pytest.approx(t_cross, abs=2 * DT)
    out = outcome(rec)
    assert out.fell and not out.recovered and out.fall_rule == "com_height"


def test_trunk_tipping_over_is_a_fall_before_the_com_is_low():
    # pitch grows at 1 rad/s from t = 0.2 s; the CoM sinks slowly, so the tilt rule fires
    # first, where both tilt > FALL_TILT_DEG and z < FALL_TILT_COM_FRAC·z0 hold
    def z(t):
        return Z0 - 0.2 * np.clip(t - 0.2, 0, None)

    rec = _record(com_z=z, pitch_rad=lambda t: 1.0 * np.clip(t - 0.2, 0, None))
    t_tilt = 0.2 + math.radians(FALL_TILT_DEG)
    t_low = 0.2 + (1 - FALL_TILT_COM_FRAC) * Z0 / 0.2
    t_fall, rule = fall(rec)
    assert rule == "trunk_tilt" and t_fall == pytest.approx(max(t_tilt, t_low), abs=2 * DT)


def test_body_contact_counts_when_it_comes_first():
    rec = _record(com_z=lambda t: Z0 - 0.3 * np.clip(t - 0.5, 0, None), touched_from=300)
    assert fall(rec) == (pytest.approx(0.3), "body_contact")


MASS = 90.0
G = 9.81


def _bow(n: int = 3000, feet_frac: float = 1.0) -> dict:
    """A bow the robot comes back from: the pitch rises as a cosine bump to 70° (over
    0.5-2.5 s) and the CoM sinks as a cosine bump to 0.78 z0, both soles on the
    floor carrying ``feet_frac`` of m (g + z̈) (z̈ of the bump, analytic)."""
    T0, T1, H = 0.5, 2.5, 0.22 * Z0

    def bump(t):
        x = np.clip((t - T0) / (T1 - T0), 0.0, 1.0)
        return 0.5 - 0.5 * np.cos(2 * np.pi * x)

    rec = _record(n, com_z=lambda t: Z0 - H * bump(t), pitch_rad=lambda t: np.radians(70) * bump(t))
    t = rec["time_ns"] * 1e-9
    w = 2 * np.pi / (T1 - T0)
    inside = (t > T0) & (t < T1)
    vz = np.where(inside, -H * 0.5 * w * np.sin(w * (t - T0)), 0.0)
    zdd = np.where(inside, -H * 0.5 * w * w * np.cos(w * (t - T0)), 0.0)
    rec["com_vel"] = np.stack([0 * t, 0 * t, vz], 1)
    fz = feet_frac * MASS * (G + zdd)
    for s in ("left_sole", "right_sole"):
        rec[f"wrench_{s}"] = np.zeros((n, 6))
        rec[f"wrench_{s}"][:, 2] = 0.5 * fz
    rec["wrench_right_hand"] = np.zeros((n, 6))
    rec["meta"] = {"push": None, "mass_kg": MASS}
    return rec


def _old_rule_fires(rec: dict) -> bool:
    """The pose condition alone (the old rule) on the record's geometry."""
    z = rec["com"][:, 2]
    w, y = rec["base_quat_wxyz"][:, 0], rec["base_quat_wxyz"][:, 2]
    tilt = np.degrees(2 * np.arctan2(np.abs(y), w))
    low = z < FALL_COM_FRAC * Z0
    return bool(np.any(low | ((tilt > FALL_TILT_DEG) & (z < FALL_TILT_COM_FRAC * Z0))))


def test_a_bow_on_the_feet_that_it_comes_back_from_is_no_fall():
    rec = _bow()
    assert _old_rule_fires(rec)
    assert fall(rec) == (None, None)
    out = outcome(rec)
    assert not out.fell and out.recovered, out
    # without wrenches: the pose condition ended before the run did
    for k in ("wrench_left_sole", "wrench_right_sole", "wrench_right_hand"):
        del rec[k]
    assert fall(rec) == (None, None)


def test_a_bow_whose_feet_stop_carrying_it_is_a_fall_from_its_start():
    # the soles carry 0.3 of m (g + z̈): something else carries the rest. Fall time: the
    # first sample of the pose run, where the tilt first exceeds 45° with z < 0.85 z0
    rec = _bow(feet_frac=0.3)
    t = rec["time_ns"] * 1e-9
    x = (t - 0.5) / 2.0
    b = 0.5 - 0.5 * np.cos(2 * np.pi * np.clip(x, 0, 1))
    pose = (np.radians(70) * b > np.radians(FALL_TILT_DEG)) & (
        Z0 - 0.22 * Z0 * b < FALL_TILT_COM_FRAC * Z0
    )
    t_fall, rule = fall(rec)
    assert rule == "trunk_tilt" and t_fall == pytest.approx(t[np.argmax(pose)], abs=2 * DT)
    assert outcome(rec).fell


def test_unsupported_mask_is_newtons_vertical_balance():
    """CoM z = z0 + A sin(ω t): m (g + z̈) is analytic; feet carrying 0.4 of it are
    unsupported exactly where m (g + z̈) >= 0.5 m g; carrying all of it, never."""
    from ecmp_viz.analysis.autopsy import unsupported_mask

    t = np.arange(0, 2.0, DT)
    A, w = 0.05, 2 * np.pi * 2.0
    z = Z0 + A * np.sin(w * t)
    vz = A * w * np.cos(w * t)
    need = MASS * (G - A * w * w * np.sin(w * t))
    assert not unsupported_mask(t, z, need, MASS, vz).any()
    got = unsupported_mask(t, z, 0.4 * need, MASS, vz)
    expect = need >= 0.5 * MASS * G
    # the 50 ms window averages z̈ (a factor sinc = 0.97 at 2 Hz): compare away from
    # the switching instants and the ends
    margin = np.abs(need - 0.5 * MASS * G) > 0.05 * MASS * G
    inner = (t > 0.03) & (t < t[-1] - 0.03) & margin
    assert np.array_equal(got[inner], expect[inner])
    # Σ f_z unknown (NaN) at a sample: no verdict there
    fz = 0.4 * need
    fz[1000] = np.nan
    assert not unsupported_mask(t, z, fz, MASS, vz)[975:1026].any()
