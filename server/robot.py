"""The robot in the scene: the TORO-like URDF through viser's ``ViserUrdf``, posed per frame.

The floating base is a scene frame (``/robot``) the URDF hangs under; joints
are set by name, so any log whose joint names match the URDF poses it
(unknown names are ignored, missing joints keep their standing value).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import viser
import yourdfpy
from viser.extras import ViserUrdf

from server.shapes import rotation_to_wxyz

#: The generated TORO-like model (ecmp_viz/model; ``python -m ecmp_viz.model``).
TORO_URDF = Path(__file__).resolve().parent.parent / "assets" / "toro" / "toro.urdf"
#: Semi-transparent so the sets at the feet stay visible (RGBA 0-1).
GHOST_RGBA = (0.72, 0.74, 0.80, 0.45)


def standing_posture() -> dict[str, float]:
    """The model's nominal bent-knee posture by joint name [rad] (empty if unavailable)."""
    try:
        from ecmp_viz.model.toro import STANDING_POSTURE
    except ImportError:
        return {}
    return dict(STANDING_POSTURE)


class RobotView:
    """A URDF robot posed from a base pose and joint positions.

    Args:
        scene_target: the viser server (the robot is shared by every client).
        urdf_path: the URDF file.
        root: scene-tree name of the base frame.
        rgba: colour override of every visual (None: the URDF's materials).
    """

    def __init__(
        self,
        scene_target: viser.ViserServer,
        urdf_path: Path = TORO_URDF,
        root: str = "/robot",
        rgba: tuple[float, float, float, float] | None = GHOST_RGBA,
    ) -> None:
        self.urdf = yourdfpy.URDF.load(str(urdf_path))
        self.base = scene_target.scene.add_frame(root, show_axes=False)
        self.viser_urdf = ViserUrdf(
            scene_target, self.urdf, root_node_name=root, mesh_color_override=rgba
        )
        self.joint_names: tuple[str, ...] = tuple(self.viser_urdf.get_actuated_joint_names())
        self._index = {n: i for i, n in enumerate(self.joint_names)}
        self._standing = self._cfg(standing_posture())
        self.q = self._standing.copy()

    def _cfg(self, joints: Mapping[str, float]) -> np.ndarray:
        q = np.zeros(len(self.joint_names))
        for name, v in joints.items():
            i = self._index.get(name)
            if i is not None:
                q[i] = float(v)
        return q

    def set_visible(self, on: bool) -> None:
        """Show or hide the whole robot."""
        self.base.visible = on

    def pose(
        self,
        base_position: np.ndarray,
        base_wxyz: np.ndarray,
        joints: Mapping[str, float] | None = None,
    ) -> None:
        """Place the base (position [m], quaternion **wxyz**) and set joints by name [rad]."""
        q = self._standing.copy()
        if joints:
            for name, v in joints.items():
                i = self._index.get(name)
                if i is not None:
                    q[i] = float(v)
        if not np.array_equal(q, self.q):
            self.viser_urdf.update_cfg(q)
            self.q = q
        self.base.position = np.asarray(base_position, dtype=float)
        self.base.wxyz = np.asarray(base_wxyz, dtype=float)

    def stand_between(
        self, feet_xy: np.ndarray, soles: tuple[str, ...] = ("left_sole", "right_sole")
    ) -> None:
        """Standing posture, base placed so the soles' midpoint is over ``feet_xy`` on z = 0.

        Args:
            feet_xy: where the soles' midpoint goes [m], (2,).
            soles: the sole links to centre (one for single support).
        """
        self.viser_urdf.update_cfg(self._standing)
        self.q = self._standing.copy()
        base = self.urdf.base_link
        try:
            T = [self.urdf.get_transform(s, base) for s in soles]
        except (KeyError, ValueError):
            T = [np.eye(4)]
        mid = np.mean([t[:3, 3] for t in T], axis=0)
        p = np.array([feet_xy[0] - mid[0], feet_xy[1] - mid[1], -min(t[2, 3] for t in T)])
        self.base.position = p
        self.base.wxyz = rotation_to_wxyz(np.eye(3))
