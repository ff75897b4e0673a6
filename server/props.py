"""The explorer's props: the bar of experiment #4 and the roller board of experiment #2.

Drawn from the scenario, not from a simulation: a vertical bar behind every
hand point contact (its axis one bar radius behind the contact point, against
the contact normal, as :mod:`ecmp_viz.sim.world` builds it), and under the feet
of the roller-board scenario (and its lessons) the board with two rollers.
The board's top is just below the floor plane z = 0 on which the scenario's
soles stand, so the sets drawn at z ≥ 0 stay on top.

A log played back draws the props of its simulated world when its metadata's
``scenario`` tag names an :data:`ecmp_viz.sim.runner.SCENARIOS` entry
(:meth:`PropsView.show_log`): the bar where the simulation puts it (a 2-m
cylinder on the hand's contact point, as ``ecmp_viz/sim/world.py``), and the
board under the feet, its top at the soles and centred between them at every
frame (:meth:`PropsView.follow`): the log does not record the board's pose,
and the guided board carries the feet. The simulated board slides on guides
(no rollers), so none are drawn under it.
"""

from __future__ import annotations

import numpy as np
import viser

from ecmp_viz.geometry.contacts import PointContact
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.sim.scene import BAR_CONTACT_POINT, WorldConfig

#: Bar radius [m] (the simulation's BAR_RADIUS_M) and how far it rises above the hand [m].
BAR_RADIUS_M = 0.02
BAR_ABOVE_M = 0.5
#: Board size (x, y, thickness) [m] and its centre (x, y) (the simulation's board).
BOARD_SIZE_M = (0.7, 0.6, 0.04)
BOARD_XY_M = (0.02, 0.0)
ROLLER_RADIUS_M = 0.025
BAR_RGB = (150, 150, 160)
BOARD_RGB = (128, 77, 51)
ROLLER_RGB = (60, 60, 60)
#: The board is see-through: sets at e_z < 0 are drawn below it.
BOARD_OPACITY = 0.45
#: Scenario names (explorer or a lesson's base) that stand on the roller board.
BOARD_SCENARIOS = frozenset({"roller_board"})
#: The simulation's bar: a vertical cylinder from the floor to this height [m].
SIM_BAR_HEIGHT_M = 2.0


def sim_world(scenario: str | None) -> WorldConfig | None:
    """The world of the ``ecmp_viz.sim`` scenario a log's ``scenario`` tag names (None: none)."""
    if not scenario:
        return None
    from ecmp_viz.sim.runner import SCENARIOS  # no MuJoCo import (ecmp_viz/sim/scene.py)

    cfg = SCENARIOS.get(scenario)
    return None if cfg is None else cfg.world


def bar_axis(c: PointContact) -> np.ndarray:
    """The bar's axis point at the contact's height: one radius behind the contact [m]."""
    n = np.asarray(c.normal, float)
    return np.asarray(c.position, float) - BAR_RADIUS_M * n / np.linalg.norm(n)


class PropsView:
    """Bars and the roller board under ``root`` (replaced at every scenario change)."""

    def __init__(self, scene: viser.SceneApi, root: str = "/props") -> None:
        self._scene = scene
        self._root = root
        self._handles: list[viser.SceneNodeHandle] = []
        #: What is drawn: "bar:<contact>", "bar:sim" and "board" (for tests).
        self.drawn: list[str] = []
        self._board: viser.BoxHandle | None = None  # a log's board, moved by follow()

    def show(self, frame: Frame, scenario: str) -> None:
        """Draw the props of ``frame`` (``scenario``: its name, or its lesson's base)."""
        self.clear()
        for c in frame.contacts:
            if isinstance(c, PointContact) and "hand" in c.name.lower():
                axis = bar_axis(c)
                top = float(c.position[2]) + BAR_ABOVE_M
                self._handles.append(
                    self._scene.add_cylinder(
                        f"{self._root}/bar_{len(self._handles)}",
                        radius=BAR_RADIUS_M,
                        height=top,
                        color=BAR_RGB,
                        position=(float(axis[0]), float(axis[1]), 0.5 * top),
                        cast_shadow=False,
                    )
                )
                self.drawn.append(f"bar:{c.name}")
        if scenario in BOARD_SCENARIOS:
            lx, ly, h = BOARD_SIZE_M
            x, y = BOARD_XY_M
            self._handles.append(
                self._scene.add_box(
                    f"{self._root}/board",
                    color=BOARD_RGB,
                    dimensions=(lx, ly, h),
                    position=(x, y, -0.5 * h - 0.002),
                    opacity=BOARD_OPACITY,
                    cast_shadow=False,
                )
            )
            # rollers along y (a cylinder's axis is its z: turned 90° about x)
            q = (float(np.cos(np.pi / 4)), float(np.sin(np.pi / 4)), 0.0, 0.0)
            for i, dx in enumerate((-0.25, 0.25)):
                self._handles.append(
                    self._scene.add_cylinder(
                        f"{self._root}/roller_{i}",
                        radius=ROLLER_RADIUS_M,
                        height=ly * 0.9,
                        color=ROLLER_RGB,
                        wxyz=q,
                        position=(x + dx, y, -h - ROLLER_RADIUS_M - 0.002),
                        cast_shadow=False,
                    )
                )
            self.drawn.append("board")

    def show_log(self, world: WorldConfig | None, frame: Frame) -> None:
        """Draw the props of a simulated log's world (None: none), placed for ``frame``."""
        self.clear()
        if world is None:
            return
        if world.bar:
            axis = BAR_CONTACT_POINT + np.array([BAR_RADIUS_M, 0.0, 0.0])  # as sim/world.py
            self._handles.append(
                self._scene.add_cylinder(
                    f"{self._root}/bar_sim",
                    radius=BAR_RADIUS_M,
                    height=SIM_BAR_HEIGHT_M,
                    color=BAR_RGB,
                    position=(float(axis[0]), float(axis[1]), 0.5 * SIM_BAR_HEIGHT_M),
                    cast_shadow=False,
                )
            )
            self.drawn.append("bar:sim")
        if world.roller_board:
            lx, ly, _ = BOARD_SIZE_M
            self._board = self._scene.add_box(
                f"{self._root}/board",
                color=BOARD_RGB,
                dimensions=(lx, ly, float(world.board_height_m)),
                opacity=BOARD_OPACITY,
                cast_shadow=False,
            )
            self._handles.append(self._board)
            self.drawn.append("board")
            self.follow(frame)

    def board_pose(self, frame: Frame) -> tuple[float, float, float] | None:
        """Centre of a log's board for ``frame`` [m]: between the soles, its top at theirs."""
        if self._board is None:
            return None
        soles = [np.asarray(c.position, float) for c in frame.contacts if c.kind == "surface"]
        if not soles:
            return None
        mid = np.mean(soles, axis=0)
        h = float(self._board.dimensions[2])
        top = min(float(p[2]) for p in soles) - 0.002
        return float(mid[0]), float(mid[1]), top - 0.5 * h

    def follow(self, frame: Frame) -> None:
        """Move a log's board under the feet of ``frame`` (nothing without one)."""
        pos = self.board_pose(frame)
        if pos is not None and self._board is not None:
            self._board.position = pos

    def clear(self) -> None:
        """Remove every prop."""
        for h in self._handles:
            h.remove()
        self._handles = []
        self.drawn = []
        self._board = None
