"""The bridge MuJoCo <-> controller: state conversion, the controller's input, measured wrenches.

SIM-NOTES pitfalls handled here, once:
- quaternions: MuJoCo ``qpos[3:7]`` is w, x, y, z; pinocchio ``q[3:7]`` is x, y, z, w;
- free-joint velocity: MuJoCo ``qvel[0:3]`` is the world-frame linear velocity
  of the base origin, ``qvel[3:6]`` the body-frame angular velocity;
  pinocchio's are both body-frame (``v_lin = Rᵀ qvel[0:3]``);
- joint order differs between the two models: map by name;
- actuator order is XML order: map through ``actuator_trnid``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import mujoco
import numpy as np

from ecmp_viz.control.state import RobotMeasurement, SupportState
from ecmp_viz.model.robot import RobotModel
from ecmp_viz.sim.world import board_velocity
from ecmp_viz.spatial import matrix_from_quat_wxyz


class StateMap:
    """Index maps between a MuJoCo model containing the robot and a :class:`RobotModel`.

    Attributes:
        qpos_joint: MuJoCo qpos index of each pinocchio joint (pinocchio order).
        dof_joint: MuJoCo dof index of each pinocchio joint.
        ctrl_of_joint: for each actuator (XML order), the pinocchio joint index
            (0-based among actuated joints).
    """

    def __init__(self, m: mujoco.MjModel, robot: RobotModel, root: str = "root") -> None:
        jid = m.joint(root).id
        self.root_qpos = int(m.jnt_qposadr[jid])
        self.root_dof = int(m.jnt_dofadr[jid])
        self.base_body = int(m.jnt_bodyid[jid])
        self.qpos_joint = np.array([m.jnt_qposadr[m.joint(n).id] for n in robot.joint_names])
        self.dof_joint = np.array([m.jnt_dofadr[m.joint(n).id] for n in robot.joint_names])
        index = {n: i for i, n in enumerate(robot.joint_names)}
        ctrl = []
        for a in range(m.nu):
            jname = m.joint(int(m.actuator_trnid[a, 0])).name
            ctrl.append(index[jname])
        self.ctrl_of_joint = np.array(ctrl)
        self.nq, self.nv = robot.nq, robot.nv

    def to_pinocchio(self, d: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) in pinocchio conventions from MuJoCo qpos/qvel."""
        r, rd = self.root_qpos, self.root_dof
        qpos, qvel = d.qpos, d.qvel  # each attribute access makes a new view
        q = np.empty(self.nq)
        q[:3] = qpos[r : r + 3]
        w, x, y, z = qpos[r + 3 : r + 7].tolist()
        q[3:7] = (x, y, z, w)
        q[7:] = qpos[self.qpos_joint]
        R = matrix_from_quat_wxyz((w, x, y, z), normalize=False)
        v = np.empty(self.nv)
        v[:3] = R.T @ qvel[rd : rd + 3]
        v[3:6] = qvel[rd + 3 : rd + 6]
        v[6:] = qvel[self.dof_joint]
        return q, v

    def to_mujoco(self, q: np.ndarray, v: np.ndarray, d: mujoco.MjData) -> None:
        """Write pinocchio (q, v) into MuJoCo qpos/qvel (other bodies untouched)."""
        r, rd = self.root_qpos, self.root_dof
        x, y, z, w = q[3:7]
        d.qpos[r : r + 3] = q[:3]
        d.qpos[r + 3 : r + 7] = (w, x, y, z)
        d.qpos[self.qpos_joint] = q[7:]
        d.qvel[rd : rd + 3] = matrix_from_quat_wxyz((w, x, y, z), normalize=False) @ v[:3]
        d.qvel[rd + 3 : rd + 6] = v[3:6]
        d.qvel[self.dof_joint] = v[6:]

    def set_torques(self, tau: np.ndarray, d: mujoco.MjData) -> None:
        """Write joint torques (pinocchio joint order) [N·m] to ``d.ctrl``."""
        d.ctrl[:] = tau[self.ctrl_of_joint]


@dataclass(frozen=True, slots=True)
class ContactReading:
    """Contact wrenches measured from MuJoCo in one step.

    Attributes:
        wrenches: {site name: (f [N], τ [N·m]) stacked (6,)}: the world's wrench on
            the robot link of that site, at the site origin, world axes.
        other_contacts: names of robot bodies other than the end effectors that
            touch anything (a fall or a collision).
    """

    wrenches: Mapping[str, np.ndarray]
    other_contacts: tuple[str, ...]


