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
