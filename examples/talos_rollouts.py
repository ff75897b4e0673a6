"""Talos (example-robot-data) rollouts simulated in MuJoCo, with the physics' own truth.

Makes the data for end-to-end tests of ``import-rollout`` + ``analyze`` (issue 11,
point 5): a joint-PD stance controller holds the SRDF ``half_sitting`` posture of
``talos_reduced_box.urdf`` on box feet (0.21 m x 0.13 m), a logged push or yaw
torque acts on the base, and each run is written as a rollout ``.npz`` in the
format of ``loaders/rollout.py`` (qpos with the MuJoCo w,x,y,z quaternion, qvel
with the body-frame base angular velocity, ``time_s``, the feet's world wrenches
about the sole centre, the push).

The truth comes from the MuJoCo state during the simulation, not from
ecmp_viz (see :class:`Truth`):

* per foot and tick: tilt angle of the sole vs the floor [rad], its rate
  (foot angular velocity perpendicular to the floor normal) [rad/s], the
  signed pitch (> 0: toes down, heel up, i.e. tipping over the toes) and roll,
  the slip speed (tangential velocity of the foot at the centroid of its floor
  contact points: zero while the foot rolls about an edge) [m/s], the yaw rate
  about the floor normal [rad/s], and whether it touches the floor;
* the fall: the first tick at which a geom that is not a foot touches the
  floor (MuJoCo's contact list; spheres are added on the pelvis, torso, head,
  elbows, hands and knees so that a falling robot lands on them);
* onsets: when each foot's tilt exceeded ``TILT_ONSET_RAD`` and its slip
  exceeded ``SLIP_ONSET_MPS`` (for ``ONSET_HOLD_S``), which foot did first.

Run ``python examples/talos_rollouts.py OUT_DIR`` to write every case
(``<case>.npz``, ``<case>.truth.json``, ``feet_mu<μ>.toml``); see examples/README.md.
"""

from __future__ import annotations

import argparse
import json
import re
import sysconfig
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

try:
    import mujoco
except ImportError:  # pragma: no cover - mujoco is a dependency of the project
    mujoco = None

DATA = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix/share/example-robot-data"
DATA = DATA / "robots" / "talos_data"
TALOS = DATA / "robots" / "talos_reduced_box.urdf"
SRDF = DATA / "srdf" / "talos.srdf"
FOOT_LINKS = {"left_foot": "leg_left_6_link", "right_foot": "leg_right_6_link"}
#: Sole centre in the foot link frame [m]: bottom face of the collision box (z -0.1, 0.02 thick).
P_LINK_SOLE = np.array([0.0, 0.0, -0.11])
#: Physics step [s] (SIM-NOTES.md) and logging decimation (log at 1/(DT*LOG_EVERY) Hz).
DT = 0.001
LOG_EVERY = 2
#: Unlogged settling before t = 0 [s].
SETTLE_S = 1.0
#: Stance PD gains [N·m/rad], [N·m·s/rad] (legs, rest).
KP_LEG, KD_LEG = 3000.0, 100.0
KP, KD = 800.0, 20.0
#: Onset thresholds of the truth.
TILT_ONSET_RAD = np.deg2rad(1.0)
SLIP_ONSET_MPS = 0.02
ONSET_HOLD_S = 0.02
#: The fall is under way from: base tilted this much, or the base this low (fraction).
FALLING_TILT_RAD = np.deg2rad(30.0)
FALLING_HEIGHT_FRAC = 0.8
#: Spheres added for the fall rule: (body, radius [m], offset in the body frame [m]).
BUMPERS = (
    ("base_link", 0.15, (0.0, 0.0, 0.0)),
    ("torso_2_link", 0.18, (0.0, 0.0, 0.25)),
    ("head_2_link", 0.12, (0.0, 0.0, 0.1)),
    ("arm_left_4_link", 0.06, (0.0, 0.0, 0.0)),
    ("arm_right_4_link", 0.06, (0.0, 0.0, 0.0)),
    ("arm_left_7_link", 0.06, (0.0, 0.0, 0.0)),
    ("arm_right_7_link", 0.06, (0.0, 0.0, 0.0)),
    ("leg_left_4_link", 0.07, (0.0, 0.0, 0.0)),
    ("leg_right_4_link", 0.07, (0.0, 0.0, 0.0)),
)


