"""The fall autopsy of ROS 2 bags of Talos falls, against MuJoCo's physics.

The falls of ``examples/talos_rollouts.py`` (tests/test_autopsy_talos.py holds
their rollouts against the physics) are written as rosbag2 bags the way a
robot stack records them, by the independent ``rosbags`` writer
(``tests/talos_sim.py``: ``write_fall_bag``): ``/joint_states`` at 500 Hz in
alphabetical joint order, each ankle's F/T as ``WrenchStamped`` at the
physics' 1 kHz *in the F/T link's frame* (what MuJoCo's force/torque sensor at
the ``leg_*_6_link`` origin reads: the wrench through the ankle joint, 0.11 m
above the sole, foot weight included), the base as ``/odom`` or ``/tf``, header
stamps jittered by ±0.2 ms, logged 0.2-1.5 ms later; one MCAP and one sqlite3
bag. Each goes through ``import-ros2`` (a mapping TOML as a user writes it) and
``analyze``, and the verdict is held against the physics: MuJoCo's contacts
and body motion (``Truth``), the tolerances of tests/test_autopsy_talos.py.

The bag's verdict must also be the rollout importer's on the same run: same
fall, cause, contact; fall time and capture loss within FRAMES_TOL analysed
frames.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
import talos_sim as S
from talos_sim import assert_fall_time, first_onset

gen = S.talos_rollouts()
if not gen.TALOS.is_file():
    pytest.skip("example-robot-data Talos URDF not installed", allow_module_level=True)

ONSET_TOL_S = 0.05
EARLY_TOL_S = 0.02
#: Analysed frames per second (the bags' joint states are at 500 Hz).
RATE_HZ = 50.0
#: Bag vs rollout: fall time and capture loss within this many analysed frames.
FRAMES_TOL = 2
#: How each case is recorded: storage, base topic, base decimation (500/n Hz), and the
#: simulated time [s]: cut 0.3-0.4 s after the physics' impact (or the push) to save test
#: time; the run is an exact prefix of the examples' case (same deterministic steps).
BAGS = {
    "quiet": {"storage": "mcap", "base": "odom", "duration_s": 1.0},
    "push_survived": {"storage": "sqlite3", "base": "odom", "duration_s": 1.2},
    "tip_sideways": {"storage": "mcap", "base": "tf", "duration_s": 1.75},
    "tip_forward": {"storage": "mcap", "base": "odom", "duration_s": 2.2},
    "tip_backward": {"storage": "sqlite3", "base": "tf", "duration_s": 2.0},
    "slide": {"storage": "sqlite3", "base": "tf", "base_every": 2, "duration_s": 2.0},
    "twist": {"storage": "sqlite3", "base": "odom", "duration_s": 1.2},
}


@dataclasses.dataclass
class BagRun:
    rollout: object
    ft: np.ndarray
    bag: object
    log: object
    summary: dict
    warnings: list[str]
    root: object

    @property
    def truth(self):
        return self.rollout.truth

    @property
    def autopsy(self) -> dict:
        assert "autopsy" in self.summary, sorted(self.summary)
        return self.summary["autopsy"]

    def events(self, kinds: set[str], contact: str | None = None) -> list[dict]:
        return [
            e
            for e in self.summary["contact_events"]
            if e["event"] in kinds and (contact is None or e["contact"] == contact)
        ]


@pytest.fixture(scope="module")
def no_report():
    """Skip report.html's plots (half of ``analyze``'s time here; summary.json, which is
    what these tests read, is computed before and without them)."""
    from ecmp_viz.pipeline import analyze

    with pytest.MonkeyPatch.context() as mp:
        if hasattr(analyze, "render_report"):
            mp.setattr(analyze, "render_report", lambda *a, **k: "<p>not rendered</p>")
        yield


@pytest.fixture(scope="module")
def falls(tmp_path_factory, no_report):
    """``falls(name) -> BagRun``: simulate (F/T at 1 kHz), write the bag, import, analyse."""
    from ecmp_viz.pipeline.analyze import analyze_log
    from loaders.ros2 import import_ros2_bag

    cache: dict[str, BagRun] = {}
    root = tmp_path_factory.mktemp("ros2falls")

    def get(name: str) -> BagRun:
        if name not in cache:
            how = dict(BAGS[name])
            case = dataclasses.replace(gen.CASES[name], duration_s=how.pop("duration_s"))
            r, ft = S.simulate_with_ankle_ft(case)
            bag = S.write_fall_bag(r, ft, root / f"{name}_bag", seed=len(name), **how)
            mapping = S.fall_bag_mapping(root / f"{name}.toml", r.case.mu, how["base"])
            with warnings.catch_warnings(record=True) as w:
                warnings.simplefilter("always")
                log = import_ros2_bag(bag, mapping, root / f"{name}.mcap")
            summary = analyze_log(log, root / f"{name}.res", rate_hz=RATE_HZ, workers=1)
            cache[name] = BagRun(r, ft, bag, log, summary, [str(x.message) for x in w], root)
        return cache[name]

    return get


@pytest.fixture(scope="module")
def rollout_verdict(falls):
    """``rollout_verdict(name) -> autopsy``: the same run through ``import-rollout``."""
    from ecmp_viz.pipeline.analyze import analyze_log
    from loaders.rollout import import_rollout

    cache: dict[str, dict] = {}

    def get(name: str) -> dict:
        if name not in cache:
            run = falls(name)
            npz, _ = run.rollout.save(run.root)
            log = import_rollout(
                npz,
                gen.TALOS,
                run.root / f"{name}.rollout.mcap",
                feet=gen.feet_spec(run.rollout.case.mu),
            )
            s = analyze_log(log, run.root / f"{name}.rollout.res", rate_hz=RATE_HZ, workers=1)
            cache[name] = s["autopsy"]
        return cache[name]

    return get


def _imported_wrenches(log) -> tuple[np.ndarray, np.ndarray]:
    """(T,) log times [s] and (T, 2, 6) imported world wrenches about the sole centres."""
    from loaders.reader import LogReader

    ts, ws = [], []
    with LogReader(log) as rd:
        t0 = None
        for fr in rd:
            t0 = fr.log_time_ns if t0 is None else t0
            ts.append((fr.log_time_ns - t0) * 1e-9)
            by = {c.name: c for c in fr.contacts}
            ws.append(
                [
                    None if by[f].wrench_N_Nm is None else np.asarray(by[f].wrench_N_Nm, float)
                    for f in S.FT_TOPICS
                ]
            )
    if all(x is not None for row in ws for x in row):
        return np.array(ts), np.array(ws)
    out = np.empty((len(ws), len(S.FT_TOPICS)), dtype=object)  # some ticks without a wrench
    for k, row in enumerate(ws):
        for j, x in enumerate(row):
            out[k, j] = x
    return np.array(ts), out


# ---------------------------------------------------------------------------
# The bags are what a robot records (physics and bag only).


def test_the_bags_hold_ankle_ft_at_1khz_and_joints_at_500hz_jittered(falls):
    from rosbags.highlevel import AnyReader

    run = falls("slide")  # the sqlite3 bag, base on /tf at 250 Hz
    stamps: dict[str, list[int]] = {}
    frames: dict[str, set[str]] = {}
    with AnyReader([run.bag]) as rd:
        for conn, _t, raw in rd.messages():
            msg = rd.deserialize(raw, conn.msgtype)
            h = msg.transforms[0].header if conn.topic == "/tf" else msg.header
            stamps.setdefault(conn.topic, []).append(h.stamp.sec * 10**9 + h.stamp.nanosec)
            frames.setdefault(conn.topic, set()).add(h.frame_id)
    rate = {k: 1e9 / np.median(np.diff(sorted(v))) for k, v in stamps.items()}
    np.testing.assert_allclose(rate["/joint_states"], 500.0, rtol=0.01)
    np.testing.assert_allclose(rate["/left_ankle_ft"], 1000.0, rtol=0.01)
    np.testing.assert_allclose(rate["/tf"], 250.0, rtol=0.01)
    assert frames["/left_ankle_ft"] == {"leg_left_6_link"}
    dt = np.diff(stamps["/joint_states"])
    assert dt.min() < 1.9e6 and dt.max() > 2.1e6  # jittered, not a perfect clock


def test_the_ft_reading_is_the_ankle_joint_wrench_of_the_physics(falls):
    """Independent check of the sensor stand-in: in quiet stance, Newton-Euler on the
    (static) foot: F/T = MuJoCo's contact wrench moved to the ankle minus the foot's weight."""
    run = falls("quiet")
    m = gen.build_model()
    tr = run.truth
    cf = run.rollout.arrays["contact_forces"]  # world, about the sole centre (MuJoCo contacts)
    for j, (foot, link) in enumerate(S.FT_FRAMES.items()):
        b = m.body(link).id
        mf = m.body_subtreemass[b]
        R = tr.R_world_sole[foot]  # = the link's rotation (the sole is not rotated)
        ft = run.ft[::2][: len(cf), j]  # the F/T samples at the logged ticks
        f_link = np.einsum("kji,kj->ki", R, cf[:, j, :3])
        tau_sole_link = np.einsum("kji,kj->ki", R, cf[:, j, 3:])
        # about the ankle (0.11 m above the sole centre): τ_a = τ_s + (p_s - p_a) × f
        tau_ankle = tau_sole_link + np.cross(gen.P_LINK_SOLE, f_link)
        g_link = np.einsum("kji,j->ki", R, [0.0, 0.0, -9.81 * mf])
        com = m.body_ipos[b]
        # foot on ankle = contact + weight (static foot)
        np.testing.assert_allclose(ft[:, :3], f_link + g_link, atol=1.0)
        np.testing.assert_allclose(ft[:, 3:], tau_ankle + np.cross(com, g_link), atol=0.3)


def test_the_imported_wrench_is_the_sole_wrench_of_the_physics(falls):
    """The importer moves each F/T reading from the ankle frame to the sole centre, in
    world coordinates, at the joint-state instants: while a foot rolls over its toes,
    the CoP from the imported wrench is on the toe edge (MuJoCo's contacts: 0.105 m),
    as the rollout's CoP is (tests/test_autopsy_talos.py, ±6 mm)."""
    run = falls("tip_forward")
    tr = run.truth
    t, w = _imported_wrenches(run.log)
    assert len(t) == len(tr.t_s)
    cop_bag = tr.cop_sole_m(w)[..., 0]
    cop_phys = tr.cop_sole_m(run.rollout.arrays["contact_forces"])[..., 0]
    for j, foot in enumerate(gen.FOOT_LINKS):
        tilting = (tr.tilt_rad[foot] > np.deg2rad(2)) & (tr.t_s < tr.fall_time_s - 0.4)
        assert tilting.sum() > 50
        np.testing.assert_allclose(cop_phys[tilting, j], 0.105, atol=0.006)
        np.testing.assert_allclose(cop_bag[tilting, j], 0.105, atol=0.006)


#: Imported vs MuJoCo's contact force per foot [N]. Quiet stance: every tick (measured
#: 0.05 N max: interpolation of the jittered F/T stamps). Tipping (feet rolling, up to
#: the impact): the median, and the 95th percentile, which holds the foot's inertia
#: the importer leaves in (its m·a at the toe-off and impact: measured 3.7 N; the max,
#: 81 N at the impact, is not held). benchmarks/ros2_ft_weight.py prints these.
QUIET_TOL_N = 0.3
TIP_MEDIAN_TOL_N = 0.5
TIP_P95_TOL_N = 6.0


def _no_weight_removal(name, run, tmp_path):
    """The same bag imported with ``options.remove_weight_below = false`` (the old
    behaviour): the F/T wrench moved to the sole as given."""
    from loaders.ros2 import import_ros2_bag

    mp = S.fall_bag_mapping(tmp_path / "old.toml", run.rollout.case.mu, BAGS[name]["base"])
    mp.write_text(mp.read_text() + "[options]\nremove_weight_below = false\n")
    return import_ros2_bag(run.bag, mp, tmp_path / "old.mcap")


@pytest.mark.parametrize("name", ["quiet", "tip_forward"])
def test_the_imported_wrench_is_mujocos_contact_force_per_foot(falls, tmp_path, name):
    """The ankle F/T reads the contact wrench less the foot below it (MuJoCo: 1.60 kg,
    15.7 N; its CoM 2 cm behind the ankle: 0.33 N·m). The importer removes that
    weight (mass and CoM from the URDF, the sensor's orientation from each tick's
    kinematics): each foot's imported force is MuJoCo's sole-floor contact force
    (truth), where that foot carries > 20 N; with the removal turned off, the old
    bias of m_foot·g is back on f_z."""
    run = falls(name)
    truth = run.rollout.arrays["contact_forces"]
    m = gen.build_model()
    _, new = _imported_wrenches(run.log)
    _, old = _imported_wrenches(_no_weight_removal(name, run, tmp_path))
    assert len(new) == len(old) == len(truth)
    for j, (foot, link) in enumerate(S.FT_FRAMES.items()):
        w_foot = 9.81 * m.body_subtreemass[m.body(link).id]
        assert 15.5 < w_foot < 16.0  # the physics' foot: 1.59 kg + the 10 g sole link
        on = truth[:, j, 2] > 20.0
        if name == "tip_forward":
            on &= run.truth.t_s < run.truth.fall_time_s
        assert on.sum() > 200
        err_new = np.linalg.norm(new[on, j, :3] - truth[on, j, :3], axis=1)
        dfz_old = old[on, j, 2] - truth[on, j, 2]
        if name == "quiet":
            assert err_new.max() < QUIET_TOL_N, (foot, err_new.max())
            np.testing.assert_allclose(dfz_old, -w_foot, atol=QUIET_TOL_N)
            # torque about the sole: the foot's weight 2 cm behind the ankle was 0.33 N·m
            dtau = np.linalg.norm(new[on, j, 3:] - truth[on, j, 3:], axis=1)
            dtau_old = np.linalg.norm(old[on, j, 3:] - truth[on, j, 3:], axis=1)
            assert dtau.max() < 0.05 and dtau_old.min() > 0.3, (dtau.max(), dtau_old.min())
        else:
            assert np.median(err_new) < TIP_MEDIAN_TOL_N, (foot, np.median(err_new))
            assert np.percentile(err_new, 95) < TIP_P95_TOL_N, (foot, np.percentile(err_new, 95))
            assert abs(np.median(dfz_old) + w_foot) < 1.0, (foot, np.median(dfz_old))
    # Σf_z: the momentum balance check sees the robot's whole weight, no warning
    assert not [x for x in run.warnings if "contact forces look" in x], run.warnings


# ---------------------------------------------------------------------------
# The autopsy against the physics.


def test_quiet_stance_bag_no_fall_no_cause(falls):
    a = falls("quiet").autopsy
    assert a["fell"] is False and a["fall_time_s"] is None
    assert a["cause"]["constraint"] is None
    assert a["first_saturation"] is None, a["first_saturation"]
    assert falls("quiet").summary["contact_events"] == []


@pytest.mark.parametrize("name", ["tip_forward", "tip_backward"])
def test_tipping_bag_is_a_cop_fall_with_capture_lostfirst_onset(falls, name):
    """Over the toes (mcap, /odom) and over the heels (sqlite3, /tf)."""
    run = falls(name)
    tr, a = run.truth, run.autopsy
    tilt = tr.tilt_onset()
    t_tilt = first_onset(tilt)
    assert a["fell"] is True
    assert_fall_time(a, tr)
    assert a["cause"]["constraint"] == "cop", a["cause"]
    first_feet = {f for f, t in tilt.items() if t is not None and t <= t_tilt + ONSET_TOL_S}
    assert a["cause"]["contact"] in first_feet, (a["cause"], tilt)
    fs = a["first_saturation"]
    assert fs is not None and tr.push_s[0] - EARLY_TOL_S <= fs["t_s"] <= t_tilt + ONSET_TOL_S
    # capture lost after the push began and before the physics' fall was under way
    assert a["capture_lost_s"] is not None
    assert tr.push_s[0] - EARLY_TOL_S <= a["capture_lost_s"] < tr.falling_from_s(), a
    for foot, t in tilt.items():
        ev = run.events({"tilting"}, foot)
        assert ev and min(e["t_start_s"] for e in ev) <= t + ONSET_TOL_S, (foot, t, ev)


def test_survived_push_bag_no_fall_no_cause(falls):
    run = falls("push_survived")
    tr, a = run.truth, run.autopsy
    assert tr.fall_time_s is None  # physics: no tilt > 0.2°, no slip > 5 mm/s
    assert max(np.max(v) for v in tr.tilt_rad.values()) < np.deg2rad(0.2)
    assert a["fell"] is False and a["fall_time_s"] is None
    assert a["cause"]["constraint"] is None
    assert run.events({"tilting", "sliding", "twisting"}) == [], run.summary["contact_events"]


def test_tip_sideways_bag_names_the_foot_it_pivots_on(falls):
    """Pushed to the right: the physics has the left foot lift off and the right one roll
    over its outer edge (the F/T's lateral force times its 0.11 m lever is the roll
    torque about the sole): the cause is the right foot's CoP."""
    run = falls("tip_sideways")
    tr, a = run.truth, run.autopsy
    off = tr.liftoff()
    assert off["left_foot"] is not None and off["right_foot"] is None  # physics
    assert a["fell"] is True
    assert_fall_time(a, tr)
    assert a["cause"]["constraint"] == "cop" and a["cause"]["contact"] == "right_foot", a
    lifts = run.events({"lifting"}, "left_foot")
    assert lifts and min(e["t_start_s"] for e in lifts) <= off["left_foot"] + ONSET_TOL_S
    assert not any(e["t_start_s"] < off["left_foot"] for e in run.events({"lifting"}, "right_foot"))
    assert a["capture_lost_s"] is not None and a["capture_lost_s"] < tr.falling_from_s(), a


def test_slide_sqlite3_tf_bag_is_a_friction_fall(falls):
    run = falls("slide")
    tr, a = run.truth, run.autopsy
    slip = tr.slip_onset()
    t_slip = first_onset(slip)
    assert a["fell"] is True
    assert_fall_time(a, tr)
    assert a["cause"]["constraint"] == "friction", (a["cause"], slip, tr.tilt_onset())
    assert a["cause"]["contact"] in {f for f, t in slip.items() if t is not None}
    fs = a["first_saturation"]
    assert fs is not None and fs["constraint"] == "friction", fs
    assert tr.push_s[0] - EARLY_TOL_S <= fs["t_s"] <= t_slip + ONSET_TOL_S, (fs, slip)
    assert a["capture_lost_s"] is not None and a["capture_lost_s"] < tr.falling_from_s(), a
    for foot, t in slip.items():
        ev = run.events({"sliding"}, foot)
        assert ev and min(e["t_start_s"] for e in ev) <= t + ONSET_TOL_S, (foot, t, ev)


def test_twist_bag_twists_or_slides_and_does_not_fall(falls):
    run = falls("twist")
    tr, a = run.truth, run.autopsy
    assert tr.fall_time_s is None  # physics
    assert a["fell"] is False and a["cause"]["constraint"] is None
    t0, t1 = tr.push_s
    for foot in gen.FOOT_LINKS:
        assert np.nanmax(np.abs(tr.yaw_rate_radps[foot])) > 1.0  # physics
        ev = run.events({"twisting", "sliding"}, foot)
        assert any(t0 - EARLY_TOL_S <= e["t_start_s"] <= t1 for e in ev), (foot, ev)


@pytest.mark.parametrize("name", ["tip_forward", "slide"])
def test_the_bag_verdict_is_the_rollout_verdict(falls, rollout_verdict, name):
    a, b = falls(name).autopsy, rollout_verdict(name)
    tol = FRAMES_TOL / RATE_HZ + 1e-9
    assert a["fell"] is b["fell"] is True
    assert abs(a["fall_time_s"] - b["fall_time_s"]) <= tol, (a["fall_time_s"], b["fall_time_s"])
    assert (a["cause"]["constraint"], a["cause"]["contact"]) == (
        b["cause"]["constraint"],
        b["cause"]["contact"],
    ), (a["cause"], b["cause"])
    assert abs(a["capture_lost_s"] - b["capture_lost_s"]) <= tol, (a, b)


def test_the_bags_rescues_save_the_robot_in_the_physics(falls):
    """The rescue the bag's autopsy names, re-simulated: the cause foot as long as it
    says (tip) / the floor as slippery as 1.1x its μ (slide) does not fall; 80 % of it
    does (as tests/test_autopsy_talos.py holds the rollouts' rescues), over the
    examples' full case duration."""
    run = falls("tip_forward")
    a = run.autopsy
    contact, L = a["cause"]["contact"], a["rescue"].get("foot_length_required_m")
    assert L is not None and L > 0.21, a["rescue"]
    for scale, fell in ((1.0, False), (0.8, True)):
        case = dataclasses.replace(gen.CASES["tip_forward"], foot_length_m=((contact, scale * L),))
        assert (gen.simulate(case).truth.fall_time_s is not None) is fell, (scale, L)
    run = falls("slide")
    mu = run.autopsy["rescue"].get("mu_required")
    assert mu is not None, run.autopsy["rescue"]
    for scale, fell in ((1.1, False), (0.8, True)):
        case = dataclasses.replace(gen.CASES["slide"], mu=scale * float(mu))
        assert (gen.simulate(case).truth.fall_time_s is not None) is fell, (scale, mu)


# ---------------------------------------------------------------------------
# What broke in the importer on these bags (one test per fix).


def _sine_wrench(t_s: np.ndarray) -> np.ndarray:
    """A 4 Hz ±300 N swing on f_z (and ±20 N·m on τ_y) about the stance load."""
    out = np.zeros((len(t_s), 6))
    out[:, 2] = 430.0 + 300.0 * np.sin(2 * np.pi * 4.0 * t_s)
    out[:, 4] = 20.0 * np.cos(2 * np.pi * 4.0 * t_s)
    return out


def test_ft_stamps_out_of_receive_order_are_resampled_in_stamp_order(falls, tmp_path):
    """A 1 kHz driver's stamps jitter by more than half a period (here ±0.6 ms), so
    they do not increase in the bag's receive order; np.interp was handed them in
    receive order. The reference: the bag's F/T samples read with ``rosbags``,
    sorted by stamp, linearly interpolated at the joint stamps. |f| is compared
    (the importer rotates the force to the world; its norm is unchanged): to 1e-6 N.
    (Measured before the fix: up to 0.1 N off on this ±300 N, 4 Hz swing: small,
    as an inversion only swaps neighbours, but wrong.)"""
    from rosbags.highlevel import AnyReader

    from loaders.reader import LogReader
    from loaders.ros2 import import_ros2_bag

    run = falls("quiet")
    bag = S.write_fall_bag(
        run.rollout, run.ft, tmp_path / "bag", ft_jitter_ns=600_000, ft_signal=_sine_wrench
    )
    st, fz = [], []
    with AnyReader([bag]) as rd:
        conns = [c for c in rd.connections if c.topic == "/left_ankle_ft"]
        for conn, _t, raw in rd.messages(connections=conns):
            msg = rd.deserialize(raw, conn.msgtype)
            st.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
            fz.append(msg.wrench.force.z)
    st, fz = np.array(st, dtype=np.int64), np.array(fz)
    assert (np.diff(st) < 0).sum() > 50  # the bag does have inversions
    mp = S.fall_bag_mapping(tmp_path / "m.toml", 1.0)
    # the samples as given: the foot's weight removal (in the world, at each tick's
    # sensor orientation) would change |f|
    mp.write_text(mp.read_text() + "[options]\nremove_weight_below = false\n")
    log = import_ros2_bag(bag, mp, tmp_path / "l.mcap")
    with LogReader(log) as rd:
        t_js = np.array([fr.log_time_ns for fr in rd], dtype=np.int64)
    _, w = _imported_wrenches(log)
    o = np.argsort(st, kind="stable")
    want = np.interp((t_js - st[o][0]).astype(float), (st[o] - st[o][0]).astype(float), fz[o])
    np.testing.assert_allclose(np.linalg.norm(w[:, 0, :3], axis=1), want, atol=1e-6)


def test_ft_that_starts_late_or_stops_early_is_not_held(falls, tmp_path):
    """The F/T driver came up 0.3 s after the recording began, or died at 0.7 s: the
    importer held its first / last sample over those ticks (a stale load on the feet);
    now those ticks have no wrench (contacts from kinematics), with a warning, and
    the ticks it covers carry the physics' wrench; a base topic that stops early
    cuts the log there."""
    from loaders.errors import ImporterWarning
    from loaders.ros2 import import_ros2_bag

    run = falls("quiet")
    mp = S.fall_bag_mapping(tmp_path / "m.toml", 1.0)
    for tag, kw, lo, hi in (
        ("late", {"ft_start_s": 0.3}, 0.3, 1.0),
        ("early", {"ft_stop_s": 0.7}, 0.0, 0.7),
    ):
        bag = S.write_fall_bag(run.rollout, run.ft, tmp_path / tag, **kw)
        with pytest.warns(ImporterWarning, match=r"_foot.wrench_topic: no wrench for"):
            log = import_ros2_bag(bag, mp, tmp_path / f"{tag}.mcap")
        t, w = _imported_wrenches(log)
        assert len(t) == len(run.truth.t_s)  # no tick dropped
        inside = np.array([x is not None for x in w[:, 0]])
        # covered: from within 0.3 ms (stamp jitter + 1.5 F/T periods) of the F/T's span
        assert np.all(inside[(t > lo + 0.002) & (t < hi - 0.002)])
        assert not np.any(inside[(t < lo - 0.002) | (t > hi + 0.002)])
        fz = np.array([x[2] for x in w[inside, 0]])
        phys = run.rollout.arrays["contact_forces"][inside, 0, 2]  # (the foot's weight removed)
        np.testing.assert_allclose(fz, phys, atol=QUIET_TOL_N)
    bag = S.write_fall_bag(run.rollout, run.ft, tmp_path / "base", base_stop_s=0.6)
    with pytest.warns(ImporterWarning, match=r"start and 19[89] at the end .* dropped"):
        log = import_ros2_bag(bag, mp, tmp_path / "base.mcap")
    t, _ = _imported_wrenches(log)
    # joint states 0-0.6 s, and up to 1.5 odometry periods (3 ms) past its last stamp
    assert len(t) in (301, 302) and 0.6 - 0.0005 <= t[-1] <= 0.603


def test_ft_on_another_clock_is_an_error_naming_the_topic(falls, tmp_path, capsys):
    """F/T stamped on the sensor's own clock (from 0) while the joint states carry wall
    time: no instant in common; the importer gave every tick the F/T's last sample."""
    from ecmp_viz import cli
    from loaders.errors import MappingError
    from loaders.ros2 import import_ros2_bag

    run = falls("quiet")
    bag = S.write_fall_bag(run.rollout, run.ft, tmp_path / "bag", ft_clock_offset_ns=-S.BAG_T0_NS)
    mp = S.fall_bag_mapping(tmp_path / "m.toml", 1.0)
    with pytest.raises(MappingError, match=r"feet.left_foot.wrench_topic.*do not overlap"):
        import_ros2_bag(bag, mp, tmp_path / "l.mcap")
    rc = cli.main(
        ["import-ros2", str(bag), "--mapping", str(mp), "--out", str(tmp_path / "c.mcap")]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "wrench_topic" in err[0], err


def test_cli_import_ros2_of_a_fall_bag_is_the_same_log(falls, tmp_path, capsys):
    """The user's command on the tip bag: exit 0, no warning, the same ticks and wrenches."""
    from ecmp_viz import cli

    run = falls("tip_forward")
    out = tmp_path / "cli.mcap"
    mapping = run.root / "tip_forward.toml"
    rc = cli.main(["import-ros2", str(run.bag), "--mapping", str(mapping), "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    assert run.warnings == []
    t1, w1 = _imported_wrenches(out)
    t0, w0 = _imported_wrenches(run.log)
    np.testing.assert_array_equal(t1, t0)
    np.testing.assert_allclose(w1, w0, atol=1e-9)


#: F/T stalls in the tip bag [s]: three short ones, and 50 ms as the feet roll over
#: their toes just before the impact (1.89 s); the base topic stalls 50 ms earlier.
FT_STALLS_S = ((0.5, 0.53), (0.9, 0.93), (1.2, 1.23), (1.8, 1.85))
BASE_STALL_S = ((1.6, 1.65),)


def _gap_intervals(msg: str) -> list[tuple[float, float]]:
    import re

    return [(float(a), float(b)) for a, b in re.findall(r"(\d+\.\d+)-(\d+\.\d+) s", msg)]


def test_topic_gaps_at_a_fall_are_not_interpolated_across(falls, tmp_path):
    """A wrench driver that stalls 30-50 ms mid-log (4 times, the last while the robot
    tips over) and an odometry that stalls 50 ms: the importer interpolated across
    (made-up data). Now ticks inside an F/T gap have no wrench for that foot (its
    contact from kinematics), ticks inside a base gap are dropped; one warning per
    topic names it, the gap count and the first three intervals; every other tick
    still carries MuJoCo's contact force, and the autopsy still sees the fall."""
    from ecmp_viz.pipeline.analyze import analyze_log
    from loaders.errors import ImporterWarning
    from loaders.ros2 import GAP_PERIODS, import_ros2_bag

    run = falls("tip_forward")
    bag = S.write_fall_bag(
        run.rollout,
        run.ft,
        tmp_path / "bag",
        seed=3,
        ft_gaps_s=FT_STALLS_S,
        base_gaps_s=BASE_STALL_S,
    )
    mp = S.fall_bag_mapping(tmp_path / "m.toml", run.rollout.case.mu)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        log = import_ros2_bag(bag, mp, tmp_path / "gaps.mcap")
    msgs = [str(w.message) for w in caught if issubclass(w.category, ImporterWarning)]
    assert len(msgs) == 3, msgs  # two F/T topics, the base
    for field in ("feet.left_foot.wrench_topic", "feet.right_foot.wrench_topic"):
        (msg,) = [x for x in msgs if field in x]
        assert f"4 gap(s) longer than {GAP_PERIODS:g} median periods" in msg and "…" in msg
        got = _gap_intervals(msg)
        assert len(got) == 3  # the first three
        np.testing.assert_allclose(got, FT_STALLS_S[:3], atol=0.0015)  # ± one F/T period
    (msg,) = [x for x in msgs if "topics.odometry" in x]
    assert "1 gap(s)" in msg and "dropped" in msg
    np.testing.assert_allclose(_gap_intervals(msg), BASE_STALL_S, atol=0.0025)
    t, w = _imported_wrenches(log)
    t_phys = run.truth.t_s
    # base stall: its joint states dropped (stamps jitter by 0.2 ms, odometry by 0.2 ms)
    (a, b) = BASE_STALL_S[0]
    assert not np.any((t > a + 0.0025) & (t < b - 0.0025))
    assert np.sum((t_phys > a + 0.003) & (t_phys < b - 0.003)) >= 20
    keep = ~((t_phys > a - 0.0025) & (t_phys < b + 0.0025))
    assert len(t) - np.sum(keep) in range(0, 5)  # only ticks near the stall's edges differ
    has = np.array([[x is not None for x in row] for row in w])
    for a, b in FT_STALLS_S:
        inside = (t > a + 0.0015) & (t < b - 0.0015)
        assert inside.sum() >= 12 and not has[inside].any(), (a, b)
    near = np.zeros(len(t), dtype=bool)
    for a, b in FT_STALLS_S:
        near |= (t > a - 0.0015) & (t < b + 0.0015)
    assert has[~near].all()
    # every tick with a wrench: MuJoCo's contact force there (the tick's physics instant)
    k_phys = np.searchsorted(t_phys, t - 0.001)  # the log's ticks are the physics' 500 Hz
    truth = run.rollout.arrays["contact_forces"][k_phys]
    for j in range(2):
        sel = has[:, j] & (truth[:, j, 2] > 20.0) & (t < run.truth.fall_time_s)
        err = np.linalg.norm(np.array([x[:3] for x in w[sel, j]]) - truth[sel, j, :3], axis=1)
        assert np.median(err) < TIP_MEDIAN_TOL_N and np.percentile(err, 95) < TIP_P95_TOL_N
    a = analyze_log(log, tmp_path / "res", rate_hz=RATE_HZ, workers=1)["autopsy"]
    assert a["fell"] is True and a["cause"]["constraint"] == "cop", a
    assert_fall_time(a, run.truth)
