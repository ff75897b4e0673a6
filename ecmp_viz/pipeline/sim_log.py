"""Simulation record → ecmp_viz MCAP log (``loaders/SCHEMA.md``), after or during a run.

One log frame per tick (or every ``stride``-th tick):

- ``state``: base pose, base velocities (world), joints;
- ``centroidal``: CoM, CoM velocity, DCM, angular momentum about the CoM, and
  the measured τ_c = l̇_c and CoM acceleration from Newton–Euler with the
  measured end-effector wrenches and the push (see :mod:`ecmp_viz.sim.record`);
- ``contacts``: soles (surface) and the hand on the bar (point) with their
  measured wrenches (world axes, about the contact position), active when the
  measured normal force exceeds :data:`ACTIVE_FORCE_N` (the grasp: always);
  geometry and limits from the meta record: the controller's μ, the foot
  rectangle, the hand's push ≤ 35 N / pull ≤ 5 N;
- ``controller``: ξ^d, e^d, e_nom (63), e_ankle (64), e_cmd (74), e_z_cmd,
  τ_c_cmd, the four V̇, the phase, and ``law``: the τ_c and e_z the ankle QP (64)
  and the law saw before the realisation QP (``BalanceOutput.tau_c_law`` /
  ``e_z_law``; schema 1.2; absent when the balance law does not report them);
- ``disturbance``: the push force and point at ticks where it acts.

A foot's reduced CoP area (``SurfaceContact.cop_bounds``, the roller board's
±0.05 m) goes into the contact specs (``cop_bounds_m``, schema 1.1), so the
analysis sees the same constraint the controller used; the meta tags
``cop_half_x_m`` / ``cop_half_y_m`` repeat it for people reading the tags.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ecmp_viz.model.toro import FOOT_LENGTH_M, FOOT_WIDTH_M
from ecmp_viz.sim.record import END_EFFECTORS, LOG_PHASES, SOLES
from ecmp_viz.sim.world import BAR_CONTACT_POINT
from ecmp_viz.spatial import GRAVITY_MPS2, matrix_from_quat_wxyz
from loaders.schema import (
    TOPIC_CENTROIDAL,
    TOPIC_CONTACTS,
    TOPIC_CONTROLLER,
    TOPIC_STATE,
    ContactSpec,
    LogMeta,
)
from loaders.writer import BackgroundLogWriter, LogWriter

#: Measured normal force above which a sole counts as in contact [N].
ACTIVE_FORCE_N = 1.0
_HAND_NORMAL = np.array([-1.0, 0.0, 0.0])


def log_meta(record: dict, stride: int = 1) -> LogMeta:
    """The log's metadata record for a simulation record (``record["meta"]``)."""
    meta = record["meta"]
    hx, hy = float(meta["cop_half_x_m"]), float(meta["cop_half_y_m"])
    reduced = hx < FOOT_LENGTH_M / 2 - 1e-12 or hy < FOOT_WIDTH_M / 2 - 1e-12
    specs = [
        ContactSpec(
            s,
            "surface",
            s,
            FOOT_LENGTH_M / 2,
            FOOT_WIDTH_M / 2,
            meta["mu"],
            0.0,
            cop_bounds_m=(-hx, hx, -hy, hy) if reduced else None,
        )
        for s in SOLES
    ]
    if meta.get("hand_contact"):
        specs.append(
            ContactSpec(
                "right_hand", "point", "right_hand", None, None, None, 0.0, -5.0, 35.0, 35.0
            )
        )
    push = meta.get("push") or {}
    strategies = meta["strategies"]
    tags = {
        "scenario": meta["scenario"],
        "strategies": ",".join(["ankle", *(k for k in ("hip", "height", "step") if strategies[k])]),
        "balance_law": meta.get("balance_law", "recovery"),
        "cop_half_x_m": float(meta["cop_half_x_m"]),
        "cop_half_y_m": float(meta["cop_half_y_m"]),
        "roller_board": bool(meta.get("roller_board", False)),
        "stride_ticks": int(stride),
    }
    for k in ("peak_N", "direction_deg", "duration_s", "start_s", "impulse_Ns"):
        if k in push:
            tags[f"push_{k}"] = float(push[k])
    if push:
        tags["push_body"] = push["body"]
    return LogMeta(
        robot_name="toro_like",
        joint_names=tuple(meta["joint_names"]),
        mass_kg=float(meta["mass_kg"]),
        delta_z_m=float(meta["delta_z_m"]),
        gravity_mps2=GRAVITY_MPS2,
        model_format="urdf",
        model_path="toro/toro.urdf",
        gains={k: float(v) for k, v in meta["gains"].items()},
        contacts=tuple(specs),
        tags=tags,
        tick_topics=(TOPIC_STATE, TOPIC_CENTROIDAL, TOPIC_CONTACTS, TOPIC_CONTROLLER),
        rate_hz=1.0 / (meta["timestep_s"] * stride),
        source="ecmp_viz.sim",
    )


