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
    [joints.rename]                 # optional: log joint name -> model joint name
    torso_1 = "torso_1_joint"
    [options]                       # optional
    delta_z_m = 0.95
    force_scale = -1.0              # e.g. FT sensors of the opposite sign convention
    remove_weight_below = false     # the F/T driver already removes the foot's weight
    [tags]
    robot_serial = "sim-0"

Every key and type is checked (``loaders/SCHEMA.md``, "Importer inputs"); the
bag may be in any rosbag2 layout (``loaders/_bag.py``).

The timeline is the joint-state stamps (header stamps, each topic sorted by
them); base pose, velocity and wrenches are interpolated there (linearly;
quaternions normalised). Joint states the base topic does not cover are
dropped, ticks a wrench topic does not cover have no wrench (both with a
warning); a topic covers its first to last stamp, less its gaps (stamps more
than :data:`GAP_PERIODS` median periods apart: never interpolated across); a
topic on another clock is an error. A wrench in a sensor frame has the weight
of the links below that frame removed (``remove_weight_below``, default on):
the contact wrench, not the ankle's (``loaders/SCHEMA.md``, "Wrench frames").
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ecmp_viz.spatial import matrix_from_quat_wxyz
from loaders import _toml as T
from loaders._bag import read_bag
from loaders._import_common import (
    FOOT_KEYS,
    JOINTS_SCHEMA,
    OPTIONS_SCHEMA,
    load_robot,
    make_feet,
    write_imported_log,
)
from loaders.errors import ImporterWarning, MappingError

JOINT_STATE = "sensor_msgs/msg/JointState"
WRENCH = "geometry_msgs/msg/WrenchStamped"
ODOMETRY = "nav_msgs/msg/Odometry"
TF = "tf2_msgs/msg/TFMessage"


FOOT_SCHEMA = {**FOOT_KEYS, "wrench_topic": T.string, "wrench_frame": T.string}
MAPPING_SCHEMA = {
    "robot": {"model": T.string},
    "topics": {"joint_states": T.string, "odometry": T.string, "tf": T.string},
    "tf": {"parent": T.string, "child": T.string},
    "feet": {"*": FOOT_SCHEMA},
    "joints": JOINTS_SCHEMA,
    "options": {**OPTIONS_SCHEMA, "remove_weight_below": T.boolean},
    "tags": {"*": T.scalar},
}


def load_mapping(path: str | Path) -> dict[str, Any]:
    """Read a mapping file and check every key and type (``loaders._toml``).

    Raises:
        MappingError: unreadable TOML, an unknown key (listing the valid ones),
            a wrong type, or a missing section/key.
    """
    path = Path(path)
    m = T.check(T.read_toml(path, "--mapping"), MAPPING_SCHEMA, path)
    for key in ("robot", "topics", "feet"):
        if key not in m:
            raise MappingError(path, key, "missing table")
    if not m["feet"]:
        raise MappingError(path, "feet", 'no feet: add [feet.left_foot] frame = "..." etc.')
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
    """Decoded messages of the mapped topics (any rosbag2 layout, ``loaders._bag``).

    Checks that the topics exist with the right type; the reader's warnings
    (cut bag, missing metadata.yaml) become :class:`ImporterWarning`.
    """
    import warnings

    topics = {t for t, _ in wanted.values()}
    contents = read_bag(bag, topics)
    for w in contents.warnings:
        warnings.warn(w, ImporterWarning, stacklevel=3)
    types = contents.types
    for field, (topic, want) in wanted.items():
        if topic not in types:
            raise MappingError(
                mapping_path, field, f"topic {topic!r} is not in {bag.name}", sorted(types)
            )
        if types[topic] != want:
            raise MappingError(
                mapping_path, field, f"topic {topic!r} has type {types[topic]}, expected {want}"
            )
    # Header stamps need not follow the log (receive) order: a 1 kHz driver's stamps
    # jitter by more than half a period. np.interp wants increasing instants: sort.
    return {
        t: sorted(
            ((_stamp(msg, lt), msg) for lt, msg in contents.messages.get(t, [])),
            key=lambda sm: sm[0],
        )
        for t in topics
    }


