"""RL rollout importer: a pushed Talos (example-robot-data) rollout made in MuJoCo here.

The test (not loaders/) uses MuJoCo to *generate* the data from the packaged
URDF; the importer itself uses pinocchio only.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import mujoco  # a required dependency: a broken install fails here, it does not skip
import numpy as np
import pytest
from talos_sim import DT, FEET, TALOS, talos_standing  # noqa: E402

from loaders.errors import MappingError, RolloutError
from loaders.reader import LogReader
from loaders.rollout import import_rollout

T = 300
PUSH = slice(100, 150)


def simulate_talos(path, *, push_N=120.0, push=PUSH, drop_m=0.0005, steps=T):
    """A PD-standing Talos in MuJoCo, pushed at the base along +x during ``push`` steps.

    ``drop_m``: initial clearance of the lowest foot geom (a drop gives touchdowns).
    Returns (path, arrays, MuJoCo CoM (T, 3), MuJoCo mass).
    """
    m, d, feet, base = talos_standing(mujoco, drop_m)
    qpos, qvel, forces, com, pushes = [], [], [], [], []
    for k in range(steps):
        f_push = np.array([push_N, 0.0, 0.0]) if push.start <= k < push.stop else np.zeros(3)
        d.xfrc_applied[base, :3] = f_push
        mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)  # kinematics and contact forces of the recorded qpos
        f = np.zeros((2, 3))
        for c in range(d.ncon):
            con = d.contact[c]
            fl = np.zeros(6)
            mujoco.mj_contactForce(m, d, c, fl)
            fw = con.frame.reshape(3, 3).T @ fl[:3]
            for j, b in enumerate(feet):
                f[j] += fw * (
                    int(m.geom_bodyid[con.geom2] == b) - int(m.geom_bodyid[con.geom1] == b)
                )
        qpos.append(d.qpos.copy())
        qvel.append(d.qvel.copy())
        forces.append(f)
        com.append(d.subtree_com[base].copy())
        pushes.append(f_push)
    arrays = dict(
        qpos=np.array(qpos),
        qvel=np.array(qvel),
        time_s=DT * np.arange(1, steps + 1),
        joint_names=np.array([m.joint(i).name for i in range(1, m.njnt)]),
        contact_forces=np.array(forces),
        contact_names=np.array(["left_foot", "right_foot"]),
        push_force_N=np.array(pushes),
        policy=np.array("pd-stand"),
        seed=np.array(7),
    )
    np.savez(path, **arrays)
    return path, arrays, np.array(com), float(np.sum(m.body_mass))


def _rollout_npz(dirpath: Path) -> Path:
    """The rollout file only (also used by tests/test_sets_real_frames.py)."""
    return simulate_talos(dirpath / "talos_push.npz")[0]


@pytest.fixture(scope="module")
def rollout(tmp_path_factory):
    if not TALOS.is_file():
        pytest.skip("example-robot-data Talos URDF not installed")
    return simulate_talos(tmp_path_factory.mktemp("rollout") / "talos_push.npz")


def test_pushed_talos_rollout_imports(rollout, tmp_path):
    src, arrays, com_mj, mass_mj = rollout
    out = import_rollout(src, TALOS, tmp_path / "talos.mcap", feet=FEET)
    with LogReader(out) as r:
        assert r.warnings == [] and len(r) == T
        meta = r.meta
        assert meta.source == "rollout" and meta.tags["policy"] == "pd-stand"
        assert meta.tags["seed"] == 7
        assert meta.mass_kg == pytest.approx(mass_mj, rel=1e-9)
        assert meta.model_format == "urdf" and "<robot" in meta.model_xml
        spec = {c.name: c for c in meta.contacts}
        assert spec["left_foot"].half_length_x_m == pytest.approx(0.105)
        assert spec["left_foot"].half_length_y_m == pytest.approx(0.065)
        frames = list(r)
    com = np.array([f.centroidal.com_m for f in frames])
    np.testing.assert_allclose(com, com_mj, atol=1e-6)  # pinocchio CoM == MuJoCo CoM
    # the feet stand flat on the floor and carry the weight
    f0 = frames[50]
    assert all(c.active for c in f0.contacts)
    assert f0.contacts[0].position_m[2] == pytest.approx(0.0, abs=2e-3)
    total_fz = sum(c.wrench_N_Nm[2] for c in f0.contacts)
    assert total_fz == pytest.approx(mass_mj * 9.81, rel=0.02)
    # the push is logged and moves the DCM forward (+x)
    pushed = [f.index for f in frames if f.disturbance is not None]
    assert pushed == list(range(PUSH.start, PUSH.stop))
    dcm_x = np.array([f.centroidal.dcm_m[0] for f in frames])
    assert dcm_x[PUSH.stop] - dcm_x[PUSH.start - 1] > 0.01
    # momentum balance: m * d(vcom)/dt ≈ contact forces + push + gravity
    k = 120
    acc = frames[k].centroidal.com_acceleration_mps2
    f_ext = (
        sum(c.wrench_N_Nm[:3] for c in frames[k].contacts) + [120.0, 0, 0] + [0, 0, -mass_mj * 9.81]
    )
    np.testing.assert_allclose(mass_mj * acc, f_ext, atol=30.0)
    d = frames[50].scenario_dict(meta)
    assert [c["name"] for c in d["contacts"]] == ["left_foot", "right_foot"]


def test_contacts_from_height_and_speed_without_forces(rollout, tmp_path):
    src, arrays, _com, _m = rollout
    a = {k: v for k, v in arrays.items() if k not in ("contact_forces", "contact_names")}
    p = tmp_path / "noforce.npz"
    np.savez(p, **a)
    with LogReader(import_rollout(p, TALOS, tmp_path / "o.mcap", feet=FEET)) as r:
        f = r.frame(10)
        assert [c.active for c in f.contacts] == [True, True]
        assert f.contacts[0].wrench_N_Nm is None


def test_rollout_from_mcap(rollout, tmp_path):
    from mcap.writer import Writer

    src, arrays, _com, _m = rollout
    p = tmp_path / "rollout.mcap"
    with open(p, "wb") as fh:
        w = Writer(fh)
        w.start()
        info = w.register_channel("/rollout/info", "json", 0)
        step = w.register_channel("/rollout/step", "json", 0)
        w.add_message(
            info, 0, json.dumps({"joint_names": arrays["joint_names"].tolist()}).encode(), 0
        )
        for k in range(0, T, 10):
            row = {"qpos": arrays["qpos"][k].tolist(), "qvel": arrays["qvel"][k].tolist()}
            t = int(round(arrays["time_s"][k] * 1e9))
            w.add_message(step, t, json.dumps(row).encode(), t)
        w.finish()
    with LogReader(import_rollout(p, TALOS, tmp_path / "o.mcap", feet=FEET)) as r:
        assert len(r) == T // 10
        np.testing.assert_allclose(r.frame(3).state.base_position_m, arrays["qpos"][30, :3])


def test_unknown_joint_name_lists_valid_ones(rollout, tmp_path):
    src, arrays, _com, _m = rollout
    a = dict(arrays)
    names = a["joint_names"].copy()
    names[0] = "knee_of_a_cat"
    a["joint_names"] = names
    p = tmp_path / "bad.npz"
    np.savez(p, **a)
    with pytest.raises(MappingError) as e, pytest.warns(UserWarning, match="knee_of_a_cat"):
        import_rollout(p, TALOS, tmp_path / "o.mcap", feet=FEET)
    # the model joint without data is named, with the log's unmatched joint beside it
    missing = str(arrays["joint_names"][0])
    assert f"'{missing}' (closest in the log:" in str(e.value) and "knee_of_a_cat" in str(e.value)


def test_unknown_foot_frame_lists_valid_ones(rollout, tmp_path):
    src, _a, _c, _m = rollout
    with pytest.raises(MappingError) as e:
        import_rollout(src, TALOS, tmp_path / "o.mcap", feet={"left_foot": {"frame": "left_hoof"}})
    assert e.value.field == "feet.left_foot.frame" and "leg_left_6_link" in e.value.valid


def test_pickled_or_malformed_rollouts_are_refused(tmp_path):
    p = tmp_path / "pickled.npz"
    np.savez(p, qpos=np.array([{"evil": 1}], dtype=object))
    with pytest.raises(RolloutError, match="pickle"):
        import_rollout(p, TALOS, tmp_path / "o.mcap", feet=FEET)
    p2 = tmp_path / "short.npz"
    np.savez(p2, qpos=np.zeros((5, 3)), dt_s=0.01)
    with pytest.raises(RolloutError, match="qpos"):
        import_rollout(p2, TALOS, tmp_path / "o.mcap", feet=FEET)
    p3 = tmp_path / "junk.npz"
    p3.write_bytes(b"not a zip")
    with pytest.raises(RolloutError, match="npz"):
        import_rollout(p3, TALOS, tmp_path / "o.mcap", feet=FEET)


def test_cli_import_then_analyze_the_talos_rollout(rollout, tmp_path, capsys):
    """The RL-policy workflow: `ecmp-viz import-rollout`, then `ecmp-viz analyze`."""
    import json

    from ecmp_viz import cli

    src, arrays, _com, _mass = rollout
    feet = tmp_path / "feet.toml"
    feet.write_text(
        '[feet]\nleft_foot = {frame = "leg_left_6_link"}\nright_foot = {frame = "leg_right_6_link"}\n'
    )
    out = tmp_path / "talos.mcap"
    rc = cli.main(
        ["import-rollout", str(src), "--model", str(TALOS), "--feet", str(feet), "--out", str(out)]
    )
    assert rc == 0, capsys.readouterr().err
    capsys.readouterr()
    rc = cli.main(["analyze", str(out), "--out", str(tmp_path / "res"), "--rate", "50"])
    assert rc == 0, capsys.readouterr().err
    s = json.loads((tmp_path / "res" / "summary.json").read_text())
    assert s["frames"] == T and not s["fell"]
    # The push (120 N along +x for 0.1 s) is found, with its impulse and direction.
    (p,) = s["pushes"]
    assert p["impulse_Ns"] == pytest.approx(120.0 * 50 * DT, rel=0.1)
    assert abs(p["direction_deg"]) < 10.0
    rc = cli.main(
        [
            "import-rollout",
            str(src),
            "--model",
            str(TALOS),
            "--feet",
            str(tmp_path / "nope.toml"),
            "--out",
            str(out),
        ]
    )
    assert rc == 2 and "--feet" in capsys.readouterr().err


def test_negated_force_sensors_are_reported_and_fixable(rollout, tmp_path):
    """FT sensors of the opposite sign: a warning naming the fix, then the fix works."""
    from loaders.errors import ImporterWarning

    src, arrays, _com, mass = rollout
    a = dict(arrays)
    a["contact_forces"] = -arrays["contact_forces"]
    p = tmp_path / "negated.npz"
    np.savez(p, **a)
    with pytest.warns(ImporterWarning, match=r"forces look negated: Σf_z ≈ -1\.0"):
        import_rollout(p, TALOS, tmp_path / "o.mcap", feet=FEET)
    with warnings.catch_warnings():
        warnings.filterwarnings("error", "forces look", ImporterWarning)  # (T, 2, 3): forces only
        out = import_rollout(p, TALOS, tmp_path / "o2.mcap", feet=FEET, force_scale=-1.0)
    with LogReader(out) as r:
        f = r.frame(50)
    assert all(c.active for c in f.contacts)
    assert sum(c.wrench_N_Nm[2] for c in f.contacts) == pytest.approx(mass * 9.81, rel=0.02)
