"""The simulation loop: MuJoCo world + the controller, one record row per 1 ms tick.

Per tick (nothing here locks to the wall clock):

1. the bridge reads the controller's input from MuJoCo
   (:func:`ecmp_viz.sim.bridge.measurement`: (q, v), the support, the last
   step's measured wrenches);
2. :meth:`ecmp_viz.control.controller.Controller.step` → joint torques and the
   tick record (estimate, reference, balance output, gait, QP solution);
3. torques, push and board drive written to MuJoCo
   (:class:`~ecmp_viz.sim.disturbance.Disturbances`), ``mj_step``, measured
   contact wrenches, one row of the record (:mod:`ecmp_viz.sim.record`).

A diverged simulation (after a step: a non-finite state, a speed above
:data:`DIVERGED_SPEED`, or MuJoCo's own "unstable, reset" warning) ends the
run before that tick is recorded: the record holds the ticks before it and
:attr:`Simulation.diverged` says when and why (None for a sound run).

The record is a dict of numpy arrays with a leading axis of ticks (see
:data:`ecmp_viz.sim.record.RECORD_FIELDS`) plus ``meta`` and
``touched_bodies``; :mod:`ecmp_viz.pipeline.sim_log` turns it into an MCAP log.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from ecmp_viz.control.controller import Controller
from ecmp_viz.control.law import BalanceLaw
from ecmp_viz.control.setup import standing_setup
from ecmp_viz.control.state import Estimate
from ecmp_viz.model.robot import RobotModel
from ecmp_viz.sim.bridge import ContactMeter, ContactReading, StateMap, measurement, support_state
from ecmp_viz.sim.disturbance import Disturbances
from ecmp_viz.sim.meta import run_meta
from ecmp_viz.sim.record import LastTickRecorder, Recorder
from ecmp_viz.sim.scene import BAR_CONTACT_POINT, Push, sole_targets
from ecmp_viz.sim.world import build_world
from ecmp_viz.wbc.qp import WbcGains

if TYPE_CHECKING:
    from ecmp_viz.sim.runner import ScenarioConfig

_add, _max = np.add.reduce, np.maximum.reduce

#: Static foot penetration with the SIM-NOTES contact settings (~0.02 mm) [m].
INITIAL_PENETRATION_M = 2e-5
#: |generalised velocity| above which a run counts as diverged [m/s, rad/s]
#: (a falling robot stays under 50; MuJoCo blows up far beyond).
DIVERGED_SPEED = 1e3


@dataclass(frozen=True)
class Divergence:
    """Why and when a run was stopped as numerically diverged.

    Attributes:
        t_s: simulated time of the step that diverged [s].
        tick: its tick index (the record holds ticks 0 .. tick - 1).
        reason: what was seen, in words.
    """

    t_s: float
    tick: int
    reason: str


def divergence_reason(d: mujoco.MjData, bad_acc_before: int) -> str | None:
    """Why the state after a step is unusable, or None when it is sound."""
    if d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number != bad_acc_before:
        return "MuJoCo found NaN/inf/huge accelerations and reset the state"
    qpos, qvel = d.qpos, d.qvel
    # a finite sum means finite entries; only a non-finite sum needs the element-wise test
    finite = math.isfinite(_add(qpos)) and math.isfinite(_add(qvel))
    if not finite and not (np.isfinite(qpos).all() and np.isfinite(qvel).all()):
        return "the state is NaN or infinite"
    vmax = float(_max(np.abs(qvel)))  # = np.abs(qvel).max(), without its Python wrapper
    if vmax > DIVERGED_SPEED:
        return f"a velocity reached {vmax:.3g} (> {DIVERGED_SPEED:g})"
    return None


class Simulation:
    """One scenario instance: the world, the controller, then :meth:`run`.

    Args:
        config: the scenario.
        balance: a balance law (:class:`~ecmp_viz.control.law.BalanceLaw`); default
            the one ``config.balance_law`` names.
        gains: the whole-body QP's gains (default ``config.wbc_gains``).

    Attributes:
        controller: the controller (MuJoCo-free).
        setup: its standing posture and reference.
        m, d: the MuJoCo model and data.
        diverged: set when a run was stopped as diverged.
    """

    def __init__(
        self,
        config: ScenarioConfig,
        balance: BalanceLaw | None = None,
        gains: WbcGains | None = None,
    ) -> None:
        self._config = config
        self._gains = gains
        self.robot = RobotModel.toro()
        self.m = build_world(config.world)
        self.d = mujoco.MjData(self.m)
        self.smap = StateMap(self.m, self.robot)
        sites = {"left_sole": "left_foot", "right_sole": "right_foot"}
        if config.world.bar:
            sites["right_hand"] = "right_hand_link"
        self.meter = ContactMeter(self.m, sites)
        hand = BAR_CONTACT_POINT.copy() if config.hand_contact else None
        self.setup = standing_setup(self.robot, sole_targets(config.world), hand)
        self.law_given = balance is not None
        cc = self._controller_config(config)
        self.controller = Controller(self.robot, cc, self.setup, balance)
        self._board = self.m.body("roller_board").id if config.world.roller_board else None
        driven = self._board is not None and config.world.board_drive == "velocity"
        self.disturbances = Disturbances(self.m, self.robot.mass, self._board, driven)
        self.last_reading: ContactReading | None = None
        self.diverged: Divergence | None = None
        self._init_physics()

    def _controller_config(self, config: ScenarioConfig):  # noqa: ANN202
        c = config.controller_config()
        return c if self._gains is None else replace(c, wbc_gains=self._gains)

    def _init_physics(self) -> None:
        q_sim = self.setup.q_ref.copy()
        q_sim[2] -= INITIAL_PENETRATION_M  # start at the contacts' static penetration
        self.smap.to_mujoco(q_sim, np.zeros(self.robot.nv), self.d)
        if self.config.hand_contact:
            self.d.eq_active[self.m.equality("right_hand_grasp").id] = 1
        mujoco.mj_forward(self.m, self.d)
        sup = support_state(self.m, self.d, self._board)
        self.controller.support_init = (sup.position, sup.rotation)

    # ------------------------------------------------------------ settings
    @property
    def config(self) -> ScenarioConfig:
        """The running scenario; setting it hands its controller part to the controller
        (the contacts and the law stay: :meth:`reconfigure` rebuilds them)."""
        return self._config

    @config.setter
    def config(self, config: ScenarioConfig) -> None:
        self._config = config
        self.controller.config = self._controller_config(config)

    def reconfigure(self, config: ScenarioConfig, contacts: bool, new_law: bool) -> None:
        """Set ``config``, rebuilding the contact tasks and/or the default law.

        Raises:
            EcmpVizError: the contacts refuse the new settings (nothing changed).
        """
        self.controller.set_config(self._controller_config(config), contacts, new_law)
        self._config = config

    @property
    def b(self) -> float:
        """The DCM time constant b = √(Δz/g) [s] (eq. 12)."""
        return self.setup.b

    def estimate(self) -> Estimate:
        """The controller's estimate of the current MuJoCo state (updates its dynamics)."""
        return self.controller.estimate(measurement(self.smap, self.d, self._support(), None))

    def _support(self):  # noqa: ANN202
        return support_state(
            self.m, self.d, self._board, self.disturbances.driven, self.disturbances.board_a_ref
        )

    # ------------------------------------------------------------ snapshots
    def snapshot(self) -> dict[str, Any]:
        """The physics and controller state, to resume from with :meth:`restore`."""
        d, ctl = self.d, self.controller
        return {
            "time": d.time,
            "qpos": d.qpos.copy(),
            "qvel": d.qvel.copy(),
            "act": d.act.copy(),
            "qacc_warmstart": d.qacc_warmstart.copy(),
            "ctrl": d.ctrl.copy(),
            "state": None if ctl.gait is None else copy.deepcopy(ctl.gait.state),
            "desired": (ctl.dcm_desired.copy(), ctl.ecmp_desired.copy()),
            "last_balance": ctl.last_balance,
            "last_reading": self.last_reading,
        }

    def restore(self, snap: dict[str, Any]) -> None:
        """Resume from a :meth:`snapshot` of a simulation of the same scenario."""
        d, ctl = self.d, self.controller
        d.time = snap["time"]
        d.qpos[:], d.qvel[:], d.act[:] = snap["qpos"], snap["qvel"], snap["act"]
        d.qacc_warmstart[:], d.ctrl[:] = snap["qacc_warmstart"], snap["ctrl"]
        mujoco.mj_forward(self.m, d)
        if ctl.gait is not None:
            ctl.gait.state = copy.deepcopy(snap["state"])
        ctl.dcm_desired, ctl.ecmp_desired = (a.copy() for a in snap["desired"])
        ctl.last_balance, self.last_reading = snap["last_balance"], snap["last_reading"]

    # ------------------------------------------------------------ the loop
    def run(
        self,
        duration_s: float | None = None,
        tick_hook: Callable[[Recorder, int], None] | None = None,
        stop: Callable[[Recorder, int], bool] | None = None,
        record: str = "full",
    ) -> dict:
        """Simulate and return the per-tick record (dict of arrays + ``meta``).

        Args:
            duration_s: simulated time [s] (default: the scenario's), from the
                current simulation time.
            tick_hook: optional ``fn(recorder, k)`` called after each tick's row is
                written (e.g. a live log writer); its time is in ``timing_s["record"]``.
            stop: optional ``fn(recorder, k) -> bool``; True ends the run after
                tick k (the record then holds k + 1 ticks), e.g. once the robot fell.
            record: "full" (a row per tick) or "last" (only the last tick, and every
                tick's push: :class:`~ecmp_viz.sim.record.LastTickRecorder`, for a live
                session that shows the state but does not record it; no hooks).
        """
        cfg, m, d, ctl = self.config, self.m, self.d, self.controller
        n = int(round((cfg.duration_s if duration_s is None else duration_s) / m.opt.timestep))
        rec: Recorder | LastTickRecorder
        if record == "full":
            rec = Recorder(n, self.robot, self.setup.sole_init)
        elif record == "last" and tick_hook is None and stop is None:
            rec = LastTickRecorder(n, self.robot, self.setup.sole_init)
        else:
            raise ValueError(f"record: 'full', or 'last' without hooks; got {record!r}")
        push, dist = cfg.push, self.disturbances
        timing = np.zeros((n, 5))  # estimate, balance, wbc, physics, record (+log)
        bad_acc = d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
        for k in range(n):
            t = d.time
            t0 = time.perf_counter()
            acc_ff = dist.begin(push, t)
            sup = support_state(m, d, self._board, dist.driven, acc_ff)
            meas = measurement(self.smap, d, sup, self.last_reading)
            t1 = time.perf_counter()
            cmd, tick = ctl.step(meas, t)
            t2 = time.perf_counter()
            self.smap.set_torques(cmd.tau, d)
            pushed = dist.apply(d, push, t)
            t3 = time.perf_counter()
            mujoco.mj_step(m, d)
            t4 = time.perf_counter()
            why = divergence_reason(d, bad_acc)
            if why is not None:  # this tick's readings are garbage: keep ticks 0 .. k-1
                self.diverged = Divergence(float(t), k, why)
                rec.truncate(k)
                timing = timing[:k]
                break
            reading = self.meter.read(d)
            self.last_reading = reading
            rec.put(k, tick, pushed, reading)
            if tick_hook is not None:
                tick_hook(rec, k)  # type: ignore[arg-type]
            # the bridge counts as estimation, torques / push / board drive as the QP's
            est_s, bal_s, wbc_s = ctl.timing_s
            timing[k] = (t1 - t0 + est_s, bal_s, wbc_s + t3 - t2, t4 - t3, time.perf_counter() - t4)
            if stop is not None and stop(rec, k):  # type: ignore[arg-type]
                rec.truncate(k + 1)
                timing = timing[: k + 1]
                break
        out = rec.finish(push_on_robot=push is None or push.body != "roller_board")
        out["meta"] = self._meta(push, timing)
        return out

    def _meta(self, push: Push | None, timing: np.ndarray) -> dict:
        """The record's metadata (:func:`ecmp_viz.sim.meta.run_meta`)."""
        return run_meta(self, push, timing)
