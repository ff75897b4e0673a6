"""``import-rollout`` with ``wrench_frame``: ankle force/torque sensors moved to the sole centre.

The physics: G1 (tests/g1_sim.py) with a MuJoCo ``force`` + ``torque`` sensor
pair at a site on each ``*_ankle_roll_link`` origin (sensor frame = the link
frame, torque about the site), in quiet stance and tipping over its toes
(g1_sim's ``tip_forward``). The rollout's ``contact_forces`` are those sensor
readings, as an RL user logs them; MuJoCo's sensors give the parent's wrench on
the child body, so the feet file sets ``force_scale = -1`` (the F/T convention,
the foot's wrench on the rest of the robot, loaders/SCHEMA.md "Wrench frames").

The truth is MuJoCo's own sole-floor contact forces summed about the sole
centre (examples/talos_rollouts.run_case, world axes). Imported with
``wrench_frame`` (weight below removed), the per-foot wrench and CoP must match
it; the foot's own inertia m·a (0.61 kg) is not removed by the importer, so the
tolerances are those of that term: see the constants. Without the key the
same readings are taken about the sole centre and the CoP is off by the
ankle's 35 mm lever (the test that this one can fail).
"""

from __future__ import annotations

import numpy as np
import pytest
from g1_sim import (
    CASES,
    FOOT_LINKS,
    G1,
    build_spec,
    p_link_sole,
    stance,
    standing,
    urdf_for_mujoco,
)
from talos_sim import talos_rollouts

from ecmp_viz import cli
from loaders.reader import LogReader

pytestmark = pytest.mark.skipif(not G1.is_file(), reason="example-robot-data G1 not installed")

#: Ticks compared: the foot carries more than this normal force [N] (a CoP is defined),
#: before the physics' fall.
MIN_FZ_N = 50.0
#: Quiet stance: max per-foot CoP error [m], force error [N], torque error [N·m]
#: (measured: 2.4 µm, 0.008 N, 0.0005 N·m).
QUIET_COP_M, QUIET_F_N, QUIET_TAU_NM = 1e-4, 0.05, 5e-3
#: Tip (the foot accelerates: m·a of the 0.61 kg foot is left in): median and 95th
#: percentile CoP error [m] (measured: 0.21 mm, 1.0 mm; max 3.9 mm).
TIP_COP_MED_M, TIP_COP_P95_M = 1e-3, 3e-3
#: Without ``wrench_frame`` the median CoP error is at least this [m] (the lever is 35 mm).
WRONG_COP_M = 20e-3


def _build_model(mu: float):
    """g1_sim.build_model's G1, plus a site and force/torque sensors at each ankle roll link."""
    import mujoco

    spec = build_spec(mu)
    for foot, link in FOOT_LINKS.items():
        spec.body(link).add_site(name=f"{foot}_ft", pos=[0.0, 0.0, 0.0])
        for kind in (mujoco.mjtSensor.mjSENS_FORCE, mujoco.mjtSensor.mjSENS_TORQUE):
            spec.add_sensor(type=kind, objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"{foot}_ft")
    return spec.compile()


