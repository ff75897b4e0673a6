"""The fall autopsy end to end, against the physics of Talos rollouts simulated here.

Issue 11, point 5: ``examples/talos_rollouts.py`` simulates Talos
(example-robot-data) in MuJoCo and extracts the truth from MuJoCo's own state
(sole tilt, slip and yaw per foot; the fall = a non-foot geom on the floor).
Each rollout goes through ``import-rollout`` and ``analyze``; summary.json's
``"autopsy"`` and ``"contact_events"`` (DESIGN.md contract 3,
notes/INTERFACE-11.md) are held against that truth. The tool never decides
what the truth is.

Tolerances (stated once). The fall time: the physics gives an interval, from
the instant the fall is under way (base tilted 30° or base at 80 % of its
height: ``Truth.falling_from_s``) to the impact (a non-foot geom touches the
floor: ``Truth.fall_time_s``); any documented fall rule (trunk tilt, CoM height,
impact) must land in it, within talos_sim.FALL_TOL_S. A saturation counts as "not late"
when it starts no later than the physics' onset + ONSET_TOL_S, and as "not
before the push" when it starts no earlier than the push - EARLY_TOL_S.

Every case is simulated, imported and analysed once per session (about 2 s each).
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from talos_sim import assert_fall_time, first_onset

ROOT = Path(__file__).resolve().parents[1]
ONSET_TOL_S = 0.05
EARLY_TOL_S = 0.02
#: Analysed frames per second (the logs are at 500 Hz).
RATE_HZ = 100.0
#: ... for the squat and the bow (no fall, no cause: only the fall rule, which reads
#: the full-rate series, is checked on them).
POSTURE_RATE_HZ = 20.0


def _generator():
    name = "talos_rollouts"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / "talos_rollouts.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


gen = _generator()
if not gen.TALOS.is_file():
    pytest.skip("example-robot-data Talos URDF not installed", allow_module_level=True)


class Run:
    """One case: the rollout (arrays + truth), its imported log and the analysis output."""

    def __init__(self, rollout, log: Path, out: Path, summary: dict):
        self.rollout, self.log, self.out, self.summary = rollout, log, out, summary
        self.truth = rollout.truth
        self.case = rollout.case

    @property
    def autopsy(self) -> dict:
        if "autopsy" not in self.summary:
            pytest.fail(f"summary.json has no 'autopsy' (keys: {sorted(self.summary)})")
        return self.summary["autopsy"]

    @property
    def events(self) -> list[dict]:
        if "contact_events" not in self.summary:
            pytest.fail(f"summary.json has no 'contact_events' (keys: {sorted(self.summary)})")
        return self.summary["contact_events"]

    def cop_x_sole(self) -> np.ndarray:
        """(T, 2) CoP along each sole's x axis [m], from MuJoCo's contact wrenches."""
        return self.truth.cop_sole_m(self.rollout.arrays["contact_forces"])[..., 0]


@pytest.fixture(scope="session")
def talos(tmp_path_factory):
    """``talos(name) -> Run``: simulate, import and analyse a case once per session."""
    from ecmp_viz.pipeline.analyze import analyze_log
    from loaders.rollout import import_rollout

    cache: dict[str, Run] = {}
    root = tmp_path_factory.mktemp("talos")

    def get(name: str) -> Run:
        if name not in cache:
            r = gen.simulate(gen.CASES[name])
            npz, _ = r.save(root)
            log = import_rollout(
                npz, gen.TALOS, root / f"{name}.mcap", feet=gen.feet_spec(r.case.mu)
            )
            out = root / f"{name}.res"
            rate = RATE_HZ if r.case.expect_fall or not r.case.posture else POSTURE_RATE_HZ
            summary = analyze_log(log, out, rate_hz=rate, workers=1)
            cache[name] = Run(r, log, out, summary)
        return cache[name]

    return get


def _events(run: Run, kinds: set[str], contact: str | None = None) -> list[dict]:
    return [
        e
        for e in run.events
        if e["event"] in kinds and (contact is None or e["contact"] == contact)
    ]


# ---------------------------------------------------------------------------
# The cases are what they claim to be (physics only: these hold without the tool).


def test_the_simulated_cases_show_what_they_are_named_for(talos):
    for name, case in gen.CASES.items():
        assert (talos(name).truth.fall_time_s is not None) is case.expect_fall, name
    quiet, survived = talos("quiet").truth, talos("push_survived").truth
    for tr in (quiet, survived):
        assert tr.fall_time_s is None
        assert max(np.max(v) for v in tr.tilt_rad.values()) < np.deg2rad(0.2)
        assert max(np.nanmax(v) for v in tr.slip_mps.values()) < 0.005
    for name, sign in (("tip_forward", 1.0), ("tip_backward", -1.0)):
        tr = talos(name).truth
        assert tr.fall_time_s is not None and tr.falling_from_s() < tr.fall_time_s - 0.1
        tilt = tr.tilt_onset()
        assert all(t is not None for t in tilt.values())  # both feet roll over an edge
        k = np.searchsorted(tr.t_s, tr.fall_time_s) - 1
        for pitch in tr.pitch_rad.values():
            assert sign * pitch[k] > np.deg2rad(20)  # over the toes (+) / heels (-)
        slip = first_onset(tr.slip_onset())
        assert slip is None or slip > first_onset(tilt) + 0.3  # no slip before it tipped
    tr = talos("slide").truth
    assert tr.fall_time_s is not None
    # slid first, then tipped
    assert first_onset(tr.slip_onset()) + 0.2 < first_onset(tr.tilt_onset())
    tr = talos("twist").truth
    assert tr.fall_time_s is None
    for w in tr.yaw_rate_radps.values():
        assert np.nanmax(np.abs(w)) > 1.0
    noforce = talos("tip_forward_noforce")
    assert "contact_forces" not in noforce.rollout.arrays
    assert noforce.truth.fall_time_s == talos("tip_forward").truth.fall_time_s


def test_the_logged_wrenches_agree_with_the_foot_motion(talos):
    """Truth cross-check: while a foot tilts in contact, its CoP is on the sole edge."""
    for name, edge in (("tip_forward", 0.105), ("tip_backward", -0.105)):
        run = talos(name)
        tr = run.truth
        cop = run.cop_x_sole()
        for j, foot in enumerate(gen.FOOT_LINKS):
            tilting = (tr.tilt_rad[foot] > np.deg2rad(2)) & (tr.t_s < tr.fall_time_s - 0.4)
            assert tilting.sum() > 50
            np.testing.assert_allclose(cop[tilting, j], edge, atol=0.006)
    quiet = talos("quiet")
    assert np.nanmax(np.abs(quiet.cop_x_sole())) < 0.05
    f = quiet.rollout.arrays["contact_forces"]
    mass = float(np.sum(gen.build_model().body_mass))
    np.testing.assert_allclose(f[:, :, 2].sum(axis=1), mass * 9.81, rtol=0.02)


# ---------------------------------------------------------------------------
# The autopsy against the truth.


def test_quiet_stance_no_fall_no_cause_no_saturation(talos):
    run = talos("quiet")
    a = run.autopsy
    assert a["fell"] is False and a["fall_time_s"] is None
    assert a["cause"]["constraint"] is None
    # physics: tilt < 0.03°, slip < 1 mm/s, CoP within 5 cm of the centre, |f_t|/f_z < 0.05
    assert a["first_saturation"] is None, a["first_saturation"]
    assert run.events == [], run.events
    assert a["capture_margin_min_m"] is None or a["capture_margin_min_m"] > 0.0


def test_survived_push_no_fall_no_cause(talos):
    run = talos("push_survived")
    a = run.autopsy
    assert a["fell"] is False and a["fall_time_s"] is None
    assert a["cause"]["constraint"] is None
    # physics: the feet neither tilted (< 0.04°) nor slid (< 1 mm/s); CoP < 0.1 m of 0.105
    assert np.nanmax(np.abs(run.cop_x_sole())) < 0.1
    assert _events(run, {"tilting", "sliding", "twisting"}) == [], run.events


@pytest.mark.parametrize("name", ["tip_forward", "tip_backward"])
def test_tipping_over_an_edge_is_a_cop_fall(talos, name):
    run = talos(name)
    tr, a = run.truth, run.autopsy
    tilt = tr.tilt_onset()
    t_tilt = first_onset(tilt)
    assert a["fell"] is True
    assert_fall_time(a, tr)
    cause = a["cause"]
    assert cause["constraint"] == "cop", cause
    # the right contact: one of the feet that tilted first (both, within ONSET_TOL_S)
    first_feet = {f for f, t in tilt.items() if t is not None and t <= t_tilt + ONSET_TOL_S}
    assert cause["contact"] in first_feet, (cause, tilt)
    assert cause["t_s"] is not None and cause["t_s"] <= a["fall_time_s"]
    fs = a["first_saturation"]
    assert fs is not None
    assert tr.push_s[0] - EARLY_TOL_S <= fs["t_s"] <= t_tilt + ONSET_TOL_S, (fs, tilt)
    # each foot that tilted has a tilting event starting by its physical onset
    for foot, t in tilt.items():
        ev = _events(run, {"tilting"}, foot)
        assert ev, f"no tilting event of {foot} (physics: tilt onset {t:.3f} s)"
        assert min(e["t_start_s"] for e in ev) <= t + ONSET_TOL_S
    # and no sliding while the physics says the feet roll on their edges without
    # slipping (up to 0.3 s before the landing; the last instants are a tumble)
    t_slip = first_onset(tr.slip_onset())
    for e in _events(run, {"sliding"}):
        if e["t_start_s"] < tr.fall_time_s - 0.3:
            assert t_slip is not None and e["t_start_s"] >= t_slip - ONSET_TOL_S, (e, t_slip)


def test_tipping_sideways_names_the_foot_it_pivots_on(talos):
    """Pushed to the right: the physics has the left foot lift off and the right foot
    roll over its outer edge; the cause is the right foot's CoP, the left one lifts."""
    run = talos("tip_sideways")
    tr, a = run.truth, run.autopsy
    off = tr.liftoff()
    assert off["left_foot"] is not None and off["right_foot"] is None  # physics
    k = np.searchsorted(tr.t_s, off["left_foot"]) + 25  # 50 ms later: right foot alone
    assert tr.in_contact["right_foot"][k] and tr.roll_rad["right_foot"][k] > np.deg2rad(1)
    assert a["fell"] is True
    assert_fall_time(a, tr)
    assert a["cause"]["constraint"] == "cop" and a["cause"]["contact"] == "right_foot", a
    lifts = _events(run, {"lifting"}, "left_foot")
    assert lifts and min(e["t_start_s"] for e in lifts) <= off["left_foot"] + ONSET_TOL_S
    assert not any(
        e["t_start_s"] < off["left_foot"] for e in _events(run, {"lifting"}, "right_foot")
    )


