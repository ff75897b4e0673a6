"""Stance inverse kinematics: place soles (and a hand) on given poses with the CoM centred.

Damped Gauss-Newton on stacked tasks (frame poses, CoM xy, base height and
orientation) with a weak pull toward a reference posture. Used to build the
initial states of the scenarios (feet on a wedge, hand on the bar).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ecmp_viz.errors import EcmpVizError
from ecmp_viz.model.robot import RobotModel


class IkError(EcmpVizError, RuntimeError):
    """The stance IK did not converge (residual reported)."""


@dataclass(frozen=True)
class FrameTarget:
    """Target of a frame: position [m] and, optionally, orientation R_world_frame."""

    frame: str
    position: np.ndarray
    rotation: np.ndarray | None = None


def stance_ik(
    robot: RobotModel,
    q0: np.ndarray,
    targets: list[FrameTarget],
    com_xy: np.ndarray | None = None,
    base_height: float | None = None,
    base_rotation: np.ndarray | None = None,
    iters: int = 200,
    tol: float = 1e-9,
    damping: float = 1e-6,
    posture_weight: float = 1e-6,
) -> np.ndarray:
    """Solve for q. Raises :class:`IkError` if the task residual stays above 1e-6.

    Returns:
        The configuration (pinocchio layout).
    """
    model, data = robot.model, robot.data
    q = q0.copy()
    q_post = q0.copy()
    err = np.inf
    for _ in range(iters):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        rows, errs = [], []
        for t in targets:
            fid = robot.frame_id(t.frame)
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            oMf = data.oMf[fid]
            rows.append(J[:3])
            errs.append(t.position - oMf.translation)
            if t.rotation is not None:
                rows.append(J[3:])
                errs.append(pin.log3(t.rotation @ oMf.rotation.T))
        if com_xy is not None:
            Jc = pin.jacobianCenterOfMass(model, data, q, False)
            rows.append(Jc[:2])
            errs.append(np.asarray(com_xy) - data.com[0][:2])
        base = data.oMi[1]
        Jb = pin.getJointJacobian(model, data, 1, pin.LOCAL_WORLD_ALIGNED)
        if base_height is not None:
            rows.append(Jb[2:3])
            errs.append(np.array([base_height - base.translation[2]]))
        if base_rotation is not None:
            rows.append(Jb[3:])
            errs.append(pin.log3(base_rotation @ base.rotation.T))
        J = np.vstack(rows)
        e = np.concatenate(errs)
        err = float(np.linalg.norm(e))
        if err < tol:
            break
        post = pin.difference(model, q, q_post)
        Jp = np.vstack([J, np.sqrt(posture_weight) * np.eye(robot.nv)])
        ep = np.concatenate([e, np.sqrt(posture_weight) * post * (err > 1e-4)])
        dq = np.linalg.solve(Jp.T @ Jp + damping * np.eye(robot.nv), Jp.T @ ep)
        q = pin.integrate(model, q, dq)
        lo, hi = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
        q[7:] = np.clip(q[7:], lo, hi)
    if err > 1e-6:
        raise IkError(f"stance IK did not converge: task residual {err:.3g}")
    return q