def _joint_rows(
    bag: Path, js: list[tuple[int, Any]], names: list[str], attr: str
) -> np.ndarray | None:
    """(T, n) ``position`` or ``velocity`` of JointState messages; checks every length."""
    rows = []
    for k, (t, x) in enumerate(js):
        if list(x.name) != names:
            raise MappingError(
                bag,
                "topics.joint_states",
                f"message {k} (t={t} ns) names other joints than "
                "the first; record one JointState topic with every joint",
            )
        v = np.asarray(getattr(x, attr), dtype=float).reshape(-1)
        if len(v) != len(names):
            if attr == "velocity":
                return None
            raise MappingError(
                bag,
                "topics.joint_states",
                f"message {k} (t={t} ns): {len(v)} positions for {len(names)} names",
            )
        rows.append(v)
    out = np.array(rows)
    if not np.all(np.isfinite(out)):
        raise MappingError(bag, "topics.joint_states", f"non-finite {attr} values")
    return out


def _interp(t_src: np.ndarray, x: np.ndarray, t: np.ndarray) -> np.ndarray:
    t_src = np.asarray(t_src, dtype=float)
    return np.stack([np.interp(t, t_src, x[:, i]) for i in range(x.shape[1])], axis=1)


#: A gap: consecutive stamps of a topic more than this many median periods apart. Ticks
#: inside it get no interpolated value. 5: jittered stamps (±1 period at most, sorted:
#: ≤ 3 periods apart) and one or two lost messages (2-3 periods) stay under it; a
#: stalled driver (a 50 ms stall is 50 periods at 1 kHz) does not.
GAP_PERIODS = 5.0
#: Gap intervals a warning lists (then "…").
GAPS_SHOWN = 3


def _unique_stamps(
    bag: Path, field: str, ts: np.ndarray, *rows: np.ndarray
) -> tuple[np.ndarray, ...]:
    """Drop messages whose stamp repeats the previous one (sorted stamps), with a warning.

    Interpolation needs increasing instants; of two messages with one stamp the first
    (in receive order) is kept, as for joint states.
    """
    import warnings

    keep = np.concatenate([[True], np.diff(ts) > 0])
    if keep.all():
        return (ts, *rows)
    warnings.warn(
        f"{bag}: {field}: {int((~keep).sum())} messages with repeated stamps dropped",
        ImporterWarning,
        stacklevel=3,
    )
    return (ts[keep], *(r[keep] for r in rows))


def _covered(
    bag: Path, t: np.ndarray, ts: np.ndarray, field: str
) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int]]]:
    """Which joint-state stamps ``t`` [ns] a stream with (increasing) stamps ``ts`` covers.

    A stream covers its first to last stamp, widened by 1.5 of its median period (a
    single message covers everything: it is held). Outside, interpolation would
    hold an end value: stale, or, on another clock, one sample for every tick.
    Inside, a gap (consecutive stamps more than :data:`GAP_PERIODS` median periods
    apart: a stalled driver) covers nothing strictly between its two stamps:
    interpolating across it would make data up.

    Returns:
        (inside the span, strictly inside a gap, the gaps as (start, end) stamps [ns]).

    Raises:
        MappingError: fewer than 2 joint states inside (the stream and the joint
            states do not overlap: another clock, sim time vs wall time, a sensor's own).
    """
    if len(ts) < 2:
        return np.ones(len(t), dtype=bool), np.zeros(len(t), dtype=bool), []
    period = float(np.median(np.diff(ts)))
    tol = 1.5 * period
    inside = (t >= ts[0] - tol) & (t <= ts[-1] + tol)
    if inside.sum() < 2:
        raise MappingError(
            bag,
            field,
            f"its stamps span {ts[0] * 1e-9:.3f}-{ts[-1] * 1e-9:.3f} s and the joint "
            f"states' {t[0] * 1e-9:.3f}-{t[-1] * 1e-9:.3f} s: they do not overlap "
            "(stamped on another clock? sim time vs wall time, a sensor's own clock)",
        )
    k = np.flatnonzero(np.diff(ts) > GAP_PERIODS * period)
    gaps = [(int(ts[i]), int(ts[i + 1])) for i in k]
    # the stamp at or before each tick: a tick strictly inside gap i has ts[i] < t < ts[i+1]
    j = np.searchsorted(ts, t, side="right") - 1
    in_gap = np.zeros(len(t), dtype=bool)
    if len(k):
        ok = (j >= 0) & (j < len(ts) - 1)
        is_gap = np.zeros(len(ts), dtype=bool)
        is_gap[k] = True
        in_gap[ok] = is_gap[j[ok]] & (t[ok] > ts[j[ok]])
    return inside, in_gap, gaps


