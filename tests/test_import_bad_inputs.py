"""Importer inputs a careless user or an attacker gives (issue #18 item 11, issue #13).

Every case goes through the CLI in-process: exit 2 and exactly one stderr
line naming the file or field — an uncaught exception fails the test. Also
the conventions: quaternion order, unknown keys.
"""

from __future__ import annotations

import io
import sysconfig
import zipfile
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from ecmp_viz import cli

TALOS = (
    Path(sysconfig.get_paths()["purelib"])
    / "cmeel.prefix/share/example-robot-data/robots/talos_data/robots"
    / "talos_reduced_box.urdf"
)
pytestmark = pytest.mark.skipif(not TALOS.is_file(), reason="example-robot-data not installed")
FEET_TOML = (
    '[feet]\nleft_foot = {frame = "leg_left_6_link"}\nright_foot = {frame = "leg_right_6_link"}\n'
)


def _standing():
    model = pin.buildModelFromUrdf(str(TALOS), pin.JointModelFreeFlyer())
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    pin.updateFramePlacements(model, data)
    z = -(data.oMf[model.getFrameId("leg_left_6_link")].translation[2] - 0.11)
    return z, [model.names[j] for j in range(2, model.njoints)]


Z0, NAMES = _standing()


def valid_arrays(T=20):
    qpos = np.zeros((T, 7 + len(NAMES)))
    qpos[:, 2] = Z0
    qpos[:, 3] = 1.0  # w, x, y, z
    qpos[:, 0] = 0.001 * np.arange(T)
    return {"qpos": qpos, "time_s": 0.01 * np.arange(T), "joint_names": np.array(NAMES)}


def run(args, capsys):
    rc = cli.main([str(a) for a in args])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def rollout(tmp_path, capsys, arrays=None, feet=FEET_TOML, extra=(), raw=None):
    src = tmp_path / "r.npz"
    if raw is not None:
        src.write_bytes(raw)
    else:
        np.savez(src, **(valid_arrays() if arrays is None else arrays))
    f = tmp_path / "feet.toml"
    f.write_bytes(feet if isinstance(feet, bytes) else feet.encode())
    return run(
        [
            "import-rollout",
            src,
            "--model",
            TALOS,
            "--feet",
            f,
            "--out",
            tmp_path / "o.mcap",
            *extra,
        ],
        capsys,
    )


