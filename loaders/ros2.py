"""Import a ROS 2 bag (MCAP, CDR) into our log, without ROS installed.

Messages are decoded with ``mcap_ros2`` from the message definitions stored in
the bag: ``sensor_msgs/msg/JointState``, ``geometry_msgs/msg/WrenchStamped``
(one topic per foot), and the floating base from ``nav_msgs/msg/Odometry`` or
``tf2_msgs/msg/TFMessage``. A TOML mapping file names the topics, the robot
model and the foot frames::

    [robot]
    model = "talos.urdf"            # relative to this file, or absolute
    [topics]
    joint_states = "/joint_states"
    odometry = "/odom"              # or: tf = "/tf"  (with [tf] parent/child)
    [tf]
    parent = "odom"
    child = "base_link"
    [feet.left_foot]
    frame = "leg_left_6_link"       # sole = this link's collision box (or give
    wrench_topic = "/left_ft"       # half_length_x_m / half_length_y_m / mu)
    wrench_frame = "leg_left_6_link"  # default: the messages' header.frame_id
    [options]
    delta_z_m = 0.95                # optional

The timeline is the joint-state stamps; base pose, velocity and wrenches are
interpolated (linearly; quaternions normalised) or held at those instants.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from loaders._import_common import make_feet, write_imported_log
from loaders._robot import RobotModel, base_rotation
from loaders.errors import ImporterWarning, MappingError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10 needs the tomli backport
    import tomli as tomllib

JOINT_STATE = "sensor_msgs/msg/JointState"
WRENCH = "geometry_msgs/msg/WrenchStamped"
ODOMETRY = "nav_msgs/msg/Odometry"
TF = "tf2_msgs/msg/TFMessage"


def load_mapping(path: str | Path) -> dict[str, Any]:
    """Read and check the shape of a mapping file.

    Raises:
        MappingError: unreadable TOML or a missing section/key.
    """
    path = Path(path)
    try:
        m = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise MappingError(path, "*", f"cannot read mapping: {e}") from None
    for key in ("robot", "topics", "feet"):
        if not isinstance(m.get(key), dict):
            raise MappingError(path, key, "missing table")
    if "model" not in m["robot"]:
        raise MappingError(path, "robot.model", "missing (URDF or MJCF path)")
    if "joint_states" not in m["topics"]:
        raise MappingError(path, "topics.joint_states", "missing")
    if ("odometry" in m["topics"]) == ("tf" in m["topics"]):
        raise MappingError(path, "topics", "give exactly one of 'odometry' or 'tf'")
    return m


def _stamp(msg: Any, log_time: int) -> int:
    h = getattr(msg, "header", None)
    if h is not None and (h.stamp.sec or h.stamp.nanosec):
        return int(h.stamp.sec) * 1_000_000_000 + int(h.stamp.nanosec)
    return int(log_time)


def _read_bag(
    bag: Path, mapping_path: Path, wanted: Mapping[str, tuple[str, str]]
) -> dict[str, list[tuple[int, Any]]]:
    """Decoded messages of the mapped topics; checks that they exist and have the right type."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list[tuple[int, Any]]] = {t: [] for t, _ in wanted.values()}
    try:
        with open(bag, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            if summary is None:
                raise MappingError(bag, "*", "bag has no summary (re-index it with `mcap recover`)")
            types = {
                c.topic: summary.schemas[c.schema_id].name
                for c in summary.channels.values()
                if c.schema_id in summary.schemas
            }
            for field, (topic, want) in wanted.items():
                if topic not in types:
                    raise MappingError(
                        mapping_path, field, f"topic {topic!r} is not in {bag.name}", sorted(types)
                    )
                if types[topic] != want:
                    raise MappingError(
                        mapping_path,
                        field,
                        f"topic {topic!r} has type {types[topic]}, expected {want}",
                    )
            for _s, ch, m, msg in reader.iter_decoded_messages(topics=list(out)):
                out[ch.topic].append((_stamp(msg, m.log_time), msg))
    except (McapError, OSError, EOFError, ValueError) as e:
        if isinstance(e, MappingError):
            raise
        raise MappingError(bag, "*", f"cannot read ROS 2 bag: {e}") from None
    return out


def _interp(t_src: np.ndarray, x: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(t, t_src, x[:, i]) for i in range(x.shape[1])], axis=1)


