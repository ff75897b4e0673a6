"""MuJoCo world around the TORO-like robot: floor, wedge, roller board, bar; pushes.

The robot comes from the same description as ``assets/toro/toro.xml``
(:func:`ecmp_viz.model.export.to_mjcf`); the world elements are added with
``mujoco.MjSpec``. World geoms carry ``priority=1`` so that their friction
coefficient, not the robot's, is the one MuJoCo uses in a contact.

Paper experiments: #1 one foot on a wedge (non-coplanar feet), #2 a roller
board sliding on the floor with μ = 0.09, #4 a vertical bar for the right hand
with the contact point at (0.3, −0.6, 1.1) m.

The roller board is moved in one of two ways (``WorldConfig.board_drive``):
``"force"``, a board push is a force on the free board, which then slides on
its floor friction (and under the feet's forces); ``"velocity"``, the board is
accelerated under the robot: the board rides on horizontal slides (no floor
contact, no vertical or rotational play) and a stiff servo (:func:`drive_board`)
makes it follow the velocity profile v(t) = (1/m_robot) ∫ f_push dt, so that
the push's force f_push(t) is exactly the force that would carry the robot
along rigidly (in the board's frame, the robot feels −f_push as an inertial
disturbance), and the board keeps the final velocity after the push.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ecmp_viz.model.export import to_mjcf
from ecmp_viz.model.toro import toro_description
from ecmp_viz.sim.scene import (
    BAR_CONTACT_POINT,
    BAR_RADIUS_M,
    BOARD_DRIVES,
    Push,
    WorldConfig,
    WorldConfigError,
    sole_targets,
)

__all__ = [
    "BAR_CONTACT_POINT",
    "BAR_RADIUS_M",
    "BOARD_DRIVES",
    "BOARD_SERVO_GAIN_PER_S",
    "Push",
    "WorldConfig",
    "WorldConfigError",
    "apply_push",
    "board_velocity",
    "build_spec",
    "build_world",
    "drive_board",
    "sole_targets",
]

#: Velocity gain of the board servo of :func:`drive_board` [1/s] (K·dt = 0.5 at 1 ms).
BOARD_SERVO_GAIN_PER_S = 500.0


def _quat_wxyz(R: np.ndarray) -> list[float]:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).reshape(9))
    return list(q)


def build_spec(config: WorldConfig) -> mujoco.MjSpec:
    """The MjSpec of robot + world (compile with ``.compile()``)."""
    spec = mujoco.MjSpec.from_string(to_mjcf(toro_description()))
    wb = spec.worldbody
    light = wb.add_light()
    light.pos = [0, 0, 4]
    light.dir = [0, 0, -1]

    def world_geom(body, **kw):
        g = body.add_geom()
        g.contype, g.conaffinity, g.priority = 0, 1, 1
        g.condim = 3
        g.solref = [0.005, 1.0]
        g.solimp = [0.99, 0.99, 0.001, 0.5, 2.0]
        for k, val in kw.items():
            setattr(g, k, val)
        return g

    floor = world_geom(wb, name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[10, 10, 0.1])
    floor.friction = [config.floor_mu, 0.005, 0.0001]
    floor.conaffinity = 1 | 2
    floor.rgba = [0.55, 0.6, 0.65, 1]

    if config.wedge_deg != 0.0:
        p, R = sole_targets(config)[config.wedge_foot]
        half = np.array([0.25, 0.08, 0.06])
        centre = p - R[:, 2] * half[2]
        world_geom(
            wb,
            name="wedge",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=list(half),
            pos=list(centre),
            quat=_quat_wxyz(R),
            friction=[config.floor_mu, 0.005, 0.0001],
            rgba=[0.8, 0.6, 0.4, 1],
        )

    if config.roller_board:
        board = wb.add_body(name="roller_board", pos=[0.02, 0, config.board_height_m / 2])
        if config.board_drive == "velocity":
            # a guided board (the floor under the robot moves): horizontal slides only,
            # no vertical or rotational play to rattle the feet's contacts
            for axis, name in (([1, 0, 0], "x"), ([0, 1, 0], "y")):
                j = board.add_joint(name=f"roller_board_{name}")
                j.type = mujoco.mjtJoint.mjJNT_SLIDE
                j.axis = axis
                j.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        else:
            board.add_freejoint(name="roller_board_root")
        h = config.board_height_m / 2
        # bottom: only touches the floor (bit 2), with the board's low friction
        bottom = world_geom(
            board,
            name="board_bottom",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.35, 0.3, h],
            mass=config.board_mass_kg,
        )
        bottom.contype, bottom.conaffinity, bottom.priority = 2, 0, 2
        if config.board_drive == "velocity":
            bottom.contype = 0  # guided: held by its slides, not by the floor
        bottom.friction = [config.board_mu, 0.005, 0.0001]
        # top skin: what the feet touch, floor-like friction
        top = world_geom(
            board,
            name="board_top",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.35, 0.3, 0.001],
            pos=[0, 0, h - 0.001],
            mass=1e-3,
            friction=[config.floor_mu, 0.005, 0.0001],
            rgba=[0.5, 0.3, 0.2, 1],
        )
        top.contype = 0

    if config.bar:
        # the hand holds the bar on its side facing the robot (contact normal −x)
        axis = BAR_CONTACT_POINT + np.array([BAR_RADIUS_M, 0.0, 0.0])
        bar = world_geom(
            wb,
            name="bar",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[BAR_RADIUS_M, 1.0, 0],
            pos=[axis[0], axis[1], 1.0],
            rgba=[0.8, 0.8, 0.85, 1],
        )
        bar.conaffinity = 0  # the grasp is the connect equality below, not a collision
        eq = spec.add_equality()
        eq.name = "right_hand_grasp"
        eq.type = mujoco.mjtEq.mjEQ_CONNECT
        eq.objtype = mujoco.mjtObj.mjOBJ_SITE
        eq.name1, eq.name2 = "right_hand", "bar_grasp"
        eq.active = False
        eq.solref = [0.005, 1.0]
        eq.solimp = [0.99, 0.99, 0.001, 0.5, 2.0]
        site = wb.add_site(name="bar_grasp", pos=list(BAR_CONTACT_POINT))
        site.size = [0.015, 0, 0]
    return spec


def build_world(config: WorldConfig | None = None) -> mujoco.MjModel:
    """Compile robot + world."""
    return build_spec(config or WorldConfig()).compile()


def apply_push(
    m: mujoco.MjModel, d: mujoco.MjData, push: Push | None, t: float, site: str = "pelvis_push"
) -> np.ndarray:
    """Write the push force of time t into ``d.xfrc_applied`` and return it [N].

    Pelvis pushes act at ``site`` (the torque of the offset to the body CoM is
    added); roller-board pushes act at the board's CoM. Clears all other
    applied forces.
    """
    d.xfrc_applied[:] = 0.0
    if push is None:
        return np.zeros(3)
    f = push.force(t)
    if not f.any():
        return f
    b = m.body(push.body).id
    d.xfrc_applied[b, :3] = f
    if push.body == "pelvis":
        r0, r1, r2 = (d.site_xpos[m.site(site).id] - d.xipos[b]).tolist()
        f0, f1, f2 = f.tolist()
        # r × f written out (np.cross costs ~10 µs per tick; the same IEEE operations)
        d.xfrc_applied[b, 3:] = (r1 * f2 - r2 * f1, r2 * f0 - r0 * f2, r0 * f1 - r1 * f0)
    return f


def board_velocity(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    """The roller board's [linear, angular] velocity (6,), world axes, at its frame origin."""
    res = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, m.body("roller_board").id, res, 0)
    return np.concatenate((res[3:], res[:3]))  # = np.r_[...], without its overhead


