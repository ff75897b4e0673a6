"""What is in a simulated world, free of MuJoCo: world elements, sole placements, pushes.

:mod:`ecmp_viz.sim.world` builds the MuJoCo model of a :class:`WorldConfig` and
applies :class:`Push` es; the controller's setup reads :func:`sole_targets` and
:data:`BAR_CONTACT_POINT` (paper experiments #1 wedge, #2 roller board, #4 bar).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ecmp_viz.errors import EcmpVizError

#: Hand contact point on the bar (paper, experiment #4: a hand on a handle in front) [m].
#: 0.47 m from the right shoulder (the arm reaches 0.59 m): the elbow starts at −0.86 rad
#: and stays ≥ 0.08 rad from its 0 rad limit under the default push. At y = −0.6 the arm
#: started stretched (−0.21 rad) and was on its limit for 71 % of the hip phase, where
#: the WBC could not realise the law's τ_c (benchmarks/exp4_reach.py, README).
BAR_CONTACT_POINT = np.array([0.3, -0.4, 1.1])
BAR_RADIUS_M = 0.02
BOARD_DRIVES = ("force", "velocity")


class WorldConfigError(EcmpVizError, ValueError):
    """A world or push parameter is out of range."""


@dataclass(frozen=True)
class WorldConfig:
    """What is in the world.

    Attributes:
        floor_mu: floor friction coefficient (physics, not the controller's).
        wedge_deg: pitch of the wedge under ``wedge_foot`` [deg] (toe up for
            positive values); 0 means no wedge.
        wedge_foot: "left" or "right".
        wedge_height_m: height of the sole centre on the wedge [m].
        roller_board: put a free board of ``board_mass_kg`` under both feet.
        board_mu: board-floor friction (experiment #2: 0.09; force drive only).
        board_mass_kg: [kg].
        board_height_m: board thickness [m].
        board_drive: "force" or "velocity" (see the module docstring).
        bar: add the vertical bar of experiment #4 and a (deactivated) grasp.
    """

    floor_mu: float = 0.8
    wedge_deg: float = 0.0
    wedge_foot: str = "left"
    wedge_height_m: float = 0.03
    roller_board: bool = False
    board_mu: float = 0.09
    board_mass_kg: float = 5.0
    board_height_m: float = 0.04
    board_drive: str = "force"
    bar: bool = False

    def __post_init__(self) -> None:
        if not 0.0 <= self.floor_mu <= 5.0:
            raise WorldConfigError(f"field 'floor_mu': {self.floor_mu} not in [0, 5]")
        if not -20.0 <= self.wedge_deg <= 20.0:
            raise WorldConfigError(f"field 'wedge_deg': {self.wedge_deg} not in [-20, 20]")
        if self.wedge_foot not in ("left", "right"):
            raise WorldConfigError("field 'wedge_foot': must be 'left' or 'right'")
        if self.board_drive not in BOARD_DRIVES:
            raise WorldConfigError(
                f"field 'board_drive': {self.board_drive!r} not in {BOARD_DRIVES}"
            )
        if self.roller_board and self.wedge_deg != 0.0:
            raise WorldConfigError("field 'roller_board': cannot be combined with a wedge")

    @property
    def R_world_wedge(self) -> np.ndarray:
        """Orientation of the wedge surface (columns t_x, t_y, n)."""
        a = -math.radians(self.wedge_deg)  # negative pitch about y lifts the toe
        c, s = math.cos(a), math.sin(a)
        return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def sole_targets(config: WorldConfig, foot_half_width_y: float = 0.09, sole_x: float = 0.02):
    """Where each sole centre rests in the world: {side: (p_world_sole, R_world_sole)}."""
    z0 = config.board_height_m if config.roller_board else 0.0
    out = {}
    for side, y in (("left", foot_half_width_y), ("right", -foot_half_width_y)):
        p = np.array([sole_x, y, z0])
        R = np.eye(3)
        if config.wedge_deg != 0.0 and side == config.wedge_foot:
            p[2] = config.wedge_height_m
            R = config.R_world_wedge
        out[side] = (p, R)
    return out


@dataclass(frozen=True)
class Push:
    """An external force on a body (ground truth is logged by the runner).

    Attributes:
        peak_N: peak force [N].
        direction_deg: direction about z, 0° = +x, 90° = +y [deg].
        duration_s: [s].
        start_s: [s].
        profile: "half_sine" (impulse = 2/π · peak · duration) or
            "trapezoid" (10 % ramps; impulse = 0.9 · peak · duration).
        body: "pelvis" (applied at the ``pelvis_push`` site) or "roller_board".
    """

    peak_N: float
    direction_deg: float
    duration_s: float
    start_s: float
    profile: str = "half_sine"
    body: str = "pelvis"

    def __post_init__(self) -> None:
        if self.peak_N < 0 or self.duration_s <= 0 or self.start_s < 0:
            raise WorldConfigError("push: peak_N >= 0, duration_s > 0, start_s >= 0 required")
        if self.profile not in ("half_sine", "trapezoid"):
            raise WorldConfigError(f"push: field 'profile': unknown {self.profile!r}")

    @classmethod
    def from_cli(cls, text: str, body: str = "pelvis") -> Push:
        """Parse ``F_N,DIR_DEG,DUR_S,START_S`` (DESIGN.md contract 1)."""
        try:
            f, d, dur, start = (float(x) for x in text.split(","))
        except ValueError:
            raise WorldConfigError(f"--push {text!r}: expected F_N,DIR_DEG,DUR_S,START_S") from None
        return cls(f, d, dur, start, body=body)

    @property
    def direction(self) -> np.ndarray:
        """Unit horizontal direction (3,)."""
        a = math.radians(self.direction_deg)
        return np.array([math.cos(a), math.sin(a), 0.0])

    @property
    def impulse_Ns(self) -> float:
        """∫ |f| dt [N·s]."""
        if self.profile == "half_sine":
            return 2.0 / math.pi * self.peak_N * self.duration_s
        return 0.9 * self.peak_N * self.duration_s

    def magnitude(self, t: float) -> float:
        """|f(t)| [N]."""
        s = (t - self.start_s) / self.duration_s
        if not 0.0 <= s <= 1.0:
            return 0.0
        if self.profile == "half_sine":
            return self.peak_N * math.sin(math.pi * s)
        return self.peak_N * min(1.0, s / 0.1, (1.0 - s) / 0.1)

    def force(self, t: float) -> np.ndarray:
        """f(t) in the world [N], shape (3,)."""
        return self.magnitude(t) * self.direction