def import_ros2_bag(bag: str | Path, mapping: str | Path, out: str | Path) -> Path:
    """Convert a ROS 2 bag into an ecmp_viz log.

    Args:
        bag: the ``.mcap`` ROS 2 bag.
        mapping: the TOML mapping file (see the module docstring).
        out: output ``.mcap``.

    Raises:
        MappingError: unknown topics, joints or frames (listing the valid ones),
            or a malformed mapping.
    """
    import warnings

    bag, mapping_path = Path(bag), Path(mapping)
    m = load_mapping(mapping_path)
    model = Path(m["robot"]["model"])
    if not model.is_absolute():
        model = mapping_path.parent / model
    robot = RobotModel(model, source=mapping_path)
    topics = m["topics"]
    wanted: dict[str, tuple[str, str]] = {
        "topics.joint_states": (topics["joint_states"], JOINT_STATE)
    }
    if "odometry" in topics:
        wanted["topics.odometry"] = (topics["odometry"], ODOMETRY)
    else:
        wanted["topics.tf"] = (topics["tf"], TF)
    for name, spec in m["feet"].items():
        if "wrench_topic" in spec:
            wanted[f"feet.{name}.wrench_topic"] = (spec["wrench_topic"], WRENCH)
    msgs = _read_bag(bag, mapping_path, wanted)
    js = msgs[topics["joint_states"]]
    if not js:
        raise MappingError(mapping_path, "topics.joint_states", "topic has no messages")
    names = list(js[0][1].name)
    order = robot.joint_order(names, "topics.joint_states (JointState.name)")
    t = np.array([s for s, _ in js], dtype=np.int64)
    keep = np.concatenate([[True], np.diff(t) > 0])
    if not keep.all():
        warnings.warn(
            f"{bag}: {int((~keep).sum())} joint states with repeated stamps dropped",
            ImporterWarning,
            stacklevel=2,
        )
    js = [x for x, k in zip(js, keep) if k]
    t = t[keep]
    qj = np.array([np.asarray(x.position, dtype=float) for _, x in js])[:, order]
    dqj = None
    if all(len(x.velocity) == len(names) for _, x in js):
        dqj = np.array([np.asarray(x.velocity, dtype=float) for _, x in js])[:, order]
    # floating base
    if "odometry" in topics:
        od = msgs[topics["odometry"]]
        if not od:
            raise MappingError(mapping_path, "topics.odometry", "topic has no messages")
        tb = np.array([s for s, _ in od], dtype=float)
        P = np.array(
            [
                [o.pose.pose.position.x, o.pose.pose.position.y, o.pose.pose.position.z]
                for _, o in od
            ]
        )
        Q = np.array(
            [
                [
                    o.pose.pose.orientation.w,
                    o.pose.pose.orientation.x,
                    o.pose.pose.orientation.y,
                    o.pose.pose.orientation.z,
                ]
                for _, o in od
            ]
        )
        # Odometry twist is expressed in child_frame_id (the base): rotate to world
        V: np.ndarray | None = np.array(
            [
                base_rotation(q)
                @ [o.twist.twist.linear.x, o.twist.twist.linear.y, o.twist.twist.linear.z]
                for q, (_, o) in zip(Q, od)
            ]
        )
        W: np.ndarray | None = np.array(
            [
                base_rotation(q)
                @ [o.twist.twist.angular.x, o.twist.twist.angular.y, o.twist.twist.angular.z]
                for q, (_, o) in zip(Q, od)
            ]
        )
    else:
        tfc = m.get("tf", {})
        parent, child = tfc.get("parent"), tfc.get("child")
        if not parent or not child:
            raise MappingError(mapping_path, "tf", "needs 'parent' and 'child' frame names")
        rows, seen = [], set()
        for s, msg in msgs[topics["tf"]]:
            for tr in msg.transforms:
                seen.add(f"{tr.header.frame_id}->{tr.child_frame_id}")
                if tr.header.frame_id == parent and tr.child_frame_id == child:
                    ts = _stamp(tr, s)
                    a, r = tr.transform.translation, tr.transform.rotation
                    rows.append((ts, a.x, a.y, a.z, r.w, r.x, r.y, r.z))
        if not rows:
            raise MappingError(
                mapping_path, "tf", f"no transform {parent}->{child} in the bag", sorted(seen)
            )
        arr = np.array(sorted(rows))
        tb, P, Q = arr[:, 0], arr[:, 1:4], arr[:, 4:8]
        V = W = None
    Qs = Q.copy()
    Qs[1:][np.sum(Qs[1:] * Qs[:-1], axis=1) < 0] *= -1
    p_base = _interp(tb, P, t.astype(float))
    q_base = _interp(tb, Qs, t.astype(float))
    q_base /= np.linalg.norm(q_base, axis=1, keepdims=True)
    v_world = None if V is None else _interp(tb, V, t.astype(float))
    w_world = None if W is None else _interp(tb, W, t.astype(float))
    feet = make_feet(robot, m["feet"], mapping_path)
    wrenches: dict[str, np.ndarray] = {}
    frames: dict[str, int] = {}
    for name, spec in m["feet"].items():
        if "wrench_topic" not in spec:
            continue
        wm = msgs[spec["wrench_topic"]]
        if not wm:
            raise MappingError(mapping_path, f"feet.{name}.wrench_topic", "topic has no messages")
        frame = spec.get("wrench_frame", wm[0][1].header.frame_id)
        frames[name] = robot.frame_id(frame, f"feet.{name}.wrench_frame (header.frame_id)")
        tw = np.array([s for s, _ in wm], dtype=float)
        X = np.array(
            [
                [
                    x.wrench.force.x,
                    x.wrench.force.y,
                    x.wrench.force.z,
                    x.wrench.torque.x,
                    x.wrench.torque.y,
                    x.wrench.torque.z,
                ]
                for _, x in wm
            ]
        )
        wrenches[name] = _interp(tw, X, t.astype(float))
    opts = m.get("options", {})
    return write_imported_log(
        out,
        robot,
        feet,
        t,
        p_base,
        q_base,
        qj,
        v_base_world=v_world,
        w_base_world=w_world,
        dqj=dqj,
        wrenches=wrenches,
        wrench_frames=frames,
        delta_z_m=opts.get("delta_z_m"),
        force_threshold_N=opts.get("force_threshold_N"),
        source="ros2bag",
        tags={"bag": bag.name, **{k: v for k, v in m.get("tags", {}).items()}},
    )
