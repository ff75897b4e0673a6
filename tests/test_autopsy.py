"""The fall autopsy (issue 11, DESIGN.md contract 3) on synthetic series whose chain of
events is known by construction, rescues against the analytic sets of flat feet (eqs. 30,
53), the robust figures, and the wiring into ``analyze`` (summary, analysis.mcap, report)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from conftest import foot, frame
from synthetic import synthetic_meta, synthetic_tick

from ecmp_viz.analysis.autopsy import autopsy_from, fall_time, rescue_for
from ecmp_viz.analysis.contact_state import ContactState
from ecmp_viz.analysis.events import PERSIST_S, runs
from ecmp_viz.analysis.robust import infer_phases, windowed_extreme
from ecmp_viz.pipeline.analyze import analyze_log, read_analysis_mcap
from loaders.writer import LogWriter

DT = 0.001
T = np.arange(0.0, 1.5, DT)
Z0 = 0.9


def _states(name, **intervals):
    """States of one contact: flag -> list of (t0, t1) intervals where it is set."""
    out = []
    for t in T:
        flags = {f: any(a <= t < b for a, b in iv) for f, iv in intervals.items()}
        out.append(ContactState(name, source="wrench", **flags))
    return tuple(out)


def _com_z(t_fall=None):
    z = np.full(len(T), Z0)
    if t_fall is not None:  # falls linearly to 0.4 m from t_fall - 0.2
        k = T > t_fall - 0.2
        z[k] = Z0 - (T[k] - (t_fall - 0.2)) * (Z0 - 0.4) / 0.4
    return z


FT = T[::10]  # analysed frames at 100 Hz


def _margins(lost_at=None, back_at=None):
    m = np.full(len(FT), 0.05)
    if lost_at is not None:
        m[FT >= lost_at] = -0.03
    if back_at is not None:
        m[FT >= back_at] = 0.04
    return list(m)


def test_no_fall_no_cause():
    st = {"left": _states("left"), "right": _states("right", tilting=[(0.3, 0.5)])}
    ap = autopsy_from(T, _com_z(), None, st, FT, _margins())
    assert not ap.fell and ap.fall_time_s is None
    assert ap.cause == {"constraint": None, "contact": None, "t_s": None}
    assert ap.first_saturation == {
        "constraint": "cop",
        "contact": "right",
        "t_s": pytest.approx(0.3),
    }
    assert ap.capture_lost_s is None and ap.capture_margin_min_m == pytest.approx(0.05)


def test_slide_then_tip_is_a_friction_fall():
    # the left foot slides from 0.50 s and keeps sliding; its CoP reaches the toe at 0.60 s
    st = {
        "left": _states("left", sliding=[(0.5, 1.5)], tilting=[(0.6, 1.5)]),
        "right": _states("right", lifting=[(0.7, 1.5)]),
    }
    ap = autopsy_from(T, _com_z(1.2), None, st, FT, _margins(lost_at=0.55))
    # CoM below 0.7 Z0: (1.2 − 0.2) + 0.3 Z0 / (0.5 m / 0.4 s)
    assert ap.fell and ap.fall_time_s == pytest.approx(1.0 + 0.3 * Z0 / 1.25, abs=2 * DT)
    assert ap.cause == {"constraint": "friction", "contact": "left", "t_s": pytest.approx(0.5)}
    assert ap.capture_lost_s == pytest.approx(0.55)
    assert ap.to_json()["cause_lead_s"] == pytest.approx(ap.fall_time_s - 0.5)


def test_the_cause_is_the_saturation_never_followed_by_a_safe_state():
    # an early persistent tilt of the right foot ends in a safe state (no saturation, DCM
    # inside); a 10 ms twist blip is not persistent; the left foot's tilt at 0.8 s is the root
    st = {
        "left": _states("left", tilting=[(0.8, 1.5)], twisting_upper=[(0.6, 0.61)]),
        "right": _states("right", tilting=[(0.2, 0.35)]),
    }
    ap = autopsy_from(T, _com_z(1.3), None, st, FT, _margins(lost_at=0.25, back_at=0.4))
    assert ap.cause["constraint"] == "cop" and ap.cause["contact"] == "left"
    assert ap.cause["t_s"] == pytest.approx(0.8)
    assert ap.first_saturation["contact"] == "right"
    assert all(e.event != "twisting" for e in ap.events)  # 10 ms < PERSIST_S
    assert ap.to_json()["last_safe_s"] == pytest.approx(0.8 - DT)


def test_the_unloading_foot_of_a_sideways_tip_is_not_the_cause():
    # tipped to the right: the left foot's CoP sweeps to its inner edge as it unloads, then
    # it lifts off for good; the right foot rolls over its outer edge until the fall
    st = {
        "left": _states(
            "left", tilting=[(0.5, 0.6)], twisting_lower=[(0.52, 0.6)], lifting=[(0.6, 1.5)]
        ),
        "right": _states("right", tilting=[(0.504, 1.5)]),
    }
    ap = autopsy_from(T, _com_z(1.2), None, st, FT, _margins(lost_at=0.55))
    assert ap.cause == {"constraint": "cop", "contact": "right", "t_s": pytest.approx(0.504)}
    assert ap.first_saturation["contact"] == "left"


def test_a_foot_that_slips_away_and_lifts_stays_the_cause():
    st = {
        "left": _states("left", sliding=[(0.5, 0.6)], lifting=[(0.6, 1.5)]),
        "right": _states("right", tilting=[(0.55, 1.5)]),
    }
    ap = autopsy_from(T, _com_z(1.2), None, st, FT, _margins(lost_at=0.55))
    assert ap.cause == {"constraint": "friction", "contact": "left", "t_s": pytest.approx(0.5)}


def test_same_sample_slide_and_tip_rank_friction_first():
    st = {"left": _states("left", tilting=[(0.5, 1.5)], sliding=[(0.5, 1.5)])}
    ap = autopsy_from(T, _com_z(1.2), None, st, FT, _margins(lost_at=0.6))
    assert ap.cause["constraint"] == "friction"


def test_capture_loss_without_any_saturation_names_the_limiting_constraint():
    fr = frame([foot("left", (0.0, 0.1, 0.0))], com=(0.05, 0.1, 0.9))
    xi = np.array([0.2, 0.1])  # beyond the toe (x = 0.095)

    st = {"left": _states("left")}
    ap = autopsy_from(
        T, _com_z(1.2), None, st, FT, _margins(lost_at=0.7), frame_at=lambda t: (fr, xi)
    )
    assert ap.cause == {"constraint": "cop", "contact": "left", "t_s": pytest.approx(0.7)}
    assert ap.to_json()["cause_basis"] == "capture_loss"
    # rescue: a single flat foot's ankle set at e_z = 0, τ_c = 0 is the sole (eq. 30), so
    # ξ is caught by a sole reaching x = 0.2: length 2 * 0.2 (about the sole centre)
    r = ap.rescue
    assert r["foot_length_required_m"] == pytest.approx(0.4, abs=2e-4)
    assert r["step_distance_m"] == pytest.approx(0.2 - 0.095, abs=1e-6)
    assert r["foot_width_required_m"] is None  # widening does not reach a point ahead


def test_friction_rescue_matches_the_friction_square_of_eq_53():
    """Flat double support, e_z = 0: the friction set is the square |e − x|_∞ <= μ~ x_z (eq. 53),
    so ξ at lateral offset y from the CoM needs μ = √2 |y| / x_z (the feet reach further)."""
    fr = frame([foot("l", (0.0, 0.1, 0.0), mu=0.1), foot("r", (0.0, -0.1, 0.0), mu=0.1)])
    y = 0.11
    r = rescue_for(fr, np.array([0.0, y]), "friction", "l")
    assert r["mu_logged"] == 0.1
    assert r["mu_required"] == pytest.approx(math.sqrt(2.0) * y / 0.9, abs=2e-4)
    assert r["step_distance_m"] == pytest.approx(y - 0.1 / math.sqrt(2) * 0.9, abs=1e-6)
    none = rescue_for(fr, np.array([0.0, 0.5]), "friction", "l")  # beyond the feet: no μ helps
    assert none["mu_required"] is None


def test_fall_rule_trunk_tilt_and_com_height():
    q = np.tile([1.0, 0.0, 0.0, 0.0], (len(T), 1))
    ang = np.clip((T - 0.5) * 2.0, 0.0, 1.2)  # pitch grows at 2 rad/s from 0.5 s
    q[:, 0], q[:, 2] = np.cos(ang / 2), np.sin(ang / 2)
    # a rigid body tipping about its sole edge: CoM height Z0 cos(angle)
    t, why = fall_time(T, Z0 * np.cos(ang), q)
    assert why == "trunk_tilt" and t == pytest.approx(0.5 + math.radians(45) / 2.0, abs=2 * DT)
    # a pelvis pitched by the hip strategy with the CoM held up is no fall
    assert fall_time(T, np.full(len(T), Z0), q) == (None, None)
    t, why = fall_time(T, _com_z(1.0), None)
    assert why == "com_height" and _com_z(1.0)[np.searchsorted(T, t)] < 0.7 * Z0
    assert fall_time(T, np.full(len(T), Z0), None) == (None, None)


def test_fall_rule_a_posture_it_comes_back_from_and_trailing_nan_frames():
    # the rigid body's tip, but it comes back up from 1.0 s on (pitch back to 0 by 1.3 s):
    # the pose condition ends before the log does and no wrench says otherwise
    ang = np.clip((T - 0.5) * 2.0, 0.0, 1.0) - np.clip((T - 1.0) * 4.0, 0.0, 1.0)
    q = np.stack([np.cos(ang / 2), 0 * ang, np.sin(ang / 2), 0 * ang], 1)
    assert np.any((np.degrees(ang) > 45) & (Z0 * np.cos(ang) < 0.85 * Z0))  # old rule fired
    assert fall_time(T, Z0 * np.cos(ang), q) == (None, None)
    # a fall to the end of the log whose last frames have no CoM (NaN) is still a fall
    z = _com_z(1.0)
    z[-20:] = np.nan
    t, why = fall_time(T, z, None)
    assert why == "com_height" and t is not None and t < T[-20]


def test_runs_merge_gaps_and_drop_short_blips():
    m = np.zeros(len(T), bool)
    m[100:140] = True  # 40 ms
    m[150:200] = True  # after a 10 ms gap: merged
    m[500:510] = True  # 10 ms: too short
    assert runs(T, m) == [(100, 199)]
    assert PERSIST_S == 0.03


def test_windowed_extremes_ignore_a_single_tick_spike():
    ez = np.full(len(T), -0.01)
    ez[700] = -0.3  # one tick
    assert windowed_extreme(T, ez, "min") == pytest.approx(-0.01 - 0.29 / 20, abs=1e-9)
    assert windowed_extreme(T[::10], ez[::10], "min") > -0.3 / 3 - 0.01  # 3 samples at 100 Hz


def test_inferred_phases_do_not_flicker():
    rng = np.random.default_rng(0)
    tau = 2.0 + rng.normal(0, 1.5, len(FT))  # quiet stance, noisy, peaks above 5 N·m
    tau[80:100] = 9.0  # a real 0.2 s hip phase
    ph = infer_phases(
        FT,
        tau,
        np.zeros(len(FT)),
        np.full(len(FT), -0.05),
        np.ones(len(FT), bool),
        np.zeros(len(FT), bool),
    )
    runs_ = [p for i, p in enumerate(ph) if i == 0 or ph[i - 1] != p]
    assert runs_ == ["nominal", "hip_height", "nominal"], runs_


# --- wired into analyze ---------------------------------------------------------------


def _log(path, n=600, name="left_foot", fall=False):
    meta = synthetic_meta()
    feet = list(meta.contacts)
    feet[0] = dataclasses.replace(feet[0], name=name)
    meta = dataclasses.replace(meta, contacts=tuple(feet))
    with LogWriter(path, meta) as w:
        for i in range(n):
            tk = synthetic_tick(i)
            tk["contacts"][0]["name"] = name
            if fall and i >= 300:
                tk["centroidal"]["com_m"] = tk["centroidal"]["com_m"] - [0, 0, 0.0015 * (i - 300)]
            w.write_tick(i * 1_000_000, **tk)


def test_analyze_writes_the_autopsy_contract(tmp_path):
    name = "<b>left</b>_foot"
    _log(tmp_path / "run.mcap", name=name)
    s = analyze_log(tmp_path / "run.mcap", tmp_path / "out", rate_hz=50.0, workers=1)
    ap = s["autopsy"]
    assert set(ap) >= {
        "fell",
        "fall_time_s",
        "cause",
        "first_saturation",
        "capture_lost_s",
        "capture_margin_min_m",
        "rescue",
    }
    assert ap["fell"] is False and ap["cause"]["constraint"] is None and s["fell"] is False
    assert isinstance(s["contact_events"], list)
    rec = read_analysis_mcap(tmp_path / "out" / "analysis.mcap")[3]
    assert {c["contact"] for c in rec["contact_states"]} == {name, "right_foot"}
    assert rec["capture_margin_ankle_m"] > 0 and rec["capture_margin_modulated_m"] is not None
    assert set(rec["limiting"]) == {"constraint", "contact", "margin_m"}
    html = (tmp_path / "out" / "report.html").read_text()
    assert "Fall autopsy" in html and "<b>left</b>" not in html
    json.dumps(s)  # all JSON


def test_analyze_names_the_fall(tmp_path):
    _log(tmp_path / "fall.mcap", n=800, fall=True)
    s = analyze_log(tmp_path / "fall.mcap", tmp_path / "out", rate_hz=100.0, workers=1)
    ap = s["autopsy"]
    # CoM from 0.9 m down 1.5 mm per ms from 0.3 s: below 0.7 * 0.9 after 180 ms
    assert ap["fell"] and ap["fall_time_s"] == pytest.approx(0.48, abs=0.002)
    assert ap["fall_rule"] == "com_height" and s["fell"]
    html = (tmp_path / "out" / "report.html").read_text()
    assert "Fell at t = 0.48" in html


def test_analyze_without_wrenches_or_controller_reads_the_sole_motion(tmp_path):
    """An imported-style log: no wrench, no controller; the left sole slides at 0.3 m/s
    from 0.5 s, then the CoM drops (2 mm per ms from 0.7 s)."""
    meta = synthetic_meta(with_controller=False)
    with LogWriter(tmp_path / "kin.mcap", meta) as w:
        for i in range(1000):
            tk = synthetic_tick(i, with_controller=False)
            for c in tk["contacts"]:
                c["wrench_N_Nm"] = None
                if c["name"] == "left_foot" and i > 500:
                    c["position_m"] = c["position_m"] + [0.0003 * (i - 500), 0.0, 0.0]
            if i > 700:
                tk["centroidal"]["com_m"] = tk["centroidal"]["com_m"] - [0, 0, 0.002 * (i - 700)]
            w.write_tick(i * 1_000_000, **tk)
    s = analyze_log(tmp_path / "kin.mcap", tmp_path / "out", workers=1)
    ap = s["autopsy"]
    assert ap["fell"] and ap["fall_time_s"] == pytest.approx(0.7 + 0.27 / 2.0, abs=0.002)
    assert ap["cause"]["constraint"] == "friction" and ap["cause"]["contact"] == "left_foot"
    assert (
        ap["cause"]["t_s"] == pytest.approx(0.5, abs=0.003) and ap["cause_source"] == "kinematics"
    )
    (ev,) = s["contact_events"]
    assert ev["event"] == "sliding" and ev["source"] == "kinematics"
    assert s["dcm_error_reference"] == "support_centre_t0" and s["max_dcm_error_m"] is not None
    rec = read_analysis_mcap(tmp_path / "out" / "analysis.mcap")[60]  # t = 0.6 s
    left = next(c for c in rec["contact_states"] if c["contact"] == "left_foot")
    assert left["sliding"] and left["source"] == "kinematics" and left["margins"] == {}