def _simulate(case, monkeypatch):
    """run_case on the instrumented G1; ``contact_forces`` replaced by the sensor readings.

    The sensors are read after each ``mj_step`` (which evaluates them, like the
    contacts run_case reads, at the state before the integration).
    """
    import mujoco

    TR = talos_rollouts()
    m = _build_model(case.mu)
    q_ref = stance(m)
    d = standing(m, q_ref)
    act = np.array([m.jnt_qposadr[m.actuator_trnid[a, 0]] - 7 for a in range(m.nu)])
    feet = {n: m.body(b).id for n, b in FOOT_LINKS.items()}
    readings: list[np.ndarray] = []
    step = mujoco.mj_step

    def recording_step(m_, d_, *a):
        step(m_, d_, *a)
        readings.append(d_.sensordata.copy())

    with monkeypatch.context() as mp:
        mp.setattr(mujoco, "mj_step", recording_step)
        arrays, truth, _on = TR.run_case(
            m, d, case, q_ref[act], feet, p_link_sole(m), base="pelvis", tags={}
        )
    sensors = np.array(readings)[:: TR.LOG_EVERY].reshape(-1, len(feet), 6)
    assert sensors.shape == arrays["contact_forces"].shape
    truth_wrench = arrays["contact_forces"]
    arrays = {**arrays, "contact_forces": sensors}
    return arrays, truth_wrench, truth


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    root = tmp_path_factory.mktemp("wrench_frame")
    out = {}
    for name in ("quiet", "tip_forward"):
        case = CASES[name]
        arrays, truth_wrench, truth = _simulate(case, mp)
        npz = root / f"{name}.npz"
        np.savez(npz, **arrays)
        out[name] = (npz, truth_wrench, truth, case)
    mp.undo()
    return root, out


def _feet(mu: float, with_frame: bool) -> str:
    rows = []
    for n, link in FOOT_LINKS.items():
        extra = f', wrench_frame = "{link}"' if with_frame else ""
        rows.append(f'{n} = {{frame = "{link}", mu = {mu!r}{extra}}}')
    return "[feet]\n" + "\n".join(rows) + "\n[options]\nforce_scale = -1.0\n"


def _import(root, name, npz, mu, with_frame, options=""):
    feet = root / f"feet_{name}_{with_frame}_{len(options)}.toml"
    feet.write_text(_feet(mu, with_frame) + options)
    log = root / f"{name}_{with_frame}_{len(options)}.mcap"
    argv = ["import-rollout", str(npz), "--model", str(G1), "--feet", str(feet)]
    assert cli.main([*argv, "--out", str(log)]) == 0
    with LogReader(log) as r:
        frames = list(r)
    W = np.array([[c.wrench_N_Nm for c in f.contacts] for f in frames])  # (T, 2, 6)
    P = np.array([[c.position_m for c in f.contacts] for f in frames])
    N = np.array([[c.quat_wxyz for c in f.contacts] for f in frames])
    return W, P, N


def _cop(w: np.ndarray, n: np.ndarray) -> np.ndarray:
    """CoP offset from the sole centre: r with τ = r × f, r ⟂ n, i.e. r = n × τ / (f·n)."""
    with np.errstate(invalid="ignore", divide="ignore"):  # unloaded feet: not compared
        return np.cross(n, w[..., 3:]) / np.sum(w[..., :3] * n, axis=-1, keepdims=True)


def _normals(q: np.ndarray) -> np.ndarray:
    from ecmp_viz.spatial import matrix_from_quat_wxyz

    return np.array([[matrix_from_quat_wxyz(x)[:, 2] for x in row] for row in q])


def _errors(runs, name, with_frame, options=""):
    root, out = runs
    npz, truth_w, truth, case = out[name]
    W, _P, Q = _import(root, name, npz, case.mu, with_frame, options)
    n = _normals(Q)
    sel = truth_w[..., 2] > MIN_FZ_N
    if truth.fall_time_s is not None:
        sel &= (truth.t_s < truth.fall_time_s)[:, None]
    cop_err = np.linalg.norm(_cop(W, n) - _cop(truth_w, n), axis=-1)[sel]
    f_err = np.linalg.norm(W[..., :3] - truth_w[..., :3], axis=-1)[sel]
    t_err = np.linalg.norm(W[..., 3:] - truth_w[..., 3:], axis=-1)[sel]
    return cop_err, f_err, t_err, _cop(truth_w, n)[sel], (W - truth_w)[sel]


def test_quiet_stance_matches_the_contact_forces(runs):
    cop, f, tau, _, _ = _errors(runs, "quiet", True)
    print(f"quiet: CoP err median {np.median(cop):.2e} max {cop.max():.2e} m; "
          f"force max {f.max():.3g} N; torque max {tau.max():.3g} N·m")  # fmt: skip
    assert len(cop) > 300  # both feet loaded at every one of the 200 ticks
    assert cop.max() < QUIET_COP_M
    assert f.max() < QUIET_F_N and tau.max() < QUIET_TAU_NM