def _gap_note(t: np.ndarray, inside: np.ndarray) -> str:
    k = np.flatnonzero(inside)
    return (
        f"{int(k[0])} joint states at the start and {len(t) - 1 - int(k[-1])} at the end "
        f"(recorded 0-{(t[-1] - t[0]) * 1e-9:.3f} s; covered "
        f"{(t[k[0]] - t[0]) * 1e-9:.3f}-{(t[k[-1]] - t[0]) * 1e-9:.3f} s)"
    )


def _mid_gap_note(
    field: str, ts: np.ndarray, gaps: list[tuple[int, int]], n_ticks: int, t_ref: int
) -> str:
    """``field: N gap(s) longer than ...: a-b s, ...`` (times from the first joint state)."""
    period_ms = float(np.median(np.diff(ts))) * 1e-6
    shown = ", ".join(
        f"{(a - t_ref) * 1e-9:.3f}-{(b - t_ref) * 1e-9:.3f} s" for a, b in gaps[:GAPS_SHOWN]
    ) + (", …" if len(gaps) > GAPS_SHOWN else "")
    return (
        f"{field}: {len(gaps)} gap(s) longer than {GAP_PERIODS:g} median periods "
        f"({GAP_PERIODS * period_ms:.3g} ms) at {shown} (from the first joint state), "
        f"{n_ticks} joint states inside"
    )


