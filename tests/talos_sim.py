"""Talos (example-robot-data) in MuJoCo for the tests: the model, a pushed rollout, its log.

The simulation follows tests/test_import_rollout.py (Talos from
example-robot-data, PD stand, a push on the base, contact forces summed per
foot from MuJoCo's contacts); the rollout is then imported with our importer,
so the viewer sees exactly what a user's imported log holds.
"""

from __future__ import annotations

import re
import sysconfig
from pathlib import Path

import numpy as np

TALOS_DIR = (
    Path(sysconfig.get_paths()["purelib"])
    / "cmeel.prefix/share/example-robot-data/robots/talos_data/robots"
)
TALOS = TALOS_DIR / "talos_reduced_box.urdf"
FEET = {"left_foot": {"frame": "leg_left_6_link"}, "right_foot": {"frame": "leg_right_6_link"}}
DT = 0.002


def talos_mujoco_model(mujoco):
    """Talos's URDF as a MuJoCo model: boxes for feet, free base, PD position actuators."""
    txt = TALOS.read_text()
    txt = re.sub(r"<!--.*?-->", "", txt, flags=re.S)
    txt = re.sub(r"<visual>.*?</visual>", "", txt, flags=re.S)
    txt = re.sub(r"<collision>(?:(?!</collision>).)*<mesh.*?</collision>", "", txt, flags=re.S)
    txt = re.sub(r"<(gazebo|transmission).*?</\1>", "", txt, flags=re.S)
    txt = txt.replace(
        "</robot>", '<mujoco><compiler discardvisual="true" fusestatic="false"/></mujoco></robot>'
    )
    spec = mujoco.MjSpec.from_string(txt)
    spec.worldbody.first_body().add_freejoint()
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5, 5, 0.1])
    for j in spec.joints:
        if j.type != mujoco.mjtJoint.mjJNT_FREE:
            spec.add_actuator(
                trntype=mujoco.mjtTrn.mjTRN_JOINT,
                target=j.name,
                gainprm=[800] + [0] * 9,
                biasprm=[0, -800, -40] + [0] * 7,
                biastype=mujoco.mjtBias.mjBIAS_AFFINE,
            )
    m = spec.compile()
    m.opt.timestep = DT
    return m


def talos_standing(mujoco, drop_m: float = 0.0005):
    """(model, data, foot body ids, base body id): Talos with its lowest sole ``drop_m`` up."""
    m = talos_mujoco_model(mujoco)
    d = mujoco.MjData(m)
    feet = [m.body("leg_left_6_link").id, m.body("leg_right_6_link").id]
    base = m.body("base_link").id
    d.qpos[2] = 1.2
    mujoco.mj_forward(m, d)
    zmin = min(
        d.geom_xpos[g][2] - m.geom_size[g][2] for g in range(m.ngeom) if m.geom_bodyid[g] in feet
    )
    d.qpos[2] -= zmin - drop_m
    mujoco.mj_forward(m, d)
    return m, d, feet, base


def talos_rollout_npz(out: Path, steps: int, push_N: float, push: slice) -> Path:
    """Simulate Talos standing and pushed along +x; write the rollout ``.npz``."""
    import mujoco

    m, d, feet, base = talos_standing(mujoco)
    boxes = []  # the sole of each foot: its largest-footprint collision box (as the importer)
    for b in feet:
        gs = [g for g in range(m.ngeom) if m.geom_bodyid[g] == b and m.geom_type[g] == 6]
        boxes.append(max(gs, key=lambda g: m.geom_size[g][0] * m.geom_size[g][1]))
    qpos, qvel, forces, pushes = [], [], [], []
    for k in range(steps):
        f_push = np.array([push_N, 0.0, 0.0]) if push.start <= k < push.stop else np.zeros(3)
        d.xfrc_applied[base, :3] = f_push
        mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        f = np.zeros((2, 6))
        for c in range(d.ncon):
            con = d.contact[c]
            fl = np.zeros(6)
            mujoco.mj_contactForce(m, d, c, fl)
            fw = con.frame.reshape(3, 3).T @ fl[:3]
            for j, b in enumerate(feet):
                sgn = int(m.geom_bodyid[con.geom2] == b) - int(m.geom_bodyid[con.geom1] == b)
                if sgn:  # world force and torque about the sole centre (SCHEMA.md)
                    g = boxes[j]
                    sole = d.geom_xpos[g] + d.geom_xmat[g].reshape(3, 3) @ [
                        0,
                        0,
                        -m.geom_size[g][2],
                    ]
                    f[j, :3] += sgn * fw
                    f[j, 3:] += sgn * np.cross(con.pos - sole, fw)
        qpos.append(d.qpos.copy())
        qvel.append(d.qvel.copy())
        forces.append(f)
        pushes.append(f_push)
    np.savez(
        out,
        qpos=np.array(qpos),
        qvel=np.array(qvel),
        time_s=DT * np.arange(1, steps + 1),
        joint_names=np.array([m.joint(i).name for i in range(1, m.njnt)]),
        contact_forces=np.array(forces),
        contact_names=np.array(["left_foot", "right_foot"]),
        push_force_N=np.array(pushes),
        policy=np.array("pd-stand"),
    )
    return out


def talos_log(out_dir: Path, steps: int = 250, push_N: float = 120.0) -> Path:
    """An imported Talos rollout log (``talos.mcap`` in ``out_dir``)."""
    from loaders.rollout import import_rollout

    src = talos_rollout_npz(out_dir / "talos.npz", steps, push_N, slice(60, 110))
    return import_rollout(src, TALOS, out_dir / "talos.mcap", feet=FEET)