def test_a_tip_over_the_toes_matches_the_contact_forces(runs):
    cop, f, tau, cop_truth, _ = _errors(runs, "tip_forward", True)
    print(f"tip: CoP err median {np.median(cop):.2e} p95 {np.percentile(cop, 95):.2e} "
          f"max {cop.max():.2e} m; force median {np.median(f):.3g} N; "
          f"torque median {np.median(tau):.3g} N·m")  # fmt: skip
    # the physics does tip: the CoP reaches the toe spheres (x = 0.12 m, 85 mm ahead of the centre)
    assert cop_truth[:, 0].max() > 0.07
    assert np.median(cop) < TIP_COP_MED_M
    assert np.percentile(cop, 95) < TIP_COP_P95_M


@pytest.mark.parametrize("name", ["quiet", "tip_forward"])
def test_without_wrench_frame_the_cop_is_wrong(runs, name):
    cop, _f, _t, _, _ = _errors(runs, name, False)
    print(f"{name} without wrench_frame: CoP err median {np.median(cop):.2e} m")
    assert np.median(cop) > WRONG_COP_M


def test_remove_weight_below_false_leaves_the_foot_weight_in(runs):
    """Off, the force is off by the ankle roll link's weight, as MuJoCo's model has it."""
    import mujoco

    m = mujoco.MjModel.from_xml_string(urdf_for_mujoco())
    weight = m.body_mass[m.body(FOOT_LINKS["left_foot"]).id] * 9.81
    *_, dw = _errors(runs, "quiet", True, "remove_weight_below = false\n")
    np.testing.assert_allclose(dw[:, 2], -weight, atol=QUIET_F_N)


@pytest.mark.parametrize(
    "foot,options,needle",
    [
        ("wrench_frame = 3", "", "feet.left_foot.wrench_frame"),
        ('wrench_frame = "no_such_site"', "", "feet.left_foot.wrench_frame"),
        ('wrench_frme = "left_ankle_roll_link"', "", "did you mean 'wrench_frame'"),
        ('wrench_frame = "left_ankle_roll_link"', "remove_weight_below = 1", "remove_weight_below"),
        (
            'wrench_frame = "left_ankle_roll_link"',
            "remove_weight_blow = true",
            "remove_weight_blow",
        ),
    ],
)
def test_bad_wrench_frame_keys_are_exit_2(runs, tmp_path, capsys, foot, options, needle):
    root, out = runs
    npz = out["quiet"][0]
    feet = tmp_path / "feet.toml"
    feet.write_text(
        f'[feet]\nleft_foot = {{frame = "left_ankle_roll_link", {foot}}}\n'
        f'right_foot = {{frame = "right_ankle_roll_link"}}\n[options]\n{options}\n'
    )
    argv = ["import-rollout", str(npz), "--model", str(G1), "--feet", str(feet)]
    rc = cli.main([*argv, "--out", str(tmp_path / "o.mcap")])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.startswith("ecmp-viz: error: ") and err.count("\n") == 1, err
    assert needle in err and "Traceback" not in err, err


def test_forces_only_in_a_wrench_frame_is_exit_2(runs, tmp_path, capsys):
    root, out = runs
    a = dict(np.load(out["quiet"][0]))
    a["contact_forces"] = a["contact_forces"][..., :3]
    npz = tmp_path / "f3.npz"
    np.savez(npz, **a)
    feet = tmp_path / "feet.toml"
    feet.write_text(_feet(1.0, True))
    argv = ["import-rollout", str(npz), "--model", str(G1), "--feet", str(feet)]
    rc = cli.main([*argv, "--out", str(tmp_path / "o.mcap")])
    err = capsys.readouterr().err
    assert rc == 2 and "feet.left_foot.wrench_frame" in err and "(T, k, 6)" in err, err
