"""What an MJCF robot looks like, and where its bodies are: MuJoCo's own geoms and meshes.

The viewer's adapter to MuJoCo for drawing a log's MJCF robot (the importers'
kinematics adapter is another module). ``mujoco`` is imported lazily, only
when an MJCF model is loaded (DESIGN.md layering). MuJoCo compiles the model
(mesh files, ``meshdir``, defaults, ``fromto`` capsules, mesh re-centring),
so what is drawn is what MuJoCo simulates:

- every geom MuJoCo's viewer shows by default (groups 0–2, alpha > 0; planes
  and height fields are the floor, not the robot) becomes a triangle mesh in
  its body's frame (primitives through ``trimesh.creation``, meshes from
  ``mesh_vert`` / ``mesh_face``, placed by ``geom_pos`` / ``geom_quat``);
- :meth:`MjcfVisual.body_poses` runs MuJoCo's forward kinematics for a base
  pose and named joint positions and returns every drawn body's world pose.

Quaternions are **w, x, y, z** (MuJoCo's and viser's order).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from ecmp_viz.spatial import matrix_from_quat_wxyz, quat_wxyz_multiply
from loaders.errors import LoaderError

#: Geom groups MuJoCo's viewer shows by default.
VISIBLE_GROUPS = (0, 1, 2)


class MjcfModelError(LoaderError, ValueError):
    """An MJCF model cannot be compiled (names the file and MuJoCo's message)."""


@dataclass(frozen=True)
class VisualGeom:
    """One drawn geom, as a triangle mesh in its body's frame.

    Attributes:
        body: name of the body it belongs to.
        name: geom name (``geom<i>`` when unnamed).
        vertices: (n, 3) [m], body frame.
        faces: (k, 3) vertex indices.
        rgba: colour (0–1).
    """

    body: str
    name: str
    vertices: np.ndarray
    faces: np.ndarray
    rgba: tuple[float, float, float, float]


def _primitive(mujoco: Any, kind: int, size: np.ndarray) -> trimesh.Trimesh | None:
    """A MuJoCo primitive geom (half sizes, MuJoCo's convention) as a mesh centred at 0."""
    G = mujoco.mjtGeom
    if kind == G.mjGEOM_SPHERE:
        return trimesh.creation.icosphere(subdivisions=2, radius=float(size[0]))
    if kind == G.mjGEOM_ELLIPSOID:
        m = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        m.apply_scale(np.asarray(size[:3], float))
        return m
    if kind == G.mjGEOM_CAPSULE:
        r, h = float(size[0]), 2 * float(size[1])
        return trimesh.creation.capsule(height=h, radius=r, count=[12, 12])
    if kind == G.mjGEOM_CYLINDER:
        r, h = float(size[0]), 2 * float(size[1])
        return trimesh.creation.cylinder(radius=r, height=h, sections=16)
    if kind == G.mjGEOM_BOX:
        return trimesh.creation.box(extents=2 * np.asarray(size[:3], float))
    return None  # plane, height field, SDF: not part of a robot's looks


class MjcfVisual:
    """An MJCF model's drawn geoms and its forward kinematics (MuJoCo).

    Args:
        path: the ``.xml`` file (mesh files relative to it, MuJoCo's rules), or
        xml: the model as text (mesh files then only resolve when absolute).

    Raises:
        MjcfModelError: MuJoCo cannot compile the model.
    """

    def __init__(self, path: str | Path | None = None, xml: str | None = None) -> None:
        import mujoco  # lazily: only an MJCF robot needs it

        self._mj = mujoco
        src = str(path) if path is not None else "<model_xml>"
        try:
            if path is not None:
                self.model = mujoco.MjModel.from_xml_path(str(path))
            elif xml is not None:
                self.model = mujoco.MjModel.from_xml_string(xml)
            else:
                raise MjcfModelError(src, "give a path or the xml text")
        except ValueError as exc:  # MuJoCo's compile errors are ValueErrors
            raise MjcfModelError(src, " ".join(str(exc).split())) from None
        m = self.model
        self.data = mujoco.MjData(m)
        self.source = src
        self.geoms: tuple[VisualGeom, ...] = tuple(self._geoms())
        names = []
        for g in self.geoms:
            if g.body not in names:
                names.append(g.body)
        self.bodies: tuple[str, ...] = tuple(names)
        self._body_ids = np.array([m.body(n).id for n in self.bodies], dtype=int)
        self._free_adr: int | None = None
        self._joint_adr: dict[str, int] = {}
        J = mujoco.mjtJoint
        for j in range(m.njnt):
            t = int(m.jnt_type[j])
            if t == J.mjJNT_FREE and self._free_adr is None and m.jnt_bodyid[j] > 0:
                self._free_adr = int(m.jnt_qposadr[j])
            elif t in (J.mjJNT_HINGE, J.mjJNT_SLIDE):
                self._joint_adr[m.joint(j).name] = int(m.jnt_qposadr[j])
        #: The scalar joints (hinge, slide) that :meth:`body_poses` sets by name.
        self.joint_names: tuple[str, ...] = tuple(self._joint_adr)
        roots = [b for b in range(1, m.nbody) if m.body_parentid[b] == 0]
        self._root = roots[0] if roots else 0

    def _geoms(self) -> list[VisualGeom]:
        mj, m = self._mj, self.model
        out = []
        for g in range(m.ngeom):
            if int(m.geom_group[g]) not in VISIBLE_GROUPS or float(m.geom_rgba[g][3]) <= 0.0:
                continue
            if int(m.geom_bodyid[g]) == 0:
                continue  # world geoms: the floor and the scenery
            kind = int(m.geom_type[g])
            mesh: trimesh.Trimesh | None
            if kind == mj.mjtGeom.mjGEOM_MESH:
                k = int(m.geom_dataid[g])
                v0, nv = int(m.mesh_vertadr[k]), int(m.mesh_vertnum[k])
                f0, nf = int(m.mesh_faceadr[k]), int(m.mesh_facenum[k])
                mesh = trimesh.Trimesh(
                    np.array(m.mesh_vert[v0 : v0 + nv], float),
                    np.array(m.mesh_face[f0 : f0 + nf], np.int64),
                    process=False,
                )
            else:
                mesh = _primitive(mj, kind, np.asarray(m.geom_size[g], float))
                if mesh is None:
                    continue
            T = np.eye(4)
            T[:3, :3] = matrix_from_quat_wxyz(m.geom_quat[g])
            T[:3, 3] = m.geom_pos[g]
            mesh.apply_transform(T)
            body = m.body(int(m.geom_bodyid[g])).name or f"body{int(m.geom_bodyid[g])}"
            out.append(
                VisualGeom(
                    body=body,
                    name=m.geom(g).name or f"geom{g}",
                    vertices=np.asarray(mesh.vertices, np.float32),
                    faces=np.asarray(mesh.faces, np.uint32),
                    rgba=tuple(float(c) for c in m.geom_rgba[g]),  # type: ignore[arg-type]
                )
            )
        return out

    def body_poses(
        self,
        base_position: np.ndarray,
        base_wxyz: np.ndarray,
        joints: Mapping[str, float] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """World poses of :attr:`bodies` for a base pose and joint positions.

        Args:
            base_position: base (root body) position [m].
            base_wxyz: base orientation, quaternion **wxyz**.
            joints: hinge/slide positions by joint name [rad or m]; others keep
                the model's reference ``qpos0``; unknown names are ignored.

        Returns:
            (positions (B, 3) [m], quaternions (B, 4) **wxyz**), one row per body.
        """
        mj, m, d = self._mj, self.model, self.data
        d.qpos[:] = m.qpos0
        p = np.asarray(base_position, float)
        q = np.asarray(base_wxyz, float)
        q = q / np.linalg.norm(q)
        if self._free_adr is not None:
            d.qpos[self._free_adr : self._free_adr + 3] = p
            d.qpos[self._free_adr + 3 : self._free_adr + 7] = q
        for name, v in (joints or {}).items():
            adr = self._joint_adr.get(name)
            if adr is not None:
                d.qpos[adr] = float(v)
        mj.mj_kinematics(m, d)
        pos = np.array(d.xpos[self._body_ids], float)
        quat = np.array(d.xquat[self._body_ids], float)
        if self._free_adr is None:  # a fixed-base model: carry its root to the base pose
            R_root = matrix_from_quat_wxyz(d.xquat[self._root])
            p_root = np.array(d.xpos[self._root], float)
            q_inv = np.array(d.xquat[self._root], float) * np.array([1.0, -1.0, -1.0, -1.0])
            R = matrix_from_quat_wxyz(q) @ R_root.T
            pos = (R @ (pos - p_root).T).T + p
            quat = np.array([quat_wxyz_multiply(quat_wxyz_multiply(q, q_inv), b) for b in quat])
        return pos, quat
