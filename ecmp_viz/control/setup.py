"""What the controller is built from: its settings and the standing posture it balances.

:func:`standing_setup` solves the stance IK for given sole (and hand) targets
(pinocchio only) and derives the quantities the law needs: the CoM of the
posture x^d, Δz = z_x − z_ground, b = √(Δz / g) (eq. 12), the rest reference
ξ^d = x^d, e^d = x^d − Δz ẑ (the DCM at rest over the eCMP, eq. 15).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ecmp_viz.control.gait import WalkConfig
from ecmp_viz.control.state import SOLES, Pose, frozen_map
from ecmp_viz.model.ik import FrameTarget, stance_ik
from ecmp_viz.model.robot import RobotModel
from ecmp_viz.model.toro import FOOT_LENGTH_M, FOOT_WIDTH_M
from ecmp_viz.spatial import GRAVITY_MPS2
from ecmp_viz.wbc.qp import Strategies, WbcGains

#: Arm posture the stance IK starts from when the right hand holds the bar [rad].
HAND_ARM_POSTURE = {"right_shoulder_pitch": -1.2, "right_shoulder_roll": -0.6, "right_elbow": -0.6}


@dataclass(frozen=True)
class ControllerConfig:
    """The controller's settings (a scenario's controller part).

    Attributes:
        strategies: hip / height / step switches.
        mu: friction coefficient the controller assumes for the feet.
        cop_half_x, cop_half_y: CoP box the controller allows [m].
        hand_contact: the right hand holds the bar (a world-fixed point contact).
        hand_point: the hand's contact point on the bar [m] (with ``hand_contact``).
        balance_law: "recovery" (eqs. 63–74) or "standin" (eq. 22).
        k_nom, k_hhv: k_ξ,nom, k_ξ,hhv of the recovery law [1/s]; k_dcm: the stand-in's.
        walk: walking / stepping parameters (None: the robot stands).
        wbc_gains: the whole-body QP's gains (None: defaults).
    """

    strategies: Strategies = field(default_factory=Strategies)
    mu: float = 0.4
    cop_half_x: float = 0.9 * FOOT_LENGTH_M / 2
    cop_half_y: float = 0.9 * FOOT_WIDTH_M / 2
    hand_contact: bool = False
    hand_point: np.ndarray | None = None
    balance_law: str = "recovery"
    k_nom: float = 4.0
    k_hhv: float = 1.0
    k_dcm: float = 4.0
    walk: WalkConfig | None = None
    wbc_gains: WbcGains | None = None


@dataclass(frozen=True)
class StandingSetup:
    """The posture the controller balances and what follows from it.

    Attributes:
        q_ref: the standing configuration (pinocchio layout), the posture reference.
        com_desired: its CoM x^d (3,) [m].
        ground_z: mean sole height [m].
        delta_z: Δz = z_x^d − ground_z [m]; b: √(Δz/g) [s] (eq. 12).
        sole_init: {sole: pose} in ``q_ref``.
    """

    q_ref: np.ndarray
    com_desired: np.ndarray
    ground_z: float
    delta_z: float
    b: float
    sole_init: Mapping[str, Pose]

    @property
    def dcm_rest(self) -> np.ndarray:
        """ξ^d at rest: x^d (3,) [m]."""
        return self.com_desired.copy()

    @property
    def ecmp_rest(self) -> np.ndarray:
        """e^d at rest: x^d − Δz ẑ (3,) [m] (eq. 15 with ẋ = 0)."""
        return self.com_desired - np.array([0.0, 0.0, self.delta_z])


def standing_setup(
    robot: RobotModel, soles: Mapping[str, Pose], hand_point: np.ndarray | None = None
) -> StandingSetup:
    """Stance IK on the sole targets {"left"/"right": pose} (and the hand on the bar).

    The CoM is put over the midpoint of the soles, the base at the standing
    height above the mean sole height, level.
    """
    q0 = robot.standing_configuration()
    targets = [FrameTarget(f"{side}_sole", p, R) for side, (p, R) in soles.items()]
    ground = np.mean([t.position[2] for t in targets])
    if hand_point is not None:
        targets.append(FrameTarget("right_hand", np.array(hand_point, float)))
        q0 = robot.configuration(
            q0[:3],
            None,
            {**dict(zip(robot.joint_names, q0[7:], strict=True)), **HAND_ARM_POSTURE},
        )
    com_xy = np.mean([t.position[:2] for t in targets[:2]], axis=0)
    q = stance_ik(
        robot, q0, targets, com_xy=com_xy, base_height=q0[2] + ground, base_rotation=np.eye(3)
    )
    com = robot.com(q)
    delta_z = float(com[2] - float(ground))
    return StandingSetup(
        q_ref=q.copy(),
        com_desired=com,
        ground_z=float(ground),
        delta_z=delta_z,
        b=float(np.sqrt(delta_z / GRAVITY_MPS2)),
        sole_init=frozen_map({s: robot.frame_pose(q, s) for s in SOLES}),
    )
