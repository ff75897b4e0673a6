"""ROS 2 bag importer: a synthetic bag (mcap_ros2 writer, CDR) of a standing Talos."""

from __future__ import annotations

import sysconfig
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from mcap_ros2.writer import Writer as Ros2Writer
from urdf_inertia import subtree_mass_com

from loaders.errors import MappingError
from loaders.reader import LogReader
from loaders.ros2 import import_ros2_bag

TALOS = (
    Path(sysconfig.get_paths()["purelib"])
    / "cmeel.prefix/share/example-robot-data/robots/talos_data/robots"
    / "talos_reduced_box.urdf"
)
pytestmark = pytest.mark.skipif(not TALOS.is_file(), reason="example-robot-data not installed")

SEP = "=" * 80 + "\n"
TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
VEC = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
POINT = "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
QUAT = "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
JOINT_STATE = (
    "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
    "float64[] effort\n" + SEP + HEADER + SEP + TIME
)
WRENCH = (
    "std_msgs/Header header\ngeometry_msgs/Wrench wrench\n"
    + SEP
    + HEADER
    + SEP
    + TIME
    + SEP
    + "MSG: geometry_msgs/Wrench\ngeometry_msgs/Vector3 force\n"
    "geometry_msgs/Vector3 torque\n" + SEP + VEC
)
ODOM = (
    "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n"
    "geometry_msgs/TwistWithCovariance twist\n"
    + SEP
    + HEADER
    + SEP
    + TIME
    + SEP
    + "MSG: geometry_msgs/PoseWithCovariance\ngeometry_msgs/Pose pose\n"
    "float64[36] covariance\n" + SEP + "MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\n"
    "geometry_msgs/Quaternion orientation\n"
    + SEP
    + POINT
    + SEP
    + QUAT
    + SEP
    + "MSG: geometry_msgs/TwistWithCovariance\ngeometry_msgs/Twist twist\n"
    "float64[36] covariance\n"
    + SEP
    + "MSG: geometry_msgs/Twist\ngeometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n"
    + SEP
    + VEC
)
TFM = (
    "geometry_msgs/TransformStamped[] transforms\n"
    + SEP
    + "MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\n"
    "geometry_msgs/Transform transform\n"
    + SEP
    + HEADER
    + SEP
    + TIME
    + SEP
    + "MSG: geometry_msgs/Transform\ngeometry_msgs/Vector3 translation\n"
    "geometry_msgs/Quaternion rotation\n" + SEP + VEC + SEP + QUAT
)

N = 50


def _stamp(k):
    ns = 1_000_000_000 + k * 10_000_000
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}, ns


def _standing_height():
    model = pin.buildModelFromUrdf(str(TALOS), pin.JointModelFreeFlyer())
    data = model.createData()
    q = pin.neutral(model)
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    z = data.oMf[model.getFrameId("leg_left_6_link")].translation[2] - 0.11
    names = [model.names[j] for j in range(2, model.njoints)]
    return -z, names, pin.computeTotalMass(model)


def write_bag(path, *, base="odom", extra_joint=None):
    z0, names, mass = _standing_height()
    names = names[::-1] + ([extra_joint] if extra_joint else [])  # order differs from the model
    with open(path, "wb") as f:
        w = Ros2Writer(f)
        js = w.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE)
        wr = w.register_msgdef("geometry_msgs/msg/WrenchStamped", WRENCH)
        od = w.register_msgdef("nav_msgs/msg/Odometry", ODOM)
        tf = w.register_msgdef("tf2_msgs/msg/TFMessage", TFM)
        for k in range(N):
            st, ns = _stamp(k)
            hdr = {"stamp": st, "frame_id": ""}
            w.write_message(
                "/joint_states",
                js,
                {
                    "header": hdr,
                    "name": names,
                    "position": [0.0] * len(names),
                    "velocity": [0.0] * len(names),
                    "effort": [],
                },
                log_time=ns,
                publish_time=ns,
            )
            pose = {
                "position": {"x": 0.01 * k, "y": 0.0, "z": z0},
                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
            }
            if base == "odom":
                w.write_message(
                    "/odom",
                    od,
                    {
                        "header": {"stamp": st, "frame_id": "odom"},
                        "child_frame_id": "base_link",
                        "pose": {"pose": pose, "covariance": [0.0] * 36},
                        "twist": {
                            "twist": {
                                "linear": {"x": 1.0, "y": 0.0, "z": 0.0},
                                "angular": {"x": 0.0, "y": 0.0, "z": 0.0},
                            },
                            "covariance": [0.0] * 36,
                        },
                    },
                    log_time=ns,
                    publish_time=ns,
                )
            else:
                w.write_message(
                    "/tf",
                    tf,
                    {
                        "transforms": [
                            {
                                "header": {"stamp": st, "frame_id": "odom"},
                                "child_frame_id": "base_link",
                                "transform": {
                                    "translation": pose["position"],
                                    "rotation": pose["orientation"],
                                },
                            }
                        ]
                    },
                    log_time=ns,
                    publish_time=ns,
                )
            for side in ("left", "right"):
                w.write_message(
                    f"/{side}_ft",
                    wr,
                    {
                        "header": {"stamp": st, "frame_id": f"leg_{side}_6_link"},
                        "wrench": {
                            "force": {"x": 0.0, "y": 0.0, "z": mass * 9.81 / 2},
                            "torque": {"x": 0.0, "y": 0.0, "z": 0.0},
                        },
                    },
                    log_time=ns,
                    publish_time=ns,
                )
        w.finish()
    return mass