@dataclass(frozen=True)
class Case:
    """One rollout to simulate.

    Attributes:
        name: file stem.
        duration_s: simulated time [s].
        push_N: force on the base [N] (world) during ``push_s`` = (start, end) [s]
            (``ramp``: rising linearly from 0 to ``push_N`` over the window), split
            evenly over ``push_bodies`` (at their CoMs; logged at their mean CoM).
        torque_Nm: torque on the base [N·m] (world) during the same window.
        mu: floor (and feet) friction coefficient.
        with_forces: write the feet's contact wrenches into the rollout.
        foot_length_m: ((contact name, sole length [m]), ...): feet made longer or
            shorter than the URDF's 0.21 m, about the sole centre (what-if runs).
        posture: ((joint, offset [rad]), ...) added to the PD targets with the weight
            :func:`posture_weight` over ``posture_s`` = (start, reached, leave, back) [s]:
            a squat or a bow the robot comes back from.
        expect_fall: what the case is meant to show (checked against the truth by tests).
    """

    name: str
    duration_s: float
    push_N: tuple[float, float, float] = (0.0, 0.0, 0.0)
    torque_Nm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    push_s: tuple[float, float] = (0.3, 0.4)
    ramp: bool = False
    push_bodies: tuple[str, ...] = ("base_link",)
    mu: float = 1.0
    with_forces: bool = True
    expect_fall: bool = False
    foot_length_m: tuple[tuple[str, float], ...] = ()
    posture: tuple[tuple[str, float], ...] = ()
    posture_s: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)


def _legs(hip: float, knee: float, ankle: float) -> tuple[tuple[str, float], ...]:
    """Both legs' pitch offsets (hip, knee, ankle) from half_sitting [rad]."""
    return tuple(
        (f"leg_{side}_{k}_joint", v)
        for side in ("left", "right")
        for k, v in ((3, hip), (4, knee), (5, ankle))
    )


def posture_weight(t: float, window: tuple[float, float, float, float]) -> float:
    """0 → 1 (cosine) over [t0, t1], 1 until t2, 1 → 0 over [t2, t3] (``Case.posture_s``)."""
    t0, t1, t2, t3 = window
    if t <= t0 or t >= t3:
        return 0.0
    if t < t1:
        return 0.5 - 0.5 * float(np.cos(np.pi * (t - t0) / (t1 - t0)))
    if t <= t2:
        return 1.0
    return 0.5 + 0.5 * float(np.cos(np.pi * (t - t2) / (t3 - t2)))


CASES = {
    c.name: c
    for c in (
        Case("quiet", 1.0),
        Case("push_survived", 1.5, push_N=(80.0, 0.0, 0.0)),
        Case("tip_forward", 2.5, push_N=(450.0, 0.0, 0.0), expect_fall=True),
        Case("tip_backward", 2.5, push_N=(-450.0, 0.0, 0.0), expect_fall=True),
        # to the right (-y): the left foot lifts off, the right one rolls over its outer edge
        Case("tip_sideways", 2.0, push_N=(0.0, -700.0, 0.0), expect_fall=True),
        # μ = 0.1, a rising push at the shins: the feet slide forward from ~90 N
        # (μ m g) with the CoP mid-foot; the push's moment about the CoM then brings
        # the CoP to the heels while they still slide, and the robot falls on its back.
        Case(
            "slide",
            2.5,
            push_N=(400.0, 0.0, 0.0),
            push_s=(0.3, 1.3),
            ramp=True,
            mu=0.1,
            push_bodies=("leg_left_4_link", "leg_right_4_link"),
            expect_fall=True,
        ),
        Case(
            "tip_forward_noforce",
            2.5,
            push_N=(450.0, 0.0, 0.0),
            with_forces=False,
            expect_fall=True,
        ),
        Case("twist", 1.5, torque_Nm=(0.0, 0.0, 70.0), push_s=(0.3, 0.6), mu=0.3),
        # deep postures on the feet that the robot comes back from (no fall): the offsets
        # keep the CoM over the feet (kinematics, both soles flat): a squat with the pelvis
        # level and the CoM at ~0.67 of its height; a bow with the pelvis pitched ~60°
        # and the CoM at ~0.81 of its height
        Case("squat", 2.2, posture=_legs(-0.75, 1.5, -0.75), posture_s=(0.1, 0.9, 1.2, 2.0)),
        Case("bow", 2.2, posture=_legs(-1.5, 0.1, 0.35), posture_s=(0.1, 0.9, 1.2, 2.0)),
    )
}


