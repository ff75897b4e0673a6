"""Robot model for the importers (pinocchio): CoM, centroidal momentum, frames, feet.

Importers only have joint angles and a base pose; the robot model supplies the
CoM, its velocity and the angular momentum about it, and the foot rectangles
(from the URDF's collision boxes).
"""

from __future__ import annotations

import difflib
import math
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ecmp_viz.spatial import rotation_from_rpy
from loaders.errors import ImporterWarning, MappingError


@dataclass(frozen=True)
class FootBox:
    """A foot sole rectangle: the bottom face of a collision box of a link.

    Attributes:
        link: the link (pinocchio frame) the box is attached to.
        p_link_sole: bottom-face centre in the link frame [m].
        R_link_sole: box orientation in the link frame.
        half_length_x_m, half_length_y_m: half sizes of the rectangle [m].
    """

    link: str
    p_link_sole: np.ndarray
    R_link_sole: np.ndarray
    half_length_x_m: float
    half_length_y_m: float


#: Half size of a point-like sole (one sphere, or a row of spheres) [m].
POINT_SOLE_HALF_M = 0.005
#: Contact points within this height of the lowest one form the sole [m].
SOLE_PLANE_TOL_M = 1e-3


def sole_from_points(link: str, points: np.ndarray) -> FootBox:
    """The sole rectangle of a foot that touches the floor at ``points`` (link frame, z up).

    The points within :data:`SOLE_PLANE_TOL_M` of the lowest one are the
    support polygon's vertices (e.g. the bottoms of G1's 4 collision spheres:
    heel pair y = ±0.025 m, toe pair y = ±0.03 m). The rectangle spans their
    x range; its y range is the part common to the polygon's heel and toe
    slices (the points at the smallest and largest x), so it lies inside the
    polygon (a trapezoid becomes its inscribed rectangle) and a CoP or wrench
    it allows is one the point contacts allow too (the contact wrench cone of a
    rectangle is that of point contacts at its corners: paper sec. 7.1.2, App. B,
    eqs. 6-9). A row
    of points, or slices with no width in common (a triangle), is a strip
    :data:`POINT_SOLE_HALF_M` wide along their middle; one point, a square of it.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    z0 = float(pts[:, 2].min())
    p = pts[pts[:, 2] <= z0 + SOLE_PLANE_TOL_M]
    x0, x1 = float(p[:, 0].min()), float(p[:, 0].max())
    heel = p[p[:, 0] <= x0 + SOLE_PLANE_TOL_M, 1]
    toe = p[p[:, 0] >= x1 - SOLE_PLANE_TOL_M, 1]
    y0, y1 = max(heel.min(), toe.min()), min(heel.max(), toe.max())
    if y1 < y0:  # no width in common: a strip along the middle
        y0 = y1 = 0.5 * (y0 + y1)
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    hx = max(0.5 * (x1 - x0), POINT_SOLE_HALF_M)
    hy = max(0.5 * (y1 - y0), POINT_SOLE_HALF_M)
    return FootBox(link, np.array([cx, cy, z0]), np.eye(3), hx, hy)


def _origin(col: ET.Element) -> tuple[np.ndarray, np.ndarray]:
    org = col.find("origin")
    xyz = [float(v) for v in (org.get("xyz", "0 0 0") if org is not None else "0 0 0").split()]
    rpy = [float(v) for v in (org.get("rpy", "0 0 0") if org is not None else "0 0 0").split()]
    return np.array(xyz), rotation_from_rpy(*rpy)


def urdf_foot_boxes(urdf_path: str | Path) -> dict[str, FootBox]:
    """The sole of each link of a URDF that has one.

    Its largest-footprint collision box (the bottom face); a link without a
    box but with collision spheres stands on the spheres' lowest points
    (:func:`sole_from_points`, the link's z axis as the normal).
    """
    root = ET.parse(urdf_path).getroot()
    out: dict[str, FootBox] = {}
    for link in root.iter("link"):
        name = link.get("name")
        if name is None:
            continue
        best = None
        bottoms = []
        for col in link.findall("collision"):
            box = col.find("geometry/box")
            sphere = col.find("geometry/sphere")
            xyz, R = _origin(col)
            if sphere is not None:
                bottoms.append(xyz - np.array([0.0, 0.0, float(sphere.get("radius", "0"))]))
            if box is None:
                continue
            sx, sy, sz = (float(v) for v in box.get("size", "0 0 0").split())
            p = xyz + R @ np.array([0.0, 0.0, -sz / 2])
            if best is None or sx * sy > best[0]:
                best = (sx * sy, FootBox(name, p, R, sx / 2, sy / 2))
        if best is not None:
            out[name] = best[1]
        elif bottoms:
            out[name] = sole_from_points(name, np.array(bottoms))
    return out


class RobotModel:
    """A floating-base robot model (pinocchio), joints addressed by name.

    Args:
        path: URDF or MJCF (``.xml``) file.
        source: file to name in errors (the mapping file, usually).
    """

    def __init__(self, path: str | Path, source: str | Path | None = None) -> None:
        self.path = Path(path)
        src = source or self.path
        if not self.path.is_file():
            raise MappingError(src, "robot model", f"file not found: {self.path}")
        try:
            if self.path.suffix.lower() == ".urdf":
                self.model = pin.buildModelFromUrdf(str(self.path), pin.JointModelFreeFlyer())
                self.format = "urdf"
            else:
                self.model = pin.buildModelFromMJCF(str(self.path))
                self.format = "mjcf"
        except Exception as e:  # noqa: BLE001 - pinocchio raises plain errors
            raise MappingError(src, "robot model", f"cannot load {self.path}: {e}") from None
        if self.model.joints[1].shortname() != "JointModelFreeFlyer":
            raise MappingError(src, "robot model", "the model has no floating base")
        self.data = self.model.createData()
        m = self.model
        self.joint_names: tuple[str, ...] = tuple(m.names[j] for j in range(2, m.njoints))
        self._idx_q = [m.joints[j].idx_q for j in range(2, m.njoints)]
        self._nq = [m.joints[j].nq for j in range(2, m.njoints)]
        self._idx_v = [m.joints[j].idx_v for j in range(2, m.njoints)]
        self.mass_kg = float(pin.computeTotalMass(m))
        self.frame_names = tuple(f.name for f in m.frames)
        self._src = src
        self._boxes: dict[str, FootBox] | None = None
        self._below: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        #: An MJCF's soles come from MuJoCo's geoms (set by ``load_robot``).
        self.mjcf_soles: Any = None

    def foot_sole(self, frame: str) -> FootBox | None:
        """The sole of a link from the model, or None.

        URDF: :func:`urdf_foot_boxes`; MJCF: MuJoCo's geoms (``mjcf_soles``,
        :meth:`loaders.mjcf_kinematics.MujocoKinematics.foot_sole`).
        """
        if self.format != "urdf":
            return None if self.mjcf_soles is None else self.mjcf_soles.foot_sole(frame)
        if self._boxes is None:
            self._boxes = urdf_foot_boxes(self.path)
        return self._boxes.get(frame)

    def frame_id(self, name: str, field: str) -> int:
        """Pinocchio frame id; unknown names raise MappingError listing valid ones."""
        if not self.model.existFrame(name):
            raise MappingError(
                self._src,
                field,
                f"no frame {name!r} in {self.path.name}",
                sorted(set(self.frame_names) - {"universe"}),
            )
        return self.model.getFrameId(name)

    def _link_masses(self) -> list[tuple[int, int, float, np.ndarray]]:
        """(BODY frame, joint, mass [kg], CoM in the joint frame [m]) of every link.

        Pinocchio merges links fixed to a joint into ``inertias[joint]`` and keeps each
        fixed link's own inertia on its ``FIXED_JOINT`` frame; a joint's own (first)
        link is what remains of ``inertias[joint]``.
        """
        m = self.model
        F = pin.FrameType
        fixed_mass = np.zeros(m.njoints)
        fixed_moment = np.zeros((m.njoints, 3))
        out = []
        for fid, f in enumerate(m.frames):
            if f.type != F.BODY or fid == 0:
                continue
            parent = m.frames[f.parentFrame]
            if parent.type == F.FIXED_JOINT:
                c = parent.placement.act(parent.inertia.lever)
                mass = float(parent.inertia.mass)
                fixed_mass[f.parentJoint] += mass
                fixed_moment[f.parentJoint] += mass * c
                out.append((fid, int(f.parentJoint), mass, c))
        own = set()
        for fid, f in enumerate(m.frames):
            parent = m.frames[f.parentFrame]
            j = int(f.parentJoint)
            if f.type != F.BODY or fid == 0 or parent.type != F.JOINT or j in own:
                continue
            own.add(j)
            I = m.inertias[j]
            mass = float(I.mass) - fixed_mass[j]
            moment = float(I.mass) * I.lever - fixed_moment[j]
            out.append((fid, j, mass, moment / mass if mass > 1e-12 else np.zeros(3)))
        return out

    def mass_below(self, fid: int) -> float:
        """Mass [kg] of the links below frame ``fid`` (the frame's own link included).

        "Below" is the kinematic tree seen from the frame: a link frame carries its
        link and every link after it; a joint frame the same from its child link; a
        fixed-joint frame its child link on; a massless leaf (a sole frame) nothing.
        """
        return float(self._below_of(fid)[1].sum())

    def com_below(self, fid: int) -> np.ndarray:
        """World CoM [m] of the links below frame ``fid`` after :meth:`centroidal`."""
        joints, masses, levers = self._below_of(fid)
        total = masses.sum()
        if total <= 0:
            return self.data.oMf[fid].translation.copy()
        pts = [self.data.oMi[int(j)].act(c) for j, c in zip(joints, levers)]
        return np.asarray(masses @ np.array(pts) / total)

    def _below_of(self, fid: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if fid not in self._below:
            m = self.model

            def under(g: int) -> bool:  # is frame g at or below frame fid?
                while True:
                    if g == fid:
                        return True
                    if g == 0:
                        return False
                    g = m.frames[g].parentFrame

            rows = [(j, mass, c) for b, j, mass, c in self._link_masses() if under(b)]
            self._below[fid] = (
                np.array([r[0] for r in rows], dtype=int),
                np.array([r[1] for r in rows], dtype=float),
                np.array([r[2] for r in rows], dtype=float).reshape(-1, 3),
            )
        return self._below[fid]

    def joint_order(
        self,
        names: Sequence[str],
        field: str,
        rename: Mapping[str, str] | None = None,
    ) -> np.ndarray:
        """Index into ``names`` of each model joint (:func:`match_joints`)."""
        return match_joints(self.joint_names, names, field, self._src, self.path.name, rename)

    def configuration(
        self, p_base: np.ndarray, q_base_wxyz: np.ndarray, qj: np.ndarray
    ) -> np.ndarray:
        """Pinocchio q from a base pose (quaternion w first) and joints in model order."""
        q = pin.neutral(self.model)
        q[0:3] = p_base
        w, x, y, z = np.asarray(q_base_wxyz, dtype=float) / np.linalg.norm(q_base_wxyz)
        q[3:7] = (x, y, z, w)  # pinocchio stores x, y, z, w
        for k, (iq, nq) in enumerate(zip(self._idx_q, self._nq)):
            if nq == 1:
                q[iq] = qj[k]
            else:  # continuous joint: (cos, sin)
                q[iq : iq + 2] = (math.cos(qj[k]), math.sin(qj[k]))
        return q

    def velocity(
        self,
        R_world_base: np.ndarray,
        v_base_world: np.ndarray,
        w_base_world: np.ndarray,
        dqj: np.ndarray,
    ) -> np.ndarray:
        """Pinocchio v (free-flyer part in the base frame) from world-frame base velocities."""
        v = np.zeros(self.model.nv)
        v[0:3] = R_world_base.T @ v_base_world
        v[3:6] = R_world_base.T @ w_base_world
        for k, iv in enumerate(self._idx_v):
            v[iv] = dqj[k]
        return v

    def centroidal(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(CoM [m], CoM velocity [m/s], angular momentum about the CoM [N·m·s]), world.

        Also updates the frame placements used by :meth:`frame_pose`.
        """
        pin.computeCentroidalMomentum(self.model, self.data, q, v)
        pin.updateFramePlacements(self.model, self.data)
        hg = self.data.hg
        return self.data.com[0].copy(), hg.linear / self.mass_kg, hg.angular.copy()

    def frame_pose(self, fid: int) -> tuple[np.ndarray, np.ndarray]:
        """(position, rotation) of a frame after :meth:`centroidal` (world)."""
        M = self.data.oMf[fid]
        return M.translation.copy(), M.rotation.copy()


def match_joints(
    model_joints: Sequence[str],
    names: Sequence[str],
    field: str,
    source: str | Path,
    model_name: str,
    rename: Mapping[str, str] | None = None,
) -> np.ndarray:
    """Index into ``names`` (the log's joints) of each model joint, in model order.

    ``rename`` maps log names to model names (the ``[joints.rename]`` table).
    Log joints the model lacks (grippers, passive wheels) are ignored with an
    :class:`ImporterWarning`; a model joint without data is a MappingError
    naming, for each, the closest log names (difflib).
    """
    rename = dict(rename or {})
    bad = [k for k, v in rename.items() if v not in model_joints]
    if bad:
        raise MappingError(
            source,
            "joints.rename",
            f"renames to joint(s) not in {model_name}: {[rename[k] for k in bad]}",
            model_joints,
        )
    mapped = [rename.get(str(n), str(n)) for n in names]
    pos: dict[str, int] = {}
    for i, n in enumerate(mapped):
        if n in pos:
            raise MappingError(source, field, f"joint {n!r} appears twice (after renaming)")
        pos[n] = i
    extra = [n for n in names if rename.get(str(n), str(n)) not in model_joints]
    if extra:
        warnings.warn(
            f"{source}: {field}: {len(extra)} joint(s) not in {model_name} ignored: "
            f"{', '.join(map(str, extra[:8]))}{' …' if len(extra) > 8 else ''}",
            ImporterWarning,
            stacklevel=3,
        )
    missing = [n for n in model_joints if n not in pos]
    if missing:
        unused = [n for n in mapped if n not in model_joints]
        hints = []
        for n in missing[:6]:
            close = difflib.get_close_matches(n, unused, n=3, cutoff=0.5) or (
                difflib.get_close_matches(n, mapped, n=3, cutoff=0.6)
            )
            hints.append(f"{n!r} (closest in the log: {', '.join(close) or 'none'})")
        tail = f"; log joints not in the model: {', '.join(unused[:8])}" if unused else ""
        raise MappingError(
            source,
            field,
            f"{len(missing)} joint(s) of {model_name} have no data: {'; '.join(hints)}"
            f"{' …' if len(missing) > 6 else ''}{tail}; map names with [joints.rename] "
            'log_name = "model_name"',
        )
    return np.array([pos[n] for n in model_joints], dtype=int)