def import_ros2_bag(bag: str | Path, mapping: str | Path, out: str | Path) -> Path:
    """Convert a ROS 2 bag into an ecmp_viz log.

    Args:
        bag: the ROS 2 bag: a directory (with or without ``metadata.yaml``), a
            ``.mcap``, ``.db3``, ``.mcap.zstd`` or ``.db3.zstd`` file.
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
    robot = load_robot(model, source=mapping_path)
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
    names = [str(n) for n in js[0][1].name]
    rename = m.get("joints", {}).get("rename")
    order = robot.joint_order(names, "topics.joint_states (JointState.name)", rename)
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
    qj = _joint_rows(bag, js, names, "position")[:, order]  # type: ignore[index]
    vel = _joint_rows(bag, js, names, "velocity")
    dqj = None if vel is None else vel[:, order]
    # floating base
    if "odometry" in topics:
        od = msgs[topics["odometry"]]
        if not od:
            raise MappingError(mapping_path, "topics.odometry", "topic has no messages")
        tb = np.array([s for s, _ in od], dtype=np.int64)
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
                matrix_from_quat_wxyz(q)
                @ [o.twist.twist.linear.x, o.twist.twist.linear.y, o.twist.twist.linear.z]
                for q, (_, o) in zip(Q, od)
            ]
        )
        W: np.ndarray | None = np.array(
            [
                matrix_from_quat_wxyz(q)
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
        rows.sort(key=lambda r: r[0])
        tb = np.array([r[0] for r in rows], dtype=np.int64)
        arr = np.array([r[1:] for r in rows], dtype=float)
        P, Q = arr[:, 0:3], arr[:, 3:7]
        V = W = None
    base_field = "topics.odometry" if "odometry" in topics else "tf"
    if V is None or W is None:
        tb, P, Q = _unique_stamps(bag, base_field, tb, P, Q)
    else:
        tb, P, Q, V, W = _unique_stamps(bag, base_field, tb, P, Q, V, W)
    norms = np.linalg.norm(Q, axis=1)
    bad = np.flatnonzero(~np.isfinite(P).all(axis=1) | ~(np.abs(norms - 1.0) < 1e-2))
    if len(bad):
        raise MappingError(
            bag,
            base_field,
            f"base pose {bad[0]} is not finite or its quaternion is not unit "
            f"(norm {norms[bad[0]]:.4g})",
        )
    Qs = Q / norms[:, None]
    Qs[1:][np.sum(Qs[1:] * Qs[:-1], axis=1) < 0] *= -1
    feet = make_feet(robot, m["feet"], mapping_path, schema=FOOT_SCHEMA)
    raw_wrenches: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    frames: dict[str, int] = {}
    remove_weight: set[str] = set()
    for name, spec in m["feet"].items():
        if "wrench_topic" not in spec:
            continue
        wm = msgs[spec["wrench_topic"]]
        if not wm:
            raise MappingError(mapping_path, f"feet.{name}.wrench_topic", "topic has no messages")
        frame = spec.get("wrench_frame", wm[0][1].header.frame_id)
        frames[name] = robot.frame_id(frame, f"feet.{name}.wrench_frame (header.frame_id)")
        tw = np.array([s for s, _ in wm], dtype=np.int64)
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
        if not np.all(np.isfinite(X)):
            k = int(np.flatnonzero(~np.isfinite(X).all(axis=1))[0])
            raise MappingError(bag, f"feet.{name}.wrench_topic", f"message {k} is not finite")
        tw, X = _unique_stamps(bag, f"feet.{name}.wrench_topic", tw, X)
        raw_wrenches[name] = (tw, X)
        if m.get("options", {}).get("remove_weight_below", True):
            remove_weight.add(name)  # the sensor carries the links below its frame
    # Every stream is resampled at the joint-state stamps. Joint states the base does
    # not cover (or that fall in one of its gaps) are dropped; where a wrench topic has
    # no data, that foot has no wrench (NaN: its contact is then detected from
    # kinematics, as without F/T).
    t_ref = int(t[0])
    inside, in_gap, gaps = _covered(bag, t, tb, base_field)
    if not inside.all():
        warnings.warn(
            f"{bag}: {_gap_note(t, inside)} dropped: not covered by {base_field}",
            ImporterWarning,
            stacklevel=2,
        )
    if gaps:
        warnings.warn(
            f"{bag}: {_mid_gap_note(base_field, tb, gaps, int((in_gap & inside).sum()), t_ref)}"
            ": those are dropped",
            ImporterWarning,
            stacklevel=2,
        )
    keep = inside & ~in_gap
    if keep.sum() < 2:
        raise MappingError(
            bag, base_field, "fewer than 2 joint states outside its gaps: nothing to import"
        )
    t, qj = t[keep], qj[keep]
    dqj = None if dqj is None else dqj[keep]
    t0 = int(t[0])
    ts = (t - t0).astype(float)  # relative [ns]: float64 of epoch ns rounds to ~0.3 µs
    p_base = _interp(tb - t0, P, ts)
    q_base = _interp(tb - t0, Qs, ts)
    q_base /= np.linalg.norm(q_base, axis=1, keepdims=True)
    v_world = None if V is None else _interp(tb - t0, V, ts)
    w_world = None if W is None else _interp(tb - t0, W, ts)
    wrenches: dict[str, np.ndarray] = {}
    for n, (tw, X) in raw_wrenches.items():
        field = f"feet.{n}.wrench_topic"
        wrenches[n] = _interp(tw - t0, X, ts)
        inside, in_gap, gaps = _covered(bag, t, tw, field)
        wrenches[n][~inside | in_gap] = np.nan
        if not inside.all():
            warnings.warn(
                f"{bag}: {field}: no wrench for {_gap_note(t, inside)}: "
                "that contact is detected from kinematics there",
                ImporterWarning,
                stacklevel=2,
            )
        if gaps:
            warnings.warn(
                f"{bag}: {_mid_gap_note(field, tw, gaps, int((in_gap & inside).sum()), t_ref)}"
                ": no wrench there (that contact is detected from kinematics)",
                ImporterWarning,
                stacklevel=2,
            )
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
        remove_weight_below=remove_weight,
        delta_z_m=opts.get("delta_z_m"),
        force_threshold_N=opts.get("force_threshold_N"),
        force_scale=opts.get("force_scale", 1.0),
        source="ros2bag",
        source_path=bag,
        tags={"bag": bag.name, **{k: v for k, v in m.get("tags", {}).items()}},
    )
