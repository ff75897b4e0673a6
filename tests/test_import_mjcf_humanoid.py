"""Gymnasium's Humanoid-v5 model (bodies with several hinges, sphere feet), simulated here.

pinocchio merges ``right_hip_x/z/y`` into one composite joint, so the importer
computes this model's kinematics with MuJoCo (``loaders/mjcf_kinematics.py``,
summing body CoM Jacobians). The references are MuJoCo's own, independent
computations on the simulated states: ``subtree_com`` and ``mj_subtreeVel``
(CoM velocity, angular momentum about the CoM), and a finite difference.
"""

from __future__ import annotations

import json
from importlib.resources import files

import mujoco  # a required dependency: a broken install fails here, it does not skip
import numpy as np
import pytest

pytest.importorskip("gymnasium")

from loaders._import_common import load_robot  # noqa: E402
from loaders.mjcf_kinematics import POINT_SOLE_HALF_M, MujocoKinematics  # noqa: E402
from loaders.reader import LogReader  # noqa: E402
from loaders.rollout import import_rollout  # noqa: E402

HUMANOID = files("gymnasium") / "envs/mujoco/assets/humanoid.xml"
FEET = {"left_foot": {"frame": "left_foot"}, "right_foot": {"frame": "right_foot"}}
T = 250


@pytest.fixture(scope="module")
def rollout(tmp_path_factory):
    m = mujoco.MjModel.from_xml_path(str(HUMANOID))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(3)
    d.qpos[:] = m.qpos0 + rng.uniform(-0.01, 0.01, m.nq)  # Gymnasium's reset noise
    d.qpos[3:7] /= np.linalg.norm(d.qpos[3:7])
    d.qvel[:] = rng.uniform(-0.01, 0.01, m.nv)
    torso = m.body("torso").id
    qpos, qvel, com, vcom, L = [], [], [], [], []
    for k in range(T):
        d.ctrl[:] = 0.2 * np.sin(0.05 * k + np.arange(m.nu))  # some motion in every joint
        d.xfrc_applied[torso, :3] = [80.0, 0, 0] if 60 <= k < 90 else 0.0
        mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        mujoco.mj_subtreeVel(m, d)
        qpos.append(d.qpos.copy())
        qvel.append(d.qvel.copy())
        com.append(d.subtree_com[torso].copy())
        vcom.append(d.subtree_linvel[torso].copy())
        L.append(d.subtree_angmom[torso].copy())
    p = tmp_path_factory.mktemp("humanoid") / "humanoid_v5.npz"
    dt = m.opt.timestep
    np.savez(
        p,
        qpos=np.array(qpos),
        qvel=np.array(qvel),
        time_s=dt * np.arange(1, T + 1),
        joint_names=np.array([m.joint(j).name for j in range(1, m.njnt)]),
        env=np.array("Humanoid-v5"),
    )
    return p, np.array(com), np.array(vcom), np.array(L), dt, m


def test_pinocchio_cannot_represent_it_so_mujoco_does(rollout):
    import pinocchio as pin

    pm = pin.buildModelFromMJCF(str(HUMANOID))
    # composite joints: fewer joints than MuJoCo's 17 hinges, names lost
    assert pm.njoints - 2 < 17 or "right_hip_z" not in list(pm.names)
    robot = load_robot(HUMANOID)
    assert isinstance(robot, MujocoKinematics)
    assert len(robot.joint_names) == 17 and "right_hip_z" in robot.joint_names


def test_com_and_momentum_match_mujoco(rollout, tmp_path):
    src, com, vcom, L, dt, m = rollout
    out = import_rollout(src, HUMANOID, tmp_path / "h.mcap", feet=FEET)
    with LogReader(out) as r:
        meta = r.meta
        frames = list(r)
    assert len(frames) == T and meta.model_format == "mjcf" and meta.tags["env"] == "Humanoid-v5"
    assert meta.mass_kg == pytest.approx(float(m.body_mass[1:].sum()), rel=1e-12)
    c = np.array([f.centroidal.com_m for f in frames])
    v = np.array([f.centroidal.com_velocity_mps for f in frames])
    h = np.array([f.centroidal.angular_momentum_Nms for f in frames])
    np.testing.assert_allclose(c, com, atol=1e-9)  # vs subtree_com
    np.testing.assert_allclose(v, vcom, atol=1e-9)  # vs mj_subtreeVel
    np.testing.assert_allclose(h, L, atol=1e-9)  # angular momentum about the CoM
    assert np.abs(L).max() > 0.5  # the check compared real motion, not zeros
    # and the CoM velocity is the CoM's time derivative (central differences, O(dt²))
    fd = (c[2:] - c[:-2]) / (2 * dt)
    np.testing.assert_allclose(fd, v[1:-1], atol=0.02 * np.abs(v).max() + 1e-3)


