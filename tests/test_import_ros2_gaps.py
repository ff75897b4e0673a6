"""Gaps in the middle of a ROS 2 topic are not interpolated across (``import-ros2``).

Bags written by the ``rosbags`` library (as recorded): a standing Talos, joint
states and odometry at 100 Hz, one foot's F/T (or the odometry) on fuzzed stamps
— jittered, with gaps, duplicated stamps and any receive order (hypothesis).
The reference is the rule of loaders/SCHEMA.md ("Timing"), computed here from the
stamps the test wrote: a topic covers its first to last stamp ± 1.5 median
periods, less the inside of every gap longer than ``GAP_PERIODS`` median periods;
of messages with one stamp the first received counts. Covered ticks carry the
linear interpolation of the topic's samples; uncovered ones have no wrench (F/T)
or are dropped (base).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rosbags.rosbag2 import StoragePlugin, Writer
from test_import_ros2_layouts import (  # the standing Talos, its mapping
    NAMES,
    TS,
    Z0,
    pytestmark,  # noqa: F401 - skipped without example-robot-data
    write_mapping,
)

from loaders.errors import ImporterWarning, MappingError
from loaders.reader import LogReader
from loaders.ros2 import GAP_PERIODS, _covered, import_ros2_bag

M = TS.types
N = 40  # joint states
T0 = 1_000_000_000
DT = 10_000_000  # joint states / regular topics: 100 Hz
P = 5_000_000  # the fuzzed topic's nominal period: 200 Hz


def _signal(t_ns: int, dup: int) -> float:
    """A sample's value: a 3 Hz swing (interpolating across a gap would show), plus
    10 per earlier message with the same stamp (which one is kept shows)."""
    return 400.0 + 100.0 * np.sin(2 * np.pi * 3.0 * (t_ns - T0) * 1e-9) + 10.0 * dup


def _stamp(t):
    return M["builtin_interfaces/msg/Time"](sec=t // 10**9, nanosec=t % 10**9)


def _odom(t, x):
    V3 = M["geometry_msgs/msg/Vector3"]
    pose = M["geometry_msgs/msg/Pose"](
        position=M["geometry_msgs/msg/Point"](x=x, y=0.0, z=Z0),
        orientation=M["geometry_msgs/msg/Quaternion"](x=0, y=0, z=0, w=1.0),
    )
    tw = M["geometry_msgs/msg/Twist"](linear=V3(x=0, y=0, z=0), angular=V3(x=0, y=0, z=0))
    return M["nav_msgs/msg/Odometry"](
        header=M["std_msgs/msg/Header"](stamp=_stamp(t), frame_id="odom"),
        child_frame_id="base_link",
        pose=M["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=M["geometry_msgs/msg/TwistWithCovariance"](twist=tw, covariance=np.zeros(36)),
    )


def _wrench(t, side, fz):
    V3 = M["geometry_msgs/msg/Vector3"]
    w = M["geometry_msgs/msg/Wrench"](force=V3(x=0.0, y=0.0, z=fz), torque=V3(x=0, y=0, z=0))
    return M["geometry_msgs/msg/WrenchStamped"](
        header=M["std_msgs/msg/Header"](stamp=_stamp(t), frame_id=f"leg_{side}_6_link"), wrench=w
    )


def write_bag(path: Path, fuzzed: str, stamps: list[int]) -> list[float]:
    """A bag whose ``fuzzed`` topic ("wrench": /left_ft, "base": /odom) has header
    ``stamps`` in this receive order; returns each message's value (f_z or x)."""
    dup: dict[int, int] = {}
    values = []
    for s in stamps:
        values.append(_signal(s, dup.get(s, 0)) * (1e-3 if fuzzed == "base" else 1.0))
        dup[s] = dup.get(s, 0) + 1
    out = []  # (receive time, topic, message)
    for k in range(N):
        t = T0 + k * DT
        js = M["sensor_msgs/msg/JointState"](
            header=M["std_msgs/msg/Header"](stamp=_stamp(t), frame_id=""),
            name=NAMES,
            position=np.zeros(len(NAMES)),
            velocity=np.zeros(len(NAMES)),
            effort=np.zeros(0),
        )
        out.append((t, "/joint_states", js))
        out.append((t, "/right_ft", _wrench(t, "right", 450.0)))
        if fuzzed == "base":
            out.append((t, "/left_ft", _wrench(t, "left", 450.0)))
        else:
            out.append((t, "/odom", _odom(t, 0.0)))
    for i, (s, v) in enumerate(zip(stamps, values)):
        # received in list order, whatever the stamps (a reordering transport)
        rt = T0 + i * 100_000
        msg = _odom(s, v) if fuzzed == "base" else _wrench(s, "left", v)
        out.append((rt, "/odom" if fuzzed == "base" else "/left_ft", msg))
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}
        for i in sorted(range(len(out)), key=lambda i: out[i][0]):
            rt, topic, msg = out[i]
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msg.__msgtype__, typestore=TS)
            w.write(conns[topic], int(rt) + i, TS.serialize_cdr(msg, msg.__msgtype__))
    return values


def reference(stamps: list[int], values: list[float], t: np.ndarray):
    """The SCHEMA rule from the written stamps: (covered mask, interpolated values, the
    kept stamps, the number of gaps)."""
    first: dict[int, float] = {}
    for s, v in zip(stamps, values):
        first.setdefault(s, v)
    S = np.array(sorted(first), dtype=np.int64)
    V = np.array([first[s] for s in S])
    if len(S) < 2:
        return np.ones(len(t), bool), np.full(len(t), V[0]), S, 0
    period = float(np.median(np.diff(S)))
    cov = (t >= S[0] - 1.5 * period) & (t <= S[-1] + 1.5 * period)
    n_gaps = 0
    for a, b in zip(S[:-1], S[1:]):
        if b - a > GAP_PERIODS * period:
            n_gaps += 1
            cov &= ~((t > a) & (t < b))
    return cov, np.interp((t - T0).astype(float), (S - T0).astype(float), V), S, n_gaps


