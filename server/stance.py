"""The TORO model posed to match a scenario's contacts (explorer scenarios and lessons).

The explorer used to stand the robot on both feet whatever the scenario
said. :func:`scenario_stance` solves the stance IK of the model
(:func:`ecmp_viz.model.ik.stance_ik`, the one that builds the simulations'
initial states) for the frame's contacts:

* each surface contact named ``left…`` / ``right…`` puts that sole on the
  contact's pose (position and R_world_contact);
* a foot without a contact is lifted (single support: the swing sole 8 cm
  above the stance sole's height, at the usual stance width);
* a point contact named ``…left_hand…`` / ``…right_hand…`` puts that hand on the
  contact point (the arm starts from the bar-reaching posture of the
  multi-contact simulation);
* the CoM is placed over the frame's CoM (x, y), the pelvis level at the
  standing height above the stance soles.

The result is a pose for :meth:`server.robot.RobotView.pose` (base position,
base quaternion **wxyz**, joints by name); None when the contacts are not
the model's (other names) or the IK does not converge, so the caller falls
back to the standing posture.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ecmp_viz.geometry.contacts import Contact, PointContact, SurfaceContact
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.model.ik import FrameTarget, IkError, stance_ik
from ecmp_viz.model.robot import RobotModel

#: Height of a lifted (swing) sole above the stance sole [m].
SWING_LIFT_M = 0.08
#: Lateral distance between the soles of the standing model [m].
STANCE_WIDTH_M = 0.2
#: The arm posture the hand IK starts from (the multi-contact simulation's) [rad].
REACH = {"shoulder_pitch": -1.2, "shoulder_roll": -0.6, "elbow": -0.6}


@dataclass(frozen=True)
class Stance:
    """A whole-body pose.

    Attributes:
        base_position: pelvis position, world [m], (3,).
        base_wxyz: pelvis orientation, quaternion **wxyz**, (4,).
        joints: joint angles by name [rad].
        lifted: the soles without a contact (drawn lifted).
    """

    base_position: np.ndarray
    base_wxyz: np.ndarray
    joints: dict[str, float]
    lifted: tuple[str, ...] = ()


def _side(name: str) -> str | None:
    n = name.lower()
    if n.startswith("left") or "left_" in n:
        return "left"
    if n.startswith("right") or "right_" in n:
        return "right"
    return None


@functools.lru_cache(maxsize=1)
def _model() -> RobotModel:
    return RobotModel.toro()


def _targets(contacts: Sequence[Contact]) -> tuple[list[FrameTarget], list[str], set[str]]:
    """Sole and hand targets of the contacts, the lifted soles, the reaching hands."""
    targets: list[FrameTarget] = []
    soles: dict[str, SurfaceContact] = {}
    hands: set[str] = set()
    for c in contacts:
        side = _side(c.name)
        if side is None:
            continue
        if isinstance(c, SurfaceContact) and side not in soles:
            soles[side] = c
            targets.append(
                FrameTarget(f"{side}_sole", np.asarray(c.position, float), c.R_world_contact)
            )
        elif isinstance(c, PointContact) and "hand" in c.name.lower():
            hands.add(side)
            targets.append(FrameTarget(f"{side}_hand", np.asarray(c.position, float)))
    lifted = []
    if len(soles) == 1:
        side, c = next(iter(soles.items()))
        other = "right" if side == "left" else "left"
        sign = -1.0 if other == "right" else 1.0
        p = np.asarray(c.position, float) + np.array([0.0, sign * STANCE_WIDTH_M, SWING_LIFT_M])
        targets.append(FrameTarget(f"{other}_sole", p, np.eye(3)))
        lifted.append(f"{other}_sole")
    return targets, lifted, hands


def scenario_stance(frame: Frame) -> Stance | None:
    """The model posed on the frame's contacts (see the module docstring); None: not posable.

    Costs one IK solve (a few ms to tens of ms): callers cache it per scenario.
    """
    targets, lifted, hands = _targets(frame.contacts)
    com_xy = np.asarray(frame.com[:2], float)
    stance = [t for t in targets if t.frame.endswith("_sole") and t.frame not in lifted]
    if not stance:
        return None
    robot = _model()
    q0 = robot.standing_configuration()
    if hands:
        joints = dict(zip(robot.joint_names, q0[7:], strict=True))
        for side in hands:
            joints.update({f"{side}_{k}": v for k, v in REACH.items()})
        q0 = robot.configuration(q0[:3], None, joints)
    ground = float(np.mean([t.position[2] for t in stance]))
    try:
        q = stance_ik(
            robot,
            q0,
            targets,
            com_xy=com_xy,
            base_height=float(q0[2]) + ground,
            base_rotation=np.eye(3),
        )
    except IkError:
        return None
    x, y, z, w = q[3:7]  # pinocchio: xyzw
    return Stance(
        base_position=np.array(q[:3], float),
        base_wxyz=np.array([w, x, y, z], float),
        joints={n: float(v) for n, v in zip(robot.joint_names, q[7:], strict=True)},
        lifted=tuple(lifted),
    )