def write_mapping(path, **over):
    topics = over.pop("topics", 'joint_states = "/joint_states"\nodometry = "/odom"')
    left_frame = over.pop("left_frame", "leg_left_6_link")
    text = f"""
[robot]
model = "{TALOS}"
[topics]
{topics}
[tf]
parent = "odom"
child = "base_link"
[feet.left_foot]
frame = "{left_frame}"
wrench_topic = "/left_ft"
[feet.right_foot]
frame = "leg_right_6_link"
wrench_topic = "/right_ft"
[tags]
robot_serial = "sim-0"
"""
    path.write_text(text)
    return path


@pytest.mark.parametrize("base", ["odom", "tf"])
def test_standing_talos_bag_imports(tmp_path, base):
    bag = tmp_path / "talos.mcap"
    mass = write_bag(bag, base=base)
    topics = (
        'joint_states = "/joint_states"\nodometry = "/odom"'
        if base == "odom"
        else 'joint_states = "/joint_states"\ntf = "/tf"'
    )
    mp = write_mapping(tmp_path / "map.toml", topics=topics)
    out = import_ros2_bag(bag, mp, tmp_path / "log.mcap")
    with LogReader(out) as r:
        assert len(r) == N and r.warnings == []
        assert r.times_ns[0] == 1_000_000_000 and r.meta.source == "ros2bag"
        assert r.meta.tags["robot_serial"] == "sim-0"
        assert r.meta.mass_kg == pytest.approx(mass)
        f = r.frame(20)
    assert [c.active for c in f.contacts] == [True, True]
    for c, link in zip(f.contacts, ("leg_left_6_link", "leg_right_6_link")):
        assert c.position_m[2] == pytest.approx(0.0, abs=1e-9)
        # the F/T reads the contact less the foot below it (URDF XML: 1.60 kg at c):
        # the importer adds the foot's weight back
        m_foot, com = subtree_mass_com(TALOS, link)
        w = 9.81 * m_foot
        np.testing.assert_allclose(c.wrench_N_Nm[:3], [0, 0, mass * 9.81 / 2 + w], atol=1e-9)
        # the sensor sits 0.11 m above the sole centre, on the sole normal: the only
        # torque about the sole is the foot's weight's, -(c x (0, 0, -w))
        np.testing.assert_allclose(c.wrench_N_Nm[3:], [com[1] * w, -com[0] * w, 0], atol=1e-9)
    left, right = f.contacts
    assert left.position_m[1] > 0 > right.position_m[1]
    assert abs(f.centroidal.com_m[1]) < 0.02
    assert f.state.base_position_m[0] == pytest.approx(0.2)
    np.testing.assert_allclose(f.state.base_linear_velocity_mps, [1.0, 0, 0], atol=1e-9)
    np.testing.assert_allclose(f.centroidal.com_velocity_mps[0], 1.0, atol=1e-9)
    d = f.scenario_dict(r.meta)
    assert d["contacts"][0]["half_length_x"] == pytest.approx(0.105)


def test_mapping_naming_a_missing_topic_lists_bag_topics(tmp_path):
    bag = tmp_path / "talos.mcap"
    write_bag(bag)
    mp = write_mapping(
        tmp_path / "map.toml", topics='joint_states = "/joint_state"\nodometry = "/odom"'
    )
    with pytest.raises(MappingError) as e:
        import_ros2_bag(bag, mp, tmp_path / "log.mcap")
    assert e.value.field == "topics.joint_states" and "/joint_states" in e.value.valid
    assert "map.toml" in str(e.value)


def test_mapping_with_a_topic_of_the_wrong_type(tmp_path):
    bag = tmp_path / "talos.mcap"
    write_bag(bag)
    mp = write_mapping(
        tmp_path / "map.toml", topics='joint_states = "/joint_states"\nodometry = "/left_ft"'
    )
    with pytest.raises(MappingError, match="expected nav_msgs/msg/Odometry"):
        import_ros2_bag(bag, mp, tmp_path / "log.mcap")


def test_extra_joint_in_bag_is_ignored_with_a_warning(tmp_path):
    from loaders.errors import ImporterWarning

    bag = tmp_path / "talos.mcap"
    write_bag(bag, extra_joint="gripper_joint")
    mp = write_mapping(tmp_path / "map.toml")
    with pytest.warns(ImporterWarning, match="gripper_joint"):
        out = import_ros2_bag(bag, mp, tmp_path / "log.mcap")
    with LogReader(out) as r:
        assert len(r) == N and "gripper_joint" not in r.meta.joint_names


def test_unknown_foot_frame_lists_model_frames(tmp_path):
    bag = tmp_path / "talos.mcap"
    write_bag(bag)
    mp = write_mapping(tmp_path / "map.toml", left_frame="left_paw")
    with pytest.raises(MappingError) as e:
        import_ros2_bag(bag, mp, tmp_path / "log.mcap")
    assert e.value.field == "feet.left_foot.frame" and "left_sole_link" in e.value.valid


def test_malformed_mapping(tmp_path):
    p = tmp_path / "m.toml"
    p.write_text("[robot\nmodel=")
    with pytest.raises(MappingError, match="not valid TOML"):
        import_ros2_bag(tmp_path / "none.mcap", p, tmp_path / "o.mcap")
    p.write_text(
        '[robot]\nmodel = "x.urdf"\n[topics]\njoint_states = "/j"\n[feet.l]\nframe = "x"\n'
    )
    with pytest.raises(MappingError, match="exactly one of 'odometry' or 'tf'"):
        import_ros2_bag(tmp_path / "none.mcap", p, tmp_path / "o.mcap")