def half_sitting() -> dict[str, float]:
    """The SRDF ``half_sitting`` joint angles [rad] by joint name (root excluded)."""
    root = ET.parse(SRDF).getroot()
    for gs in root.iter("group_state"):
        if gs.get("name") == "half_sitting":
            return {
                j.get("name"): float(j.get("value"))
                for j in gs.iter("joint")
                if j.get("name") != "root_joint" and len(j.get("value", "").split()) == 1
            }
    raise KeyError("no half_sitting group_state in " + str(SRDF))


def urdf_for_mujoco(path: Path) -> str:
    """The URDF text MuJoCo compiles: no comments, visuals, mesh collisions, gazebo tags."""
    txt = Path(path).read_text()
    txt = re.sub(r"<!--.*?-->", "", txt, flags=re.S)
    txt = re.sub(r"<visual>.*?</visual>", "", txt, flags=re.S)
    txt = re.sub(r"<collision>(?:(?!</collision>).)*<mesh.*?</collision>", "", txt, flags=re.S)
    txt = re.sub(r"<(gazebo|transmission).*?</\1>", "", txt, flags=re.S)
    return txt.replace(
        "</robot>", '<mujoco><compiler discardvisual="true" fusestatic="false"/></mujoco></robot>'
    )


def build_model(mu: float = 1.0, foot_length_m: tuple[tuple[str, float], ...] = ()):
    """MuJoCo model of Talos from the URDF: free base, box feet, PD actuators, floor.

    Contact settings of SIM-NOTES.md (condim 3, impratio 10, step ``DT``) except
    two, measured in quiet stance here: with SIM-NOTES' solref 0.005 1, solimp
    0.99 0.99 0.001 these PD-held feet rock on their corners for ever (single-tick
    drops of f_z from 450 to 160 N, the CoP jumping to the sole edge, |f_t|/f_z
    0.9); an over-damped contact (solref 0.005 2, solimp 0.9 0.95 0.001) stands
    still (f_z std 0.3 N, CoP within 2.5 cm). And on μ = 0.1 the pyramidal cone
    still chatters (|f_t| = μ f_z and f_z down to 32 N at single ticks) where the
    elliptic cone (|f_t| <= μ f_z) does not (|f_t|/f_z <= 0.03). implicitfast integrator.
    Non-foot geoms (and the added ``BUMPERS``) collide with the floor only.
    """
    spec = mujoco.MjSpec.from_string(urdf_for_mujoco(TALOS))
    gains = lambda name: (KP_LEG, KD_LEG) if name.startswith("leg_") else (KP, KD)  # noqa: E731
    stance_spec(spec, mu, set(FOOT_LINKS.values()), gains, BUMPERS)
    m = spec.compile()
    for name, length in foot_length_m:
        bid = m.body(FOOT_LINKS[name]).id
        for g in range(m.ngeom):
            if m.geom_bodyid[g] == bid and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
                m.geom_size[g][0] = 0.5 * float(length)
    return m


