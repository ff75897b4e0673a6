"""The explorer's props: the bar of experiment #4 and the roller board of experiment #2.

Drawn from the scenario, not from a simulation: a vertical bar behind every
hand point contact (its axis one bar radius behind the contact point, against
the contact normal, as :mod:`ecmp_viz.sim.world` builds it), and under the feet
of the roller-board scenario (and its lessons) the board with two rollers.
The board's top is just below the floor plane z = 0 on which the scenario's
soles stand, so the sets drawn at z ≥ 0 stay on top.
"""

from __future__ import annotations

import numpy as np
import viser

from ecmp_viz.geometry.contacts import PointContact
from ecmp_viz.geometry.frame import Frame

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
        #: What is drawn: "bar:<contact>" and "board" (for tests).
        self.drawn: list[str] = []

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

    def clear(self) -> None:
        """Remove every prop."""
        for h in self._handles:
            h.remove()
        self._handles = []
        self.drawn = []