@st.composite
def stamp_sequences(draw):
    """Header stamps: jittered periods, duplicates, gaps of 2-40 periods, any order."""
    n = draw(st.integers(2, 60))
    t = T0 + draw(st.integers(-10, 10)) * P
    out = []
    for _ in range(n):
        kind = draw(st.sampled_from(["tick"] * 6 + ["dup", "gap"]))
        if kind == "dup" and out:
            out.append(out[-1])
            continue
        t += P * (draw(st.integers(2, 40)) if kind == "gap" else 1)
        out.append(t + draw(st.integers(-int(0.45 * P), int(0.45 * P))))
    if draw(st.booleans()):
        out = draw(st.permutations(out))
    return out


def _import(tmp_path: Path, fuzzed: str, stamps: list[int]):
    import uuid

    d = tmp_path / uuid.uuid4().hex
    d.mkdir()
    values = write_bag(d / "bag", fuzzed, stamps)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            # the wrench as given (values: the samples'): no foot weight removed
            mp = write_mapping(d / "m.toml", remove_weight_below="false")
            out = import_ros2_bag(d / "bag", mp, d / "log.mcap")
        except MappingError as e:  # a typed refusal, for stamps that cannot be used
            assert "do not overlap" in str(e) or "outside its gaps" in str(e), e
            return values, None, []
    msgs = [str(w.message) for w in caught if issubclass(w.category, ImporterWarning)]
    with LogReader(out) as rd:
        frames = list(rd)
    return values, frames, msgs


FUZZ = settings(
    max_examples=15,  # ~1.4 s each (most of it the bag reader's type registration)
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
T_JS = T0 + DT * np.arange(N, dtype=np.int64)


@FUZZ
@given(stamps=stamp_sequences())
def test_fuzzed_wrench_stamps_never_crash_nor_interpolate_across_a_gap(tmp_path, stamps):
    values, frames, msgs = _import(tmp_path, "wrench", stamps)
    if frames is None:
        return
    cov, want, S, n_gaps = reference(stamps, values, T_JS)
    assert [fr.log_time_ns for fr in frames] == T_JS.tolist()  # the base covers all
    got = [next(c for c in fr.contacts if c.name == "left_foot").wrench_N_Nm for fr in frames]
    has = np.array([w is not None for w in got])
    np.testing.assert_array_equal(has, cov)
    fz = np.array([w[2] for w in got if w is not None])
    np.testing.assert_allclose(fz, want[cov], atol=1e-6)
    # no tick with a wrench lies between two kept stamps more than GAP_PERIODS apart
    if len(S) >= 2:
        period = float(np.median(np.diff(S)))
        j = np.searchsorted(S, T_JS[has], side="right") - 1
        mid = (j >= 0) & (j < len(S) - 1)
        spans = (S[j[mid] + 1] - S[j[mid]]).astype(float)
        at_stamp = T_JS[has][mid] == S[j[mid]]
        assert np.all((spans <= GAP_PERIODS * period) | at_stamp)
    gap_msgs = [m for m in msgs if "gap(s)" in m]
    if n_gaps:
        assert len(gap_msgs) == 1 and "feet.left_foot.wrench_topic" in gap_msgs[0]
        assert f": {n_gaps} gap(s)" in gap_msgs[0], gap_msgs
    else:
        assert gap_msgs == []


@FUZZ
@given(stamps=stamp_sequences())
def test_fuzzed_base_stamps_drop_the_ticks_in_gaps(tmp_path, stamps):
    values, frames, msgs = _import(tmp_path, "base", stamps)
    if frames is None:
        return
    cov, want, _S, n_gaps = reference(stamps, values, T_JS)
    assert [fr.log_time_ns for fr in frames] == T_JS[cov].tolist()
    x = np.array([fr.state.base_position_m[0] for fr in frames])
    np.testing.assert_allclose(x, want[cov], atol=1e-9)
    gap_msgs = [m for m in msgs if "gap(s)" in m]
    assert len(gap_msgs) == (1 if n_gaps else 0)
    if n_gaps:
        assert "topics.odometry" in gap_msgs[0] and "dropped" in gap_msgs[0]


def test_a_50ms_stall_mid_log_is_a_gap_and_jittered_1khz_stamps_are_not():
    """1 kHz stamps jittered by ±0.9 ms (sorted: up to 2.8 ms apart) and single or
    double lost messages are no gap; a 50 ms stall is one, named by its two stamps,
    and the ticks strictly inside it (2 ms joint states) are exactly those between them."""
    rng = np.random.default_rng(0)
    ts = np.sort(np.arange(20_000) * 1_000_000 + rng.integers(-900_000, 900_001, 20_000))
    ts = np.delete(ts, [500, 900, 901])  # lost messages
    t = np.arange(0, 20_000_000_000, 2_000_000)
    inside, in_gap, gaps = _covered(Path("b"), t, ts, "f")
    assert gaps == [] and not in_gap.any() and inside[1:-1].all()
    stall = (ts > 5_000_000_000) & (ts < 5_050_000_000)
    inside, in_gap, gaps = _covered(Path("b"), t, ts[~stall], "f")
    ((a, b),) = gaps
    # the stamps either side: within the jitter (and a neighbour's) of the stall's ends
    assert 4_997_000_000 <= a < 5_000_000_000 < 5_050_000_000 < b <= 5_053_000_000
    np.testing.assert_array_equal(in_gap, (t > a) & (t < b))
    assert 24 <= in_gap.sum() <= 27