def stance_spec(spec, mu: float, feet: set[str], gains, bumpers=()) -> None:
    """Make a robot's MjSpec (from its URDF) a PD stand on a floor, as :func:`build_model`.

    A free base; step ``DT``, elliptic cone, impratio 10, implicitfast; a floor
    ``"floor"``; the geoms of the ``feet`` bodies collide with it, all others
    (and the ``bumpers``: (body, radius, offset) massless spheres) with the floor
    only; every geom condim 3, friction ``mu``, solref 0.005 2, solimp 0.9 0.95
    0.001; one position actuator per joint, ``gains(joint name) -> (kp, kd)``.
    """
    spec.worldbody.first_body().add_freejoint()
    spec.option.timestep = DT
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    floor = spec.worldbody.add_geom(
        type=mujoco.mjtGeom.mjGEOM_PLANE, size=[10, 10, 0.1], name="floor"
    )
    floor.contype, floor.conaffinity = 1, 3
    for g in spec.geoms:
        if g.name == "floor":
            continue
        if g.parent.name in feet:
            g.contype, g.conaffinity = 1, 1
        else:
            g.contype, g.conaffinity = 2, 0
    for body, r, off in bumpers:
        g = spec.body(body).add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[r, 0, 0], pos=off)
        g.contype, g.conaffinity = 2, 0
        g.mass = 0.0
    for g in spec.geoms:
        g.condim = 3
        g.friction = [mu, 0.005, 0.0001]
        g.solref = [0.005, 2.0]
        g.solimp = [0.9, 0.95, 0.001, 0.5, 2.0]
    for j in spec.joints:
        if j.type == mujoco.mjtJoint.mjJNT_FREE:
            continue
        kp, kd = gains(j.name)
        spec.add_actuator(
            name=j.name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            target=j.name,
            gainprm=[kp] + [0] * 9,
            biasprm=[0, -kp, -kd] + [0] * 7,
            biastype=mujoco.mjtBias.mjBIAS_AFFINE,
        )


