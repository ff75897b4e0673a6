"""Import an RL rollout (MuJoCo-style qpos/qvel per step) of any humanoid.

Input: a ``.npz`` (read with ``allow_pickle=False``) or an MCAP file, plus the
robot model (URDF or MJCF) the rollout was made with. Arrays, T steps:

* ``qpos`` (T, 7 + n): base position, base quaternion **w, x, y, z**, joints;
* ``qvel`` (T, 6 + n), optional: base linear velocity (world), base angular
  velocity (**body** frame, MuJoCo's free-joint convention), joint velocities;
* ``time_s`` (T,) or scalar ``dt_s``;
* ``joint_names`` (n,), optional: MuJoCo joint order (default: model order);
* ``contact_forces`` (T, k, 3 or 6), optional, world frame, about the sole
  centre, with ``contact_names`` (k,) naming the feet;
* ``push_force_N``, ``push_point_m`` (T, 3), optional;
* 0-d string/number arrays ``policy``, ``seed``, ... become tags.

An MCAP rollout holds one JSON message per step on ``/rollout/step`` with the
same keys (per-step rows) and one on ``/rollout/info`` with the constant ones.

Contacts come from the force when given, otherwise from the sole height and
speed. The output is our log (``loaders.writer``), which everything reads.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from loaders._import_common import make_feet, write_imported_log
from loaders._robot import RobotModel, base_rotation
from loaders.errors import MappingError, RolloutError

TAG_KEYS = ("policy", "seed", "task", "env", "checkpoint")


def load_rollout_arrays(path: str | Path) -> dict[str, Any]:
    """Arrays of a rollout file (``.npz`` or ``.mcap``), without interpreting them.

    Raises:
        RolloutError: unreadable file, or object arrays (pickles are refused).
    """
    path = Path(path)
    if path.suffix.lower() == ".mcap":
        return _load_mcap(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except ValueError as e:  # object arrays need pickle: refused
        raise RolloutError(path, f"cannot read without pickle: {e}") from None
    except (OSError, zipfile.BadZipFile, EOFError) as e:
        raise RolloutError(path, f"not a readable .npz: {e}") from None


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
    except (McapError, OSError, ValueError, EOFError) as e:
        raise RolloutError(path, f"cannot read MCAP rollout: {e}") from None
    if not rows:
        raise RolloutError(path, "no /rollout/step messages")
    out: dict[str, Any] = {k: np.asarray(v) for k, v in info.items()}
    for k in rows[0]:
        try:
            out[k] = np.array([r[k] for r in rows], dtype=float)
        except (KeyError, ValueError, TypeError):
            raise RolloutError(path, f"/rollout/step: field {k!r} missing or ragged") from None
    return out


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
) -> Path:
    """Convert a rollout into an ecmp_viz log.

    Args:
        src: rollout ``.npz`` or ``.mcap``.
        model: the robot's URDF or MJCF.
        out: output ``.mcap``.
        feet: ``{contact name: {"frame": link, optional "half_length_x_m",
            "half_length_y_m", "offset_m", "mu"}}``; sizes default to the link's
            collision box.
        delta_z_m, force_threshold_N, height_threshold_m, speed_threshold_mps: see
            :func:`loaders._import_common.write_imported_log`.
        tags: extra tags for the log metadata.

    Raises:
        RolloutError: missing arrays or wrong shapes (names the array).
        MappingError: joint or frame names that the model does not have (lists valid ones).
    """
    src = Path(src)
    a = load_rollout_arrays(src)
    robot = RobotModel(model, source=src)
    if "qpos" not in a:
        raise RolloutError(src, f"missing array 'qpos' (found: {', '.join(sorted(a))})")
    qpos = np.asarray(a["qpos"], dtype=float)
    if qpos.ndim != 2 or qpos.shape[1] < 8:
        raise RolloutError(src, f"qpos must be (T, 7 + n), got {qpos.shape}")
    T, n = qpos.shape[0], qpos.shape[1] - 7
    if "time_s" in a:
        t_s = np.asarray(a["time_s"], dtype=float).reshape(-1)
    elif "dt_s" in a:
        t_s = np.arange(T) * float(a["dt_s"])
    else:
        raise RolloutError(src, "need 'time_s' (T,) or 'dt_s'")
    if t_s.shape != (T,) or (T > 1 and not np.all(np.diff(t_s) > 0)):
        raise RolloutError(src, f"time_s must be ({T},) and strictly increasing")
    names = [str(x) for x in a["joint_names"]] if "joint_names" in a else list(robot.joint_names)
    if len(names) != n:
        raise RolloutError(src, f"qpos has {n} joints, joint_names {len(names)}")
    order = robot.joint_order(names, "joint_names")
    qj = qpos[:, 7:][:, order]
    p_base, q_base = qpos[:, 0:3], qpos[:, 3:7]
    v_world = w_world = dqj = None
    if "qvel" in a:
        qvel = np.asarray(a["qvel"], dtype=float)
        if qvel.shape != (T, 6 + n):
            raise RolloutError(src, f"qvel must be ({T}, {6 + n}), got {qvel.shape}")
        v_world = qvel[:, 0:3]
        w_world = np.stack([base_rotation(q_base[k]) @ qvel[k, 3:6] for k in range(T)])
        dqj = qvel[:, 6:][:, order]
    feet_list = make_feet(robot, feet, src)
    wrenches = None
    if "contact_forces" in a:
        cf = np.asarray(a["contact_forces"], dtype=float)
        cn = [str(x) for x in a.get("contact_names", [f.name for f in feet_list])]
        if cf.ndim != 3 or cf.shape[0] != T or cf.shape[1] != len(cn) or cf.shape[2] not in (3, 6):
            raise RolloutError(src, f"contact_forces must be ({T}, {len(cn)}, 3|6), got {cf.shape}")
        unknown = [c for c in cn if c not in feet]
        if unknown:
            raise MappingError(src, "contact_names", f"unknown contact(s) {unknown}", list(feet))
        wrenches = {c: cf[:, j] for j, c in enumerate(cn)}
    all_tags: dict[str, Any] = {"rollout": src.name}
    for k in TAG_KEYS:
        if k in a and np.ndim(a[k]) == 0:
            v = a[k].item()
            all_tags[k] = v if isinstance(v, (str, int, float, bool)) else str(v)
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
        push_force_N=a.get("push_force_N"),
        push_point_m=a.get("push_point_m"),
        delta_z_m=delta_z_m,
        force_threshold_N=force_threshold_N,
        height_threshold_m=height_threshold_m,
        speed_threshold_mps=speed_threshold_mps,
        source="rollout",
        tags=all_tags,
    )
