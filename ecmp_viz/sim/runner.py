"""The scenario catalogue: named scenarios of the paper's experiments, free of MuJoCo.

A :class:`ScenarioConfig` is a world (:class:`~ecmp_viz.sim.scene.WorldConfig`),
a push, a duration and the controller's settings
(:meth:`ScenarioConfig.controller_config`); :func:`scenario` returns a named one
with fields overridden. :class:`~ecmp_viz.sim.simulation.Simulation` runs one
(``Simulation``, ``simulation_for`` and ``Divergence`` are importable from here too,
loaded on first use so that this module does not import MuJoCo).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ecmp_viz.control.gait import WalkConfig
from ecmp_viz.control.law import BALANCE_LAWS
from ecmp_viz.control.setup import ControllerConfig
from ecmp_viz.control.step import StepLimits
from ecmp_viz.errors import EcmpVizError
from ecmp_viz.model.toro import FOOT_LENGTH_M, FOOT_WIDTH_M
from ecmp_viz.sim.record import RECORD_FIELDS
from ecmp_viz.sim.scene import BAR_CONTACT_POINT, Push, WorldConfig
from ecmp_viz.wbc.qp import Strategies, WbcGains

__all__ = ["RECORD_FIELDS", "SCENARIOS", "ScenarioConfig", "scenario"]
#: Names served lazily from :mod:`ecmp_viz.sim.simulation` (it imports MuJoCo).
_LAZY = ("Simulation", "Divergence", "DIVERGED_SPEED", "divergence_reason", "simulation_for")


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        from ecmp_viz.sim import simulation

        if name == "simulation_for":
            return simulation.Simulation
        return getattr(simulation, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class ScenarioNotFoundError(EcmpVizError, KeyError):
    """Unknown scenario name; lists the valid ones."""

    def __init__(self, name: str) -> None:
        super().__init__(f"unknown scenario {name!r}; valid: {', '.join(sorted(SCENARIOS))}")

    def __str__(self) -> str:
        return str(self.args[0])


class ScenarioConfigError(EcmpVizError, ValueError):
    """A scenario field (duration, balance law, ...) is out of range."""


@dataclass(frozen=True)
class ScenarioConfig:
    """A simulation scenario.

    Attributes:
        name: scenario name (CLI NAME).
        world: the world.
        push: the default push (None: none).
        duration_s: simulated time [s].
        strategies: hip / height switches of the whole-body QP.
        mu: friction coefficient the controller assumes for the feet.
        cop_half_x, cop_half_y: CoP box the controller allows [m] (paper
            exp. #2: ±0.05 m in x).
        hand_contact: use the right hand on the bar (experiment #4).
        balance_law: "recovery" (the paper's law, eqs. 63–74) or "standin" (eq. 22).
        k_nom, k_hhv: k_ξ,nom and k_ξ,hhv of the recovery law [1/s] (paper: 4, 1).
        k_dcm: DCM gain of the stand-in balance law [1/s].
        walk: walking / stepping parameters (None: the robot stands;
            :class:`~ecmp_viz.control.scheduler.GaitScheduler` plans the feet).
        wbc_gains: the whole-body QP's gains (None: :class:`WbcGains` defaults);
            a ``gains`` argument of ``Simulation`` takes precedence.
    """

    name: str
    world: WorldConfig = field(default_factory=WorldConfig)
    push: Push | None = None
    duration_s: float = 3.0
    strategies: Strategies = field(default_factory=Strategies)
    mu: float = 0.4
    cop_half_x: float = 0.9 * FOOT_LENGTH_M / 2
    cop_half_y: float = 0.9 * FOOT_WIDTH_M / 2
    hand_contact: bool = False
    balance_law: str = "recovery"
    k_nom: float = 4.0
    k_hhv: float = 1.0
    k_dcm: float = 4.0
    walk: WalkConfig | None = None
    wbc_gains: WbcGains | None = None

    def __post_init__(self) -> None:
        if self.balance_law not in BALANCE_LAWS:
            raise ScenarioConfigError(
                f"field 'balance_law': {self.balance_law!r} not in {BALANCE_LAWS}"
            )
        if not (self.duration_s > 0 and np.isfinite(self.duration_s)):
            raise ScenarioConfigError(f"--duration: must be > 0 s, got {self.duration_s!r}")

    def controller_config(self) -> ControllerConfig:
        """The controller's part of the scenario."""
        return ControllerConfig(
            strategies=self.strategies,
            mu=self.mu,
            cop_half_x=self.cop_half_x,
            cop_half_y=self.cop_half_y,
            hand_contact=self.hand_contact,
            hand_point=BAR_CONTACT_POINT if self.hand_contact else None,
            balance_law=self.balance_law,
            k_nom=self.k_nom,
            k_hhv=self.k_hhv,
            k_dcm=self.k_dcm,
            walk=self.walk,
            wbc_gains=self.wbc_gains,
        )


SCENARIOS: dict[str, ScenarioConfig] = {
    "stand": ScenarioConfig("stand", duration_s=5.0),
    # exp. #1: the paper's 102.7 N peak and 33.4 N·s (a half-sine of 0.511 s), the peak at
    # its "t = 0.58 s": with the push starting there the DCM is 1.5 cm off at the 0.7 s
    # snapshot that "shows the DCM approaching the edge" and ② falls at 0.9 s, after the
    # 0.8 s snapshot the paper shows modulated. Joint-limit rows in the QP (the paper's
    # WBC respects kinematic constraints, app. C.4): without them, between ③ and ④ (the
    # angular momentum held) both hip pitches run into MuJoCo's 0.6 rad limit, the
    # realised τ_c leaves the commanded one by up to 38 N·m and ④ comes 0.5 s late
    # (benchmarks/phase_timeline.py --study)
    "balance-push": ScenarioConfig(
        "balance-push",
        WorldConfig(wedge_deg=12.0),
        Push(102.7, 180.0, 0.511, 0.325),
        4.0,
        wbc_gains=WbcGains(joint_limit_horizon_s=0.1),
    ),
    # exp. #2: the board is accelerated in −x under the robot (a guided, velocity-driven
    # board: v_board = ∫ f dt / m_robot, i.e. a push of 290 N, 0.1 s, 18.5 N·s on the robot
    # in +x in the board's frame) and keeps its 0.23 m/s. With the controller's μ = 0.09
    # the feet carry at most ~50 N at f_z = m g: the translational friction set limits,
    # and only height variation (lower e_z, more f_z) grows it. Measured (3.5 s runs):
    # all strategies recover 270–305 N and fall at 310 N; ankle,hip recovers up to 275 N
    # and falls from 280 N; ankle falls from 230 N: the requirement holds for 280–305 N.
    # The paper's 29.5 N·s is beyond this model under μ = 0.09.
    "roller-board": ScenarioConfig(
        "roller-board",
        WorldConfig(roller_board=True, board_mass_kg=40.0, board_drive="velocity"),
        Push(290.0, 180.0, 0.1, 0.5, body="roller_board"),
        3.5,
        mu=0.09,
        cop_half_x=0.05,
        # joint limits in the QP: the height strategy straightens the knees; hitting
        # MuJoCo's limit kicks the feet off the friction bound
        wbc_gains=WbcGains(joint_limit_horizon_s=0.1),
    ),
    # exp. #4: the paper's 34.7 N·s (82.6 N over 0.66 s) is recovered by the feet and the
    # hand alone here; a shorter, harder push of 36.7 N·s needs the hip strategy (with
    # the bar at BAR_CONTACT_POINT: ankle recovers 190 N, fails from 192 N; all strategies
    # recover 192 N, a foot slides > 5 mm from 196 N — benchmarks/exp4_reach.py)
    "multi-contact": ScenarioConfig(
        "multi-contact",
        WorldConfig(bar=True),
        Push(192.0, 180.0, 0.3, 0.3),
        3.0,
        hand_contact=True,
    ),
    # Simulation #1's gait: walking in place, T_SS 0.7 s, T_DS 0.2 s, k_hhv 0.1 (walking).
    # Joint-limit rows in the QP (the paper's WBC respects kinematic constraints, app. C.4):
    # the hip strategy leans the pelvis and, with the CoM height held, straightens the
    # stance knee; without the rows it hits MuJoCo's 0° limit at ~0.6 rad of lean and the
    # physics' torque about the CoM leaves the WBC's (README, Simulation #1).
    # The swing foot is tracked, not traded off (app. C.6: end effectors that are to
    # establish contact are excluded from the QP's optimised variables): with the default
    # weight 3 the hip strategy swung the swing leg for angular momentum, the foot ended
    # up to 0.1 m off its trajectory and slid on landing; 300 is in the plateau where the
    # tracking no longer changes (0.1-0.5 mm; 3000 gives the same outcomes)
    "walk-in-place": ScenarioConfig(
        "walk-in-place",
        duration_s=6.0,
        strategies=Strategies(step=True),
        k_hhv=0.1,
        walk=WalkConfig("in_place", n_steps=6, swing_weight=300.0),
        wbc_gains=WbcGains(joint_limit_horizon_s=0.1),
    ),
    # exp. #3: walking forward (step 0.15 m, T_SS 0.9 s, T_DS 0.3 s), pushed from the front
    # with the paper's 100 N peak / 32.3 N·s during the swing of the right foot (footstep 3,
    # left stance, 0.2 s into it); with touchdown shifts limited to 0.2 m from the stance
    # foot and 0.6 m/s of swing, the phases run step_adjusting -> step_saturated ->
    # hip_height as in the paper's fig. 34
    "walk-push": ScenarioConfig(
        "walk-push",
        push=Push(100.0, 180.0, 0.507, 4.9),
        duration_s=8.0,
        strategies=Strategies(step=True),
        k_hhv=0.1,
        walk=WalkConfig(
            "straight",
            n_steps=8,
            step_length_m=0.15,
            t_ss_s=0.9,
            t_ds_s=0.3,
            limits=StepLimits(reach_x_m=0.2, max_swing_speed_mps=0.6),
        ),
    ),
    # sec. 5.2.2: standing, a push the ankle cannot absorb triggers a step in place
    "stand-step": ScenarioConfig(
        "stand-step",
        push=Push(550.0, 180.0, 0.1, 0.5),
        duration_s=4.0,
        strategies=Strategies(step=True),
        walk=WalkConfig("stand", n_steps=0),
    ),
}


def scenario(name: str, **overrides) -> ScenarioConfig:
    """A named scenario with fields overridden (e.g. ``push=...``, ``duration_s=...``)."""
    if name not in SCENARIOS:
        raise ScenarioNotFoundError(name)
    return replace(SCENARIOS[name], **overrides)
