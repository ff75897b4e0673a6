"""ecmp_viz.wbc: whole-body control (inverse-dynamics QP, daqp), free of mujoco."""

from ecmp_viz.wbc.qp import (
    ContactTask,
    FrameTask,
    Strategies,
    WbcCommand,
    WbcGains,
    WbcResult,
    WholeBodyController,
)

__all__ = [
    "ContactTask",
    "FrameTask",
    "Strategies",
    "WbcCommand",
    "WbcGains",
    "WbcResult",
    "WholeBodyController",
]
