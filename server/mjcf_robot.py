"""An MJCF robot in the scene: MuJoCo's geoms and meshes as viser meshes.

The geoms come from :mod:`loaders.mjcf_visual`.

Same interface as :class:`server.robot.RobotView` (``pose``, ``set_visible``,
``remove``, ``q``, ``link_names``). Each drawn body is a scene frame under the
root frame, placed at its world pose from MuJoCo's forward kinematics.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import viser

from server.robot import GHOST_RGBA, ROBOT_MATERIAL


def _node(i: int, name: str) -> str:
    return f"b{i:03d}_" + re.sub(r"[^A-Za-z0-9_.-]", "_", name)[:60]


class MjcfRobotView:
    """An MJCF robot posed from a base pose and joint positions.

    Args:
        scene_target: the viser server, or one client (a browser tab).
        path: the MJCF file, or
        xml: its text (``model_xml``).
        root: scene-tree name of the robot.
        rgba: colour of every geom (None: the model's own ``rgba``).

    Raises:
        loaders.mjcf_visual.MjcfModelError: MuJoCo cannot compile the model.
    """

    def __init__(
        self,
        scene_target: viser.ViserServer | viser.ClientHandle,
        path: Path | None = None,
        xml: str | None = None,
        root: str = "/robot",
        rgba: tuple[float, float, float, float] | None = GHOST_RGBA,
    ) -> None:
        from loaders.mjcf_visual import MjcfVisual  # imports mujoco: only for MJCF robots

        self.visual = MjcfVisual(path=path, xml=xml)
        scene = scene_target.scene
        self.base = scene.add_frame(root, show_axes=False)
        self._frames: list[viser.FrameHandle] = []
        for i, body in enumerate(self.visual.bodies):
            self._frames.append(scene.add_frame(f"{root}/{_node(i, body)}", show_axes=False))
        self._meshes = []
        index = {b: i for i, b in enumerate(self.visual.bodies)}
        for k, g in enumerate(self.visual.geoms):
            i = index[g.body]
            c = g.rgba if rgba is None else rgba
            self._meshes.append(
                scene.add_mesh_simple(
                    f"{root}/{_node(i, g.body)}/g{k:03d}",
                    g.vertices,
                    g.faces,
                    color=(int(255 * c[0]), int(255 * c[1]), int(255 * c[2])),
                    opacity=float(c[3]) if c[3] < 1.0 else None,
                    cast_shadow=False,
                    material=ROBOT_MATERIAL,
                )
            )
        self.joint_names = self.visual.joint_names
        self.q = np.zeros(len(self.joint_names))
        self.pose(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))

    @property
    def link_names(self) -> tuple[str, ...]:
        """The bodies that carry a drawn geom."""
        return self.visual.bodies

    def pose(
        self,
        base_position: np.ndarray,
        base_wxyz: np.ndarray,
        joints: Mapping[str, float] | None = None,
    ) -> None:
        """Place the base (position [m], quaternion **wxyz**) and set joints by name [rad]."""
        pos, quat = self.visual.body_poses(base_position, base_wxyz, joints)
        idx = {n: i for i, n in enumerate(self.joint_names)}
        q = np.zeros(len(self.joint_names))
        for n, v in (joints or {}).items():
            if n in idx:
                q[idx[n]] = float(v)
        self.q = q
        for fr, p, w in zip(self._frames, pos, quat):
            fr.position = p
            fr.wxyz = w

    def set_visible(self, on: bool) -> None:
        """Show or hide the whole robot."""
        self.base.visible = on

    def remove(self) -> None:
        """Remove the robot from the scene."""
        self.base.remove()