@dataclass
class Truth:
    """What the physics says happened (from MuJoCo's state, never from ecmp_viz).

    Per-foot arrays are (T,) at the logged ticks ``t_s`` [s]; NaN where the foot
    does not touch the floor (slip, yaw rate).

    Attributes:
        tilt_rad: angle between the sole normal and the floor normal.
        tilt_rate_radps: |foot angular velocity perpendicular to the floor normal|.
        pitch_rad: signed tilt about the sole's y axis (> 0: toes down, heel up).
        roll_rad: signed tilt about the sole's x axis (> 0: outer... left edge up).
        slip_mps: tangential speed of the foot at the centroid of its floor contacts.
        yaw_rate_radps: foot angular velocity along the floor normal.
        in_contact: the foot's box touches the floor.
        R_world_sole: (T, 3, 3) sole orientation (columns: toe direction, left, normal).
        fall_time_s: first tick a non-foot geom touches the floor (None: no fall).
        fall_geom: the body whose geom touched first.
        base_height_m: base (pelvis) height.
        base_tilt_rad: angle of the base z axis from its initial direction.
        com_height_m: whole-body CoM height.
        push_s: window of the applied push/torque.
    """

    t_s: np.ndarray
    tilt_rad: dict[str, np.ndarray]
    tilt_rate_radps: dict[str, np.ndarray]
    pitch_rad: dict[str, np.ndarray]
    roll_rad: dict[str, np.ndarray]
    slip_mps: dict[str, np.ndarray]
    yaw_rate_radps: dict[str, np.ndarray]
    in_contact: dict[str, np.ndarray]
    R_world_sole: dict[str, np.ndarray]
    base_height_m: np.ndarray
    base_tilt_rad: np.ndarray
    com_height_m: np.ndarray
    fall_time_s: float | None
    fall_geom: str | None
    push_s: tuple[float, float]
    onsets: dict = field(default_factory=dict)

    def onset(self, signal: dict[str, np.ndarray], thr: float, until_s: float | None = None):
        """Per foot: first t [s] at which ``signal`` > thr holds for ONSET_HOLD_S (None: never).

        Only ticks before ``until_s`` (e.g. the fall) are considered.
        """
        hold = max(1, int(round(ONSET_HOLD_S / np.median(np.diff(self.t_s)))))
        out: dict[str, float | None] = {}
        for foot, x in signal.items():
            above = np.nan_to_num(x, nan=0.0) > thr
            if until_s is not None:
                above &= self.t_s < until_s
            run = np.convolve(above.astype(int), np.ones(hold, int), "valid") == hold
            idx = np.flatnonzero(run)
            out[foot] = float(self.t_s[idx[0]]) if len(idx) else None
        return out

    def liftoff(self) -> dict[str, float | None]:
        """When each foot left the floor (no floor contact for ONSET_HOLD_S) before the fall."""
        off = {n: (~v).astype(float) for n, v in self.in_contact.items()}
        return self.onset(off, 0.5, self.fall_time_s)

    def tilt_onset(self) -> dict[str, float | None]:
        """When each foot's tilt exceeded TILT_ONSET_RAD (held ONSET_HOLD_S) before the fall."""
        return self.onset(self.tilt_rad, TILT_ONSET_RAD, self.fall_time_s)

    def slip_onset(self) -> dict[str, float | None]:
        """When each foot slid faster than SLIP_ONSET_MPS (held ONSET_HOLD_S) before the fall."""
        return self.onset(self.slip_mps, SLIP_ONSET_MPS, self.fall_time_s)

    def cop_sole_m(self, contact_forces: np.ndarray, min_fz_N: float = 20.0) -> np.ndarray:
        """(T, feet, 2) CoP in the sole frame [m] from the rollout's wrenches (NaN if unloaded).

        ``contact_forces`` (T, feet, 6) are world wrenches about the sole centre:
        in the sole frame, CoP = (-τ_y, τ_x) / f_z.
        """
        out = np.full(contact_forces.shape[:2] + (2,), np.nan)
        for j, foot in enumerate(self.R_world_sole):
            R = self.R_world_sole[foot]
            f = np.einsum("kji,kj->ki", R, contact_forces[:, j, :3])
            tau = np.einsum("kji,kj->ki", R, contact_forces[:, j, 3:])
            ok = f[:, 2] > min_fz_N
            out[ok, j, 0] = -tau[ok, 1] / f[ok, 2]
            out[ok, j, 1] = tau[ok, 0] / f[ok, 2]
        return out

    def falling_from_s(self) -> float | None:
        """When the fall was under way: base tilt > FALLING_TILT_RAD or base height below
        FALLING_HEIGHT_FRAC of its initial value, before the fall (None: no fall)."""
        if self.fall_time_s is None:
            return None
        z0 = self.base_height_m[0]
        k = np.flatnonzero(
            (self.base_tilt_rad > FALLING_TILT_RAD)
            | (self.base_height_m < FALLING_HEIGHT_FRAC * z0)
        )
        return float(min(self.t_s[k[0]], self.fall_time_s)) if len(k) else self.fall_time_s

    def to_json(self) -> dict:
        """Scalars and onsets (the per-tick arrays stay in memory)."""

        def first(d):
            ts = {k: v for k, v in d.items() if v is not None}
            return None if not ts else min(ts, key=ts.get)

        tilt, slip = self.tilt_onset(), self.slip_onset()
        return {
            "fall_time_s": self.fall_time_s,
            "falling_from_s": self.falling_from_s(),
            "fall_geom": self.fall_geom,
            "push_s": list(self.push_s),
            "tilt_onset_s": tilt,
            "slip_onset_s": slip,
            "first_tilt": first(tilt),
            "first_slip": first(slip),
            "max_tilt_rad": {k: float(np.nanmax(v)) for k, v in self.tilt_rad.items()},
            "max_slip_mps": {k: float(np.nanmax(v, initial=0.0)) for k, v in self.slip_mps.items()},
            "max_abs_yaw_rate_radps": {
                k: float(np.nanmax(np.abs(v), initial=0.0)) for k, v in self.yaw_rate_radps.items()
            },
            "rules": {
                "fall": "first tick a non-foot geom touches the floor (MuJoCo contact list)",
                "falling_from": f"base tilt > {np.degrees(FALLING_TILT_RAD):g} deg or base "
                f"height < {FALLING_HEIGHT_FRAC:g} x initial",
                "tilt_onset_rad": float(TILT_ONSET_RAD),
                "slip_onset_mps": SLIP_ONSET_MPS,
                "hold_s": ONSET_HOLD_S,
            },
        }