def test_sphere_feet_take_their_size_from_the_model(rollout, tmp_path):
    src, _c, _v, _L, _dt, m = rollout
    out = import_rollout(src, HUMANOID, tmp_path / "h.mcap", feet=FEET)
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)  # the rest pose (qpos0): where the sole is defined
    rest = {}
    for name in ("left_foot", "right_foot"):
        g, b = m.geom(name).id, m.body(name).id  # the sphere geoms are named like the feet
        lowest = d.geom_xpos[g] - [0, 0, m.geom_size[g][0]]
        rest[name] = (b, d.xmat[b].reshape(3, 3).T @ (lowest - d.xpos[b]))
    q = np.load(src)["qpos"]
    with LogReader(out) as r:
        spec = {s.name: s for s in r.meta.contacts}
        assert spec["left_foot"].half_length_x_m == POINT_SOLE_HALF_M
        for k in (0, 100, T - 1):
            d.qpos[:] = q[k]
            mujoco.mj_kinematics(m, d)
            for c in r.frame(k).contacts:
                b, off = rest[c.name]  # the rest-pose lowest point, carried with the body
                expect = d.xpos[b] + d.xmat[b].reshape(3, 3) @ off
                np.testing.assert_allclose(c.position_m, expect, atol=1e-9)


def test_cli_with_rename_table_and_humanoid(rollout, tmp_path, capsys):
    """A log whose joint names differ (`abdomen_z` → `waist_yaw`), mapped back in the TOML."""
    from ecmp_viz import cli

    src, com, *_ = rollout
    a = dict(np.load(src))
    a["joint_names"] = np.array(
        ["waist_yaw" if n == "abdomen_z" else str(n) for n in a["joint_names"]]
    )
    p = tmp_path / "renamed.npz"
    np.savez(p, **a)
    feet = tmp_path / "feet.toml"
    feet.write_text(
        '[feet]\nleft_foot = {frame = "left_foot"}\nright_foot = {frame = "right_foot"}\n'
        '[joints.rename]\nwaist_yaw = "abdomen_z"\n'
    )
    out = tmp_path / "h.mcap"
    args = [
        "import-rollout",
        str(p),
        "--model",
        str(HUMANOID),
        "--feet",
        str(feet),
        "--out",
        str(out),
    ]
    rc = cli.main(args)
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert json.loads(cap.out)["out"] == str(out)
    with LogReader(out) as r:
        np.testing.assert_allclose(r.frame(T // 2).centroidal.com_m, com[T // 2], atol=1e-9)
    # without the rename, the missing joint is named with the closest log names
    feet.write_text(
        '[feet]\nleft_foot = {frame = "left_foot"}\nright_foot = {frame = "right_foot"}\n'
    )
    rc = cli.main(args)
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") - err.count("warning:") == 1
    assert "'abdomen_z' (closest in the log: " in err and "waist_yaw" in err


CAPSULE_BOX = """
<mujoco>
  <worldbody>
    <body name="base" pos="0 0 1">
      <freejoint/>
      <geom type="box" size="0.1 0.1 0.1" mass="10"/>
      <body name="leg_l" pos="0 0.1 -0.5">
        <joint name="hip_l" type="hinge" axis="0 1 0"/>
        <joint name="roll_l" type="hinge" axis="1 0 0"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.03" mass="2"/>
        <body name="foot_l" pos="0 0 -0.4">
          <geom name="sole_l" type="capsule" fromto="-0.08 0 0 0.12 0 0" size="0.02" mass="0.5"/>
        </body>
      </body>
      <body name="leg_r" pos="0 -0.1 -0.5">
        <joint name="hip_r" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.03" mass="2"/>
        <body name="foot_r" pos="0 0 -0.4">
          <geom name="sole_r" type="box" pos="0.02 0 -0.01" size="0.11 0.05 0.015" mass="0.5"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def test_capsule_and_box_soles_from_the_model(tmp_path):
    """A capsule lying along x: a line under its axis; a box: its bottom face (sizes from the XML)."""
    p = tmp_path / "robot.xml"
    p.write_text(CAPSULE_BOX)
    robot = load_robot(p)
    assert isinstance(robot, MujocoKinematics)  # two hinges in one body
    left, right = robot.foot_sole("foot_l"), robot.foot_sole("foot_r")
    # capsule from x=-0.08 to 0.12, radius 0.02: centre x=0.02, half length 0.1, 2 cm below
    np.testing.assert_allclose(left.p_link_sole, [0.02, 0.0, -0.02], atol=1e-12)
    assert left.half_length_x_m == pytest.approx(0.1) and left.half_length_y_m == POINT_SOLE_HALF_M
    np.testing.assert_allclose(right.p_link_sole, [0.02, 0.0, -0.025], atol=1e-12)
    assert (right.half_length_x_m, right.half_length_y_m) == pytest.approx((0.11, 0.05))
    np.testing.assert_allclose(left.R_link_sole, np.eye(3), atol=1e-12)
