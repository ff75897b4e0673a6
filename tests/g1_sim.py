"""Unitree G1 (example-robot-data) in MuJoCo for the tests: the model, pushed rollouts, truth.

Like tests/talos_sim.py and examples/talos_rollouts.py, for a robot that stands
on point contacts: ``g1_29dof_rev_1_0.urdf`` collides with the floor through 4
spheres (r = 5 mm) per ``*_ankle_roll_link`` (heel pair at x = -0.05 m,
y = ±0.025 m; toe pair at x = 0.12 m, y = ±0.03 m; z = -0.03 m), kept as they
are; every other link collides through its STL mesh (MuJoCo's convex hull),
with the floor only. A joint-PD stand holds slightly bent knees; a push on the
pelvis (or the shins) is applied and logged, and each run is written in the
rollout format of ``loaders/rollout.py``.

The truth comes from MuJoCo's state (never from ecmp_viz), in the
:class:`Truth` of examples/talos_rollouts.py plus, per foot and tick, which of
its 4 spheres touch the floor (``spheres_on``): a foot tips over its toes when
its heel spheres lift while the toe spheres stay down. The fall is the first
tick a non-foot geom touches the floor.
"""

from __future__ import annotations

import re
import sysconfig
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from talos_sim import talos_rollouts

G1_DIR = (
    Path(sysconfig.get_paths()["purelib"])
    / "cmeel.prefix/share/example-robot-data/robots/g1_description"
)
G1 = G1_DIR / "urdf" / "g1_29dof_rev_1_0.urdf"
FOOT_LINKS = {"left_foot": "left_ankle_roll_link", "right_foot": "right_ankle_roll_link"}
#: Physics step [s] (talos_rollouts.stance_spec's); rollouts log every 2nd step (500 Hz).
DT = talos_rollouts().DT
SETTLE_S = 0.5
#: The stance [rad], other joints 0: slightly bent knees, the CoM over the sole centre
#: after the PD sag (the RL default -0.1/0.3/-0.2 leaves this PD stand on its toes).
STANCE = {"hip_pitch": -0.15, "knee": 0.3, "ankle_pitch": -0.15}
KP_LEG, KD_LEG = 400.0, 10.0
KP, KD = 100.0, 4.0

Case = talos_rollouts().Case
PELVIS = ("pelvis",)

CASES = {
    c.name: c
    for c in (
        Case("quiet", 0.4, push_bodies=PELVIS),
        Case("push_survived", 0.8, push_N=(40.0, 0.0, 0.0), push_s=(0.2, 0.3), push_bodies=PELVIS),
        Case(
            "tip_forward",
            1.2,
            push_N=(250.0, 0.0, 0.0),
            push_s=(0.2, 0.3),
            push_bodies=PELVIS,
            expect_fall=True,
        ),
        # to the right (-y): the left foot lifts, the right one rolls on its outer spheres
        Case(
            "tip_sideways",
            1.4,
            push_N=(0.0, -250.0, 0.0),
            push_s=(0.2, 0.3),
            push_bodies=PELVIS,
            expect_fall=True,
        ),
        Case(
            "slide",
            1.3,
            push_N=(150.0, 0.0, 0.0),
            push_s=(0.2, 1.0),
            ramp=True,
            mu=0.1,
            push_bodies=("left_knee_link", "right_knee_link"),
            expect_fall=True,
        ),
    )
}


def urdf_for_mujoco(path: Path = G1) -> str:
    """The URDF text MuJoCo compiles: no comments or visuals, meshes from ``meshes/``."""
    txt = Path(path).read_text()
    txt = re.sub(r"<!--.*?-->", "", txt, flags=re.S)
    txt = re.sub(r"<visual>.*?</visual>", "", txt, flags=re.S)
    compiler = (
        f'<compiler meshdir="{G1_DIR / "meshes"}" strippath="true" '
        'discardvisual="true" fusestatic="false"/>'
    )
    return txt.replace("</robot>", f"<mujoco>{compiler}</mujoco></robot>")


def build_spec(mu: float = 1.0):
    """MuJoCo spec of G1 (not compiled, so tests can add sites and sensors): free base,
    sphere feet, mesh hulls elsewhere, PD actuators, floor.

    The settings of examples/talos_rollouts.build_model (``stance_spec``): foot
    spheres collide with the floor, all other geoms with the floor only.
    """
    import mujoco

    spec = mujoco.MjSpec.from_string(urdf_for_mujoco())
    legs = ("hip", "knee", "ankle", "waist")
    gains = lambda n: (KP_LEG, KD_LEG) if any(s in n for s in legs) else (KP, KD)  # noqa: E731
    talos_rollouts().stance_spec(spec, mu, set(FOOT_LINKS.values()), gains)
    return spec


def build_model(mu: float = 1.0):
    """:func:`build_spec`, compiled."""
    return build_spec(mu).compile()