@dataclass
class Rollout:
    """A simulated case: the rollout arrays (``np.savez``-ready) and the physics truth."""

    case: Case
    arrays: dict
    truth: Truth

    def save(self, directory: str | Path) -> tuple[Path, Path]:
        """Write ``<name>.npz`` and ``<name>.truth.json`` into ``directory``."""
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        npz, js = d / f"{self.case.name}.npz", d / f"{self.case.name}.truth.json"
        np.savez(npz, **self.arrays)
        js.write_text(json.dumps(self.truth.to_json(), indent=1))
        return npz, js


def feet_spec(mu: float) -> dict[str, dict]:
    """The ``feet`` mapping of import_rollout for these rollouts (sizes from the URDF box)."""
    return {name: {"frame": link, "mu": float(mu)} for name, link in FOOT_LINKS.items()}


def feet_toml(mu: float) -> str:
    """The same mapping as the TOML file of ``ecmp-viz import-rollout --feet``."""
    rows = [f'{n} = {{frame = "{s["frame"]}", mu = {s["mu"]!r}}}' for n, s in feet_spec(mu).items()]
    return "[feet]\n" + "\n".join(rows) + "\n"


def _standing(m, q_ref: np.ndarray, ctrl: np.ndarray):
    d = mujoco.MjData(m)
    d.qpos[3] = 1.0
    d.qpos[7:] = q_ref
    d.qpos[2] = 1.2
    mujoco.mj_forward(m, d)
    feet = [m.body(b).id for b in FOOT_LINKS.values()]
    zmin = min(
        d.geom_xpos[g][2] - m.geom_size[g][2] for g in range(m.ngeom) if m.geom_bodyid[g] in feet
    )
    d.qpos[2] -= zmin - 0.0002
    d.ctrl[:] = ctrl
    for _ in range(int(round(SETTLE_S / DT))):  # let the PD sag and the contacts settle
        mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    return d


def simulate(case: Case) -> Rollout:
    """Simulate ``case`` and return its rollout arrays and truth."""
    if mujoco is None:
        raise RuntimeError("mujoco is not installed")
    m = build_model(case.mu, case.foot_length_m)
    hs = half_sitting()
    names = [m.joint(i).name for i in range(1, m.njnt)]
    q_ref = np.array([hs.get(n, 0.0) for n in names])
    act_dof = np.array([m.jnt_qposadr[m.actuator_trnid[a, 0]] - 7 for a in range(m.nu)])
    ctrl = q_ref[act_dof]
    d = _standing(m, q_ref, ctrl)
    feet = {n: m.body(b).id for n, b in FOOT_LINKS.items()}
    arrays, truth, _ = run_case(
        m,
        d,
        case,
        ctrl,
        feet,
        {n: P_LINK_SOLE for n in feet},
        base="base_link",
        tags={"policy": "pd-half-sitting", "seed": 0},
    )
    return Rollout(case, arrays, truth)


