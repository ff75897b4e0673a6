"""The links below a wrench frame (``import-ros2`` removes their weight from the F/T).

Their mass and CoM (``RobotModel.mass_below`` / ``com_below``, pinocchio) are
held against the URDF's XML (zero configuration), pinocchio's own subtree CoMs
and MuJoCo's ``body_subtreemass`` / ``subtree_com`` of the same URDF at random
configurations, for every kind of frame a mapping may name: a link, a joint, a
fixed joint, a massless leaf. The removal itself is held against MuJoCo's
contact forces in tests/test_autopsy_ros2_talos.py.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import talos_sim as S
from test_import_ros2 import TALOS, write_bag, write_mapping
from urdf_inertia import subtree_mass_com

from loaders._import_common import remove_gravity_below
from loaders._robot import RobotModel
from loaders.errors import MappingError
from loaders.reader import LogReader
from loaders.ros2 import import_ros2_bag

pytestmark = pytest.mark.skipif(not TALOS.is_file(), reason="example-robot-data not installed")

#: frame -> the URDF link whose subtree is below it
FRAMES = {
    "leg_left_6_link": "leg_left_6_link",  # the ankle F/T's link (1.60 kg)
    "leg_left_6_joint": "leg_left_6_link",  # a joint frame: from its child link on
    "leg_left_sole_fix_joint": "left_sole_link",  # a fixed joint: its child (10 g)
    "left_sole_link": "left_sole_link",
    "leg_left_4_link": "leg_left_4_link",  # the shin: two moving joints below
    "arm_right_5_link": "arm_right_5_link",
    "base_link": "base_link",  # the whole robot
}


def test_mass_and_com_below_each_kind_of_frame_match_the_urdf():
    r = RobotModel(TALOS)
    q = r.configuration(np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(len(r.joint_names)))
    r.centroidal(q, np.zeros(r.model.nv))
    for frame, link in FRAMES.items():
        fid = r.frame_id(frame, "x")
        mass, com_link = subtree_mass_com(TALOS, link)
        lid = r.frame_id(link, "x")
        p, R = r.frame_pose(lid)
        assert r.mass_below(fid) == pytest.approx(mass, rel=1e-9), frame
        np.testing.assert_allclose(r.com_below(fid), p + R @ com_link, atol=1e-9, err_msg=frame)
    assert r.mass_below(r.frame_id("base_link", "x")) == pytest.approx(r.mass_kg, rel=1e-12)


def test_com_below_moves_with_the_joints_as_pinocchio_and_mujoco_say():
    """Random joint angles and base pose: the CoM below a link frame is pinocchio's
    subtree CoM of its joint (``data.com[j]``, another algorithm) and MuJoCo's
    ``subtree_com`` of the body (the URDF compiled by MuJoCo, fixed links fused)."""
    import mujoco

    gen = S.talos_rollouts()
    m = gen.build_model()
    d = mujoco.MjData(m)
    r = RobotModel(TALOS)
    rng = np.random.default_rng(1)
    for _ in range(5):
        qj = rng.uniform(-0.5, 0.5, len(r.joint_names))
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        p = rng.normal(size=3)
        q = r.configuration(p, quat, qj)
        r.centroidal(q, np.zeros(r.model.nv))
        data = r.model.createData()
        pin.centerOfMass(r.model, data, q, True)  # with the subtree CoMs
        d.qpos[:3], d.qpos[3:7] = p, quat
        for name, x in zip(r.joint_names, qj):
            d.qpos[m.jnt_qposadr[m.joint(name).id]] = x
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        for link in ("leg_left_6_link", "leg_right_4_link", "arm_left_3_link"):
            fid = r.frame_id(link, "x")
            j = r.model.frames[fid].parentJoint
            # (pinocchio keeps a subtree's CoM in its joint's frame)
            np.testing.assert_allclose(r.com_below(fid), data.oMi[j].act(data.com[j]), atol=1e-9)
            b = m.body(link).id
            np.testing.assert_allclose(r.com_below(fid), d.subtree_com[b], atol=1e-6)
            assert r.mass_below(fid) == pytest.approx(m.body_subtreemass[b], rel=1e-6)


URDF = """<robot name="stick">
  <link name="base"><inertial><mass value="10"/><origin xyz="0 0 0"/>
    <inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="ankle" type="revolute"><parent link="base"/><child link="foot"/>
    <origin xyz="0 0 -0.5"/><axis xyz="0 1 0"/>
    <limit effort="1" lower="-1" upper="1" velocity="1"/></joint>
  <link name="foot"><inertial><mass value="2"/><origin xyz="0.03 0 -0.05"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="sole_fix" type="fixed"><parent link="foot"/><child link="sole"/>
    <origin xyz="0 0 -0.1"/></joint>
  <link name="sole"/>
