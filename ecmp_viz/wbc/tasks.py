"""What the whole-body QP is asked to do: contacts, frame tasks, the command, its gains.

Plain frozen data, shared by the problem builders (:mod:`ecmp_viz.wbc.problem`,
:mod:`ecmp_viz.wbc.builder`) and the controller (:mod:`ecmp_viz.wbc.qp`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ecmp_viz.errors import EcmpVizError
from ecmp_viz.geometry.contacts import PointContact, SurfaceContact


class WbcInputError(EcmpVizError, ValueError):
    """A command or contact given to the whole-body controller is malformed."""


@dataclass(frozen=True)
class ContactTask:
    """A contact the controller uses: a robot frame and its constraint geometry.

    Attributes:
        frame: robot frame whose origin is the contact position (e.g. ``left_sole``).
        contact: constraint geometry. With ``in_frame=True`` (default) it is given
            in the frame's own coordinates (position at the origin) and moves with
            the measured frame pose; with ``in_frame=False`` it is fixed in the
            world (e.g. the hand's point contact on the bar).
        kinds: constraint kinds for surface contacts (None = all: CoP, friction,
            torsion); unilaterality is always included.
        in_frame: see ``contact``.
        regularization: multiplier of the wrench regularisation weight (eq. 100)
            for this contact (larger: the QP uses this contact less).
    """

    frame: str
    contact: SurfaceContact | PointContact
    kinds: tuple[str, ...] | None = None
    in_frame: bool = True
    regularization: float = 1.0

    def __post_init__(self) -> None:
        if self.in_frame and np.linalg.norm(self.contact.position) > 1e-12:
            raise WbcInputError(
                f"contact {self.contact.name!r}: a frame-attached contact must sit at the "
                "frame origin (position 0 in frame coordinates)"
            )

    @property
    def dim(self) -> int:
        """Wrench dimension: 6 (surface) or 3 (point)."""
        return 3 if isinstance(self.contact, PointContact) else 6

    def world_contact(
        self, p_world_frame: np.ndarray, R_world_frame: np.ndarray
    ) -> SurfaceContact | PointContact:
        """The contact in the world for a frame pose (for the ankle QP / logging)."""
        if not self.in_frame:
            return self.contact
        c = self.contact
        if type(c) is SurfaceContact and type(R_world_frame) is np.ndarray:
            # SurfaceContact.transformed without its rigid-motion check (once per contact
            # per tick): a frame pose of the model is a rigid motion; the same arithmetic
            new = object.__new__(SurfaceContact)
            new.__dict__.update(c.__dict__)
            pos = R_world_frame @ c.position + p_world_frame
            rot = R_world_frame @ c.R_world_contact
            pos.setflags(write=False)
            rot.setflags(write=False)
            object.__setattr__(new, "position", pos)
            object.__setattr__(new, "R_world_contact", rot)
            return new
        return c.transformed(R_world_frame, p_world_frame)


@dataclass(frozen=True)
class WbcGains:
    """Task weights (on residuals in N, N·m, rad/s²) and reference gains.

    Attributes:
        w_force_xy: horizontal CoM force task [1/N²].
        w_force_z: vertical CoM force task [1/N²].
        w_torque: torque about the CoM task [1/(N·m)²].
        w_posture: joint reference accelerations [s⁴/rad²].
        w_base: base angular reference accelerations [s⁴/rad²].
        w_wrench: contact wrench regularisation.
        w_acc: acceleration regularisation.
        strict_factor: multiplies w_torque / w_force_z when hip / height is off and
            the other one is on (not in the ankle-only variants).
        kp_joint, kd_joint: posture PD [1/s², 1/s].
        kp_base, kd_base: base orientation PD [1/s², 1/s].
        kd_contact: contact velocity damping [1/s].
        joint_limit_horizon_s: T of the joint-limit rows: each joint may not reach
            its position limit (less ``joint_limit_margin_rad``) within T at constant
            acceleration (the paper's whole-body controller respects joint limits;
            without them a straightening knee hits MuJoCo's limit and the impact
            kicks the feet). None (default): no joint-limit rows; the roller-board
            and walk-in-place scenarios turn them on (``ScenarioConfig.wbc_gains``;
            in walk-in-place they hold the stance knee off 0° under hip/height
            variation, Simulation #1); enabled everywhere
            they make ``stand-step`` fall, not yet understood).
        joint_limit_margin_rad: [rad].
        joint_limit_active_acc: a joint's row is added only when its bound is
            below this acceleration [rad/s²] (far from a limit it cannot bind).
            The rows are best effort: when they make the QP infeasible (e.g. a
            stance ankle already at its limit), the tick is solved without them.
        hold_decay: a tick whose QP fails holds the last optimal torques, their
            deviation from gravity compensation scaled by ``hold_decay`` per failed
            tick (0.98: about 50 ms at 1 kHz; :mod:`ecmp_viz.wbc.hold`).
        hold_max_ticks: ... for at most this many failed ticks in a row; then
            gravity compensation with zero contact forces.
    """

    w_force_xy: float = 10.0
    w_force_z: float = 1e-2
    w_torque: float = 3e-2
    w_posture: float = 1e-3
    w_base: float = 1e-2
    w_wrench: float = 1e-7
    w_acc: float = 1e-7
    strict_factor: float = 1e6
    kp_joint: float = 100.0
    kd_joint: float = 20.0
    kp_base: float = 100.0
    kd_base: float = 20.0
    kd_contact: float = 20.0
    joint_limit_horizon_s: float | None = None
    joint_limit_margin_rad: float = 0.02
    joint_limit_active_acc: float = 50.0
    hold_decay: float = 0.98
    hold_max_ticks: int = 200


@dataclass(frozen=True)
class FrameTask:
    """Track a frame's spatial acceleration: ``J a + J̇ v = a_des`` (weighted, soft).

    Attributes:
        frame: robot frame (e.g. ``left_sole`` while it swings).
        a_des: desired classical acceleration (6,) [linear m/s², angular rad/s²],
            world-aligned at the frame origin (a PD on the trajectory is the caller's).
        weight: weight per row [s⁴/m²] (scalar or (6,)).
    """

    frame: str
    a_des: np.ndarray
    weight: float | np.ndarray = 1.0


@dataclass(frozen=True, slots=True)
class WbcCommand:
    """What the balance/recovery layer asks of the whole-body controller.

    Attributes:
        f_cmd: commanded CoM force (contact forces only) [N], world, (3,) (eq. 94).
        tau_c_cmd: commanded torque about the CoM [N·m], world axes, (3,) (eq. 95).
        q_ref: reference configuration (pinocchio layout) for the posture task;
            its base orientation is the base-orientation reference.
        v_ref: reference velocity (default zero).
        contact_motion: {frame: (v_des, a_des)} for contacts that stand on a moving
            support (the roller board): the contact frame's desired velocity and
            acceleration (world-aligned, at the frame origin; 6 = [linear, angular]
            for a surface contact, 3 for a point). The contact row becomes
            ``J a + J̇ v = a_des − k_c (J v − v_des)`` (board-relative contact).
            Frames not listed keep still in the world (v_des = a_des = 0).
        frame_tasks: soft acceleration tasks of frames that are not contacts
            (the swing foot), see :class:`FrameTask`.
    """

    f_cmd: np.ndarray
    tau_c_cmd: np.ndarray
    q_ref: np.ndarray
    v_ref: np.ndarray | None = None
    contact_motion: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None
    frame_tasks: tuple[FrameTask, ...] = ()
