"""One frozen type per concept of the controller's tick (world frame, SI units).

The controller (:class:`ecmp_viz.control.controller.Controller`) reads a
:class:`RobotMeasurement`, estimates a :class:`Estimate` (with its
:class:`CentroidalState`), tracks a :class:`Reference` with a balance law that
returns a :class:`BalanceOutput` (the recovery output of eqs. 63–74, or the
stand-in law of eq. 22), plans the feet (:class:`GaitTick`) and asks the
whole-body QP for torques; one :class:`TickRecord` holds all of it. The
simulation's recorder and the log decoder read these types; dicts appear only
where JSON is written (the log encoder, the CLI).

Arrays are numpy float64, shapes in the attribute docs; mappings are read-only
(:class:`types.MappingProxyType`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ecmp_viz.wbc.qp import WbcResult

#: The two soles, in record order.
SOLES = ("left_sole", "right_sole")
#: Balance-law phases of eq. (74), in the record's integer coding.
LAW_PHASES = ("nominal", "ankle_saturated", "hip_height")
#: Step-strategy phases of eqs. (75)–(78), in the record's integer coding.
STEP_PHASES = ("none", "step_adjusting", "step_saturated")

Pose = tuple[np.ndarray, np.ndarray]
"""(p_world_frame (3,) [m], R_world_frame (3, 3))."""


def frozen_map(d: Mapping[str, Pose]) -> Mapping[str, Pose]:
    """A read-only view of ``d`` (for the mappings held by the frozen types)."""
    return MappingProxyType(dict(d))


@dataclass(frozen=True, slots=True)
class SupportState:
    """What the feet stand on: the world, or the roller board.

    Attributes:
        position, rotation: the support frame's pose (world: 0, I).
        twist: its [linear, angular] velocity (6,) at its origin, world axes.
        acc_ff: reference acceleration of a driven support (3,) [m/s²], fed forward
            to the contact rows (zero for a free board or the world).
        moving: the support is a board (the references move with it).
        driven: the board is velocity-driven (``acc_ff`` is used).
    """

    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    twist: np.ndarray = field(default_factory=lambda: np.zeros(6))
    acc_ff: np.ndarray = field(default_factory=lambda: np.zeros(3))
    moving: bool = False
    driven: bool = False


@dataclass(frozen=True, slots=True)
class RobotMeasurement:
    """The controller's input at one tick (what a robot's sensors would give).

    Attributes:
        q: configuration (nq,), pinocchio layout (base xyz, quaternion **xyzw**, joints).
        v: generalised velocity (nv,), pinocchio convention (base twist in the base frame).
        support: the support's state.
        wrenches: the measured end-effector wrenches of the last step
            {frame: (6,) [f, τ] at the frame, world axes} (None before the first step).
    """

    q: np.ndarray
    v: np.ndarray
    support: SupportState = field(default_factory=SupportState)
    wrenches: Mapping[str, np.ndarray] | None = None


@dataclass(frozen=True, slots=True)
class CentroidalState:
    """CoM x [m], its velocity ẋ [m/s], the DCM ξ = x + b ẋ (eq. 12) [m] and the
    centroidal angular momentum l_c [kg·m²/s], all (3,)."""

    com: np.ndarray
    com_vel: np.ndarray
    dcm: np.ndarray
    l_c: np.ndarray


@dataclass(frozen=True, slots=True)
class Estimate:
    """The model-based state estimate of one tick.

    Attributes:
        centroidal: CoM, CoM velocity, DCM, angular momentum.
        soles: {sole frame: pose}.
        R_base: base orientation (3, 3); omega_world: base angular velocity (3,) [rad/s].
        support: the support pose (p, R).
        right_hand: the right hand's position (3,) when it holds the bar, else None.
    """

    centroidal: CentroidalState
    soles: Mapping[str, Pose]
    R_base: np.ndarray
    omega_world: np.ndarray
    support: Pose
    right_hand: np.ndarray | None = None


@dataclass(frozen=True, slots=True)
class Reference:
    """The balance reference of one tick: ξ^d and e^d (3,) [m] (eq. 19 or the rest
    point), the base orientation reference (3, 3), the DCM time constant b [s] and
    the robot mass [kg]."""

    dcm_desired: np.ndarray
    ecmp_desired: np.ndarray
    R_base_ref: np.ndarray
    b: float
    mass: float


@dataclass(frozen=True, slots=True)
class BalanceOutput:
    """What a balance law commands this tick (the recovery output of eqs. 63–74).

    Attributes:
        e_cmd: commanded eCMP (3,) [m] (eq. 74; its z is e_z_cmd).
        f_cmd: commanded CoM force (3,) [N] (eq. 94).
        tau_c_cmd: commanded torque about the CoM (3,) [N·m] (eq. 95).
        e_nom: nominal eCMP (3,) [m] (eq. 63 / eq. 22).
        e_ankle_xy: ankle eCMP (2,) [m] (eq. 64; the stand-in law: e_cmd).
        vdot: (V̇_nom, V̇_ankle, V̇_hhv, V̇_cmd) (eqs. 49, 67, 68; NaN where undefined).
        phase: one of :data:`LAW_PHASES` (eq. 74).
        fallback: the ankle QP failed and the safe command was used.
        e_ankle_boundary_xy: boundary point of the feasible ankle set along the step
            strategy's direction (2,) [m] (sec. 5.2.1), None when not asked for.
        tau_c_law: the τ_c the ankle QP (64) saw (3,) [N·m] (the recovery law's
            ``ankle_torque`` choice; None: the law has no ankle QP).
        tau_c_imp: τ_imp of eq. (97) (3,) [N·m] before the realisation QP (None: not
            computed separately).
        e_z_law: the vertical eCMP of the law (eq. 22's z row) before the realisation
            QP [m] (NaN: not computed separately).
    """

    e_cmd: np.ndarray
    f_cmd: np.ndarray
    tau_c_cmd: np.ndarray
    e_nom: np.ndarray
    e_ankle_xy: np.ndarray
    vdot: tuple[float, float, float, float] = (np.nan, np.nan, np.nan, np.nan)
    phase: str = "nominal"
    fallback: bool = False
    e_ankle_boundary_xy: np.ndarray | None = None
    tau_c_law: np.ndarray | None = None
    tau_c_imp: np.ndarray | None = None
    e_z_law: float = float("nan")


@dataclass(frozen=True, slots=True)
class GaitTick:
    """The gait scheduler's output of one tick (standing: both feet in, the rest zero).

    Attributes:
        in_contact: (left, right) sole is a contact (1) or swings (0).
        swing_ref: swing-foot reference position (3,) [m] (zero in double support).
        touchdown_xy: the swing foot's touchdown target (2,) [m].
        swing_t_remaining_s: time to the planned touchdown [s].
        step_phase: one of :data:`STEP_PHASES` (eqs. 75–78).
        delta_e1_xy, delta_e2_xy, delta_pt_xy: Δe_1, Δe_2, Δp_T of eqs. (75)–(78) (2,) [m].
        delta_e_ankle_xy: the Δe_ankle the adjustment used (eqs. 66, 77) (2,) [m].
        delta_e1_required_xy: Δξ / C_ξ,1 (eq. 76) before the per-axis clamp to Δe_ankle
            (fig. 34) (2,) [m].
    """

    in_contact: tuple[int, int] = (1, 1)
    swing_ref: np.ndarray = field(default_factory=lambda: np.zeros(3))
    touchdown_xy: np.ndarray = field(default_factory=lambda: np.zeros(2))
    swing_t_remaining_s: float = 0.0
    step_phase: str = "none"
    delta_e1_xy: np.ndarray = field(default_factory=lambda: np.zeros(2))
    delta_e2_xy: np.ndarray = field(default_factory=lambda: np.zeros(2))
    delta_pt_xy: np.ndarray = field(default_factory=lambda: np.zeros(2))
    delta_e_ankle_xy: np.ndarray = field(default_factory=lambda: np.zeros(2))
    delta_e1_required_xy: np.ndarray = field(default_factory=lambda: np.zeros(2))


@dataclass(frozen=True, slots=True)
class TickRecord:
    """Everything the controller knew and decided at one tick.

    Attributes:
        t_s: time [s].
        measurement: the input.
        estimate: the state estimate.
        reference: ξ^d, e^d of this tick.
        balance: the balance law's output.
        gait: the gait scheduler's output (None: the scenario does not walk).
        wbc: the whole-body QP's solution (torques, wrenches, what they realise).
    """

    t_s: float
    measurement: RobotMeasurement
    estimate: Estimate
    reference: Reference
    balance: BalanceOutput
    gait: GaitTick | None
    wbc: WbcResult

    @property
    def angular_momentum(self) -> np.ndarray:
        """The centroidal angular momentum l_c (3,) [kg·m²/s]."""
        return self.estimate.centroidal.l_c

    @property
    def delta_e1_xy(self) -> np.ndarray:
        """Δe_1 of eq. (76) (2,) [m] (zero while the step strategy does not adjust)."""
        return np.zeros(2) if self.gait is None else self.gait.delta_e1_xy

    @property
    def delta_e_ankle_xy(self) -> np.ndarray:
        """Δe_ankle = e_ankle − e^d of eq. (66) (2,) [m], every tick."""
        return self.balance.e_ankle_xy - self.reference.ecmp_desired[:2]


@dataclass(frozen=True, slots=True)
class JointCommand:
    """The controller's command: joint torques (nv − 6,) [N·m], pinocchio joint order."""

    tau: np.ndarray