</robot>
"""


def test_a_massless_sensor_frame_removes_nothing_and_a_joint_frame_its_child(tmp_path):
    """The stick robot: a 2 kg foot on an ankle joint, a massless sole frame below.
    The sole frame (and its fixed joint) carries nothing: the wrench is returned as
    given. The ankle joint frame carries the foot: at a 0.3 rad ankle, f_z gains
    m g and the torque about the ankle loses (c − p) × m g, c the rotated CoM."""
    path = tmp_path / "stick.urdf"
    path.write_text(URDF)
    r = RobotModel(path)
    q = r.configuration(np.zeros(3), np.array([1.0, 0, 0, 0]), np.array([0.3]))
    r.centroidal(q, np.zeros(r.model.nv))
    f, tau = np.array([1.0, 2.0, 300.0]), np.array([0.5, -4.0, 0.1])
    for frame in ("sole", "sole_fix"):
        fid = r.frame_id(frame, "x")
        assert r.mass_below(fid) == 0.0
        f2, t2 = remove_gravity_below(r, fid, r.frame_pose(fid)[0], f, tau)
        assert f2 is f and t2 is tau
    for frame in ("ankle", "foot"):
        fid = r.frame_id(frame, "x")
        assert r.mass_below(fid) == pytest.approx(2.0)
        p = r.frame_pose(fid)[0]
        np.testing.assert_allclose(p, [0, 0, -0.5], atol=1e-12)
        # the foot's CoM (0.03, 0, -0.05) rotated by 0.3 rad about y, from the ankle
        c, s = np.cos(0.3), np.sin(0.3)
        lever = np.array([0.03 * c - 0.05 * s, 0.0, -0.03 * s - 0.05 * c])
        np.testing.assert_allclose(r.com_below(fid), p + lever, atol=1e-12)
        f2, t2 = remove_gravity_below(r, fid, p, f, tau)
        np.testing.assert_allclose(f2, f + [0, 0, 2 * 9.81], atol=1e-12)
        # (c − p) × (0, 0, −m g) = (−l_y m g, l_x m g, 0): removed
        np.testing.assert_allclose(t2, tau - [0.0, lever[0] * 2 * 9.81, 0.0], atol=1e-12)


def test_remove_weight_below_is_a_typed_mapping_key(tmp_path, capsys):
    from ecmp_viz import cli

    bag = tmp_path / "talos.mcap"
    mass = write_bag(bag)
    mp = write_mapping(tmp_path / "m.toml")
    text = mp.read_text()
    mp.write_text(text + '[options]\nremove_weight_below = "no"\n')
    with pytest.raises(MappingError, match="must be true or false") as e:
        import_ros2_bag(bag, mp, tmp_path / "l.mcap")
    assert e.value.field == "options.remove_weight_below"
    mp.write_text(text + "[options]\nremove_weight_bellow = false\n")
    rc = cli.main(["import-ros2", str(bag), "--mapping", str(mp), "--out", str(tmp_path / "c")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "did you mean 'remove_weight_below'" in err[0], err
    mp.write_text(text + "[options]\nremove_weight_below = false\n")  # the reading as given
    with LogReader(import_ros2_bag(bag, mp, tmp_path / "off.mcap")) as rd:
        for c in rd.frame(10).contacts:
            np.testing.assert_allclose(c.wrench_N_Nm, [0, 0, mass * 9.81 / 2, 0, 0, 0], atol=1e-9)


MJCF = """<mujoco><worldbody>
  <body name="base"><freejoint/><geom type="box" size="0.1 0.1 0.1" mass="10"/>
    <body name="shin" pos="0 0 -0.3"><joint name="knee" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.03" mass="3"/>
      <body name="foot" pos="0 0 -0.35"><joint name="ankle" axis="0 1 0"/>
        <site name="ft" pos="0 0 0"/>
        <geom type="box" pos="0.04 0 -0.03" size="0.1 0.05 0.02" mass="1.5"/>
        <body name="toe" pos="0.12 0 -0.04"><joint name="toe" axis="0 1 0"/>
          <geom type="box" size="0.03 0.05 0.01" mass="0.2"/></body>
      </body></body></body>
</worldbody></mujoco>"""


def test_mjcf_bodies_and_sites_carry_their_subtree(tmp_path):
    """MuJoCo kinematics (MJCF): a site's sensor carries its body's subtree, as
    MuJoCo's force sensor does; mass and CoM are MuJoCo's ``body_subtreemass`` and
    ``subtree_com`` (computed by MuJoCo itself) at a bent configuration."""
    import mujoco

    from loaders.mjcf_kinematics import MujocoKinematics

    path = tmp_path / "leg.xml"
    path.write_text(MJCF)
    k = MujocoKinematics(path)
    q = k.configuration(np.array([0.1, 0.2, 1.0]), np.array([0.9, 0.1, 0.3, 0.0]), [0.4, -0.3, 0.5])
    k.centroidal(q, np.zeros(k.m.nv))
    m, d = k.m, k.data
    mujoco.mj_comPos(m, d)
    for frame, body in (("ft", "foot"), ("foot", "foot"), ("shin", "shin"), ("toe", "toe")):
        fid = k.frame_id(frame, "x")
        b = m.body(body).id
        assert k.mass_below(fid) == pytest.approx(m.body_subtreemass[b], rel=1e-12)
        np.testing.assert_allclose(k.com_below(fid), d.subtree_com[b], atol=1e-12)
    assert k.mass_below(k.frame_id("ft", "x")) == pytest.approx(1.7)