def tick_record(a: dict, k: int, mass: float, push_on_robot: bool, hand: bool) -> dict:
    """The :meth:`loaders.writer.LogWriter.write_record` mapping of tick k.

    ``a`` holds the recorder's arrays (raw fields suffice: the Newton–Euler
    quantities are computed here for this row, so the live logger can use it).
    """
    q, v = a["q"][k], a["v"][k]
    quat = a["base_quat_wxyz"][k]
    R = matrix_from_quat_wxyz(quat, normalize=False)
    com = a["com"][k]
    f_push, p_push = a["push_force"][k], a["push_point"][k]
    f_sum = np.zeros(3)
    tau_c = np.zeros(3)
    contacts = []
    for e in END_EFFECTORS if hand else SOLES:
        w = a[f"wrench_{e}"][k]
        p = a[f"{e}_pos"][k] if e != "right_hand" else a["right_hand_pos"][k]
        f_sum += w[:3]
        tau_c += np.cross(p - com, w[:3]) + w[3:]
        if e == "right_hand":
            contacts.append(
                {
                    "name": e,
                    "active": True,
                    "position_m": BAR_CONTACT_POINT,
                    "normal": _HAND_NORMAL,
                    "wrench_N_Nm": _shift(w, p, BAR_CONTACT_POINT),
                }
            )
        else:
            Rs = a[f"{e}_R"][k]
            contacts.append(
                {
                    "name": e,
                    "active": bool(w[:3] @ Rs[:, 2] > ACTIVE_FORCE_N),
                    "position_m": p,
                    "rotation": Rs,
                    "wrench_N_Nm": w,
                }
            )
    pushing = bool(np.any(f_push))
    if push_on_robot and pushing:
        f_sum += f_push
        tau_c += np.cross(p_push - com, f_push)
    acc = f_sum / mass + np.array([0.0, 0.0, -GRAVITY_MPS2])
    vd = a["vdot"][k]
    e_cmd = a["e_cmd"][k]
    controller: dict[str, Any] = {
        "dcm_desired_m": a["dcm_desired"][k],
        "ecmp_desired_m": a["ecmp_desired"][k],
        "ecmp_nominal_xy_m": a["e_nom"][k][:2],
        "ecmp_ankle_xy_m": a["e_ankle_xy"][k],
        "ecmp_cmd_xy_m": e_cmd[:2],
        "e_z_cmd_m": float(e_cmd[2]),
        "tau_c_cmd_Nm": a["tau_c_cmd"][k],
        "vdot": {"nom": vd[0], "ankle": vd[1], "hhv": vd[2], "cmd": vd[3]},
        "phase": _phase(a, k),
        "step": _step(a, k),
    }
    law = _law(a, k)
    if law is not None:
        controller["law"] = law
    rec = {
        "log_time_ns": int(a["time_ns"][k]),
        "state": {
            "base_position_m": q[:3],
            "base_quat_wxyz": quat,
            "base_linear_velocity_mps": R @ v[:3],
            "base_angular_velocity_radps": R @ v[3:6],
            "joint_positions": q[7:],
            "joint_velocities": v[6:],
        },
        "centroidal": {
            "com_m": com,
            "com_velocity_mps": a["com_vel"][k],
            "dcm_m": a["dcm"][k],
            "tau_c_Nm": tau_c,
            "angular_momentum_Nms": a["l_c"][k],
            "com_acceleration_mps2": acc,
        },
        "contacts": contacts,
        "controller": controller,
        "disturbance": None,
    }
    if pushing:
        body = "pelvis" if push_on_robot else "roller_board"
        rec["disturbance"] = {"force_N": f_push, "point_m": p_push, "body": body}
    return rec


def _phase(a: dict, k: int) -> str:
    """The law's phase (eq. 74), or the step strategy's while it adjusts (fig. 34)."""
    law = int(a["phase"][k])
    stp = int(a["step_phase"][k]) if "step_phase" in a else 0
    return LOG_PHASES[2 if law == 2 else (stp + 2 if stp else law)]


