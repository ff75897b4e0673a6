"""Synthetic ticks for tests and benchmarks: a standing TORO-sized robot, pushed.

Deterministic (seeded); shapes and magnitudes like the simulation's records,
not physics. Used by ``tests/test_log_*.py`` and ``benchmarks/io_analysis.py``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from loaders.schema import TICK_TOPICS, ContactSpec, LogMeta

N_JOINTS = 31
FEET = (
    ContactSpec("left_foot", "surface", "l_sole", 0.095, 0.0475, 0.4),
    ContactSpec("right_foot", "surface", "r_sole", 0.095, 0.0475, 0.4),
)
HAND = ContactSpec(
    "right_hand", "point", "r_hand", mu=None, f_n_min_N=-5.0, f_n_max_N=35.0, f_t_max_N=35.0
)


def synthetic_meta(
    n_joints: int = N_JOINTS, with_controller: bool = True, rate_hz: float = 1000.0, **tags: Any
) -> LogMeta:
    """Metadata of a synthetic TORO-like log (79.2 kg, Δz 0.9 m)."""
    topics = TICK_TOPICS if with_controller else TICK_TOPICS[:3]
    return LogMeta(
        robot_name="toro-synthetic",
        joint_names=tuple(f"joint_{i:02d}" for i in range(n_joints)),
        mass_kg=79.2,
        delta_z_m=0.9,
        gains={"k_nom": 3.0, "k_hhv": 5.0},
        contacts=(*FEET, HAND),
        tags={"seed": 0, **tags},
        tick_topics=topics,
        rate_hz=rate_hz,
        source="tests/synthetic.py",
    )


def synthetic_tick(
    i: int,
    n_joints: int = N_JOINTS,
    with_controller: bool = True,
    hand: bool = False,
    push: bool | None = None,
    rng: np.random.Generator | None = None,
    law: bool = False,
) -> dict[str, Any]:
    """Records of tick ``i`` as the keyword arguments of ``LogWriter.write_tick``.

    Args:
        i: tick number (1 ms per tick).
        push: whether a disturbance is written; default during ticks 200–299.
        hand: add the right-hand point contact (active).
        rng: noise source (default seeded by ``i``).
        law: add the controller's optional ``law`` object (schema 1.2).
    """
    rng = np.random.default_rng(i) if rng is None else rng
    t = i * 1e-3
    q = 0.1 * np.sin(t + np.arange(n_joints))
    com = np.array([0.02 * np.sin(3 * t), 0.0, 0.9])
    vcom = np.array([0.06 * np.cos(3 * t), 0.0, 0.0])
    dcm = com + 0.3 * vcom
    feet = []
    for spec, y in ((FEET[0], 0.1), (FEET[1], -0.1)):
        feet.append(
            {
                "name": spec.name,
                "active": True,
                "position_m": np.array([0.0, y, 0.0]),
                "quat_wxyz": np.array([1.0, 0.0, 0.0, 0.0]),
                "wrench_N_Nm": np.array([1.0, 0.0, 388.0, 0.0, 0.5, 0.0]) + rng.normal(0, 0.1, 6),
            }
        )
    if hand:
        feet.append(
            {
                "name": HAND.name,
                "active": True,
                "position_m": np.array([0.3, -0.6, 1.1]),
                "normal": np.array([-1.0, 0.0, 0.0]),
                "wrench_N_Nm": None,
            }
        )
    rec: dict[str, Any] = {
        "state": {
            "base_position_m": np.array([0.0, 0.0, 1.0]) + rng.normal(0, 1e-3, 3),
            "base_quat_wxyz": np.array([1.0, 0.0, 0.0, 0.0]),
            "base_linear_velocity_mps": vcom,
            "base_angular_velocity_radps": rng.normal(0, 1e-2, 3),
            "joint_positions": q,
            "joint_velocities": np.cos(t + np.arange(n_joints)),
        },
        "centroidal": {
            "com_m": com,
            "com_velocity_mps": vcom,
            "dcm_m": dcm,
            "tau_c_Nm": rng.normal(0, 0.5, 3),
            "angular_momentum_Nms": rng.normal(0, 0.1, 3),
        },
        "contacts": feet,
        "controller": None,
        "disturbance": None,
    }
    if with_controller:
        rec["controller"] = {
            "dcm_desired_m": np.array([0.0, 0.0, 0.9]),
            "ecmp_desired_m": np.zeros(3),
            "ecmp_nominal_xy_m": dcm[:2] * 1.5,
            "ecmp_ankle_xy_m": np.clip(dcm[:2] * 1.5, -0.1, 0.1),
            "ecmp_cmd_xy_m": np.clip(dcm[:2] * 1.5, -0.1, 0.1),
            "e_z_cmd_m": 0.0,
            "tau_c_cmd_Nm": np.zeros(3),
            "vdot": {"nom": -1.0, "ankle": -0.5, "hhv": -0.7, "cmd": -0.7},
            "phase": "nominal" if i < 200 else "ankle_saturated",
            "step": None,
        }
        if law:
            rec["controller"]["law"] = {
                "tau_c_Nm": rng.normal(0, 20.0, 3),
                "e_z_m": float(rng.normal(0, 0.01)),
            }
    if push if push is not None else 200 <= i < 300:
        rec["disturbance"] = {
            "force_N": np.array([-330.0, 0.0, 0.0]),
            "point_m": com + [0.0, 0.0, 0.3],
            "body": "pelvis",
        }
    return rec


def standing_record(n: int = 1001, dt: float = 1e-3) -> dict:
    """A simulation record (``ecmp_viz.sim.record`` arrays) standing still for n ticks:
    both feet in contact, no DCM error; for the outcome criteria of ``sim.metrics``."""
    z3 = np.zeros((n, 3))
    return {
        "time_ns": (np.arange(n) * dt * 1e9).astype(np.int64),
        "dcm": z3.copy(),
        "dcm_desired": z3.copy(),
        "com": np.tile([0.0, 0.0, 0.94], (n, 1)),
        "other_contacts": np.zeros(n, dtype=np.int64),
        "in_contact": np.ones((n, 2), dtype=np.int64),
        "left_sole_pos": z3.copy(),
        "right_sole_pos": z3.copy(),
        "left_sole_tilt": np.zeros(n),
        "right_sole_tilt": np.zeros(n),
        "qp_status": np.ones(n, dtype=np.int64),
        "meta": {},
    }
