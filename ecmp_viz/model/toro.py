"""TORO-like humanoid: the single source of truth for the URDF and the MJCF.

No TORO model is public. This module describes a TORO-like humanoid from the
published figures (1.74 m, 79.2 kg, 25 torque-controlled joints, feet
0.19 m x 0.095 m, IMU in the torso; paper section 6) with segment masses,
centre-of-mass locations and radii of gyration from de Leva (1996), "Adjustments
to Zatsiorsky-Seluyanov's segment inertia parameters", J. Biomech. 29(9),
Table 4 (male), scaled to 79.2 kg. ``assets/toro/README.md`` lists every
assumption. :mod:`ecmp_viz.model.export` turns :func:`toro_description` into
URDF and MJCF text; regenerate the files with ``python -m ecmp_viz.model``.

Frames: x forward, y left, z up; every link frame is parallel to its parent's
at q = 0 (legs straight, arms hanging). Units: m, kg, kg·m², rad, N·m, rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ecmp_viz.errors import EcmpVizError

TOTAL_MASS_KG = 79.2
HEIGHT_M = 1.74
FOOT_LENGTH_M = 0.19
FOOT_WIDTH_M = 0.095


class ModelDescriptionError(EcmpVizError, ValueError):
    """A link, joint or geometry of the robot description is inconsistent."""


@dataclass(frozen=True)
class JointSpec:
    """A revolute joint between a link and its parent.

    Attributes:
        name: joint name (also the actuator name).
        axis: unit rotation axis in the parent (= child, at q = 0) frame.
        lower: lower position limit [rad].
        upper: upper position limit [rad].
        effort: torque limit [N·m].
        velocity: speed limit [rad/s].
        armature: reflected rotor inertia [kg·m²] (MuJoCo armature; pinocchio
            ``model.armature``).
    """

    name: str
    axis: tuple[float, float, float]
    lower: float
    upper: float
    effort: float
    velocity: float = 6.0
    armature: float = 0.0

    def __post_init__(self) -> None:
        if not np.isclose(np.linalg.norm(self.axis), 1.0):
            raise ModelDescriptionError(f"joint {self.name!r}: field 'axis' is not a unit vector")
        if not self.lower < self.upper:
            raise ModelDescriptionError(f"joint {self.name!r}: needs lower < upper")
        if self.effort <= 0 or self.velocity <= 0 or self.armature < 0:
            raise ModelDescriptionError(f"joint {self.name!r}: effort/velocity/armature sign")


@dataclass(frozen=True)
class GeomSpec:
    """A primitive shape attached to a link (link frame, axis-aligned).

    Attributes:
        kind: "box" (size = half extents), "capsule" / "cylinder" (size =
            (radius, half length), axis along ``axis``) or "sphere" (size = (r,)).
        pos: centre in the link frame [m].
        size: see ``kind`` [m].
        axis: "x", "y" or "z", the long axis of a capsule/cylinder.
        collide: whether the shape collides with the world in MuJoCo.
        name: MuJoCo geom name ("" for unnamed).
    """

    kind: str
    pos: tuple[float, float, float]
    size: tuple[float, ...]
    axis: str = "z"
    collide: bool = True
    name: str = ""


@dataclass(frozen=True)
class LinkSpec:
    """A rigid link with its joint to the parent.

    Attributes:
        name: link (MuJoCo body) name.
        parent: parent link name, None for the floating base.
        joint: joint to the parent; None means a fixed joint (or the base).
        origin: joint origin in the parent link frame [m].
        mass: [kg].
        com: centre of mass in the link frame [m].
        inertia_diag: principal moments about the CoM, axes = link axes [kg·m²].
        geoms: shapes for display and collision.
        sites: named frames (position in the link frame, parallel axes) that
            become URDF fixed child links and MJCF sites.
    """

    name: str
    parent: str | None
    joint: JointSpec | None
    origin: tuple[float, float, float]
    mass: float
    com: tuple[float, float, float]
    inertia_diag: tuple[float, float, float]
    geoms: tuple[GeomSpec, ...] = ()
    sites: tuple[tuple[str, tuple[float, float, float]], ...] = ()

    def __post_init__(self) -> None:
        if self.mass < 0:
            raise ModelDescriptionError(f"link {self.name!r}: field 'mass' is negative")
        ixx, iyy, izz = self.inertia_diag
        if min(ixx, iyy, izz) <= 0 or ixx + iyy < izz or iyy + izz < ixx or ixx + izz < iyy:
            raise ModelDescriptionError(f"link {self.name!r}: field 'inertia_diag' not physical")


@dataclass(frozen=True)
class RobotDescription:
    """The whole robot: links in tree order (parents before children).

    Attributes:
        name: model name.
        links: all links, the first being the floating base.
        base_height: height of the base frame above the soles at q = 0 [m].
    """

    name: str
    links: tuple[LinkSpec, ...]
    base_height: float
    contact_friction: float = field(default=1.0)

    def __post_init__(self) -> None:
        seen: set[str] = set()
        for i, link in enumerate(self.links):
            if link.name in seen:
                raise ModelDescriptionError(f"duplicate link name {link.name!r}")
            if i == 0 and link.parent is not None:
                raise ModelDescriptionError("the first link must be the floating base")
            if i > 0 and link.parent not in seen:
                raise ModelDescriptionError(f"link {link.name!r}: parent listed after it")
            seen.add(link.name)

    @property
    def joints(self) -> tuple[JointSpec, ...]:
        """Actuated joints in tree (MJCF) order."""
        return tuple(lk.joint for lk in self.links if lk.joint is not None)

    @property
    def total_mass(self) -> float:
        """Sum of link masses [kg]."""
        return float(sum(lk.mass for lk in self.links))


# de Leva (1996), Table 4, males: mass fraction [-], CoM from the proximal end
# [fraction of length], radii of gyration about (sagittal = x, transverse = y,
# longitudinal = z) axes [fraction of length].
_DE_LEVA = {
    "head": (0.0694, 0.5976, (0.362, 0.376, 0.312)),
    "upper_middle_trunk": (0.1596 + 0.1633, 0.50, (0.372, 0.347, 0.191)),
    "lower_trunk": (0.1117, 0.6115, (0.615, 0.551, 0.587)),
    "upper_arm": (0.0271, 0.5772, (0.285, 0.269, 0.158)),
    "forearm": (0.0162, 0.4574, (0.276, 0.265, 0.121)),
    "hand": (0.0061, 0.7900, (0.628, 0.513, 0.401)),
    "thigh": (0.1416, 0.4095, (0.329, 0.329, 0.149)),
    "shank": (0.0433, 0.4459, (0.255, 0.249, 0.103)),
    "foot": (0.0137, 0.4415, (0.124, 0.257, 0.245)),
}

# Robot segment lengths [m] (chosen so that the robot is 1.74 m tall).
ANKLE_HEIGHT = 0.08
SHANK = 0.42
THIGH = 0.42
HIP_HALF_WIDTH = 0.09
WAIST_ABOVE_HIP = 0.10
TORSO = 0.40  # waist joint to shoulder line
SHOULDER_HALF_WIDTH = 0.20
NECK_ABOVE_SHOULDER = 0.05
HEAD = HEIGHT_M - (ANKLE_HEIGHT + SHANK + THIGH + WAIST_ABOVE_HIP + TORSO + NECK_ABOVE_SHOULDER)
UPPER_ARM = 0.28
FOREARM = 0.26
HAND = 0.10
SOLE_OFFSET_X = 0.02  # sole centre ahead of the ankle axis


def _segment(key: str, length: float) -> tuple[float, float, tuple[float, float, float]]:
    """Mass [kg], CoM distance [m] and principal inertia [kg·m²] of a de Leva segment."""
    frac, com_frac, radii = _DE_LEVA[key]
    mass = frac * TOTAL_MASS_KG
    inertia = tuple(float(mass * (r * length) ** 2) for r in radii)
    return mass, com_frac * length, inertia  # type: ignore[return-value]


def _scaled(v: tuple[float, float, float], k: float) -> tuple[float, float, float]:
    return (k * v[0], k * v[1], k * v[2])


def _small(mass: float, radius: float = 0.04) -> tuple[float, float, float]:
    """Inertia of a solid sphere (the small actuator links) [kg·m²]."""
    i = 0.4 * mass * radius**2
    return (i, i, i)


def _leg(side: str) -> list[LinkSpec]:
    s = 1.0 if side == "left" else -1.0
    p = f"{side}_"
    m_th, c_th, i_th = _segment("thigh", THIGH)
    m_sh, c_sh, i_sh = _segment("shank", SHANK)
    m_ft, _, i_ft = _segment("foot", FOOT_LENGTH_M)
    # The hip actuator links take 15 % of the thigh mass, the ankle pitch link
    # 20 % of the foot mass (assumption: motors sit at the joints).
    hip_eff, knee_eff, ank_eff = 200.0, 200.0, 150.0
    leg_arm = 0.1
    return [
        LinkSpec(
            p + "hip_yaw_link",
            "pelvis",
            JointSpec(p + "hip_yaw", (0, 0, 1), -0.8, 0.8, 100.0, armature=leg_arm),
            (0.0, s * HIP_HALF_WIDTH, 0.0),
            0.05 * m_th,
            (0, 0, 0.03),
            _small(0.05 * m_th),
            (GeomSpec("sphere", (0, 0, 0), (0.05,), collide=False),),
        ),
        LinkSpec(
            p + "hip_roll_link",
            p + "hip_yaw_link",
            JointSpec(
                p + "hip_roll",
                (1, 0, 0),
                -0.5 if s > 0 else -0.8,
                0.8 if s > 0 else 0.5,
                150.0,
                armature=leg_arm,
            ),
            (0.0, 0.0, 0.0),
            0.10 * m_th,
            (0, 0, 0),
            _small(0.10 * m_th),
        ),
        LinkSpec(
            p + "thigh",
            p + "hip_roll_link",
            JointSpec(p + "hip_pitch", (0, 1, 0), -2.0, 0.6, hip_eff, armature=leg_arm),
            (0.0, 0.0, 0.0),
            0.85 * m_th,
            (0, 0, -c_th),
            _scaled(i_th, 0.85),
            (GeomSpec("capsule", (0, 0, -THIGH / 2), (0.07, THIGH / 2 - 0.07)),),
        ),
        LinkSpec(
            p + "shank",
            p + "thigh",
            JointSpec(p + "knee", (0, 1, 0), 0.0, 2.4, knee_eff, armature=leg_arm),
            (0.0, 0.0, -THIGH),
            m_sh,
            (0, 0, -c_sh),
            i_sh,
            (GeomSpec("capsule", (0, 0, -SHANK / 2), (0.055, SHANK / 2 - 0.06)),),
        ),
        LinkSpec(
            p + "ankle_pitch_link",
            p + "shank",
            JointSpec(p + "ankle_pitch", (0, 1, 0), -0.9, 0.7, ank_eff, armature=leg_arm),
            (0.0, 0.0, -SHANK),
            0.2 * m_ft,
            (0, 0, 0),
            _small(0.2 * m_ft, 0.03),
        ),
        LinkSpec(
            p + "foot",
            p + "ankle_pitch_link",
            JointSpec(p + "ankle_roll", (1, 0, 0), -0.5, 0.5, 80.0, armature=leg_arm),
            (0.0, 0.0, 0.0),
            0.8 * m_ft,
            (SOLE_OFFSET_X, 0.0, -ANKLE_HEIGHT + 0.025),
            _scaled(i_ft, 0.8),
            (
                GeomSpec(
                    "box",
                    (SOLE_OFFSET_X, 0.0, -ANKLE_HEIGHT + 0.02),
                    (FOOT_LENGTH_M / 2, FOOT_WIDTH_M / 2, 0.02),
                    name=p + "sole_geom",
                ),
                GeomSpec(
                    "box", (0.0, 0.0, -ANKLE_HEIGHT / 2 - 0.01), (0.03, 0.03, 0.02), collide=False
                ),
            ),
            ((p + "sole", (SOLE_OFFSET_X, 0.0, -ANKLE_HEIGHT)),),
        ),
    ]


def _arm(side: str) -> list[LinkSpec]:
    s = 1.0 if side == "left" else -1.0
    p = f"{side}_"
    m_ua, c_ua, i_ua = _segment("upper_arm", UPPER_ARM)
    m_fa, c_fa, i_fa = _segment("forearm", FOREARM)
    m_h, c_h, i_h = _segment("hand", HAND)
    arm_arm = 0.05
    return [
        LinkSpec(
            p + "shoulder_pitch_link",
            "torso",
            JointSpec(p + "shoulder_pitch", (0, 1, 0), -3.0, 1.2, 80.0, armature=arm_arm),
            (0.0, s * SHOULDER_HALF_WIDTH, TORSO),
            0.1 * m_ua,
            (0, 0, 0),
            _small(0.1 * m_ua),
            (GeomSpec("sphere", (0, 0, 0), (0.055,), collide=False),),
        ),
        LinkSpec(
            p + "shoulder_roll_link",
            p + "shoulder_pitch_link",
            JointSpec(
                p + "shoulder_roll",
                (1, 0, 0),
                -0.3 if s > 0 else -2.5,
                2.5 if s > 0 else 0.3,
                80.0,
                armature=arm_arm,
            ),
            (0.0, 0.0, 0.0),
            0.1 * m_ua,
            (0, 0, 0),
            _small(0.1 * m_ua),
        ),
        LinkSpec(
            p + "upper_arm",
            p + "shoulder_roll_link",
            JointSpec(p + "shoulder_yaw", (0, 0, 1), -1.8, 1.8, 60.0, armature=arm_arm),
            (0.0, 0.0, 0.0),
            0.8 * m_ua,
            (0, 0, -c_ua),
            _scaled(i_ua, 0.8),
            (GeomSpec("capsule", (0, 0, -UPPER_ARM / 2), (0.045, UPPER_ARM / 2 - 0.05)),),
        ),
        LinkSpec(
            p + "elbow_link",
            p + "upper_arm",
            JointSpec(p + "elbow", (0, 1, 0), -2.4, 0.0, 60.0, armature=arm_arm),
            (0.0, 0.0, -UPPER_ARM),
            0.2 * m_fa,
            (0, 0, 0),
            _small(0.2 * m_fa, 0.035),
        ),
        LinkSpec(
            p + "forearm",
            p + "elbow_link",
            JointSpec(p + "wrist_yaw", (0, 0, 1), -1.8, 1.8, 20.0, armature=0.01),
            (0.0, 0.0, 0.0),
            0.8 * m_fa,
            (0, 0, -c_fa),
            _scaled(i_fa, 0.8),
            (GeomSpec("capsule", (0, 0, -FOREARM / 2), (0.04, FOREARM / 2 - 0.04)),),
        ),
        LinkSpec(
            p + "hand_link",
            p + "forearm",
            JointSpec(p + "wrist_pitch", (0, 1, 0), -1.2, 1.2, 20.0, armature=0.01),
            (0.0, 0.0, -FOREARM),
            m_h,
            (0, 0, -c_h * 0.6),
            i_h,
            (GeomSpec("box", (0, 0, -HAND / 2), (0.02, 0.04, HAND / 2), name=p + "hand_geom"),),
            ((p + "hand", (0.0, 0.0, -HAND / 2)),),
        ),
    ]


def toro_description() -> RobotDescription:
    """The TORO-like humanoid (paper section 6 figures, de Leva 1996 segments).

    Returns:
        The robot description; its total mass is exactly 79.2 kg.
    """
    m_lt, _, i_lt = _segment("lower_trunk", 0.15)
    m_tr, _, i_tr = _segment("upper_middle_trunk", TORSO + NECK_ABOVE_SHOULDER)
    m_hd, c_hd, i_hd = _segment("head", HEAD)
    base_height = ANKLE_HEIGHT + SHANK + THIGH
    links: list[LinkSpec] = [
        LinkSpec(
            "pelvis",
            None,
            None,
            (0.0, 0.0, base_height),
            m_lt,
            (0.0, 0.0, 0.03),
            i_lt,
            (GeomSpec("box", (0, 0, 0.03), (0.09, 0.14, 0.07)),),
            (("pelvis_push", (0.0, 0.0, 0.03)),),
        ),
        LinkSpec(
            "torso",
            "pelvis",
            JointSpec("waist_yaw", (0, 0, 1), -1.0, 1.0, 150.0, armature=0.1),
            (0.0, 0.0, WAIST_ABOVE_HIP),
            m_tr,
            (0.0, 0.0, 0.5 * (TORSO + NECK_ABOVE_SHOULDER)),
            i_tr,
            (GeomSpec("box", (0, 0, TORSO / 2 + 0.02), (0.10, 0.16, TORSO / 2)),),
            (("imu", (0.0, 0.0, 0.25)),),
        ),
        LinkSpec(
            "head",
            "torso",
            None,
            (0.0, 0.0, TORSO + NECK_ABOVE_SHOULDER),
            m_hd,
            (0.0, 0.0, (1.0 - 0.5976) * HEAD),
            i_hd,
            (GeomSpec("sphere", (0, 0, HEAD - 0.11), (0.11,)),),
        ),
    ]
    del c_hd
    links += _leg("left") + _leg("right") + _arm("left") + _arm("right")
    desc = RobotDescription("toro_like", tuple(links), base_height)
    if not np.isclose(desc.total_mass, TOTAL_MASS_KG, rtol=1e-12):
        raise ModelDescriptionError(f"total mass {desc.total_mass} != {TOTAL_MASS_KG}")
    if len(desc.joints) != 25:
        raise ModelDescriptionError(f"{len(desc.joints)} actuated joints, expected 25")
    return desc


#: Nominal standing posture (bent knees) by joint name [rad]; others are 0.
STANDING_POSTURE: dict[str, float] = {
    "left_hip_pitch": -0.35,
    "left_knee": 0.70,
    "left_ankle_pitch": -0.35,
    "right_hip_pitch": -0.35,
    "right_knee": 0.70,
    "right_ankle_pitch": -0.35,
    "left_shoulder_roll": 0.15,
    "right_shoulder_roll": -0.15,
    "left_elbow": -0.4,
    "right_elbow": -0.4,
}