def foot_spheres(m) -> dict[str, np.ndarray]:
    """Per foot: the (4,) geom ids of its collision spheres (MuJoCo's model)."""
    import mujoco

    out = {}
    for name, link in FOOT_LINKS.items():
        b = m.body(link).id
        out[name] = np.array(
            [
                g
                for g in range(m.ngeom)
                if m.geom_bodyid[g] == b and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
            ]
        )
    return out


def sphere_bottoms_link(m) -> dict[str, np.ndarray]:
    """Per foot: (4, 3) lowest points of its spheres in the link frame (MuJoCo's geom_pos)."""
    return {
        n: np.array([m.geom_pos[g] - [0, 0, m.geom_size[g][0]] for g in gs])
        for n, gs in foot_spheres(m).items()
    }


def p_link_sole(m) -> dict[str, np.ndarray]:
    """The point the rollout's wrenches are taken about: the mean of the sphere bottoms."""
    return {n: p.mean(axis=0) for n, p in sphere_bottoms_link(m).items()}


@dataclass
class G1Rollout:
    """A simulated case: rollout arrays, Talos-style :class:`Truth`, per-sphere contact."""

    case: object
    arrays: dict
    truth: object
    #: per foot: (T, 4) which spheres touch the floor, in :func:`foot_spheres` order.
    spheres_on: dict[str, np.ndarray]
    #: per foot: (4, 3) sphere bottoms in the link frame (same order).
    sphere_xyz: dict[str, np.ndarray]

    def save(self, directory: Path) -> Path:
        npz = Path(directory) / f"{self.case.name}.npz"
        np.savez(npz, **self.arrays)
        return npz

    def heel_toe_lift(self, foot: str, until_s: float | None = None) -> tuple[float, float]:
        """Fraction of the ticks with the foot loaded where only its toe (heel) spheres touch."""
        on, x = self.spheres_on[foot], self.sphere_xyz[foot][:, 0]
        toe, heel = x > x.mean(), x < x.mean()
        sel = on.any(axis=1)
        if until_s is not None:
            sel &= self.truth.t_s < until_s
        only_toe = on[:, toe].any(axis=1) & ~on[:, heel].any(axis=1)
        only_heel = on[:, heel].any(axis=1) & ~on[:, toe].any(axis=1)
        n = max(1, int(sel.sum()))
        return float((only_toe & sel).sum() / n), float((only_heel & sel).sum() / n)


def stance(m) -> np.ndarray:
    """Joint targets (MuJoCo joint order, root excluded) of :data:`STANCE`."""
    names = [m.joint(i).name for i in range(1, m.njnt)]
    return np.array(
        [next((v for k, v in STANCE.items() if n.endswith(f"_{k}_joint")), 0.0) for n in names]
    )


def standing(m, q_ref: np.ndarray):
    """MjData of G1 settled (SETTLE_S, unlogged) on its spheres under the PD stand."""
    import mujoco

    d = mujoco.MjData(m)
    d.qpos[3] = 1.0
    d.qpos[7:] = q_ref
    d.qpos[2] = 1.0
    mujoco.mj_forward(m, d)
    gs = np.concatenate(list(foot_spheres(m).values()))
    d.qpos[2] -= min(d.geom_xpos[g][2] - m.geom_size[g][0] for g in gs) - 0.0002
    d.ctrl[:] = q_ref[_actuated(m)]
    for _ in range(int(round(SETTLE_S / DT))):
        mujoco.mj_step(m, d)
    return d


def _actuated(m) -> np.ndarray:
    return np.array([m.jnt_qposadr[m.actuator_trnid[a, 0]] - 7 for a in range(m.nu)])


def simulate(case) -> G1Rollout:
    """Simulate ``case`` (a talos_rollouts ``Case``; its loop, :func:`run_case`)."""
    m = build_model(case.mu)
    q_ref = stance(m)
    d = standing(m, q_ref)
    feet = {n: m.body(b).id for n, b in FOOT_LINKS.items()}
    tags = {"policy": "pd-stand"}
    arrays, truth, on = talos_rollouts().run_case(
        m, d, case, q_ref[_actuated(m)], feet, p_link_sole(m), base="pelvis", tags=tags
    )
    spheres = foot_spheres(m)
    sph = {n: np.array([[g in o for g in spheres[n]] for o in on[n]]) for n in feet}
    return G1Rollout(case, arrays, truth, sph, sphere_bottoms_link(m))


def feet_toml(mu: float) -> str:
    """The ``import-rollout --feet`` file a G1 user writes: frames and μ, sizes from the model."""
    rows = [f'{n} = {{frame = "{link}", mu = {float(mu)!r}}}' for n, link in FOOT_LINKS.items()]
    return "[feet]\n" + "\n".join(rows) + "\n"