def test_sliding_on_low_friction_is_a_friction_fall(talos):
    run = talos("slide")
    tr, a = run.truth, run.autopsy
    slip = tr.slip_onset()
    t_slip = first_onset(slip)
    assert a["fell"] is True
    assert_fall_time(a, tr)
    cause = a["cause"]
    assert cause["constraint"] == "friction", (cause, slip, tr.tilt_onset())
    assert cause["contact"] in {f for f, t in slip.items() if t is not None}
    fs = a["first_saturation"]
    assert fs is not None and fs["constraint"] == "friction", fs
    assert tr.push_s[0] - EARLY_TOL_S <= fs["t_s"] <= t_slip + ONSET_TOL_S, (fs, slip)
    for foot, t in slip.items():
        ev = _events(run, {"sliding"}, foot)
        assert ev and min(e["t_start_s"] for e in ev) <= t + ONSET_TOL_S, (foot, t, run.events)


def test_the_same_tip_without_contact_forces(talos):
    run, ref = talos("tip_forward_noforce"), talos("tip_forward")
    tr, a = run.truth, run.autopsy
    assert a["fell"] is True
    assert_fall_time(a, tr)
    # Without wrenches it may name a kinematic cause, but never one the physics denies
    # (the feet tilted, they did not slide or twist before the fall).
    assert a["cause"]["constraint"] in (None, "cop"), a["cause"]
    if a["first_saturation"] is not None:
        assert a["first_saturation"]["constraint"] in (None, "cop"), a["first_saturation"]
        t_tilt = first_onset(tr.tilt_onset())
        assert a["first_saturation"]["t_s"] <= t_tilt + 0.15
    # ... and it says what it cannot know: no contact state claims a measured wrench
    from mcap.reader import make_reader

    sources = set()
    with open(run.out / "analysis.mcap", "rb") as fh:
        for _s, _ch, msg in make_reader(fh).iter_messages(topics=["/ecmp/analysis"]):
            rec = json.loads(msg.data)
            for cs in rec.get("contact_states", []):
                sources.add(cs["source"])
    assert sources, "analysis.mcap records carry no contact_states"
    assert "wrench" not in sources and sources <= {"kinematics", "unknown"}
    assert ref.autopsy["fell"] is True


