"""The robot in the scene: a URDF through viser's ``ViserUrdf``, posed per frame.

The floating base is a scene frame (``/robot``) the URDF hangs under; joints
are set by name, so any log whose joint names match the URDF poses it
(unknown names are ignored, missing joints keep their standing value). The
explorer and our own logs show the TORO-like model; an imported log shows its
own URDF (:func:`load_urdf`, mesh URIs resolved by
:mod:`server.robot_models`) or MJCF (:mod:`server.mjcf_robot`).
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from pathlib import Path
from typing import Literal

import numpy as np
import viser
import yourdfpy
from viser.extras import ViserUrdf

from server.robot_models import ModelChoice, resolve_uri, uri_handler
from server.shapes import rotation_to_wxyz

#: The generated TORO-like model (ecmp_viz/model; ``python -m ecmp_viz.model``).
TORO_URDF = Path(__file__).resolve().parent.parent / "assets" / "toro" / "toro.urdf"
#: Semi-transparent so the sets at the feet stay visible (RGBA 0-1).
GHOST_RGBA = (0.72, 0.74, 0.80, 0.45)
#: viser material of the robot's meshes. Toon shading ignores the environment
#: map: with software WebGL (headless Chromium, no GPU) the image-based lighting
#: of the ghost robot's "standard" material cost ~40 ms of a ~90 ms frame
#: (benchmarks/viewer.py --browser-latency), the toon one ~5 ms.
ROBOT_MATERIAL: Literal["standard", "toon3", "toon5"] = "toon3"


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix about a unit axis (Rodrigues)."""
    x, y, z = axis
    c, s = np.cos(angle), np.sin(angle)
    C = 1.0 - c
    return np.array(
        [
            [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
            [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
            [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
        ]
    )


def standing_posture() -> dict[str, float]:
    """The model's nominal bent-knee posture by joint name [rad] (empty if unavailable)."""
    try:
        from ecmp_viz.model.toro import STANDING_POSTURE
    except ImportError:
        return {}
    return dict(STANDING_POSTURE)


def load_urdf(choice: ModelChoice) -> tuple[yourdfpy.URDF, list[str]]:
    """The URDF of a model choice with its meshes, and the mesh URIs that did not resolve.

    Raises:
        ValueError: the choice has neither a file nor text; yourdfpy's errors for
            a malformed URDF.
    """
    handler = uri_handler(choice.base_dir)
    if choice.path is not None:
        src: object = str(choice.path)
    elif choice.xml is not None:
        src = io.BytesIO(choice.xml.encode("utf-8"))
    else:
        raise ValueError("no URDF file or text to load")
    urdf = yourdfpy.URDF.load(src, filename_handler=handler)
    missing = sorted(
        {
            v.geometry.mesh.filename
            for link in urdf.robot.links
            for v in link.visuals
            if v.geometry is not None
            and v.geometry.mesh is not None
            and resolve_uri(v.geometry.mesh.filename, choice.base_dir) is None
        }
    )
    return urdf, missing


class RobotView:
    """A URDF robot posed from a base pose and joint positions.

    Args:
        scene_target: the viser server, or one client (a browser tab).
        urdf_path: the URDF file (ignored when ``urdf`` is given).
        root: scene-tree name of the base frame.
        rgba: colour override of every visual (None: the URDF's materials).
        urdf: an already loaded URDF (e.g. :func:`load_urdf` of a log's model).
        posture: initial joint positions by name (default: TORO's standing posture
            for the TORO model, zeros otherwise).
    """

    def __init__(
        self,
        scene_target: viser.ViserServer | viser.ClientHandle,
        urdf_path: Path = TORO_URDF,
        root: str = "/robot",
        rgba: tuple[float, float, float, float] | None = GHOST_RGBA,
        urdf: yourdfpy.URDF | None = None,
        posture: Mapping[str, float] | None = None,
    ) -> None:
        self.urdf = urdf if urdf is not None else yourdfpy.URDF.load(str(urdf_path))
        self.base = scene_target.scene.add_frame(root, show_axes=False)
        self.viser_urdf = ViserUrdf(
            scene_target, self.urdf, root_node_name=root, mesh_color_override=rgba
        )
        for mesh in getattr(self.viser_urdf, "_meshes", ()):  # ViserUrdf takes no material
            if isinstance(mesh, viser.MeshHandle):
                mesh.material = ROBOT_MATERIAL
        self.joint_names: tuple[str, ...] = tuple(self.viser_urdf.get_actuated_joint_names())
        self._index = {n: i for i, n in enumerate(self.joint_names)}
        if posture is None and urdf is None:
            posture = standing_posture()
        self._standing = self._cfg(posture or {})
        self.q = self._standing.copy()
        self.viser_urdf.update_cfg(self.q)  # also places the fixed joints, once
        self._fast = self._fast_joints()

    def _fast_joints(self) -> list[tuple[int, np.ndarray, np.ndarray, viser.FrameHandle]] | None:
        """(q index, origin, axis, frame) of each actuated revolute joint, for :meth:`_apply`.

        ViserUrdf.update_cfg recomputes every joint (fixed ones included) through
        the URDF scene graph; a joint's frame is T_parent_child = origin · R(axis, q),
        which is cheap to write directly. Relies on ViserUrdf's joint/frame lists
        (viser 1.x); None (fall back to update_cfg) if they are not there.
        """
        joints = getattr(self.viser_urdf, "_joint_map_values", None)
        frames = getattr(self.viser_urdf, "_joint_frames", None)
        if not joints or not frames or len(joints) != len(frames):
            return None
        out = []
        for j, fr in zip(joints, frames):
            if j.type == "fixed":
                continue
            if (
                j.type not in ("revolute", "continuous")
                or j.mimic is not None
                or j.name not in self._index
            ):
                return None
            origin = np.eye(4) if j.origin is None else np.asarray(j.origin, dtype=float)
            axis = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), dtype=float)
            out.append((self._index[j.name], origin, axis / np.linalg.norm(axis), fr))
        return out

    def _apply(self, q: np.ndarray) -> None:
        """Write the joint frames for configuration ``q``."""
        if self._fast is None:
            self.viser_urdf.update_cfg(q)
            return
        for i, origin, axis, fr in self._fast:
            T = origin[:3, :3] @ _axis_angle(axis, float(q[i]))
            fr.wxyz = rotation_to_wxyz(T)
            fr.position = origin[:3, 3]

    def _cfg(self, joints: Mapping[str, float]) -> np.ndarray:
        q = np.zeros(len(self.joint_names))
        for name, v in joints.items():
            i = self._index.get(name)
            if i is not None:
                q[i] = float(v)
        return q

    @property
    def link_names(self) -> tuple[str, ...]:
        """The links that carry a drawn visual mesh."""
        scene = self.urdf.scene
        if scene is None:
            return ()
        parents = scene.graph.transforms.parents
        return tuple(sorted({parents[g] for g in scene.geometry if g in parents}))

    def set_visible(self, on: bool) -> None:
        """Show or hide the whole robot."""
        self.base.visible = on

    def remove(self) -> None:
        """Remove the robot from the scene."""
        self.viser_urdf.remove()
        self.base.remove()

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
            self._apply(q)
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