class ContactMeter:
    """Measured end-effector wrenches from MuJoCo's ``cfrc_ext`` (contacts + equalities).

    ``mj_rnePostConstraint`` gives each body's external spatial force about its
    subtree root's CoM (torque first, world axes); it is shifted here to the
    end-effector site. Non end-effector robot bodies in contact are reported.
    """

    def __init__(self, m: mujoco.MjModel, sites: dict[str, str]) -> None:
        """Args: sites maps a site name (e.g. ``left_sole``) to the robot body it sits on."""
        self.m = m
        self.sites = dict(sites)
        self.site_id = {s: m.site(s).id for s in sites}
        self.site_body = {s: m.body(b).id for s, b in sites.items()}
        self._items = tuple(
            (s, b, int(m.body_rootid[b]), self.site_id[s]) for s, b in self.site_body.items()
        )
        root = m.body("pelvis").id
        robot = np.array([_is_descendant(m, i, root) for i in range(m.nbody)])
        allowed = np.zeros(m.nbody, dtype=bool)
        allowed[list(self.site_body.values())] = True
        self._robot_geom = robot[m.geom_bodyid]
        self._bad_geom = (robot & ~allowed)[m.geom_bodyid]

    def read(self, d: mujoco.MjData) -> ContactReading:
        """Measured wrenches and unexpected contacts of the last step (call after mj_step)."""
        m = self.m
        mujoco.mj_rnePostConstraint(m, d)
        # per-tick hot path: Python floats (the same IEEE operations as numpy scalars)
        cf, sc, sx = d.cfrc_ext, d.subtree_com, d.site_xpos
        out = {}
        for s, b, root, site in self._items:
            t0, t1, t2, f0, f1, f2 = cf[b].tolist()
            c0, c1, c2 = sc[root].tolist()
            p0, p1, p2 = sx[site].tolist()
            r0, r1, r2 = c0 - p0, c1 - p1, c2 - p2
            out[s] = np.array(
                [
                    f0,
                    f1,
                    f2,
                    t0 + (r1 * f2 - r2 * f1),
                    t1 + (r2 * f0 - r0 * f2),
                    t2 + (r0 * f1 - r1 * f0),
                ]
            )
        other: tuple[str, ...] = ()
        if d.ncon:
            geoms = d.contact.geom[: d.ncon]
            bad = self._bad_geom[geoms] & ~self._robot_geom[geoms[:, ::-1]]
            if bad.any():
                bodies = {int(m.geom_bodyid[g]) for g in geoms[bad]}
                other = tuple(sorted(m.body(i).name for i in bodies))
        return ContactReading(MappingProxyType(out), other)


def _is_descendant(m: mujoco.MjModel, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = int(m.body_parentid[body])
    return False


def _world_support() -> SupportState:
    """The world as the support (read-only arrays: one instance serves every tick)."""
    w = SupportState()
    for a in (w.position, w.rotation, w.twist, w.acc_ff):
        a.setflags(write=False)
    return w


_WORLD = _world_support()


def support_state(
    m: mujoco.MjModel,
    d: mujoco.MjData,
    board: int | None,
    driven: bool = False,
    acc_ff: np.ndarray | None = None,
) -> SupportState:
    """What the feet stand on, for the controller: the world, or the roller board
    (body id ``board``: its pose, its velocity, a driven board's reference acceleration)."""
    if board is None:
        return _WORLD
    return SupportState(
        d.xpos[board].copy(),
        d.xmat[board].reshape(3, 3).copy(),
        board_velocity(m, d),
        np.zeros(3) if acc_ff is None else acc_ff,
        moving=True,
        driven=driven,
    )


def measurement(
    smap: StateMap,
    d: mujoco.MjData,
    support: SupportState,
    reading: ContactReading | None,
) -> RobotMeasurement:
    """The controller's input from MuJoCo: (q, v) in pinocchio conventions, the support,
    the last step's measured wrenches."""
    q, v = smap.to_pinocchio(d)
    return RobotMeasurement(q, v, support, None if reading is None else reading.wrenches)