def assert_exit2(rc, err, *needles):
    assert rc == 2, err
    assert err.startswith("ecmp-viz: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in err, err


def test_valid_rollout_imports(tmp_path, capsys):
    rc, out, err = rollout(tmp_path, capsys)
    assert rc == 0, err


def _with(**over):
    a = valid_arrays()
    a.update(over)
    return a


@pytest.mark.parametrize(
    "arrays,needle",
    [
        (_with(time_s=np.full(20, np.nan)), "time_s"),
        ({k: v for k, v in _with(dt_s=np.array([0.01, 0.02])).items() if k != "time_s"}, "dt_s"),
        ({k: v for k, v in _with(dt_s=np.array("0.01")).items() if k != "time_s"}, "dt_s"),
        ({k: v for k, v in _with(dt_s=np.array(-1.0)).items() if k != "time_s"}, "dt_s"),
        (_with(qpos=np.array([["a"] * 40] * 20)), "qpos"),
        (_with(qpos=np.zeros((20, 7 + len(NAMES)))), "unit quaternions"),
        (_with(joint_names=np.arange(len(NAMES))), "joint_names"),
        (_with(qvel=np.zeros((20, 3))), "qvel"),
        (
            _with(
                contact_forces=np.zeros((20, 2, 3)), contact_names=np.array(["left_foot", "paw"])
            ),
            "paw",
        ),
        (_with(push_force_N=np.array(["x"] * 20)), "push_force_N"),
        (_with(push_force_N=np.zeros((3, 3))), "push_force_N"),
    ],
)
def test_bad_arrays(tmp_path, capsys, arrays, needle):
    rc, _o, err = rollout(tmp_path, capsys, arrays=arrays)
    assert_exit2(rc, err, needle)


def test_plain_npy_pickle_and_junk(tmp_path, capsys):
    buf = io.BytesIO()
    np.save(buf, np.zeros((20, 40)))
    rc, _o, err = rollout(tmp_path, capsys, raw=buf.getvalue())
    assert_exit2(rc, err, "plain .npy")
    p = tmp_path / "pk.npz"
    np.savez(p, qpos=np.array([{"evil": 1}], dtype=object))
    rc, _o, err = rollout(tmp_path, capsys, raw=p.read_bytes())
    assert_exit2(rc, err, "pickle")
    rc, _o, err = rollout(tmp_path, capsys, raw=b"PK\x03\x04garbage")
    assert_exit2(rc, err, "npz")


def test_a_25_gb_header_is_refused_before_allocation(tmp_path, capsys):
    """A .npy member whose header claims 25 GB and holds a few bytes (MemoryError before)."""
    hdr = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        hdr, {"descr": "<f8", "fortran_order": False, "shape": (25 * 10**9 // 8 // 40, 40)}
    )
    z = io.BytesIO()
    with zipfile.ZipFile(z, "w") as zf:
        zf.writestr("qpos.npy", b"\x93NUMPY\x01\x00" + hdr.getvalue()[8:] + b"\x00" * 64)
        zf.writestr("dt_s.npy", _npy(np.array(0.01)))
    rc, _o, err = rollout(tmp_path, capsys, raw=z.getvalue())
    assert_exit2(rc, err, "qpos", "header claims")


def _npy(a):
    b = io.BytesIO()
    np.save(b, a)
    return b.getvalue()


@pytest.mark.parametrize(
    "feet,needle",
    [
        ('[feet]\nleft_foot = "leg_left_6_link"\n', "feet.left_foot: must be a table"),
        (
            '[feet]\nleft_foot = {frame = "leg_left_6_link", half_length_x_m = "big", half_length_y_m = 0.1}\n',
            "half_length_x_m",
        ),
        ('[feet]\nleft_foot = {frame = "leg_left_6_link", mu = "high"}\n', "mu"),
        ('[feet]\nleft_foot = {frame = "leg_left_6_link", offset_m = [0, "a", 0]}\n', "offset_m"),
        ('[feet]\nleft_foot = {frame = "leg_left_6_link", offset_m = 3}\n', "offset_m"),
        ('[feet]\nleft_foot = {frame = "leg_left_6_link", mu = nan}\n', "mu"),
        ("[feet]\nleft_foot = {frame = 7}\n", "frame"),
        ('[feet]\nleft_foot = {frme = "leg_left_6_link"}\n', "did you mean 'frame'"),
        (FEET_TOML + '[options]\nquaternion_ordr = "xyzw"\n', "quaternion_order"),
        (FEET_TOML + '[options]\nquaternion_order = "zyxw"\n', "quaternion_order"),
        (FEET_TOML + "[joints]\nrename = {a = 1}\n", "joints.rename"),
        (FEET_TOML + '[joints]\nrename = {a = "no_such_joint"}\n', "no_such_joint"),
        ("[feet]\n", "no feet"),
        ("[feet\n", "not valid TOML"),
        (b"\xff\xfe[feet]\n", "UTF-8"),
        ("a = " + "[" * 5000 + "]" * 5000 + "\n", "nested too deeply"),
    ],
)
def test_bad_feet_files(tmp_path, capsys, feet, needle):
    rc, _o, err = rollout(tmp_path, capsys, feet=feet)
    assert_exit2(rc, err, needle)


@pytest.mark.parametrize("dz", ["nan", "inf", "-1", "0"])
def test_non_finite_delta_z(tmp_path, capsys, dz):
    rc, _o, err = rollout(tmp_path, capsys, extra=["--delta-z", dz])
    assert_exit2(rc, err, "delta_z")


def _yawed(order, y0, y1):
    a = valid_arrays()
    yaw = np.linspace(y0, y1, 20)  # turning on the spot
    q = np.column_stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)])  # w, x, y, z
    a["qpos"][:, 3:7] = q if order == "wxyz" else q[:, [1, 2, 3, 0]]
    return a


def test_quaternion_order_is_checked(tmp_path, capsys):
    from loaders.reader import LogReader

    # x,y,z,w read as w,x,y,z tilts a base yawed by 100-150° over 60°: refused
    rc, _o, err = rollout(tmp_path, capsys, arrays=_yawed("xyzw", 1.8, 2.6))
    assert_exit2(rc, err, "--quat-order xyzw")
    rc, _o, err = rollout(
        tmp_path, capsys, arrays=_yawed("xyzw", 1.8, 2.6), extra=["--quat-order", "xyzw"]
    )
    assert rc == 0, err
    with LogReader(tmp_path / "o.mcap") as r:
        want = _yawed("wxyz", 1.8, 2.6)["qpos"][0, 3:7]
        np.testing.assert_allclose(r.frame(0).state.base_quat_wxyz, want, atol=1e-12)
    rc, _o, err = rollout(tmp_path, capsys, arrays=_yawed("wxyz", 1.8, 2.6))
    assert rc == 0 and err == "", err
    # near the identity, x,y,z,w read as w,x,y,z is an upright 180° yaw: a warning
    rc, out, err = rollout(tmp_path, capsys, arrays=_yawed("xyzw", 0.0, 0.1))
    assert rc == 0 and "~180° yaw" in err and "--quat-order xyzw" in out
    # given explicitly but implausible (w,x,y,z read as x,y,z,w: upside down): a warning
    rc, out, err = rollout(
        tmp_path,
        capsys,
        arrays=_yawed("wxyz", 0.0, 0.3),
        extra=["--quat-order", "xyzw", "--delta-z", "0.9"],
    )
    assert rc == 0 and "warning:" in err and "check quaternion_order" in out