def drive_board(
    m: mujoco.MjModel,
    d: mujoco.MjData,
    v_ref: np.ndarray,
    a_ref: np.ndarray,
    gain_per_s: float = BOARD_SERVO_GAIN_PER_S,
) -> np.ndarray:
    """Velocity-driven roller board: add the servo force to ``d.xfrc_applied`` [N].

    f = m_board (a_ref + K (v_ref − v)), horizontal only, at the board's CoM: a
    stiff actuator (a strong hand) that makes the board follow the
    reference velocity whatever the floor friction and the feet's forces do
    (with K = 500 1/s, 200 N of disturbance leave ~1 cm/s of velocity error on a
    40 kg board). Call after :func:`apply_push` (which clears the applied forces).
    """
    b = m.body("roller_board").id
    v = board_velocity(m, d)[:3]
    f = float(m.body_subtreemass[b]) * (
        np.asarray(a_ref, float) + gain_per_s * (np.asarray(v_ref, float) - v)
    )
    f[2] = 0.0
    d.xfrc_applied[b, :3] += f
    return f


def silence_mujoco_warnings() -> None:
    """MuJoCo prints its instability warning itself; callers report divergence instead
    (:attr:`ecmp_viz.sim.simulation.Simulation.diverged`)."""
    mujoco.set_mju_user_warning(lambda _msg: None)