def test_a_yaw_torque_makes_the_feet_twist_or_slide_not_fall(talos):
    run = talos("twist")
    tr, a = run.truth, run.autopsy
    assert a["fell"] is False and a["cause"]["constraint"] is None
    t0, t1 = tr.push_s
    for foot in gen.FOOT_LINKS:
        # physics: both feet yaw at > 1 rad/s during the torque
        ev = _events(run, {"twisting", "sliding"}, foot)
        assert any(t0 - EARLY_TOL_S <= e["t_start_s"] <= t1 for e in ev), (foot, run.events)
    # (the left foot also rolls onto its inner heel corner, CoP there: any family may come first)
    fs = a["first_saturation"]
    assert fs is not None and t0 - EARLY_TOL_S <= fs["t_s"] <= t1, fs


@pytest.mark.parametrize("name", ["tip_forward", "tip_backward"])
def test_the_rescue_foot_length_saves_it_in_the_physics(talos, name):
    """Re-simulate with the cause foot as long as the rescue says: it must not fall;
    at 80 % of that length it must (the rescue is sufficient, and not loose by > 25 %).

    (Measured: the physics' threshold for the left foot alone is 0.269-0.276 m
    forward, 0.344-0.356 m backward.)"""
    import dataclasses

    run = talos(name)
    a = run.autopsy
    contact, L = a["cause"]["contact"], a["rescue"].get("foot_length_required_m")
    assert L is not None and L > 0.21, a["rescue"]
    for scale, falls in ((1.0, False), (0.8, True)):
        case = dataclasses.replace(run.case, foot_length_m=((contact, scale * L),))
        tr = gen.simulate(case).truth
        assert (tr.fall_time_s is not None) is falls, (scale, L, tr.fall_time_s)