# --- import-ros2 -------------------------------------------------------------------

MAPPING = f"""
[robot]
model = "{TALOS}"
[topics]
joint_states = "/joint_states"
odometry = "/odom"
[feet.left_foot]
frame = "leg_left_6_link"
[feet.right_foot]
frame = "leg_right_6_link"
"""


def ros2(tmp_path, capsys, mapping, bag=None):
    m = tmp_path / "map.toml"
    m.write_bytes(mapping if isinstance(mapping, bytes) else mapping.encode())
    bag = bag or tmp_path / "nothing.mcap"
    return run(["import-ros2", bag, "--mapping", m, "--out", tmp_path / "o.mcap"], capsys)


@pytest.mark.parametrize(
    "mapping,needle",
    [
        (MAPPING.replace(f'model = "{TALOS}"', "model = 3"), "robot.model"),
        (MAPPING.replace(f'model = "{TALOS}"', 'model = ["a.urdf"]'), "robot.model"),
        (MAPPING.split("[feet.left_foot]")[0] + "[feet]\n", "no feet"),
        (
            MAPPING.replace('joint_states = "/joint_states"', 'joint_states = ["/a", "/b"]'),
            "topics.joint_states",
        ),
        (MAPPING.replace('odometry = "/odom"', "odometry = {a = 1}"), "topics.odometry"),
        (MAPPING + "wrench_frame = 3\n", "wrench_frame"),
        (MAPPING + "[options]\nforce_scale = true\n", "force_scale"),
        (MAPPING + "[tags]\nx = [1, 2]\n", "tags.x"),
        (MAPPING + "[robots]\n", "did you mean 'robot'"),
        ("a = " + "{b = " * 3000 + "1" + "}" * 3000 + "\n", "nested too deeply"),
        (b'[robot]\nmodel = "\xe9"\n', "UTF-8"),
    ],
)
def test_bad_mappings(tmp_path, capsys, mapping, needle):
    rc, _o, err = ros2(tmp_path, capsys, mapping)
    assert_exit2(rc, err, needle)


def test_short_joint_state_position(tmp_path, capsys):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    M = ts.types
    bag = tmp_path / "bag"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        cj = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
        co = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        for k in range(5):
            t = 10**9 + k * 10**7
            hdr = M["std_msgs/msg/Header"](
                stamp=M["builtin_interfaces/msg/Time"](sec=1, nanosec=k * 10**7), frame_id=""
            )
            n = len(NAMES) if k != 3 else 4  # message 3 is short
            js = M["sensor_msgs/msg/JointState"](
                header=hdr,
                name=NAMES,
                position=np.zeros(n),
                velocity=np.zeros(0),
                effort=np.zeros(0),
            )
            w.write(cj, t, ts.serialize_cdr(js, js.__msgtype__))
            od = M["nav_msgs/msg/Odometry"](
                header=hdr,
                child_frame_id="base_link",
                pose=M["geometry_msgs/msg/PoseWithCovariance"](
                    pose=M["geometry_msgs/msg/Pose"](
                        position=M["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=Z0),
                        orientation=M["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                    ),
                    covariance=np.zeros(36),
                ),
                twist=M["geometry_msgs/msg/TwistWithCovariance"](
                    twist=M["geometry_msgs/msg/Twist"](
                        linear=M["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                        angular=M["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                    ),
                    covariance=np.zeros(36),
                ),
            )
            w.write(co, t, ts.serialize_cdr(od, od.__msgtype__))
    rc, _o, err = ros2(tmp_path, capsys, MAPPING, bag=bag)
    assert_exit2(rc, err, "message 3", "4 positions")
    # an unreadable bag path says what a bag is
    rc, _o, err = ros2(tmp_path, capsys, MAPPING, bag=tmp_path / "map.toml")
    assert_exit2(rc, err, "expected a bag directory")
