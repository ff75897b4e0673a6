"""An MJCF robot's kinematics computed by MuJoCo (the one adapter that imports mujoco here).

pinocchio's MJCF parser merges the several hinges of one body into a
composite joint (Gymnasium's ``humanoid.xml``: ``right_hip_x/z/y``), so joint
names no longer match the rollout's. MuJoCo compiles the model as the
rollout's simulator did. This class offers the interface of
:class:`loaders._robot.RobotModel` that the importers use.

Centroidal quantities are summed over the robot's bodies from their CoM
Jacobians (``mj_jacBodyCom``), not taken from ``mj_subtreeVel``, so the tests
can hold them against that independent MuJoCo computation::

    c = Σ m_b c_b / M,   p = Σ m_b J_p,b v,
    L = Σ [ m_b (c_b − c) × (J_p,b v) + R_b I_b R_bᵀ (J_r,b v) ]   (about the CoM, world)

``mujoco`` is imported when the class is instantiated, never at import of the
loaders package (DESIGN.md layering).
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from loaders._robot import (
    POINT_SOLE_HALF_M,  # the square of a point-like sole: the sets need a positive area
    SOLE_PLANE_TOL_M,
    FootBox,
    match_joints,
    sole_from_points,
)
from loaders.errors import MappingError


class MujocoKinematics:
    """A floating-base MJCF robot, kinematics by MuJoCo.

    Args:
        path: the MJCF (``.xml``) file.
        source: file to name in errors.

    Frames are the model's bodies and sites, by name.
    """

    format = "mjcf"

    def __init__(self, path: str | Path, source: str | Path | None = None) -> None:
        import mujoco

        self._mj = mujoco
        self.path = Path(path)
        self._src = source or self.path
        if not self.path.is_file():
            raise MappingError(self._src, "robot model", f"file not found: {self.path}")
        try:
            m = mujoco.MjModel.from_xml_path(str(self.path))
        except (ValueError, RuntimeError) as e:
            raise MappingError(self._src, "robot model", f"cannot load {self.path}: {e}") from None
        FREE, HINGE, SLIDE = (
            int(mujoco.mjtJoint.mjJNT_FREE),
            int(mujoco.mjtJoint.mjJNT_HINGE),
            int(mujoco.mjtJoint.mjJNT_SLIDE),
        )
        if m.njnt == 0 or int(m.jnt_type[0]) != FREE:
            raise MappingError(
                self._src,
                "robot model",
                "the model has no floating base (its first joint must be a free joint)",
            )
        self.m, self.data = m, mujoco.MjData(m)
        root = int(m.jnt_bodyid[0])
        self._bodies = np.array([b for b in range(1, m.nbody) if m.body_rootid[b] == root])
        names, self._qadr, self._vadr = [], [], []
        for j in range(1, m.njnt):
            if m.body_rootid[m.jnt_bodyid[j]] != root:
                continue  # another free body in the scene (a box, a ball)
            if int(m.jnt_type[j]) not in (HINGE, SLIDE):
                raise MappingError(
                    self._src,
                    "robot model",
                    f"joint {m.joint(j).name!r} is a "
                    "ball or free joint: only hinge and slide joints are supported",
                )
            names.append(m.joint(j).name or f"joint{j}")
            self._qadr.append(int(m.jnt_qposadr[j]))
            self._vadr.append(int(m.jnt_dofadr[j]))
        self.joint_names: tuple[str, ...] = tuple(names)
        self._q0, self._v0 = int(m.jnt_qposadr[0]), int(m.jnt_dofadr[0])
        self.mass_kg = float(m.body_mass[self._bodies].sum())
        self._frames = {m.body(b).name: ("body", b) for b in range(1, m.nbody) if m.body(b).name}
        self._frames.update({m.site(s).name: ("site", s) for s in range(m.nsite) if m.site(s).name})
        self.frame_names = tuple(self._frames)
        self._ids: list[tuple[str, int]] = []
        self._subtrees: dict[int, np.ndarray] = {}
        self._jacp = np.zeros((3, m.nv))
        self._jacr = np.zeros((3, m.nv))

    # --- the RobotModel interface used by loaders._import_common ------------------------
    def frame_id(self, name: str, field: str) -> int:
        """Index of a body or site; unknown names raise MappingError listing the closest."""
        if name not in self._frames:
            close = difflib.get_close_matches(name, self.frame_names, n=5, cutoff=0.3)
            raise MappingError(
                self._src,
                field,
                f"no body or site {name!r} in {self.path.name}",
                close or sorted(self.frame_names),
            )
        self._ids.append(self._frames[name])
        return len(self._ids) - 1

    def joint_order(
        self, names: Sequence[str], field: str, rename: Mapping[str, str] | None = None
    ) -> np.ndarray:
        """Index into ``names`` of each model joint (:func:`loaders._robot.match_joints`)."""
        return match_joints(self.joint_names, names, field, self._src, self.path.name, rename)

    def configuration(
        self, p_base: np.ndarray, q_base_wxyz: np.ndarray, qj: np.ndarray
    ) -> np.ndarray:
        """MuJoCo qpos from a base pose (quaternion w first, as MuJoCo) and joints."""
        q = self.m.qpos0.copy()
        q[self._q0 : self._q0 + 3] = p_base
        q[self._q0 + 3 : self._q0 + 7] = np.asarray(q_base_wxyz, float) / np.linalg.norm(
            q_base_wxyz
        )
        q[self._qadr] = qj
        return q

    def velocity(
        self,
        R_world_base: np.ndarray,
        v_base_world: np.ndarray,
        w_base_world: np.ndarray,
        dqj: np.ndarray,
    ) -> np.ndarray:
        """MuJoCo qvel: free-joint linear velocity in world, angular in the base frame."""
        v = np.zeros(self.m.nv)
        v[self._v0 : self._v0 + 3] = v_base_world
        v[self._v0 + 3 : self._v0 + 6] = R_world_base.T @ w_base_world
        v[self._vadr] = dqj
        return v

    def centroidal(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(CoM [m], CoM velocity [m/s], angular momentum about the CoM [N·m·s]), world.

        Also places the frames read by :meth:`frame_pose`.
        """
        mj, m, d = self._mj, self.m, self.data
        d.qpos[:] = q
        d.qvel[:] = v
        mj.mj_kinematics(m, d)
        mj.mj_comPos(m, d)
        mass = m.body_mass[self._bodies]
        c_b = d.xipos[self._bodies]
        com = mass @ c_b / self.mass_kg
        p = np.zeros(3)
        L = np.zeros(3)
        for i, b in enumerate(self._bodies):
            mj.mj_jacBodyCom(m, d, self._jacp, self._jacr, int(b))
            vb, wb = self._jacp @ v, self._jacr @ v
            R = d.ximat[b].reshape(3, 3)
            p += mass[i] * vb
            L += mass[i] * np.cross(c_b[i] - com, vb) + R @ (m.body_inertia[b] * (R.T @ wb))
        return com, p / self.mass_kg, L

    def frame_pose(self, fid: int) -> tuple[np.ndarray, np.ndarray]:
        """(position, rotation) of a frame after :meth:`centroidal` (world)."""
        kind, i = self._ids[fid]
        d = self.data
        if kind == "body":
            return d.xpos[i].copy(), d.xmat[i].reshape(3, 3).copy()
        return d.site_xpos[i].copy(), d.site_xmat[i].reshape(3, 3).copy()

    def _subtree(self, fid: int) -> np.ndarray:
        """Bodies at or below frame ``fid`` (a site: its body's), MuJoCo's force-sensor subtree."""
        if fid in self._subtrees:
            return self._subtrees[fid]
        kind, i = self._ids[fid]
        b = i if kind == "body" else int(self.m.site_bodyid[i])
        par = self.m.body_parentid
        out = []
        for c in range(1, self.m.nbody):
            g = c
            while g != b and g != 0:
                g = int(par[g])
            if g == b:
                out.append(c)
        self._subtrees[fid] = np.array(out, dtype=int)
        return self._subtrees[fid]

    def mass_below(self, fid: int) -> float:
        """Mass [kg] of the bodies below frame ``fid`` (its own body included)."""
        return float(self.m.body_mass[self._subtree(fid)].sum())

    def com_below(self, fid: int) -> np.ndarray:
        """World CoM [m] of the bodies below frame ``fid`` after :meth:`centroidal`."""
        sub = self._subtree(fid)
        mass = self.m.body_mass[sub]
        if mass.sum() <= 0:
            return self.frame_pose(fid)[0]
        return np.asarray(mass @ self.data.xipos[sub] / mass.sum())

    def foot_sole(self, frame: str) -> FootBox | None:
        """The sole of a body from its lowest collision geom, in the model's rest pose.

        Box: its bottom face. Sphere: the lowest point (a square of
        :data:`POINT_SOLE_HALF_M`); several spheres at that level (G1's 4 per
        foot): the rectangle inscribed in their lowest points, in world axes
        (:func:`loaders._robot.sole_from_points`). Capsule lying flat: the line under its axis
        (half length = half the axis, width :data:`POINT_SOLE_HALF_M`);
        standing: its lowest point. Cylinder standing: the square inscribed in
        its disc. Other shapes: the bottom of their bounding box. The sole
        normal is world up at rest.
        """
        kind_id = self._frames.get(frame)
        if kind_id is None or kind_id[0] != "body":
            return None
        mj, m = self._mj, self.m
        d = mj.MjData(m)
        mj.mj_kinematics(m, d)
        b = kind_id[1]
        best: tuple[float, np.ndarray, np.ndarray, float, float] | None = None
        for g in range(m.ngeom):
            if m.geom_bodyid[g] != b or not (m.geom_contype[g] or m.geom_conaffinity[g]):
                continue
            cand = _geom_sole(
                mj,
                m.geom_type[g],
                m.geom_size[g],
                m.geom_aabb[g],
                d.geom_xpos[g],
                d.geom_xmat[g].reshape(3, 3),
            )
            if cand is not None and (best is None or cand[0] < best[0]):
                best = cand
        if best is None:
            return None
        _z, p_world, R_world_sole, hx, hy = best
        Rb, pb = d.xmat[b].reshape(3, 3), d.xpos[b]
        bottoms = [
            d.geom_xpos[g] - [0.0, 0.0, m.geom_size[g][0]]
            for g in range(m.ngeom)
            if m.geom_bodyid[g] == b
            and (m.geom_contype[g] or m.geom_conaffinity[g])
            and m.geom_type[g] == mj.mjtGeom.mjGEOM_SPHERE
            and d.geom_xpos[g][2] - m.geom_size[g][0] <= _z + SOLE_PLANE_TOL_M
        ]
        if len(bottoms) > 1:  # several spheres at the lowest level (G1): stands on them
            s = sole_from_points(frame, np.array(bottoms))
            p_world, R_world_sole = s.p_link_sole, s.R_link_sole
            hx, hy = s.half_length_x_m, s.half_length_y_m
        return FootBox(frame, Rb.T @ (p_world - pb), Rb.T @ R_world_sole, hx, hy)