def test_the_rescue_friction_saves_the_slide_in_the_physics(talos):
    """The slide does not happen on μ = 1 (the physics: no fall; threshold μ 0.18-0.21):
    the rescue must name a μ near the physics' threshold. It is computed on frozen
    states, so it may fall short by a little: 10 % more than it must save the robot
    in the re-simulation, and 80 % of it must not."""
    import dataclasses

    run = talos("slide")
    tr1 = gen.simulate(dataclasses.replace(run.case, mu=1.0)).truth
    assert tr1.fall_time_s is None  # the physics: friction would have saved it
    mu = run.autopsy["rescue"].get("mu_required")
    assert mu is not None, run.autopsy["rescue"]
    for scale, falls in ((1.1, False), (0.8, True)):
        tr = gen.simulate(dataclasses.replace(run.case, mu=scale * float(mu))).truth
        assert (tr.fall_time_s is not None) is falls, (scale, mu, tr.fall_time_s)


def test_cli_import_then_analyze_names_the_cause(talos, tmp_path, capsys):
    """The user's workflow on files: feet TOML with μ, `import-rollout`, `analyze`."""
    from ecmp_viz import cli

    ref = talos("tip_backward")
    npz = tmp_path / "tip_backward.npz"
    np.savez(npz, **ref.rollout.arrays)
    feet = tmp_path / "feet.toml"
    feet.write_text(gen.feet_toml(ref.case.mu))
    mcap = tmp_path / "tb.mcap"
    rc = cli.main(
        [
            "import-rollout",
            str(npz),
            "--model",
            str(gen.TALOS),
            "--feet",
            str(feet),
            "--out",
            str(mcap),
        ]
    )
    assert rc == 0, capsys.readouterr().err
    rc = cli.main(["analyze", str(mcap), "--out", str(tmp_path / "res"), "--rate", "50"])
    assert rc == 0, capsys.readouterr().err
    s = json.loads((tmp_path / "res" / "summary.json").read_text())
    assert s["fell"] is True
    a = s["autopsy"]
    assert a["fell"] is True and a["cause"]["constraint"] == "cop"
    assert_fall_time(a, ref.truth)


# ---------------------------------------------------------------------------
# The fall rule: deep postures on the feet that the robot comes back from are no fall;
# a log cut at the fall (an RL rollout's termination) is one.


def _analyse(arrays: dict, mu: float, out: Path, name: str) -> dict:
    """summary.json of a rollout's arrays (import-rollout + analyze; 20 frames/s: the
    fall rule reads the full-rate series, the frames only feed the cause)."""
    from ecmp_viz.pipeline.analyze import analyze_log
    from loaders.rollout import import_rollout

    npz = out / f"{name}.npz"
    np.savez(npz, **arrays)
    log = import_rollout(npz, gen.TALOS, out / f"{name}.mcap", feet=gen.feet_spec(mu))
    return analyze_log(log, out / f"{name}.res", rate_hz=20.0, workers=1)


def _pose_condition(tr) -> np.ndarray:
    """The documented pose condition (autopsy module docstring) on MuJoCo's own CoM
    height and base tilt: CoM < 0.7 z0, or base > 45° with the CoM < 0.85 z0."""
    z = tr.com_height_m / tr.com_height_m[0]
    return (z < 0.7) | ((tr.base_tilt_rad > np.deg2rad(45.0)) & (z < 0.85))


