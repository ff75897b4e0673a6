"""Scenario runner: physics + estimator + balance law + whole-body QP, one record per tick.

The record is a dict of numpy arrays with a leading axis of ticks (see
:data:`RECORD_FIELDS`) plus ``meta`` and ``touched_bodies``; the MCAP writer of
``loaders/`` consumes it. Nothing here locks to the wall clock.

Plugging in the push-recovery law: pass ``balance=fn`` to :class:`Simulation`,
``fn(sim, est) -> BalanceOutput``. ``est`` holds ``com``, ``com_vel``, ``dcm``
(with ``sim.b``), ``l_c``, ``soles`` {frame: (p, R)}, ``R_base``,
``omega_world``; ``sim.world_contacts(est)`` gives the contacts in the world
(geometry dataclasses, for the ankle QP), ``sim.com_desired`` /
``sim.delta_z`` the reference, ``sim.config.strategies`` the hip/height
switches. Use :func:`ecmp_viz.wbc.balance.com_force_command` (eq. 94) and
:func:`ecmp_viz.wbc.balance.base_torque_command` (eq. 97) for f_cmd and τ_c_cmd.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

from ecmp_viz.errors import EcmpVizError
from ecmp_viz.geometry.contacts import PointContact, SurfaceContact
from ecmp_viz.model.ik import FrameTarget, stance_ik
from ecmp_viz.model.robot import GRAVITY, RobotModel
from ecmp_viz.model.toro import FOOT_LENGTH_M, FOOT_WIDTH_M
from ecmp_viz.sim.bridge import ContactMeter, StateMap
from ecmp_viz.sim.world import (
    BAR_CONTACT_POINT,
    Push,
    WorldConfig,
    apply_push,
    build_world,
    sole_targets,
)
from ecmp_viz.wbc.balance import BalanceOutput, DcmBalance
from ecmp_viz.wbc.qp import ContactTask, Strategies, WbcCommand, WbcGains, WholeBodyController

SOLES = ("left_sole", "right_sole")
#: Static foot penetration with the SIM-NOTES contact settings (~0.02 mm) [m].
INITIAL_PENETRATION_M = 2e-5


class ScenarioNotFoundError(EcmpVizError, KeyError):
    """Unknown scenario name; lists the valid ones."""

    def __init__(self, name: str) -> None:
        super().__init__(f"unknown scenario {name!r}; valid: {', '.join(sorted(SCENARIOS))}")

    def __str__(self) -> str:
        return str(self.args[0])


@dataclass(frozen=True)
class ScenarioConfig:
    """A simulation scenario.

    Attributes:
        name: scenario name (CLI NAME).
        world: the world.
        push: the default push (None: none).
        duration_s: simulated time [s].
        strategies: hip / height switches of the whole-body QP.
        mu: friction coefficient the controller assumes for the feet.
        cop_half_x, cop_half_y: CoP box the controller allows [m] (paper
            exp. #2: ±0.05 m in x).
        hand_contact: use the right hand on the bar (experiment #4).
        k_dcm: DCM gain of the stand-in balance law [1/s].
    """

    name: str
    world: WorldConfig = field(default_factory=WorldConfig)
    push: Push | None = None
    duration_s: float = 3.0
    strategies: Strategies = field(default_factory=Strategies)
    mu: float = 0.4
    cop_half_x: float = 0.9 * FOOT_LENGTH_M / 2
    cop_half_y: float = 0.9 * FOOT_WIDTH_M / 2
    hand_contact: bool = False
    k_dcm: float = 4.0


SCENARIOS: dict[str, ScenarioConfig] = {
    "stand": ScenarioConfig("stand", duration_s=5.0),
    "balance-push": ScenarioConfig(
        "balance-push", WorldConfig(wedge_deg=12.0), Push(102.7, 180.0, 0.5, 0.6), 4.0
    ),
    "roller-board": ScenarioConfig(
        "roller-board",
        WorldConfig(roller_board=True),
        Push(400.0, 180.0, 0.15, 1.0, body="roller_board"),
        4.0,
        mu=0.09,
        cop_half_x=0.05,
    ),
    "multi-contact": ScenarioConfig(
        "multi-contact",
        WorldConfig(bar=True),
        Push(82.6, 180.0, 0.66, 0.3),
        4.0,
        hand_contact=True,
    ),
}


def scenario(name: str, **overrides) -> ScenarioConfig:
    """A named scenario with fields overridden (e.g. ``push=...``, ``duration_s=...``)."""
    if name not in SCENARIOS:
        raise ScenarioNotFoundError(name)
    return replace(SCENARIOS[name], **overrides)


#: Per-tick record fields: name -> shape of one tick (nq/nv/nj filled at run time).
RECORD_FIELDS = (
    "time_ns",
    "base_pos",
    "base_quat_wxyz",
    "q",
    "v",
    "com",
    "com_vel",
    "dcm",
    "dcm_desired",
    "ecmp_desired",
    "e_cmd",
    "e_nom",
    "e_realized",
    "f_cmd",
    "f_realized",
    "tau_c_cmd",
    "tau_c_realized",
    "l_c",
    "push_force",
    "tau",
    "qp_status",
    "qp_time_s",
    "wrench_left_sole",
    "wrench_right_sole",
    "wrench_right_hand",
    "qp_wrench_left_sole",
    "qp_wrench_right_sole",
    "other_contacts",
    "left_sole_pos",
    "right_sole_pos",
    "left_sole_tilt",
    "right_sole_tilt",
)


class Simulation:
    """One scenario instance: build world and controllers, then :meth:`run`.

    A custom balance law may be given as ``balance(sim, est) -> BalanceOutput``
    (``est`` is the dict of :meth:`estimate`); default: :class:`DcmBalance`.
    """

    def __init__(
        self,
        config: ScenarioConfig,
        balance: Callable[[Simulation, dict], BalanceOutput] | None = None,
        gains: WbcGains | None = None,
    ) -> None:
        self.config = config
        self.robot = RobotModel.toro()
        self.m = build_world(config.world)
        self.d = mujoco.MjData(self.m)
        self.smap = StateMap(self.m, self.robot)
        sites = {"left_sole": "left_foot", "right_sole": "right_foot"}
        if config.world.bar:
            sites["right_hand"] = "right_hand_link"
        self.meter = ContactMeter(self.m, sites)
        self.wbc = WholeBodyController(self.robot, gains)
        self.dcm_law = DcmBalance(k_dcm=config.k_dcm)
        self.balance = balance
        self._init_state()
        self._make_contacts()

    # --------------------------------------------------------------- setup
    def _init_state(self) -> None:
        cfg, robot = self.config, self.robot
        q0 = robot.standing_configuration()
        targets = [
            FrameTarget(f"{side}_sole", p, R) for side, (p, R) in sole_targets(cfg.world).items()
        ]
        ground = np.mean([t.position[2] for t in targets])
        if cfg.hand_contact:
            targets.append(FrameTarget("right_hand", BAR_CONTACT_POINT.copy()))
            q0 = robot.configuration(
                q0[:3],
                None,
                {
                    **dict(zip(robot.joint_names, q0[7:], strict=True)),
                    "right_shoulder_pitch": -1.2,
                    "right_shoulder_roll": -0.6,
                    "right_elbow": -0.6,
                },
            )
        com_xy = np.mean([t.position[:2] for t in targets[:2]], axis=0)
        q = stance_ik(
            robot, q0, targets, com_xy=com_xy, base_height=q0[2] + ground, base_rotation=np.eye(3)
        )
        self.q_ref = q.copy()
        self.ground_z = float(ground)
        q_sim = q.copy()
        q_sim[2] -= INITIAL_PENETRATION_M  # start at the contacts' static penetration
        self.smap.to_mujoco(q_sim, np.zeros(robot.nv), self.d)
        if cfg.hand_contact:
            self.d.eq_active[self.m.equality("right_hand_grasp").id] = 1
        mujoco.mj_forward(self.m, self.d)
        self.com_desired = robot.com(q)
        self.delta_z = float(self.com_desired[2] - self.ground_z)
        self.b = float(np.sqrt(self.delta_z / GRAVITY))
        self.sole_init = {s: robot.frame_pose(q, s) for s in SOLES}

    # --------------------------------------------------------------- tick
    def _make_contacts(self) -> None:
        cfg = self.config
        self.contact_tasks = []
        for s in SOLES:
            c = SurfaceContact(
                s,
                np.zeros(3),
                np.eye(3),
                FOOT_LENGTH_M / 2,
                FOOT_WIDTH_M / 2,
                cfg.mu,
                cop_bounds=(-cfg.cop_half_x, cfg.cop_half_x, -cfg.cop_half_y, cfg.cop_half_y),
            )
            self.contact_tasks.append(ContactTask(s, c))
        if cfg.hand_contact:
            hand = PointContact(
                "right_hand", BAR_CONTACT_POINT, np.array([0.0, 1.0, 0.0]), -5.0, 35.0, None, 35.0
            )
            self.contact_tasks.append(
                ContactTask("right_hand", hand, in_frame=False, regularization=1e3)
            )

    def estimate(self, q: np.ndarray, v: np.ndarray) -> dict:
        """Model-based state estimate: CoM, CoM velocity, DCM, angular momentum, sole poses.

        Runs the whole-body controller's dynamics update (shared, computed once).
        """
        wbc = self.wbc
        wbc.update(q, v)
        com, vcom = wbc.com, wbc.com_velocity
        soles = {s: wbc.frame_pose(s) for s in SOLES}
        R_base = wbc.data.oMi[1].rotation.copy()
        return {
            "com": com,
            "com_vel": vcom,
            "dcm": com + self.b * vcom,
            "l_c": wbc.momentum[3:],
            "soles": soles,
            "R_base": R_base,
            "omega_world": R_base @ v[3:6],
        }

    def contacts(self, est: dict) -> list[ContactTask]:
        """Contact tasks (frame-attached feet, world-fixed hand on the bar)."""
        return self.contact_tasks

    def world_contacts(self, est: dict) -> list:
        """The active contacts placed in the world (for the recovery law's ankle QP)."""
        out = []
        for c in self.contact_tasks:
            p, R = est["soles"].get(c.frame, (None, None))
            out.append(c.world_contact(p, R) if c.in_frame else c.contact)
        return out

    def _command(self, est: dict) -> BalanceOutput:
        if self.balance is not None:
            return self.balance(self, est)
        e_d = self.com_desired - np.array([0.0, 0.0, self.delta_z])
        return self.dcm_law.command(
            est["com"],
            est["dcm"],
            self.com_desired,
            e_d,
            self.b,
            self.robot.mass,
            est["R_base"],
            est["omega_world"],
            np.eye(3),
            est["l_c"],
        )

    def run(self, duration_s: float | None = None) -> dict:
        """Simulate and return the per-tick record (dict of arrays + ``meta``)."""
        cfg, m, d, robot = self.config, self.m, self.d, self.robot
        n = int(round((cfg.duration_s if duration_s is None else duration_s) / m.opt.timestep))
        rec = _Recorder(n, robot)
        push = cfg.push
        timing = np.zeros((n, 4))  # estimate, wbc, physics, record
        for k in range(n):
            t = d.time
            t0 = time.perf_counter()
            q, v = self.smap.to_pinocchio(d)
            est = self.estimate(q, v)
            contacts = self.contacts(est)
            bal = self._command(est)
            t1 = time.perf_counter()
            res = self.wbc.solve(
                WbcCommand(bal.f_cmd, bal.tau_c_cmd, self.q_ref), contacts, cfg.strategies
            )
            self.smap.set_torques(res.tau, d)
            f_push = apply_push(m, d, push, t)
            t2 = time.perf_counter()
            mujoco.mj_step(m, d)
            t3 = time.perf_counter()
            reading = self.meter.read(d)
            rec.put(k, t, q, v, est, bal, res, f_push, reading, self)
            timing[k] = (t1 - t0, t2 - t1, t3 - t2, time.perf_counter() - t3)
        out = rec.finish()
        out["meta"] = {
            "scenario": cfg.name,
            "joint_names": list(robot.joint_names),
            "strategies": {"hip": cfg.strategies.hip, "height": cfg.strategies.height},
            "push": None
            if push is None
            else {
                "peak_N": push.peak_N,
                "direction_deg": push.direction_deg,
                "duration_s": push.duration_s,
                "start_s": push.start_s,
                "impulse_Ns": push.impulse_Ns,
                "body": push.body,
                "profile": push.profile,
            },
            "mass_kg": robot.mass,
            "b_s": self.b,
            "delta_z_m": self.delta_z,
            "timestep_s": m.opt.timestep,
            "mu": cfg.mu,
            "sole_init": {s: (p.tolist(), R.tolist()) for s, (p, R) in self.sole_init.items()},
            "timing_s": {
                "estimate": timing[:, 0],
                "wbc": timing[:, 1],
                "physics": timing[:, 2],
                "record": timing[:, 3],
            },
        }
        return out


class _Recorder:
    def __init__(self, n: int, robot: RobotModel) -> None:
        nq, nv, nj = robot.nq, robot.nv, robot.nv - 6
        shapes = {
            "time_ns": (),
            "base_pos": (3,),
            "base_quat_wxyz": (4,),
            "q": (nq,),
            "v": (nv,),
            "tau": (nj,),
            "qp_status": (),
            "qp_time_s": (),
            "other_contacts": (),
            "wrench_left_sole": (6,),
            "wrench_right_sole": (6,),
            "wrench_right_hand": (6,),
            "qp_wrench_left_sole": (6,),
            "qp_wrench_right_sole": (6,),
        }
        self.a = {}
        for name in RECORD_FIELDS:
            dtype = np.int64 if name in ("time_ns", "qp_status", "other_contacts") else float
            self.a[name] = np.zeros((n, *shapes.get(name, (3,))), dtype=dtype)
        self.touched: set[str] = set()

    def put(self, k, t, q, v, est, bal, res, f_push, reading, sim) -> None:  # noqa: ANN001
        a = self.a
        a["time_ns"][k] = int(round(t * 1e9))
        a["base_pos"][k] = q[:3]
        a["base_quat_wxyz"][k] = (q[6], q[3], q[4], q[5])
        a["q"][k], a["v"][k] = q, v
        a["com"][k], a["com_vel"][k], a["dcm"][k] = est["com"], est["com_vel"], est["dcm"]
        a["dcm_desired"][k] = sim.com_desired
        a["ecmp_desired"][k] = sim.com_desired - np.array([0.0, 0.0, sim.delta_z])
        a["e_cmd"][k], a["f_cmd"][k], a["tau_c_cmd"][k] = bal.e_cmd, bal.f_cmd, bal.tau_c_cmd
        a["e_nom"][k] = bal.internals.get("e_nom", bal.e_cmd)
        a["f_realized"][k], a["tau_c_realized"][k] = res.f_realized, res.tau_c_realized
        a["e_realized"][k] = est["com"] - (sim.b**2 / sim.robot.mass) * res.f_realized
        a["l_c"][k], a["push_force"][k], a["tau"][k] = est["l_c"], f_push, res.tau
        a["qp_status"][k], a["qp_time_s"][k] = res.status, res.solve_time_s
        for s, w in reading.wrenches.items():
            a[f"wrench_{s}"][k] = w
        for s in SOLES:
            a[f"qp_wrench_{s}"][k] = res.wrenches.get(s, np.zeros(6))
        a["other_contacts"][k] = len(reading.other_contacts)
        for s in SOLES:
            p, R = est["soles"][s]
            R0 = sim.sole_init[s][1]
            a[f"{s}_pos"][k] = p
            a[f"{s}_tilt"][k] = np.arccos(np.clip(R[:, 2] @ R0[:, 2], -1.0, 1.0))
        self.touched.update(reading.other_contacts)

    def finish(self) -> dict:
        out = dict(self.a)
        out["touched_bodies"] = sorted(self.touched)
        return out