def run_case(
    m, d, case: Case, ctrl, feet: dict, p_link_sole: dict, base: str, tags: dict
) -> tuple[dict, Truth, dict[str, list[tuple[int, ...]]]]:
    """Run ``case`` on any robot from its settled state ``d``: the rollout and the truth.

    Args:
        ctrl: PD targets held every step (plus ``case.posture``, weighted by
            :func:`posture_weight`); feet: contact name -> foot body id;
        p_link_sole: contact name -> the point (foot body frame) the wrenches are
            taken about; base: the base body's name (tilt, height, torque);
        tags: 0-d arrays for the rollout (``policy``, ``seed``; ``task`` is the case).

    Returns:
        (arrays, truth, per foot and logged tick: the ids of its geoms on the floor).
    """
    names = [m.joint(i).name for i in range(1, m.njnt)]
    # Case.posture: offsets of the PD targets, per actuator (a joint's actuator by name)
    offset = dict(case.posture)
    dctrl = np.array([offset.get(m.joint(m.actuator_trnid[a, 0]).name, 0.0) for a in range(m.nu)])
    base_id = m.body(base).id
    push_ids = [m.body(b).id for b in case.push_bodies]
    foot_ids = dict(feet)
    floor = m.geom("floor").id
    dt = m.opt.timestep
    nsteps = int(round(case.duration_s / dt))
    rec = {k: [] for k in ("qpos", "qvel", "t", "wrench", "push", "point")}
    keys = ("tilt", "rate", "pitch", "roll", "slip", "yaw", "on", "R")
    tr: dict[str, dict[str, list]] = {k: {n: [] for n in foot_ids} for k in keys}
    geoms_on: dict[str, list[tuple[int, ...]]] = {n: [] for n in foot_ids}
    zb: list[float] = []
    tilt_b: list[float] = []
    zc: list[float] = []
    z0_base = d.xmat[base_id].reshape(3, 3)[:, 2].copy()
    fall_t, fall_geom = None, None
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for k in range(nsteps):
        t = k * dt
        t0, t1 = case.push_s
        gain = 0.0 if not t0 <= t < t1 else (t - t0) / (t1 - t0) if case.ramp else 1.0
        f_push = gain * np.array(case.push_N)
        for b in push_ids:
            d.xfrc_applied[b, :3] = f_push / len(push_ids)
        d.xfrc_applied[base_id, 3:] = gain * np.array(case.torque_Nm)
        d.ctrl[:] = ctrl + posture_weight(t, case.posture_s) * dctrl
        q0, v0 = d.qpos.copy(), d.qvel.copy()
        # mj_step runs the forward pass on (q0, v0) and then integrates: after it,
        # d.xpos/xmat/contact/efc_force still describe the state (q0, v0).
        mujoco.mj_step(m, d)
        if fall_t is None:
            for c in d.contact[: d.ncon]:
                other = c.geom2 if c.geom1 == floor else c.geom1 if c.geom2 == floor else None
                if other is not None and m.geom_bodyid[other] not in foot_ids.values():
                    fall_t, fall_geom = t, m.body(m.geom_bodyid[other]).name
                    break
        if k % LOG_EVERY:
            continue
        wr = np.zeros((len(foot_ids), 6))
        cpts: dict[int, list] = {b: [] for b in foot_ids.values()}
        cgeoms: dict[int, list[int]] = {b: [] for b in foot_ids.values()}
        for i, c in enumerate(d.contact[: d.ncon]):
            if floor not in (c.geom1, c.geom2):
                continue
            fg = c.geom2 if c.geom1 == floor else c.geom1
            b = m.geom_bodyid[fg]
            if b not in cpts:
                continue
            fl = np.zeros(6)
            mujoco.mj_contactForce(m, d, i, fl)
            f_w = c.frame.reshape(3, 3).T @ fl[:3] * (1.0 if c.geom2 == fg else -1.0)
            j = list(foot_ids.values()).index(b)
            p_sole = d.xpos[b] + d.xmat[b].reshape(3, 3) @ p_link_sole[list(foot_ids)[j]]
            wr[j, :3] += f_w
            wr[j, 3:] += np.cross(c.pos - p_sole, f_w)
            cpts[b].append(c.pos.copy())
            cgeoms[b].append(int(fg))
        for n, b in foot_ids.items():
            R = d.xmat[b].reshape(3, 3)
            nz = R[:, 2]
            mujoco.mj_jacBody(m, d, None, jacr, b)
            w = jacr @ v0
            tr["R"][n].append(R.copy())
            tr["tilt"][n].append(float(np.arccos(np.clip(nz[2], -1.0, 1.0))))
            tr["rate"][n].append(float(np.linalg.norm(w[:2])))
            tr["pitch"][n].append(float(np.arcsin(np.clip(-R[2, 0], -1.0, 1.0))))
            tr["roll"][n].append(float(np.arctan2(R[2, 1], R[2, 2])))
            on = bool(cpts[b])
            tr["on"][n].append(on)
            geoms_on[n].append(tuple(sorted(set(cgeoms[b]))))
            if on:
                pc = np.mean(cpts[b], axis=0)
                mujoco.mj_jac(m, d, jacp, None, pc, b)
                v = jacp @ v0
                tr["slip"][n].append(float(np.linalg.norm(v[:2])))
                tr["yaw"][n].append(float(w[2]))
            else:
                tr["slip"][n].append(np.nan)
                tr["yaw"][n].append(np.nan)
        rec["qpos"].append(q0)
        rec["qvel"].append(v0)
        rec["t"].append(t)
        rec["wrench"].append(wr)
        rec["push"].append(f_push)
        rec["point"].append(d.xipos[push_ids].mean(axis=0))
        zb.append(float(q0[2]))
        zc.append(float(d.subtree_com[0][2]))
        zbase = d.xmat[base_id].reshape(3, 3)[:, 2]
        tilt_b.append(float(np.arccos(np.clip(zbase @ z0_base, -1.0, 1.0))))
    arrays = {
        "qpos": np.array(rec["qpos"]),
        "qvel": np.array(rec["qvel"]),
        "time_s": np.array(rec["t"]),
        "joint_names": np.array(names),
        "push_force_N": np.array(rec["push"]),
        "push_point_m": np.array(rec["point"]),
        "task": np.array(case.name),
        **{k: np.array(v) for k, v in tags.items()},
    }
    if case.with_forces:
        arrays["contact_forces"] = np.array(rec["wrench"])
        arrays["contact_names"] = np.array(list(foot_ids))
    a = lambda key: {n: np.array(v, dtype=float) for n, v in tr[key].items()}  # noqa: E731
    truth = Truth(
        t_s=arrays["time_s"],
        tilt_rad=a("tilt"),
        tilt_rate_radps=a("rate"),
        pitch_rad=a("pitch"),
        roll_rad=a("roll"),
        slip_mps=a("slip"),
        yaw_rate_radps=a("yaw"),
        in_contact={n: np.array(v, dtype=bool) for n, v in tr["on"].items()},
        R_world_sole=a("R"),
        base_height_m=np.array(zb),
        base_tilt_rad=np.array(tilt_b),
        com_height_m=np.array(zc),
        fall_time_s=fall_t,
        fall_geom=fall_geom,
        push_s=case.push_s,
    )
    return arrays, truth, geoms_on


def main(argv: list[str] | None = None) -> int:
    """Write every case (or the named ones) into OUT_DIR: npz, truth json, feet TOML."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out_dir", type=Path)
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated: " + ",".join(CASES))
    args = ap.parse_args(argv)
    for name in args.cases.split(","):
        if name not in CASES:
            ap.error(f"unknown case {name!r} (valid: {', '.join(CASES)})")
        r = simulate(CASES[name])
        npz, _js = r.save(args.out_dir)
        toml = args.out_dir / f"feet_mu{r.case.mu:g}.toml"
        toml.write_text(feet_toml(r.case.mu))
        j = r.truth.to_json()
        print(f"{npz}  fall {j['fall_time_s']}  tilt {j['tilt_onset_s']}  slip {j['slip_onset_s']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