def _law(a: dict, k: int) -> dict | None:
    """The (τ_c, e_z) the ankle QP (64) and the recovery law saw (before the realisation
    QP of :mod:`ecmp_viz.control.balance_law`), or None when the law did not report them."""
    if "tau_c_law" not in a:
        return None
    tau, e_z = a["tau_c_law"][k], float(a["e_z_law"][k])
    if not (np.isfinite(tau).all() and np.isfinite(e_z)):
        return None
    return {"tau_c_Nm": tau, "e_z_m": e_z}


def _step(a: dict, k: int) -> dict | None:
    """The swing foot's touchdown target (and the planned one) while a foot is in the air."""
    if "in_contact" not in a or bool(np.all(a["in_contact"][k])):
        return None
    foot = "left_sole" if int(a["in_contact"][k][0]) == 0 else "right_sole"
    stp = int(a["step_phase"][k]) if "step_phase" in a else 0
    target = np.asarray(a["touchdown_xy"][k], float)
    out = {
        "active": stp > 0,
        "foot": foot,
        "target_m": [float(target[0]), float(target[1]), 0.0],
        "t_remaining_s": float(a["swing_t_remaining_s"][k]),
    }
    if "step_delta_pt_xy" in a:  # the plan's touchdown before the step strategy moved it
        planned = target - np.asarray(a["step_delta_pt_xy"][k], float)
        out["planned_m"] = [float(planned[0]), float(planned[1]), 0.0]
    for key in ("delta_e1_required_xy", "delta_e1_xy", "delta_e_ankle_xy"):
        if f"step_{key}" in a:  # the step strategy's eqs. 76, 75, 77 (fig. 34)
            out[f"{key}_m"] = [float(x) for x in a[f"step_{key}"][k]]
    return out


def write_log(
    record: dict,
    path: str | Path,
    stride: int = 1,
    background: bool = False,
    foxglove: bool = False,
) -> int:
    """Write a finished record as an MCAP log; returns the number of frames written.

    Args:
        record: :meth:`ecmp_viz.sim.runner.Simulation.run` output.
        path: output file (overwritten).
        stride: write every ``stride``-th tick (demo logs: 10 → 100 Hz).
        background: encode in a child process (:class:`BackgroundLogWriter`).
        foxglove: also write the channels Foxglove draws (:mod:`loaders.foxglove`).
    """
    stride = max(1, int(stride))
    meta = record["meta"]
    push = meta.get("push")
    on_robot = push is None or push["body"] != "roller_board"
    hand = bool(meta.get("hand_contact"))
    cls = BackgroundLogWriter if background else LogWriter
    n = len(record["time_ns"])
    with cls(path, log_meta(record, stride), foxglove=foxglove) as w:
        for k in range(0, n, stride):
            w.write_record(tick_record(record, k, meta["mass_kg"], on_robot, hand))
    return len(range(0, n, stride))


class LiveLog:
    """A ``tick_hook`` for :meth:`Simulation.run` that streams each tick to a log.

    The meta record needs the run's metadata, so the writer opens on the first
    tick (from ``sim``); encoding runs in a child process (BackgroundLogWriter)
    so the tick pays only packing.
    """

    def __init__(  # noqa: ANN001
        self, sim, path: str | Path, stride: int = 1, *, foxglove: bool = False
    ) -> None:
        self.sim, self.path, self.stride = sim, Path(path), max(1, int(stride))
        cfg = sim.config
        meta = sim._meta(cfg.push, np.zeros((1, 5)))
        self._on_robot = cfg.push is None or cfg.push.body != "roller_board"
        self._hand = cfg.hand_contact
        self._mass = sim.robot.mass
        self.writer = BackgroundLogWriter(
            self.path, log_meta({"meta": meta}, self.stride), foxglove=foxglove
        )

    def __call__(self, rec, k: int) -> None:  # noqa: ANN001 - Recorder
        if k % self.stride == 0:
            self.writer.write_record(tick_record(rec.a, k, self._mass, self._on_robot, self._hand))

    def finish(self) -> None:
        """Close the log (summary and footer)."""
        self.writer.finish()


def _shift(w: np.ndarray, p_from: np.ndarray, p_to: np.ndarray) -> np.ndarray:
    """The wrench w (about p_from) about p_to: τ' = τ + (p_from − p_to) × f."""
    return np.r_[w[:3], w[3:] + np.cross(p_from - p_to, w[:3])]
