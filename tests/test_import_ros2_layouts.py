"""ROS 2 bags as recorded, written by an independent writer (the ``rosbags`` library).

Each rosbag2 layout — an MCAP bag directory, zstd chunks, whole-file zstd,
sqlite3 (directory and bare ``.db3``), a split bag, and interrupted
recordings (no ``metadata.yaml``, a cut file) — must import into the same log
of a standing Talos whose base slides along +x at 1 m/s.
"""

from __future__ import annotations

import json
import shutil
import sysconfig
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402
from ruamel.yaml import YAML  # noqa: E402
from urdf_inertia import subtree_mass_com  # noqa: E402

from loaders.errors import ImporterWarning, LogFormatError, MappingError  # noqa: E402
from loaders.reader import LogReader  # noqa: E402
from loaders.ros2 import import_ros2_bag  # noqa: E402

TALOS = (
    Path(sysconfig.get_paths()["purelib"])
    / "cmeel.prefix/share/example-robot-data/robots/talos_data/robots"
    / "talos_reduced_box.urdf"
)
pytestmark = pytest.mark.skipif(not TALOS.is_file(), reason="example-robot-data not installed")
TS = get_typestore(Stores.ROS2_HUMBLE)
N = 60
T0 = 1_000_000_000
DT = 10_000_000


def _talos():
    model = pin.buildModelFromUrdf(str(TALOS), pin.JointModelFreeFlyer())
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    pin.updateFramePlacements(model, data)
    z = data.oMf[model.getFrameId("leg_left_6_link")].translation[2] - 0.11
    names = [model.names[j] for j in range(2, model.njoints)]
    return -z, names, pin.computeTotalMass(model)


Z0, NAMES, MASS = _talos()
#: The weight of the foot below each ankle F/T (URDF XML): the F/T reads each foot's
#: contact force (half the weight) less it; the importer adds it back.
FOOT_N = 9.81 * subtree_mass_com(TALOS, "leg_left_6_link")[0]