@pytest.mark.parametrize("name", ["squat", "bow"])
def test_a_deep_posture_on_the_feet_that_it_comes_back_from_is_no_fall(talos, name):
    run = talos(name)
    tr, a = run.truth, run.autopsy
    z = tr.com_height_m / tr.com_height_m[0]
    # physics: only the soles touched the floor (MuJoCo's contact list, every step),
    # both feet throughout, and it stood back up
    assert tr.fall_time_s is None, tr.fall_geom
    assert all(v.all() for v in tr.in_contact.values())
    assert z[-1] > 0.97 and tr.base_tilt_rad[-1] < np.deg2rad(5.0)
    # ... after a posture the old rule (the pose condition alone) called a fall
    pose = _pose_condition(tr)
    assert pose.any() and not pose[-1]
    if name == "squat":  # the CoM criterion
        assert z.min() < 0.65, z.min()
    else:  # the tilt criterion, the CoM above 0.7 throughout
        assert tr.base_tilt_rad.max() > np.deg2rad(60.0) and z.min() > 0.75, z.min()
    assert run.summary["fell"] is False
    assert a["fell"] is False and a["fall_time_s"] is None and a["fall_rule"] is None, a
    assert a["fall_basis"] is None and a["cause"]["constraint"] is None
    # it saw the posture: one pose-condition run, starting where the physics' does
    t_pose = float(tr.t_s[np.flatnonzero(pose)[0]])
    assert len(a["came_back_s"]) == 1 and abs(a["came_back_s"][0] - t_pose) <= 0.02, (
        a["came_back_s"],
        t_pose,
    )


def test_a_deep_squat_without_contact_wrenches_is_no_fall(talos, tmp_path):
    """Kinematic contacts only: the pose condition ended before the log did."""
    run = talos("squat")
    arrays = {
        k: v for k, v in run.rollout.arrays.items() if k not in ("contact_forces", "contact_names")
    }
    s = _analyse(arrays, run.case.mu, tmp_path, "squat_noforce")
    assert s["fell"] is False and s["autopsy"]["fell"] is False, s["autopsy"]


def _cut(arrays: dict, k: int) -> dict:
    """The rollout's first k + 1 ticks (per-tick arrays sliced)."""
    n = len(arrays["time_s"])
    return {
        key: (v[: k + 1] if isinstance(v, np.ndarray) and v.ndim and len(v) == n else v)
        for key, v in arrays.items()
    }


@pytest.mark.parametrize("forces", [True, False])
def test_a_log_cut_at_the_fall_is_a_fall(talos, tmp_path, forces):
    """RL rollouts end at the fall (their termination is a pose test): cut 4 ms after
    the physics' first pose-condition tick, still in the air (the impact is > 0.1 s
    later, the feet still carry weight), the log shows no recovery: a fall by clause 1,
    in the physics' fall."""
    ref = talos("tip_forward")
    tr = ref.truth
    k = int(np.flatnonzero(_pose_condition(tr))[0]) + 2
    assert tr.t_s[k] < tr.fall_time_s - 0.1  # physics: no body on the floor yet
    arrays = ref.rollout.arrays
    if not forces:
        arrays = {k: v for k, v in arrays.items() if k not in ("contact_forces", "contact_names")}
    s = _analyse(_cut(arrays, k), ref.case.mu, tmp_path, f"cut_{forces}")
    a = s["autopsy"]
    assert s["fell"] is True and a["fell"] is True, a
    assert_fall_time(a, tr)
    assert a["fall_time_s"] <= tr.t_s[k] + 1e-9 and a["fall_basis"] == "log_end", a


def test_a_fall_that_lies_on_the_ground_is_unsupported_by_the_feet(talos):
    """With wrenches the falls are seen on the ground: from 0.1 s after the impact the
    physics has the feet carry 0.25-0.30 m g on average (MuJoCo's contact forces; 0 on
    the front, the heels under the legs on the back), the ground under the body the rest."""
    mass = float(np.sum(gen.build_model().body_mass))
    for name in ("tip_forward", "tip_backward", "slide"):
        run = talos(name)
        tr = run.truth
        after = tr.t_s > tr.fall_time_s + 0.1
        fz = run.rollout.arrays["contact_forces"][:, :, 2].sum(axis=1)
        assert after.sum() > 25 and np.mean(fz[after]) < 0.35 * mass * 9.81  # physics
        assert run.autopsy["fall_basis"] == "unsupported", (name, run.autopsy)
    assert talos("tip_forward_noforce").autopsy["fall_basis"] == "log_end"
