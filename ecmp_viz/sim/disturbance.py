"""The world's disturbances of one tick: the push, and the roller board's velocity drive.

A pelvis push is a force at the ``pelvis_push`` site (:func:`~ecmp_viz.sim.world.apply_push`).
On a velocity-driven board (``WorldConfig.board_drive == "velocity"``) a board push
is not a force: the board follows v_ref = (1/m_robot) ∫ f_push dt through the
servo of :func:`~ecmp_viz.sim.world.drive_board`; its reference acceleration
f_push/m_robot is what the controller feeds forward to the feet's contact rows,
and the logged push is f_push at the board's CoM (the force that would carry the
robot along rigidly, not the servo's force).
"""

from __future__ import annotations

import mujoco
import numpy as np

from ecmp_viz.sim.scene import Push
from ecmp_viz.sim.world import apply_push, drive_board


class Disturbances:
    """Push and board drive of a simulation (state: the board's reference velocity).

    Args:
        m: the MuJoCo model.
        robot_mass: [kg].
        board: the roller board's body id (None: no board).
        driven: the board is velocity-driven.

    Attributes:
        board_v_ref, board_a_ref: the driven board's reference velocity and
            acceleration of this tick [m/s, m/s²].
    """

    def __init__(self, m: mujoco.MjModel, robot_mass: float, board: int | None, driven: bool):
        self.m, self.mass, self.board, self.driven = m, robot_mass, board, driven
        self.push_site = m.site("pelvis_push").id
        self.board_v_ref = np.zeros(3)
        self.board_a_ref = np.zeros(3)
        self._f_board = np.zeros(3)

    @staticmethod
    def board_push(push: Push | None) -> Push | None:
        """The push when it acts on the roller board (else None)."""
        return push if push is not None and push.body == "roller_board" else None

    def begin(self, push: Push | None, t: float) -> np.ndarray:
        """Before the controller's tick: the driven board's reference acceleration [m/s²]."""
        if self.driven:
            bp = self.board_push(push)
            self._f_board = bp.force(t) if bp is not None else np.zeros(3)
            self.board_a_ref = self._f_board / self.mass
        return self.board_a_ref

    def apply(self, d: mujoco.MjData, push: Push | None, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Write this tick's applied forces; the logged push (force [N], point [m])."""
        m, bp = self.m, self.board_push(push)
        if self.driven:
            # clears the applied forces; a board push is the drive's, not a force
            f_push = apply_push(m, d, None if bp is not None else push, t)
            if bp is not None:
                f_push = self._f_board
            # the servo tracks v_ref at the end of this step
            self.board_v_ref = self.board_v_ref + self.board_a_ref * m.opt.timestep
            drive_board(m, d, self.board_v_ref, self.board_a_ref)
        else:
            f_push = apply_push(m, d, push, t)
        if bp is not None:
            p_push = d.xipos[self.board].copy()
        else:
            p_push = d.site_xpos[self.push_site].copy()
        return f_push, p_push
