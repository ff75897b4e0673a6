"""The metadata of a simulation record (``record["meta"]``, JSON-ready but the timings).

``ecmp_viz.pipeline.sim_log`` turns it into the log's meta record (DESIGN.md, SCHEMA.md).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ecmp_viz.control.balance_law import RecoveryBalance
from ecmp_viz.sim.scene import Push

if TYPE_CHECKING:
    from ecmp_viz.sim.simulation import Simulation

TIMING_COLUMNS = ("estimate", "balance", "wbc", "physics", "record")


def push_meta(push: Push | None) -> dict | None:
    """A push as a JSON object (None: none)."""
    if push is None:
        return None
    return {
        "peak_N": push.peak_N,
        "direction_deg": push.direction_deg,
        "duration_s": push.duration_s,
        "start_s": push.start_s,
        "impulse_Ns": push.impulse_Ns,
        "body": push.body,
        "profile": push.profile,
    }


def run_meta(sim: Simulation, push: Push | None, timing: np.ndarray) -> dict:
    """The meta of a run of ``sim`` with ``push``; ``timing`` (ticks, 5) wall times [s]."""
    cfg, robot, setup, ctl = sim.config, sim.robot, sim.setup, sim.controller
    custom = sim.law_given and not isinstance(ctl.law, RecoveryBalance)
    meta = {
        "scenario": cfg.name,
        "joint_names": list(robot.joint_names),
        "strategies": {
            "hip": cfg.strategies.hip,
            "height": cfg.strategies.height,
            "step": cfg.strategies.step,
        },
        "balance_law": "custom" if custom else cfg.balance_law,
        "gains": {"k_nom": cfg.k_nom, "k_hhv": cfg.k_hhv}
        if cfg.balance_law == "recovery"
        else {"k_nom": cfg.k_dcm},
        "push": push_meta(push),
        "mass_kg": robot.mass,
        "b_s": setup.b,
        "delta_z_m": setup.delta_z,
        "timestep_s": sim.m.opt.timestep,
        "mu": cfg.mu,
        "cop_half_x_m": cfg.cop_half_x,
        "cop_half_y_m": cfg.cop_half_y,
        "hand_contact": cfg.hand_contact,
        "roller_board": cfg.world.roller_board,
        "board_drive": cfg.world.board_drive if cfg.world.roller_board else None,
        "sole_init": {s: (p.tolist(), R.tolist()) for s, (p, R) in setup.sole_init.items()},
        "timing_s": {name: timing[:, i] for i, name in enumerate(TIMING_COLUMNS)},
    }
    if ctl.gait is not None:
        meta["walk"] = ctl.gait.meta()
    return meta
