"""Import an RL rollout (MuJoCo-style qpos/qvel per step) of any humanoid.

Input: a ``.npz`` (read with ``allow_pickle=False``) or an MCAP file, plus the
robot model (URDF or MJCF) the rollout was made with. Arrays, T steps:

* ``qpos`` (T, 7 + n): base position, base quaternion **w, x, y, z**, joints;
* ``qvel`` (T, 6 + n), optional: base linear velocity (world), base angular
  velocity (**body** frame, MuJoCo's free-joint convention), joint velocities;
* ``time_s`` (T,) or scalar ``dt_s``;
* ``joint_names`` (n,), optional: MuJoCo joint order (default: model order);
* ``contact_forces`` (T, k, 3 or 6), optional, world frame, about the sole
  centre, with ``contact_names`` (k,) naming the feet (forces only: the CoP
  is the sole centre, with a warning); a foot with ``wrench_frame`` in the
  feet file has its wrench in that model frame instead (coordinates and
  reference point, e.g. a MuJoCo force/torque sensor pair at an ankle site),
  read as an F/T sensor (the links below it included, their weight removed
  unless ``options.remove_weight_below = false``), as ``import-ros2`` does;
* ``push_force_N``, ``push_point_m`` (T, 3), optional;
* 0-d string/number arrays ``policy``, ``seed``, ... become tags.

An MCAP rollout holds one JSON message per step on ``/rollout/step`` with the
same keys (per-step rows) and one on ``/rollout/info`` with the constant ones.

Contacts come from the force when given, otherwise from the sole height and
speed. The output is our log (``loaders.writer``), which everything reads.
"""

from __future__ import annotations

import json
import tokenize
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ecmp_viz.spatial import matrix_from_quat_wxyz
from loaders import _toml as T
from loaders._import_common import (
    FOOT_KEYS,
    JOINTS_SCHEMA,
    OPTIONS_SCHEMA,
    load_robot,
    make_feet,
    write_imported_log,
)
from loaders.errors import ImporterWarning, MappingError, RolloutError

TAG_KEYS = ("policy", "seed", "task", "env", "checkpoint")


#: An array of a rollout may not be larger than this (checked on its header) [bytes].
MAX_ARRAY_BYTES = 2 << 30
NPY_MAGIC = b"\x93NUMPY"


