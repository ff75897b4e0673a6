"""Fuzz suite of the importers (issue #18): TOML mappings and .npz rollouts from hypothesis.

Whatever the input, ``import-rollout`` / ``import-ros2`` exit 0, or exit 2
with one stderr line; no exception escapes ``cli.main`` (a traceback), and
each run is bounded in time.
"""

from __future__ import annotations

import io
import json
import math
import time
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_import_bad_inputs import FEET_TOML, MAPPING, NAMES, TALOS, valid_arrays  # noqa: E402

from ecmp_viz import cli

pytestmark = pytest.mark.skipif(not TALOS.is_file(), reason="example-robot-data not installed")
SETTINGS = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
MAX_RUN_S = 20.0
OUTCOMES: dict[str, list[int]] = {}


def toml_value(v):
    """A tiny TOML emitter for the generated documents (inline tables)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return (
            "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        )
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"


def toml_doc(d):
    return "".join(f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in d.items())


KEYS = st.sampled_from(
    [
        "feet",
        "left_foot",
        "right_foot",
        "frame",
        "half_length_x_m",
        "half_length_y_m",
        "mu",
        "offset_m",
        "joints",
        "rename",
        "options",
        "quaternion_order",
        "delta_z_m",
        "force_scale",
        "force_threshold_N",
        "tags",
        "robot",
        "model",
        "topics",
        "joint_states",
        "odometry",
        "tf",
        "parent",
        "child",
        "wrench_topic",
        "wrench_frame",
        "leg_left_6_link",
        "x",
        "",
    ]
)
SCALARS = st.one_of(
    st.booleans(),
    st.integers(-(2**63), 2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(
        [
            "leg_left_6_link",
            "leg_right_6_link",
            "wxyz",
            "xyzw",
            "/odom",
            "/joint_states",
            str(TALOS),
            "",
            "é",
        ]
    ),
    st.text(max_size=8),
)
VALUES = st.recursive(
    SCALARS,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(KEYS, inner, max_size=4),
    max_leaves=12,
)


def _run(args, capsys, kind=None):
    t0 = time.monotonic()
    rc = cli.main([str(a) for a in args])  # an escaping exception fails the test
    dt = time.monotonic() - t0
    cap = capsys.readouterr()
    assert dt < MAX_RUN_S
    assert rc in (0, 2), cap.err
    errors = [ln for ln in cap.err.splitlines() if not ln.startswith("ecmp-viz: warning: ")]
    if rc == 2:
        assert len(errors) == 1 and errors[0].startswith("ecmp-viz: error: "), cap.err
    else:
        assert errors == [] and json.loads(cap.out)["out"]
    if kind:
        OUTCOMES.setdefault(kind, []).append(rc)
    return rc


@pytest.fixture(scope="module")
def npz(tmp_path_factory):
    p = tmp_path_factory.mktemp("fz") / "r.npz"
    np.savez(p, **valid_arrays())
    return p


@SETTINGS
@given(doc=st.dictionaries(KEYS, VALUES, max_size=5))
def test_fuzzed_feet_tables(npz, tmp_path, capsys, doc):
    f = tmp_path / "feet.toml"
    f.write_text(toml_doc(doc))
    _run(
        ["import-rollout", npz, "--model", TALOS, "--feet", f, "--out", tmp_path / "o.mcap"],
        capsys,
        "toml",
    )


@SETTINGS
@given(
    data=st.data(),
    base=st.sampled_from(
        [FEET_TOML, FEET_TOML + '[options]\nquaternion_order = "wxyz"\ndelta_z_m = 0.9\n']
    ),
)
def test_mutated_feet_files(npz, tmp_path, capsys, data, base):
    raw = bytearray(base.encode())
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(raw) - 1))
        op = data.draw(st.sampled_from(["flip", "delete", "insert"]))
        if op == "flip":
            raw[i] = data.draw(st.integers(0, 255))
        elif op == "delete":
            del raw[i]
        else:
            raw[i:i] = data.draw(
                st.sampled_from([b"[", b"]", b"=", b'"', b"\n", b"{", b"x", b"\xff"])
            )
    f = tmp_path / "feet.toml"
    f.write_bytes(bytes(raw))
    _run(
        ["import-rollout", npz, "--model", TALOS, "--feet", f, "--out", tmp_path / "o.mcap"],
        capsys,
        "mutated",
    )


@SETTINGS
@given(doc=st.dictionaries(KEYS, VALUES, max_size=5), keep=st.booleans())
def test_fuzzed_ros2_mappings(tmp_path, capsys, doc, keep):
    m = tmp_path / "map.toml"
    m.write_text((MAPPING if keep else "") + toml_doc(doc))
    _run(
        ["import-ros2", tmp_path / "no_bag.mcap", "--mapping", m, "--out", tmp_path / "o.mcap"],
        capsys,
    )


N_J = len(NAMES)


def _array(draw, shape_hint):
    kind = draw(st.sampled_from(["ok", "shape", "str", "nan", "int", "bool", "scalar", "empty"]))
    T = 20
    if kind == "ok":
        return np.zeros(shape_hint)
    if kind == "shape":
        return np.zeros(tuple(draw(st.lists(st.integers(0, 45), min_size=0, max_size=3))))
    if kind == "str":
        return np.array(["a"] * T)
    if kind == "nan":
        a = np.zeros(shape_hint)
        a.flat[draw(st.integers(0, a.size - 1))] = draw(
            st.sampled_from([np.nan, np.inf, -np.inf, 1e308])
        )
        return a
    if kind == "int":
        return np.ones(shape_hint, dtype=np.int64)
    if kind == "bool":
        return np.ones(shape_hint, dtype=bool)
    if kind == "scalar":
        return np.array(draw(st.floats(allow_nan=True, allow_infinity=True)))
    return np.zeros((0,))


@st.composite
def rollouts(draw):
    a = valid_arrays()
    shapes = {
        "qpos": (20, 7 + N_J),
        "qvel": (20, 6 + N_J),
        "time_s": (20,),
        "dt_s": (),
        "contact_forces": (20, 2, 3),
        "push_force_N": (20, 3),
        "push_point_m": (20, 3),
    }
    for k in draw(st.lists(st.sampled_from(sorted(shapes)), max_size=3, unique=True)):
        a[k] = _array(draw, shapes[k])
        if k == "qpos" and a[k].shape == shapes[k]:
            a[k][:, 3] = 1.0
    for k in draw(st.lists(st.sampled_from(["time_s", "joint_names", "qpos"]), max_size=1)):
        a.pop(k, None)
    if draw(st.booleans()):
        a["contact_names"] = np.array(
            draw(st.lists(st.sampled_from(["left_foot", "right_foot", "x"]), max_size=3))
            or ["left_foot"]
        )
    if draw(st.booleans()):
        a["joint_names"] = np.array(draw(st.permutations(NAMES))[: draw(st.integers(N_J - 2, N_J))])
    return a


@SETTINGS
@given(arrays=rollouts())
def test_fuzzed_npz_rollouts(tmp_path, capsys, arrays):
    src = tmp_path / "r.npz"
    np.savez(src, **arrays)
    f = tmp_path / "feet.toml"
    f.write_text(FEET_TOML)
    _run(
        ["import-rollout", src, "--model", TALOS, "--feet", f, "--out", tmp_path / "o.mcap"],
        capsys,
        "npz",
    )


@SETTINGS
@given(data=st.data())
def test_damaged_npz_bytes(npz, tmp_path, capsys, data):
    """Byte flips and truncation of a valid .npz (zip CRCs, .npy headers)."""
    raw = bytearray(npz.read_bytes())
    if data.draw(st.booleans()):
        raw = raw[: data.draw(st.integers(0, len(raw)))]
    for _ in range(data.draw(st.integers(0, 6))):
        if raw:
            raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
    src = tmp_path / "r.npz"
    src.write_bytes(bytes(raw))
    f = tmp_path / "feet.toml"
    f.write_text(FEET_TOML)
    _run(
        ["import-rollout", src, "--model", TALOS, "--feet", f, "--out", tmp_path / "o.mcap"], capsys
    )


@SETTINGS
@given(
    shape=st.lists(st.integers(0, 2**40), min_size=1, max_size=3),
    dtype=st.sampled_from(["<f8", "<U20", "|b1", "<c16"]),
)
def test_crafted_npy_headers(tmp_path, capsys, shape, dtype):
    """A member's header may claim any shape and dtype; only its real bytes are ever read."""
    hdr = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        hdr, {"descr": dtype, "fortran_order": False, "shape": tuple(shape)}
    )
    z = io.BytesIO()
    with zipfile.ZipFile(z, "w") as zf:
        zf.writestr("qpos.npy", hdr.getvalue() + b"\x00" * 256)
        zf.writestr("dt_s.npy", _npy(np.array(0.01)))
    src = tmp_path / "r.npz"
    src.write_bytes(z.getvalue())
    f = tmp_path / "feet.toml"
    f.write_text(FEET_TOML)
    _run(
        ["import-rollout", src, "--model", TALOS, "--feet", f, "--out", tmp_path / "o.mcap"], capsys
    )