def _msgs(k, force_sign=1.0, quat_w=1.0):
    """(topic, msgtype, message) of frame k."""
    t = T0 + k * DT
    M = TS.types
    stamp = M["builtin_interfaces/msg/Time"](sec=t // 10**9, nanosec=t % 10**9)
    hdr = lambda f: M["std_msgs/msg/Header"](stamp=stamp, frame_id=f)  # noqa: E731
    V3, Q = M["geometry_msgs/msg/Vector3"], M["geometry_msgs/msg/Quaternion"]
    js = M["sensor_msgs/msg/JointState"](
        header=hdr(""),
        name=NAMES[::-1],
        position=np.full(len(NAMES), 0.0) + 1e-7 * k,  # unique bytes per message
        velocity=np.zeros(len(NAMES)),
        effort=np.zeros(0),
    )
    pose = M["geometry_msgs/msg/Pose"](
        position=M["geometry_msgs/msg/Point"](x=0.01 * k, y=0.0, z=Z0),
        orientation=Q(x=0, y=0, z=0, w=quat_w),
    )
    twist = M["geometry_msgs/msg/Twist"](linear=V3(x=1.0, y=0, z=0), angular=V3(x=0, y=0, z=0))
    od = M["nav_msgs/msg/Odometry"](
        header=hdr("odom"),
        child_frame_id="base_link",
        pose=M["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=M["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
    )
    out = [("/joint_states", js), ("/odom", od)]
    for side in ("left", "right"):
        w = M["geometry_msgs/msg/Wrench"](
            force=V3(x=0.0, y=0.0, z=force_sign * (MASS * 9.81 / 2 - FOOT_N)),
            torque=V3(x=0, y=0, z=0),
        )
        out.append(
            (
                f"/{side}_ft",
                M["geometry_msgs/msg/WrenchStamped"](header=hdr(f"leg_{side}_6_link"), wrench=w),
            )
        )
    return t, out


def write_bag(
    path, *, storage="mcap", compression=None, frames=range(N), force_sign=1.0, quat_w=1.0
):
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    w = Writer(path, version=9, storage_plugin=plugin)
    if compression:
        w.set_compression(compression, CompressionFormat.ZSTD)
    with w:
        conns = {}
        for k in frames:
            t, msgs = _msgs(k, force_sign, quat_w if k == 5 else 1.0)
            for topic, msg in msgs:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, msg.__msgtype__, typestore=TS)
                w.write(conns[topic], t, TS.serialize_cdr(msg, msg.__msgtype__))
    return path


def write_mapping(path, **extra):
    opts = "".join(f"{k} = {v}\n" for k, v in extra.items())
    path.write_text(
        f"""
[robot]
model = "{TALOS}"
[topics]
joint_states = "/joint_states"
odometry = "/odom"
[feet.left_foot]
frame = "leg_left_6_link"
wrench_topic = "/left_ft"
[feet.right_foot]
frame = "leg_right_6_link"
wrench_topic = "/right_ft"
{"[options]" if opts else ""}
{opts}
"""
    )
    return path


def check_log(out, n=N, n_odom=None):
    """The log of the standing, sliding Talos: the bag's values, frame for frame.

    ``n_odom``: odometry messages kept (a cut bag); later frames hold the last pose.
    """
    n_odom = n if n_odom is None else n_odom
    with LogReader(out) as r:
        assert len(r) == n
        np.testing.assert_array_equal(r.times_ns, T0 + DT * np.arange(n))
        for i in (0, n // 2, n - 1):
            f = r.frame(i)
            assert f.state.base_position_m[0] == pytest.approx(0.01 * min(i, n_odom - 1), abs=1e-12)
            np.testing.assert_allclose(f.state.joint_positions, 1e-7 * i, atol=1e-15)
            assert [c.active for c in f.contacts] == [True, True]
            for c in f.contacts:
                # joints at 1e-7 k rad tilt the sensor by < 1e-4 rad: < 0.1 N sideways
                np.testing.assert_allclose(c.wrench_N_Nm[:3], [0, 0, MASS * 9.81 / 2], atol=0.1)
            assert f.centroidal.com_velocity_mps[0] == pytest.approx(1.0, abs=1e-9)


def _import(bag, tmp_path, **opts):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = import_ros2_bag(
            bag, write_mapping(tmp_path / "map.toml", **opts), tmp_path / "log.mcap"
        )
    return out, [str(w.message) for w in caught if issubclass(w.category, ImporterWarning)]


@pytest.mark.parametrize(
    "storage,compression",
    [
        ("mcap", None),
        ("mcap", CompressionMode.STORAGE),  # zstd chunks
        ("mcap", CompressionMode.FILE),  # .mcap.zstd
        ("mcap", CompressionMode.MESSAGE),
        ("sqlite3", None),
        ("sqlite3", CompressionMode.FILE),  # .db3.zstd
    ],
)
def test_bag_directory_in_every_storage(tmp_path, storage, compression):
    bag = write_bag(tmp_path / "bag", storage=storage, compression=compression)
    assert (bag / "metadata.yaml").is_file()
    out, warns = _import(bag, tmp_path)
    assert warns == []
    check_log(out)


@pytest.mark.parametrize("storage,compression", [("sqlite3", None), ("mcap", CompressionMode.FILE)])
def test_bare_storage_file(tmp_path, storage, compression):
    bag = write_bag(tmp_path / "bag", storage=storage, compression=compression)
    (f,) = [p for p in bag.iterdir() if p.name != "metadata.yaml"]
    assert f.suffix in (".db3", ".zstd")
    out, warns = _import(f, tmp_path)
    assert warns == []
    check_log(out)


def test_split_bag(tmp_path):
    """Two storage files under one metadata.yaml, as `ros2 bag record --max-bag-size` leaves."""
    a = write_bag(tmp_path / "a", frames=range(0, 25))
    b = write_bag(tmp_path / "b", frames=range(25, N))
    bag = tmp_path / "bag"
    bag.mkdir()
    shutil.move(a / "a.mcap", bag / "bag_0.mcap")
    shutil.move(b / "b.mcap", bag / "bag_1.mcap")
    y = YAML(typ="safe")
    ma = y.load((a / "metadata.yaml").read_text())
    mb = y.load((b / "metadata.yaml").read_text())
    info = ma["rosbag2_bagfile_information"]
    info["relative_file_paths"] = ["bag_0.mcap", "bag_1.mcap"]
    info["files"] = [
        {**info["files"][0], "path": "bag_0.mcap"},
        {**mb["rosbag2_bagfile_information"]["files"][0], "path": "bag_1.mcap"},
    ]
    with open(bag / "metadata.yaml", "w") as fh:
        y.dump(ma, fh)
    out, warns = _import(bag, tmp_path)
    assert warns == []
    check_log(out)


def _cut_after_joint_state(bag_file, k):
    """Truncate right after the k-th JointState's CDR bytes (found in the file)."""
    raw = bag_file.read_bytes()
    _t, msgs = _msgs(k)
    cdr = bytes(TS.serialize_cdr(msgs[0][1], msgs[0][1].__msgtype__))
    at = raw.find(cdr)
    assert at > 0 and raw.find(cdr, at + 1) == -1
    bag_file.write_bytes(raw[: at + len(cdr)])
    return at + len(cdr)


@pytest.mark.parametrize("k", [7, 41])
def test_interrupted_mcap_keeps_every_complete_message(tmp_path, k):
    """Recorder killed: no metadata.yaml, the file cut inside its (only) chunk."""
    bag = write_bag(tmp_path / "bag")
    (bag / "metadata.yaml").unlink()
    _cut_after_joint_state(bag / "bag.mcap", k)
    out, warns = _import(bag, tmp_path)
    assert any("no metadata.yaml" in w for w in warns)
    assert any("bag was cut" in w for w in warns), warns
    check_log(out, n=k + 1, n_odom=k)  # joint states 0..k are complete, odometry 0..k-1
    # one byte less and the k-th joint state is incomplete: it is not invented
    bag2 = write_bag(tmp_path / "bag2")
    end = _cut_after_joint_state(bag2 / "bag2.mcap", k)
    (bag2 / "bag2.mcap").write_bytes((bag2 / "bag2.mcap").read_bytes()[: end - 1])
    with pytest.warns(ImporterWarning, match="bag was cut inside the record"):
        out2 = import_ros2_bag(bag2 / "bag2.mcap", tmp_path / "map.toml", tmp_path / "log2.mcap")
    check_log(out2, n=k)


def test_interrupted_zstd_chunk_keeps_its_readable_prefix(tmp_path):
    from mcap.reader import make_reader

    n_written = 300  # > 128 KiB of records: several zstd blocks in the chunk
    bag = write_bag(tmp_path / "bag", compression=CompressionMode.STORAGE, frames=range(n_written))
    f = bag / "bag.mcap"
    with open(f, "rb") as fh:  # where the chunk is, by the mcap package's reader
        (ci,) = make_reader(fh).get_summary().chunk_indexes
    f.write_bytes(f.read_bytes()[: ci.chunk_start_offset + int(0.8 * ci.chunk_length)])
    out, warns = _import(f, tmp_path)
    assert any("bag was cut" in w for w in warns)
    with LogReader(out) as r:
        n = len(r)
        x_last = r.frame(n - 1).state.base_position_m[0]
    assert 5 <= n < n_written
    # the cut may fall between the last joint state and its odometry message
    check_log(out, n=n, n_odom=n if x_last == pytest.approx(0.01 * (n - 1)) else n - 1)


@pytest.mark.parametrize("frac", [0.35, 0.8])
def test_cut_sqlite_bag_keeps_the_messages_before_the_cut(tmp_path, frac):
    """A .db3 copied while recording (cut): the messages on the pages before the cut."""
    n_written = 300
    bag = write_bag(tmp_path / "bag", storage="sqlite3", frames=range(n_written))
    f = bag / "bag.db3"
    f.write_bytes(f.read_bytes()[: int(frac * f.stat().st_size)])
    out, warns = _import(bag, tmp_path)
    assert any("bag was cut" in w for w in warns), warns
    with LogReader(out) as r:
        n = len(r)
        x_last = r.frame(n - 1).state.base_position_m[0]
    # messages fill the file in order: about frac of them survive (pages hold the rest)
    assert 0.5 * frac * n_written < n < min(1.0, frac + 0.15) * n_written
    check_log(out, n=n, n_odom=n if x_last == pytest.approx(0.01 * (n - 1)) else n - 1)


def test_negated_force_sensors_are_reported(tmp_path):
    bag = write_bag(tmp_path / "bag", force_sign=-1.0)
    _out, warns = _import(bag, tmp_path)
    assert any("forces look negated" in w for w in warns), warns
    # the documented fix: options.force_scale = -1
    out, warns = _import(bag, tmp_path, force_scale=-1)
    assert warns == []
    check_log(out)


def test_scaled_force_sensors_are_reported(tmp_path):
    bag = write_bag(tmp_path / "bag", force_sign=9.81)  # e.g. kgf read as N the other way
    _out, warns = _import(bag, tmp_path)
    # the feet's weight (in N) is added to readings 9.81x too large: Σf_z / mg is
    w = MASS * 9.81
    k = (9.81 * (w - 2 * FOOT_N) + 2 * FOOT_N) / w
    assert 9.4 < k < 9.6 and any(f"scaled by {k:.3g}" in x for x in warns), (k, warns)
    _out, warns = _import(bag, tmp_path, remove_weight_below="false")  # the reading itself
    k = 9.81 * (w - 2 * FOOT_N) / w
    assert any(f"scaled by {k:.3g}" in x for x in warns), (k, warns)


@pytest.mark.parametrize("w", [0.0, float("nan")])
def test_a_broken_base_quaternion_is_named(tmp_path, w):
    bag = write_bag(tmp_path / "bag", quat_w=w)
    with pytest.raises(
        MappingError, match="base pose 5 is not finite or its quaternion is not unit"
    ):
        import_ros2_bag(bag, write_mapping(tmp_path / "m.toml"), tmp_path / "o.mcap")


def test_not_a_bag_says_what_it_is(tmp_path):
    p = tmp_path / "notes"
    p.mkdir()
    (p / "readme.txt").write_text("hi")
    with pytest.raises(LogFormatError, match="not a rosbag2 bag"):
        import_ros2_bag(p, write_mapping(tmp_path / "m.toml"), tmp_path / "o.mcap")
    db = tmp_path / "broken.db3"
    db.write_bytes(b"SQLite format 3\x00" + b"\x00" * 200)
    with pytest.raises(LogFormatError, match="sqlite bag"):
        import_ros2_bag(db, tmp_path / "m.toml", tmp_path / "o.mcap")
    z = tmp_path / "x.mcap.zstd"
    z.write_bytes(b"definitely not zstd")
    with pytest.raises(LogFormatError, match="not a zstd file"):
        import_ros2_bag(z, tmp_path / "m.toml", tmp_path / "o.mcap")


def test_cli_import_of_a_bag_directory(tmp_path, capsys):
    from ecmp_viz import cli

    bag = write_bag(tmp_path / "bag", storage="sqlite3")
    rc = cli.main(
        [
            "import-ros2",
            str(bag),
            "--mapping",
            str(write_mapping(tmp_path / "m.toml")),
            "--out",
            str(tmp_path / "o.mcap"),
        ]
    )
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert json.loads(cap.out) == {"out": str(tmp_path / "o.mcap"), "warnings": []}
    check_log(tmp_path / "o.mcap")


def test_mapping_typo_is_refused_with_the_valid_keys(tmp_path, capsys):
    from ecmp_viz import cli

    bag = write_bag(tmp_path / "bag")
    m = write_mapping(tmp_path / "m.toml")
    m.write_text(m.read_text().replace('wrench_topic = "/left_ft"', 'wrench_topc = "/left_ft"'))
    with pytest.raises(MappingError) as e:
        import_ros2_bag(bag, m, tmp_path / "o.mcap")
    assert e.value.field == "feet.left_foot.wrench_topc" and "wrench_topic" in e.value.valid
    rc = cli.main(["import-ros2", str(bag), "--mapping", str(m), "--out", str(tmp_path / "o.mcap")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "did you mean 'wrench_topic'" in err