def load_rollout_arrays(path: str | Path) -> dict[str, Any]:
    """Arrays of a rollout file (``.npz`` or ``.mcap``), without interpreting them.

    ``.npz`` members are read with numpy's ``.npy`` format reader after their
    header was checked: object arrays (pickles) are refused, and so is any
    array whose header claims more than :data:`MAX_ARRAY_BYTES` or more bytes
    than the member holds (a crafted header would otherwise allocate it).

    Raises:
        RolloutError: unreadable file, a plain ``.npy``, object arrays, or a
            header that does not fit its data.
    """
    path = Path(path)
    if path.suffix.lower() == ".mcap":
        return _load_mcap(path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(6)
    except OSError as e:
        raise RolloutError(path, f"cannot read: {e.strerror or e}") from None
    if head == NPY_MAGIC:
        raise RolloutError(
            path,
            "a plain .npy array, not a rollout: save the arrays by name with "
            "np.savez(path, qpos=..., time_s=..., ...)",
        )
    try:
        with zipfile.ZipFile(path) as z:
            return {_member_name(i.filename): _read_member(path, z, i) for i in z.infolist()}
    except (OSError, zipfile.BadZipFile, EOFError, zlib.error, NotImplementedError) as e:
        raise RolloutError(path, f"not a readable .npz: {e}") from None


#: What numpy's .npy header parser (it uses ``ast.literal_eval``) and the zip
#: reader raise on a damaged member.
_HEADER_ERRORS = (
    ValueError,
    SyntaxError,
    TypeError,
    EOFError,
    OverflowError,
    MemoryError,
    tokenize.TokenError,
    zipfile.BadZipFile,
    zlib.error,
    OSError,
)


def _member_name(filename: str) -> str:
    return filename[:-4] if filename.endswith(".npy") else filename


def _read_member(path: Path, z: zipfile.ZipFile, info: zipfile.ZipInfo) -> np.ndarray:
    name = _member_name(info.filename)
    with z.open(info) as f:
        try:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
            else:
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
        except _HEADER_ERRORS as e:
            raise RolloutError(path, f"array {name!r}: not a .npy member ({e})") from None
        if dtype.hasobject:
            raise RolloutError(
                path,
                f"array {name!r} holds Python objects: cannot read without "
                "pickle (refused); save numbers and strings only",
            )
        nbytes = int(np.prod(shape, dtype=object)) * dtype.itemsize
        if nbytes > MAX_ARRAY_BYTES or nbytes > info.file_size:
            raise RolloutError(
                path,
                f"array {name!r}: header claims shape {shape} "
                f"({nbytes} bytes) but the member holds {info.file_size} bytes",
            )
    with z.open(info) as f:
        try:
            return np.lib.format.read_array(f, allow_pickle=False)
        except _HEADER_ERRORS as e:
            raise RolloutError(path, f"array {name!r}: {e}") from None


def _numeric(src: Path, a: Mapping[str, Any], key: str, ndim: int | None = None) -> np.ndarray:
    """A finite float array ``a[key]``; names the array when it is not one."""
    x = np.asarray(a[key])
    if x.dtype.kind not in "biuf":
        raise RolloutError(src, f"{key} must be numeric, got dtype {x.dtype}")
    x = x.astype(float)
    if ndim is not None and x.ndim != ndim:
        raise RolloutError(src, f"{key} must have {ndim} dimension(s), got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        k = int(np.argwhere(~np.isfinite(x))[0][0]) if x.ndim else 0
        raise RolloutError(src, f"{key} has non-finite values (first at index {k})")
    return x


def _strings(src: Path, a: Mapping[str, Any], key: str) -> list[str]:
    x = np.asarray(a[key])
    if x.ndim != 1 or x.dtype.kind not in "US":
        raise RolloutError(src, f"{key} must be a 1-D array of strings, got {x.dtype} {x.shape}")
    return [v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v) for v in x.tolist()]


def base_quaternions(src: Path, q: np.ndarray, order: str | None) -> np.ndarray:
    """Base quaternions as w, x, y, z from ``order`` (default ``"wxyz"``), checked.

    Plausibility: a humanoid's base is upright most of the time. If the given
    (or default) order tilts the base by more than 60° in most steps while the
    other order keeps it within 30° in 90 % of them, the order is wrong: an
    error when the order was not given, a warning when it was. A rollout that
    starts at a ~180° yaw which the other order reads as the identity (the
    usual sign of x,y,z,w read as w,x,y,z) gets a warning.
    """
    import warnings

    norm = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(np.abs(norm - 1.0) > 1e-2)
    if len(bad):
        raise RolloutError(
            src, f"qpos[:, 3:7] must be unit quaternions; step {bad[0]} has norm {norm[bad[0]]:.4g}"
        )
    wxyz = q if (order or "wxyz") == "wxyz" else q[:, [3, 0, 1, 2]]
    other = q[:, [3, 0, 1, 2]] if (order or "wxyz") == "wxyz" else q
    up = lambda qq: 1 - 2 * (qq[:, 1] ** 2 + qq[:, 2] ** 2)  # noqa: E731  R[2, 2]
    given_ok = float(np.mean(up(wxyz) > np.cos(np.radians(60))))
    other_ok = float(np.mean(up(other) > np.cos(np.radians(30))))
    used, alt = order or "wxyz", "xyzw" if (order or "wxyz") == "wxyz" else "wxyz"
    if given_ok < 0.5 and other_ok >= 0.9:
        msg = (
            f"base quaternions read as {used} tilt the base over 60° in "
            f"{100 * (1 - given_ok):.0f}% of steps; read as {alt} it stays upright"
        )
        if order is None:
            raise RolloutError(src, f"{msg}: pass --quat-order {alt} (options.quaternion_order)")
        warnings.warn(f"{src}: {msg}; check quaternion_order", ImporterWarning, stacklevel=3)
    elif abs(wxyz[0, 0]) < 0.1 and abs(other[0, 0]) > 0.99:
        warnings.warn(
            f"{src}: the first base pose read as {used} is a ~180° yaw, but ~identity "
            f"read as {alt}: if the rollout starts facing +x, pass --quat-order {alt}",
            ImporterWarning,
            stacklevel=3,
        )
    return wxyz


def _load_mcap(path: Path) -> dict[str, Any]:
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    rows: list[dict[str, Any]] = []
    info: dict[str, Any] = {}
    try:
        with open(path, "rb") as f:
            for _s, ch, m in make_reader(f).iter_messages(
                topics=["/rollout/step", "/rollout/info"]
            ):
                d = json.loads(m.data)
                if ch.topic == "/rollout/info":
                    info.update(d)
                else:
                    d.setdefault("time_s", m.log_time * 1e-9)
                    rows.append(d)
    except (McapError, OSError, ValueError, EOFError, RecursionError) as e:
        raise RolloutError(path, f"cannot read MCAP rollout: {type(e).__name__}: {e}") from None
    if not rows:
        raise RolloutError(path, "no /rollout/step messages")
    out: dict[str, Any] = {k: np.asarray(v) for k, v in info.items()}
    for k in rows[0]:
        try:
            out[k] = np.array([r[k] for r in rows], dtype=float)
        except (KeyError, ValueError, TypeError):
            raise RolloutError(path, f"/rollout/step: field {k!r} missing or ragged") from None
    return out


#: ``[feet.<name>]`` of a rollout: :data:`FOOT_KEYS` and ``import-ros2``'s ``wrench_frame``.
ROLLOUT_FOOT_KEYS = {**FOOT_KEYS, "wrench_frame": T.string}

FEET_FILE_SCHEMA = {
    "feet": {"*": ROLLOUT_FOOT_KEYS},
    "joints": JOINTS_SCHEMA,
    "options": {**OPTIONS_SCHEMA, "remove_weight_below": T.boolean},
    "tags": {"*": T.scalar},
}


def load_feet_file(path: str | Path) -> dict[str, Any]:
    """Read ``import-rollout --feet``: ``[feet]``, optional ``[joints]``, ``[options]``, ``[tags]``.

    A file without a ``[feet]`` table is taken as the feet table itself (the
    older form ``left_foot = {frame = ...}``). Every key and type is checked.

    Raises:
        MappingError: unreadable, unknown key (listing the valid ones), wrong type,
            or no feet.
    """
    path = Path(path)
    doc = T.read_toml(path, "--feet")
    if "feet" not in doc:
        doc = {"feet": doc}
    doc = T.check(doc, FEET_FILE_SCHEMA, path)
    if not doc["feet"]:
        raise MappingError(path, "feet", 'no feet: add [feet] left_foot = {frame = "..."}')
    return doc


def import_rollout(
    src: str | Path,
    model: str | Path,
    out: str | Path,
    *,
    feet: Mapping[str, Mapping[str, Any]],
    delta_z_m: float | None = None,
    force_threshold_N: float | None = None,
    height_threshold_m: float = 0.01,
    speed_threshold_mps: float = 0.1,
    tags: Mapping[str, Any] | None = None,
    rename: Mapping[str, str] | None = None,
    quaternion_order: str | None = None,
    force_scale: float = 1.0,
    remove_weight_below: bool = True,
) -> Path:
    """Convert a rollout into an ecmp_viz log.

    Args:
        src: rollout ``.npz`` or ``.mcap``.
        model: the robot's URDF or MJCF (an MJCF that pinocchio cannot represent
            is computed by MuJoCo, :func:`loaders._import_common.load_robot`).
        out: output ``.mcap``.
        feet: ``{contact name: {"frame": link, optional "half_length_x_m",
            "half_length_y_m", "offset_m", "mu"}}``; sizes default to the model's
            sole geometry. ``"wrench_frame"``: that foot's ``contact_forces`` are
            in this model frame (link/body, joint or site): coordinates and
            reference point, as an F/T sensor there reads them; they are moved
            to the sole centre (:func:`loaders._import_common.write_imported_log`).
        remove_weight_below: remove the weight of the links below each
            ``wrench_frame`` (:func:`loaders._import_common.remove_gravity_below`).
        delta_z_m, force_threshold_N, height_threshold_m, speed_threshold_mps, force_scale:
            see :func:`loaders._import_common.write_imported_log`.
        tags: extra tags for the log metadata.
        rename: log joint name -> model joint name.
        quaternion_order: ``"wxyz"`` or ``"xyzw"`` for ``qpos[:, 3:7]``; None means
            ``"wxyz"`` with a plausibility check (:func:`base_quaternions`).

    Raises:
        RolloutError: missing arrays, wrong shapes or types (names the array).
        MappingError: joint or frame names that the model does not have (lists the closest).
    """
    src = Path(src)
    a = load_rollout_arrays(src)
    robot = load_robot(model, source=src)
    if "qpos" not in a:
        raise RolloutError(src, f"missing array 'qpos' (found: {', '.join(sorted(a))})")
    qpos = _numeric(src, a, "qpos")
    if qpos.ndim != 2 or qpos.shape[1] < 8 or qpos.shape[0] < 1:
        raise RolloutError(src, f"qpos must be (T, 7 + n), got {qpos.shape}")
    T_, n = qpos.shape[0], qpos.shape[1] - 7
    if "time_s" in a:
        t_s = _numeric(src, a, "time_s").reshape(-1)
    elif "dt_s" in a:
        dt = _numeric(src, a, "dt_s")
        if dt.size != 1 or not float(dt.reshape(-1)[0]) > 0:
            raise RolloutError(src, f"dt_s must be one positive number, got shape {dt.shape}")
        t_s = np.arange(T_) * float(dt.reshape(-1)[0])
    else:
        raise RolloutError(src, "need 'time_s' (T,) or 'dt_s'")
    if t_s.shape != (T_,) or (T_ > 1 and not np.all(np.diff(t_s) > 0)):
        raise RolloutError(src, f"time_s must be ({T_},) and strictly increasing")
    if np.any(np.abs(t_s) > 1e9):
        raise RolloutError(src, "time_s beyond 1e9 s: give seconds from the start")
    names = _strings(src, a, "joint_names") if "joint_names" in a else list(robot.joint_names)
    if len(names) != n:
        raise RolloutError(src, f"qpos has {n} joints, joint_names {len(names)}")
    order = robot.joint_order(names, "joint_names", rename)
    qj = qpos[:, 7:][:, order]
    p_base = qpos[:, 0:3]
    q_base = base_quaternions(src, qpos[:, 3:7], quaternion_order)
    v_world = w_world = dqj = None
    if "qvel" in a:
        qvel = _numeric(src, a, "qvel")
        if qvel.shape != (T_, 6 + n):
            raise RolloutError(src, f"qvel must be ({T_}, {6 + n}), got {qvel.shape}")
        v_world = qvel[:, 0:3]
        w_world = np.stack([matrix_from_quat_wxyz(q_base[k]) @ qvel[k, 3:6] for k in range(T_)])
        dqj = qvel[:, 6:][:, order]
    feet_list = make_feet(robot, feet, src, schema=ROLLOUT_FOOT_KEYS)
    frames = {
        name: robot.frame_id(spec["wrench_frame"], f"feet.{name}.wrench_frame")
        for name, spec in feet.items()
        if "wrench_frame" in spec
    }
    wrenches = None
    if "contact_forces" in a:
        cf = _numeric(src, a, "contact_forces")
        cn = (
            _strings(src, a, "contact_names")
            if "contact_names" in a
            else [f.name for f in feet_list]
        )
        if cf.ndim != 3 or cf.shape[0] != T_ or cf.shape[1] != len(cn) or cf.shape[2] not in (3, 6):
            raise RolloutError(
                src, f"contact_forces must be ({T_}, {len(cn)}, 3|6), got {cf.shape}"
            )
        unknown = [c for c in cn if c not in feet]
        if unknown:
            raise MappingError(src, "contact_names", f"unknown contact(s) {unknown}", list(feet))
        wrenches = {c: cf[:, j] for j, c in enumerate(cn)}
        if cf.shape[2] == 3 and any(c in frames for c in cn):
            raise MappingError(
                src,
                f"feet.{next(c for c in cn if c in frames)}.wrench_frame",
                "contact_forces are forces only (T, k, 3): a force in a sensor frame "
                "without its torque does not give the CoP; give (T, k, 6) or drop wrench_frame",
            )
        if cf.shape[2] == 3:
            import warnings

            warnings.warn(
                f"{src}: contact_forces are forces only (T, k, 3): each foot's CoP is "
                "taken at its sole centre, so a foot tipping over an edge cannot be seen "
                "in them; give (T, k, 6) wrenches about the sole centre, or leave the "
                "forces out to detect tilting from the sole motion",
                ImporterWarning,
                stacklevel=2,
            )
    push = {}
    for k in ("push_force_N", "push_point_m"):
        if k in a:
            push[k] = _numeric(src, a, k)
            if push[k].shape != (T_, 3):
                raise RolloutError(src, f"{k} must be ({T_}, 3), got {push[k].shape}")
    all_tags: dict[str, Any] = {"rollout": src.name}
    for k in TAG_KEYS:
        if k in a and np.ndim(a[k]) == 0:
            v = a[k].item()
            all_tags[k] = v if isinstance(v, (str, int, float, bool)) else str(v)
            if isinstance(v, float) and not np.isfinite(v):
                all_tags[k] = str(v)
    all_tags.update(tags or {})
    return write_imported_log(
        out,
        robot,
        feet_list,
        np.round(t_s * 1e9).astype(np.int64),
        p_base,
        q_base,
        qj,
        v_base_world=v_world,
        w_base_world=w_world,
        dqj=dqj,
        wrenches=wrenches,
        wrench_frames=frames,
        remove_weight_below=set(frames) if remove_weight_below else set(),
        push_force_N=push.get("push_force_N"),
        push_point_m=push.get("push_point_m"),
        delta_z_m=delta_z_m,
        force_threshold_N=force_threshold_N,
        force_scale=force_scale,
        height_threshold_m=height_threshold_m,
        speed_threshold_mps=speed_threshold_mps,
        source="rollout",
        tags=all_tags,
        source_path=src,
    )