def _geom_sole(
    mj: Any, gtype: int, size: np.ndarray, aabb: np.ndarray, pos: np.ndarray, R: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray, float, float] | None:
    """(lowest z, sole centre, R_world_sole, half x, half y) of one geom, world frame."""
    G = mj.mjtGeom
    gtype = int(gtype)
    up = np.array([0.0, 0.0, 1.0])
    level = np.eye(3)
    if gtype == int(G.mjGEOM_SPHERE):
        c = pos - size[0] * up
        return c[2], c, level, POINT_SOLE_HALF_M, POINT_SOLE_HALF_M
    if gtype in (int(G.mjGEOM_CAPSULE), int(G.mjGEOM_CYLINDER)):
        r, h, a = size[0], size[1], R[:, 2]
        if abs(a[2]) < 0.1:  # lying flat: a line (capsule) or a strip (cylinder) under the axis
            x = np.array([a[0], a[1], 0.0]) / np.linalg.norm(a[:2])
            if x[0] < -1e-9 or (abs(x[0]) <= 1e-9 and x[1] < 0):
                x = -x  # sole x towards world +x (MuJoCo's capsule axis may point either way)
            Rs = np.column_stack([x, np.cross(up, x), up])
            c = pos - r * up
            return c[2], c, Rs, float(h), POINT_SOLE_HALF_M
        end = pos - np.sign(a[2]) * h * a
        if gtype == int(G.mjGEOM_CAPSULE):
            c = end - r * up
            return c[2], c, level, POINT_SOLE_HALF_M, POINT_SOLE_HALF_M
        return end[2], end, level, float(r / np.sqrt(2)), float(r / np.sqrt(2))
    if gtype == int(G.mjGEOM_BOX):
        half, centre = np.asarray(size[:3], float), pos
    else:  # mesh, ellipsoid, ...: the geom's local bounding box
        half, centre = np.asarray(aabb[3:6], float), pos + R @ aabb[:3]
    k = int(np.argmax(np.abs(R[2, :])))  # the box axis closest to vertical
    others = [i for i in range(3) if i != k]
    c = centre - np.sign(R[2, k]) * half[k] * R[:, k]
    ix = max(others, key=lambda i: abs(R[0, i]))  # the face axis closest to world x
    iy = [i for i in others if i != ix][0]
    x = R[:, ix] * np.sign(R[0, ix] or 1.0)
    Rs = np.column_stack([x, np.cross(up, x), up])
    return c[2], c, Rs, float(half[ix]), float(half[iy])
