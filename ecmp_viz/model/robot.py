"""Pinocchio wrapper: CoM, centroidal momentum and frames by name.

Conventions (pinocchio's, stated here once):
    q = (p_world_base [m], quat_world_base as x, y, z, w, joint angles [rad]);
    v = (v_base in the base frame [m/s], omega_base in the base frame [rad/s],
    joint rates [rad/s]); a = dv/dt in the same coordinates. Use
    :meth:`RobotModel.configuration` to build q from a wxyz quaternion.
    Centroidal momentum h = (p_c [kg·m/s], l_c [kg·m²/s]) about the CoM with
    world-aligned axes (paper eq. 1, 86). Frame Jacobians are
    LOCAL_WORLD_ALIGNED: rows (linear [m/s], angular [rad/s]) of the frame
    origin in world axes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from ecmp_viz.errors import EcmpVizError
from ecmp_viz.model.export import to_urdf
from ecmp_viz.model.toro import STANDING_POSTURE, RobotDescription, toro_description


class FrameNotFoundError(EcmpVizError, KeyError):
    """A frame name is not in the model.

    Attributes:
        name: the unknown name.
        valid: the valid frame names.
    """

    def __init__(self, name: str, valid: list[str]) -> None:
        self.name = name
        self.valid = valid
        super().__init__(f"unknown frame {name!r}; valid frames: {', '.join(valid)}")

    def __str__(self) -> str:  # KeyError would quote the whole message
        return str(self.args[0])


class ConfigurationError(EcmpVizError, ValueError):
    """A configuration, velocity or acceleration vector has the wrong size or content."""


class RobotModel:
    """A floating-base robot model (pinocchio) with named frames.

    Attributes:
        model: the pinocchio model (free-flyer root).
        data: its data (mutated by every call).
        joint_names: actuated joint names in pinocchio order.
        mass: total mass [kg].
    """

    def __init__(self, model: pin.Model) -> None:
        """Wrap a pinocchio model whose first joint is a free flyer."""
        if model.joints[1].shortname() != "JointModelFreeFlyer":
            raise ConfigurationError("the model's first joint must be a free flyer")
        self.model = model
        self.data = model.createData()
        self.joint_names: list[str] = list(model.names[2:])
        self.mass = float(pin.computeTotalMass(model))
        self._frame_ids = {f.name: i for i, f in enumerate(model.frames)}

    # ----------------------------------------------------------- constructors
    @classmethod
    def from_urdf(cls, path: str | Path, armature: dict[str, float] | None = None) -> RobotModel:
        """Load a URDF with a free-flyer root.

        Args:
            path: URDF file.
            armature: reflected rotor inertia per joint name [kg·m²] (URDF
                cannot hold it).
        """
        model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
        return cls._with_armature(model, armature or {})

    @classmethod
    def toro(cls, description: RobotDescription | None = None) -> RobotModel:
        """The TORO-like humanoid, built from the same description as the asset files."""
        desc = description or toro_description()
        model = pin.buildModelFromXML(to_urdf(desc), pin.JointModelFreeFlyer())
        return cls._with_armature(model, {j.name: j.armature for j in desc.joints})

    @classmethod
    def _with_armature(cls, model: pin.Model, armature: dict[str, float]) -> RobotModel:
        for name, value in armature.items():
            if not model.existJointName(name):
                raise ConfigurationError(f"armature for unknown joint {name!r}")
            model.armature[model.joints[model.getJointId(name)].idx_v] = value
        return cls(model)

    # ------------------------------------------------------------ basics
    @property
    def nq(self) -> int:
        """Configuration size (7 + joints)."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Velocity size (6 + joints)."""
        return int(self.model.nv)

    @property
    def frame_names(self) -> list[str]:
        """All frame names (links, joints, sites)."""
        return list(self._frame_ids)

    def frame_id(self, name: str) -> int:
        """Index of a frame; raises :class:`FrameNotFoundError` listing the valid names."""
        try:
            return self._frame_ids[name]
        except KeyError:
            raise FrameNotFoundError(name, sorted(self._frame_ids)) from None

    def configuration(
        self,
        p_world_base: np.ndarray | None = None,
        quat_wxyz: np.ndarray | None = None,
        joints: dict[str, float] | None = None,
    ) -> np.ndarray:
        """Build q from a base pose (quaternion **wxyz**) and joint angles by name.

        Args:
            p_world_base: base position [m], default origin.
            quat_wxyz: base orientation, w first; default identity.
            joints: joint angles [rad] by name; missing joints are 0.
        """
        q = pin.neutral(self.model)
        if p_world_base is not None:
            q[:3] = p_world_base
        if quat_wxyz is not None:
            w, x, y, z = np.asarray(quat_wxyz, dtype=float) / np.linalg.norm(quat_wxyz)
            q[3:7] = (x, y, z, w)
        for name, value in (joints or {}).items():
            if not self.model.existJointName(name):
                raise ConfigurationError(
                    f"unknown joint {name!r}; valid joints: {', '.join(self.joint_names)}"
                )
            q[self.model.joints[self.model.getJointId(name)].idx_q] = value
        return q

    def standing_configuration(self) -> np.ndarray:
        """Nominal bent-knee posture with both soles on z = 0 (level)."""
        q = self.configuration(joints=STANDING_POSTURE)
        p, _ = self.frame_pose(q, "left_sole")
        q[2] -= p[2]
        return q

    def _check(self, q: np.ndarray, v: np.ndarray | None = None, a: np.ndarray | None = None):
        if q.shape != (self.nq,):
            raise ConfigurationError(f"q has shape {q.shape}, expected ({self.nq},)")
        for name, x in (("v", v), ("a", a)):
            if x is not None and x.shape != (self.nv,):
                raise ConfigurationError(f"{name} has shape {x.shape}, expected ({self.nv},)")

    # ------------------------------------------------------------ CoM
    def com(self, q: np.ndarray) -> np.ndarray:
        """p_world_com [m]."""
        self._check(q)
        return pin.centerOfMass(self.model, self.data, q, False).copy()

    def com_velocity(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """CoM velocity in the world frame [m/s]."""
        self._check(q, v)
        pin.centerOfMass(self.model, self.data, q, v, False)
        return self.data.vcom[0].copy()

    def com_jacobian(self, q: np.ndarray) -> np.ndarray:
        """J_com (3, nv) with CoM velocity = J_com v."""
        self._check(q)
        return pin.jacobianCenterOfMass(self.model, self.data, q, False).copy()

    # ------------------------------------------------------------ momentum
    def centroidal_matrix(self, q: np.ndarray) -> np.ndarray:
        """Centroidal momentum matrix A_g (6, nv): h = A_g v. Implements eq. (86)."""
        self._check(q)
        return pin.computeCentroidalMap(self.model, self.data, q).copy()

    def centroidal_momentum(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """h = (linear [kg·m/s], angular about the CoM [kg·m²/s]), world axes."""
        self._check(q, v)
        return np.asarray(pin.computeCentroidalMomentum(self.model, self.data, q, v)).copy()

    def centroidal_momentum_rate(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """h_dot = A_g a + A_g_dot v [N, N·m] (time derivative of eq. 86)."""
        self._check(q, v, a)
        pin.computeCentroidalMomentumTimeVariation(self.model, self.data, q, v, a)
        return np.asarray(self.data.dhg).copy()

    def centroidal_bias(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """A_g_dot v (6,): the momentum rate at zero acceleration."""
        return self.centroidal_momentum_rate(q, v, np.zeros(self.nv))

    # ------------------------------------------------------------ frames
    def frame_pose(self, q: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(p_world_frame [m], R_world_frame) of a named frame."""
        fid = self.frame_id(name)
        self._check(q)
        pin.framesForwardKinematics(self.model, self.data, q)
        oMf = self.data.oMf[fid]
        return oMf.translation.copy(), oMf.rotation.copy()

    def frame_jacobian(self, q: np.ndarray, name: str) -> np.ndarray:
        """J (6, nv): (linear, angular) velocity of the frame origin, world axes."""
        fid = self.frame_id(name)
        self._check(q)
        return pin.computeFrameJacobian(
            self.model, self.data, q, fid, pin.LOCAL_WORLD_ALIGNED
        ).copy()

    def frame_velocity(self, q: np.ndarray, v: np.ndarray, name: str) -> np.ndarray:
        """(linear [m/s], angular [rad/s]) velocity of the frame origin, world axes."""
        fid = self.frame_id(name)
        self._check(q, v)
        pin.forwardKinematics(self.model, self.data, q, v)
        return pin.getFrameVelocity(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED).vector

    def frame_acceleration_bias(self, q: np.ndarray, v: np.ndarray, name: str) -> np.ndarray:
        """J_dot v (6,): classical acceleration of the frame origin at a = 0, world axes."""
        fid = self.frame_id(name)
        self._check(q, v)
        pin.forwardKinematics(self.model, self.data, q, v, np.zeros(self.nv))
        return pin.getFrameClassicalAcceleration(
            self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED
        ).vector

    # ------------------------------------------------------------ dynamics
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia M(q) (nv, nv), symmetric, armature included."""
        self._check(q)
        M = pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T

    def nonlinear_effects(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(q, v) v + g(q) (nv,) [N, N·m]."""
        self._check(q, v)
        return pin.nonLinearEffects(self.model, self.data, q, v).copy()