def _npy(a):
    b = io.BytesIO()
    np.save(b, a)
    return b.getvalue()


def test_the_fuzzers_reached_both_outcomes():
    """Guard: the fuzzed inputs were not all refused (or all accepted) at the first check."""
    rcs = OUTCOMES.get("npz", [])
    assert rcs.count(0) >= 3 and rcs.count(2) >= 3, rcs
    assert OUTCOMES.get("mutated", []).count(2) >= 3


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    from rosbags.rosbag2 import CompressionMode
    from test_import_ros2_layouts import write_bag, write_mapping

    tmp = tmp_path_factory.mktemp("bags")
    out = {
        "mcap": write_bag(tmp / "m", frames=range(12)) / "m.mcap",
        "zstd_chunks": write_bag(tmp / "z", frames=range(12), compression=CompressionMode.STORAGE)
        / "z.mcap",
        "db3": write_bag(tmp / "d", storage="sqlite3", frames=range(12)) / "d.db3",
    }
    return out, write_mapping(tmp / "map.toml")


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data(), kind=st.sampled_from(["mcap", "zstd_chunks", "db3"]))
def test_damaged_bags(bags, tmp_path, capsys, data, kind):
    """Truncated and byte-flipped bags: imported (possibly with a cut warning) or refused."""
    files, mapping = bags
    raw = bytearray(files[kind].read_bytes())
    if data.draw(st.booleans()):
        raw = raw[: data.draw(st.integers(0, len(raw)))]
    for _ in range(data.draw(st.integers(0, 4))):
        if raw:
            raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
    src = tmp_path / files[kind].name
    src.write_bytes(bytes(raw))
    _run(["import-ros2", src, "--mapping", mapping, "--out", tmp_path / "o.mcap"], capsys, "bag")
