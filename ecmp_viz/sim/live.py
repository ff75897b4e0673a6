"""A live simulation session: the scenario runner stepped in small chunks at wall-clock speed.

:class:`LiveSession` owns one :class:`~ecmp_viz.sim.runner.Simulation` and
advances it with :meth:`Simulation.run` over short chunks (a few ms of
simulated time), so every tick runs exactly the scenario runner's loop
(estimate → contacts → balance law → whole-body QP → torques → push →
``mj_step`` → record). Between chunks it applies what the user asked for: a
push starting now, other strategies, another controller μ, a reset. After each
chunk it publishes a :class:`LiveSnapshot` (robot pose, CoM/DCM/eCMP, the
active contacts in the world, the commanded e_z and τ_c, the push).

:class:`server.live_runner.LiveRunner` runs a session in a background thread
paced to the wall clock (catching up with longer chunks of at most
:data:`MAX_CHUNK_S`, dropping wall time beyond :data:`MAX_LAG_S`).

Recording: :meth:`LiveSession.start_recording` keeps every chunk's record;
:meth:`LiveSession.stop_recording` joins them into one record of the same form
as :meth:`Simulation.run` returns (``ecmp_viz.pipeline.sim_log.write_log`` writes it).
When not recording, a chunk records only its last tick (and every tick's push,
``Simulation.run(record="last")``): the snapshot needs no more.

Nothing here imports viser or the loaders; the server draws the snapshots.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ecmp_viz.analysis.ankle_section import AnkleSection, ankle_section
from ecmp_viz.analysis.autopsy import (
    SUPPORT_FRAC,
    SUPPORT_MIN_FRAC,
    base_tilt_deg,
    fall_rule_mask,
)
from ecmp_viz.analysis.events import PERSIST_S
from ecmp_viz.control.balance_law import RecoveryBalance
from ecmp_viz.control.state import Pose
from ecmp_viz.errors import InvalidContactError
from ecmp_viz.geometry.contacts import Contact
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.sim.record import END_EFFECTORS, PHASE_CODES, SOLES
from ecmp_viz.sim.runner import ScenarioConfig, ScenarioConfigError, scenario
from ecmp_viz.sim.simulation import Simulation
from ecmp_viz.sim.world import Push
from ecmp_viz.spatial import GRAVITY_MPS2
from ecmp_viz.wbc.qp import Strategies

#: Scenarios offered by the live session (quiet standing, exp. #1, #2, #4, walking in place).
LIVE_SCENARIOS = ("stand", "balance-push", "roller-board", "multi-contact", "walk-in-place")
#: Live scenarios built on another scenario's configuration: standing runs the
#: ``stand-step`` gait (feet planted; with the step strategy on, the step-in-place
#: trigger of sec. 5.2.2 acts), so the "step" switch works while standing.
LIVE_BASE_SCENARIO = {"stand": "stand-step"}
#: Footsteps of the live walk in place (about 0.9 s each), then it stands.
LIVE_WALK_STEPS = 40
#: Longest chunk simulated between two snapshots when catching up [s].
MAX_CHUNK_S = 0.05
#: Lag behind the wall clock beyond which the missed time is dropped [s].
MAX_LAG_S = 0.25
#: Snapshot callback rate [Hz].
SNAPSHOT_HZ = 30.0
#: Measured normal force above which a contact counts as active [N] (as in the logs).
ACTIVE_FORCE_N = 1.0
#: Longest recording kept [s] (about 2.5 MB per simulated second); later chunks are not kept.
MAX_RECORD_S = 120.0
#: After a push ends, its arrow stays in the snapshots this long [s of simulated time],
#: so that a 0.1 s push is seen at any frame rate of the viewer.
PUSH_SHOWN_AFTER_S = 0.5
_PHASE_NAMES = {v: k for k, v in PHASE_CODES.items()}
_SKIP = ("meta", "touched_bodies")


def _finite_or_none(v: object) -> float | None:
    """A logged scalar that may be absent or NaN (not reported), as a float or None."""
    if v is None:
        return None
    x = float(v)  # type: ignore[arg-type]
    return x if math.isfinite(x) else None


def _finite_arg(name: str, v: object) -> float:
    """``v`` as a finite float, else :class:`ScenarioConfigError` naming the push field."""
    try:
        x = float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ScenarioConfigError(f"push: {name} must be a number, got {v!r}") from None
    if not math.isfinite(x):
        raise ScenarioConfigError(f"push: {name} must be finite, got {v!r}")
    return x


@dataclass(frozen=True)
class LiveSnapshot:
    """The state after one chunk (world frame, SI units).

    Attributes:
        t_s: simulated time [s].
        scenario: scenario name.
        strategies: the enabled strategies (ankle first).
        mu: friction coefficient the controller assumes.
        base_position: floating-base position [m]; base_wxyz its quaternion **wxyz**.
        joints: joint positions by name [rad].
        com, com_vel, dcm, dcm_desired, ecmp_desired: [m], [m/s].
        e_cmd: commanded eCMP (3,) [m] (its z is the commanded e_z).
        e_nom: nominal eCMP (eq. 63) (3,) [m]; e_ankle_xy: ankle eCMP (eq. 64) (2,) [m].
        e_realized: realised eCMP (3,) [m].
        tau_c_cmd: commanded torque about the CoM [N·m].
        tau_c_law, e_z_law: the law's own τ_c [N·m] and e_z [m] (before the
            realisation QP; ``BalanceOutput.tau_c_law`` / ``e_z_law``), None / NaN
            when the balance law does not report them.
        phase: "nominal", "ankle_saturated" or "hip_height".
        push: (point [m], peak force [N]) of the last push, from its start until
            :data:`PUSH_SHOWN_AFTER_S` after its end, else None.
        push_force_now: the push force acting at the end of the chunk (3,) [N].
        contacts: the active contacts in the world (measured normal force > 1 N).
        mass: [kg]; b: DCM time constant [s].
        fallen: the robot fell: another body touched the world, or the autopsy's pose
            condition (:func:`ecmp_viz.analysis.autopsy.fall_rule_mask`) held while the
            end effectors carried less than SUPPORT_FRAC of m (g + z̈) for PERSIST_S
            (the fall rule's clause 2; clause 1, "to the end of the log", has no
            place in a run that goes on: a deep posture it comes back from is no fall).
        touchdown: {"planned": (2,), "adjusted": (2,)} [m] when the run steps, else {}.
        k_nom: nominal DCM gain [1/s].
    """

    t_s: float
    scenario: str
    strategies: tuple[str, ...]
    mu: float
    base_position: np.ndarray
    base_wxyz: np.ndarray
    joints: dict[str, float]
    com: np.ndarray
    com_vel: np.ndarray
    dcm: np.ndarray
    dcm_desired: np.ndarray
    ecmp_desired: np.ndarray
    e_cmd: np.ndarray
    e_nom: np.ndarray
    e_ankle_xy: np.ndarray
    e_realized: np.ndarray
    tau_c_cmd: np.ndarray
    phase: str
    push: tuple[np.ndarray, np.ndarray] | None
    contacts: tuple[Contact, ...]
    mass: float
    b: float
    fallen: bool
    touchdown: dict[str, np.ndarray] = field(default_factory=dict)
    k_nom: float = 4.0
    push_force_now: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tau_c_law: np.ndarray | None = None
    e_z_law: float | None = None

    def ankle_section(self) -> AnkleSection:
        """The ankle set's (e_z, τ_c): the law's when reported, else the commanded ones
        (:func:`ecmp_viz.analysis.ankle_section.ankle_section`, as for a log)."""
        return ankle_section(float(self.e_cmd[2]), self.tau_c_cmd, self.e_z_law, self.tau_c_law)

    def frame(self) -> Frame:
        """The geometric frame at the ankle set's e_z and τ_c (the sets the law had,
        :meth:`ankle_section`)."""
        sec = self.ankle_section()
        return Frame(
            mass=self.mass,
            com=self.com,
            b=self.b,
            e_z=sec.e_z,
            tau_c=sec.tau_c,
            contacts=self.contacts,
            dcm=self.dcm,
            dcm_desired=self.dcm_desired,
            ecmp_desired=self.ecmp_desired,
        )


def merge_records(chunks: list[dict]) -> dict:
    """Join consecutive :meth:`Simulation.run` records into one (tick arrays concatenated).

    ``meta`` is the last chunk's (its push is the last push applied) with the
    per-tick timings concatenated; ``touched_bodies`` is the union.

    Raises:
        ValueError: no chunk.
    """
    if not chunks:
        raise ValueError("no recorded chunk")
    out: dict = {}
    for key in chunks[0]:
        if key in _SKIP:
            continue
        out[key] = np.concatenate([c[key] for c in chunks], axis=0)
    meta = dict(chunks[-1]["meta"])
    meta["timing_s"] = {
        k: np.concatenate([c["meta"]["timing_s"][k] for c in chunks])
        for k in chunks[-1]["meta"]["timing_s"]
    }
    pushes = [c["meta"]["push"] for c in chunks if c["meta"].get("push") is not None]
    meta["push"] = pushes[-1] if pushes else None
    out["meta"] = meta
    out["touched_bodies"] = sorted({b for c in chunks for b in c.get("touched_bodies", ())})
    return out


class LiveSession:
    """A simulation stepped chunk by chunk, with user actions applied between chunks.

    Not thread-safe by itself: one thread calls :meth:`advance` and the
    mutators (:class:`server.live_runner.LiveRunner` does, through its command queue).

    Args:
        name: scenario (one of :data:`LIVE_SCENARIOS`, or any runner scenario).
        strategies: enabled strategies (default: the scenario's; all but step for
            "stand", step included for "walk-in-place").
        mu: controller friction coefficient (default: the scenario's).
    """

    def __init__(
        self, name: str = "stand", strategies: Strategies | None = None, mu: float | None = None
    ) -> None:
        base = scenario(LIVE_BASE_SCENARIO.get(name, name), push=None, duration_s=3600.0)
        if name in LIVE_BASE_SCENARIO:  # the named scenario's own strategies
            base = replace(base, name=name, strategies=scenario(name).strategies)
        if base.walk is not None and base.walk.mode == "in_place":
            base = replace(base, walk=replace(base.walk, n_steps=LIVE_WALK_STEPS))
        self.default_push: Push | None = scenario(name).push
        cfg = replace(
            base,
            strategies=strategies or base.strategies,
            mu=base.mu if mu is None else float(mu),
        )
        self.sim = Simulation(cfg)
        self._com0_z = float(self.sim.setup.com_desired[2])
        q0 = self.sim.smap.to_pinocchio(self.sim.d)[0]
        self._base0_wxyz = np.array([q0[6], q0[3], q0[4], q0[5]])  # pinocchio: x, y, z, w
        self._recording: list[dict] | None = None
        self._last: dict | None = None
        self._push_point: np.ndarray | None = None
        self.fallen = False
        self._unheld_since: float | None = None  # pose condition, end effectors unloaded
        self._prev_vz: tuple[float, float] | None = None  # (t, ż) of the last snapshot
        self.snapshot = self._snapshot(None)

    # ------------------------------------------------------------- settings
    @property
    def config(self) -> ScenarioConfig:
        """The running configuration (push, strategies, μ)."""
        return self.sim.config

    @property
    def t(self) -> float:
        """Simulated time [s]."""
        return float(self.sim.d.time)

    @property
    def timestep(self) -> float:
        """Physics time step [s] (1 ms)."""
        return float(self.sim.m.opt.timestep)

    @property
    def recording(self) -> bool:
        """Whether chunks are being recorded."""
        return self._recording is not None

    def push(self, peak_N: float, direction_deg: float, duration_s: float, body: str = "pelvis"):
        """Start a half-sine push now (replaces a push still acting).

        Args:
            peak_N: peak force [N].
            direction_deg: direction about z, 0° = +x [deg].
            duration_s: [s].
            body: "pelvis", or "roller_board" on the roller board.

        Raises:
            ScenarioConfigError: a value is not finite, the peak is negative or the
                duration not positive (nothing changed).
        """
        peak = _finite_arg("peak_N", peak_N)
        direction = _finite_arg("direction_deg", direction_deg)
        duration = _finite_arg("duration_s", duration_s)
        if peak < 0.0 or duration <= 0.0:
            raise ScenarioConfigError(
                f"push: peak_N must be >= 0 and duration_s > 0, got {peak_N!r}, {duration_s!r}"
            )
        if body == "roller_board" and not self.config.world.roller_board:
            body = "pelvis"
        start = self.t + self.timestep
        p = Push(peak, direction, duration, start, body=body)
        self.sim.config = replace(self.sim.config, push=p)
        self._push_point = None

    def set_strategies(self, strategies: Strategies) -> None:
        """Switch the hip / height / step strategies (the ankle strategy is always on)."""
        cfg = replace(self.sim.config, strategies=strategies)
        # a fresh recovery law for the new hip/height switch (eq. 74)
        self.sim.reconfigure(cfg, False, isinstance(self.sim.controller.law, RecoveryBalance))

    def set_mu(self, mu: float) -> None:
        """Change the friction coefficient the controller assumes for the feet.

        Raises:
            InvalidContactError: μ is not a finite number >= 0 (checked before anything
                changes: the session goes on with its old μ).
        """
        try:
            value = float(mu)
        except (TypeError, ValueError):
            raise InvalidContactError("feet", "mu", f"must be a number, got {mu!r}") from None
        if not (math.isfinite(value) and value >= 0.0):
            raise InvalidContactError("feet", "mu", f"must be a finite number >= 0, got {mu!r}")
        # the contacts may refuse it after all: the session keeps its old μ then
        self.sim.reconfigure(replace(self.sim.config, mu=value), True, False)

    # --------------------------------------------------------------- record
    @property
    def recorded_s(self) -> float:
        """Simulated seconds recorded so far (0 when not recording)."""
        if not self._recording:
            return 0.0
        return sum(len(c["time_ns"]) for c in self._recording) * self.timestep

    def start_recording(self) -> None:
        """Keep every following chunk, up to :data:`MAX_RECORD_S` (restarts a recording)."""
        self._recording = []

    def stop_recording(self) -> dict | None:
        """End the recording; the joined record, or None when nothing was recorded."""
        chunks, self._recording = self._recording, None
        if not chunks:
            return None
        return merge_records(chunks)

    # ----------------------------------------------------------------- step
    def advance(self, seconds: float) -> LiveSnapshot:
        """Simulate ``seconds`` (rounded to whole ticks, at least one) and snapshot."""
        n = max(1, int(round(seconds / self.timestep)))
        push = self.sim.config.push
        if push is not None and self.t > push.start_s + push.duration_s + 1.0:
            self.sim.config = replace(self.sim.config, push=None)  # long over
        keep = self._recording is not None and self.recorded_s < MAX_RECORD_S
        # not recording: the snapshot needs only the last tick (and the chunk's pushes)
        rec = self.sim.run(n * self.timestep, record="full" if keep else "last")
        if keep and self._recording is not None:
            self._recording.append(rec)
        self._last = rec
        self.snapshot = self._snapshot(rec)
        return self.snapshot

    def _snapshot(self, rec: dict | None) -> LiveSnapshot:
        sim, cfg = self.sim, self.sim.config
        if rec is None:  # before the first tick: the initial state
            q, _v = sim.smap.to_pinocchio(sim.d)
            est = sim.estimate()
            c, e_d = est.centroidal, sim.controller.ecmp_desired
            row: dict[str, Any] = {
                "q": q,
                "com": c.com,
                "com_vel": c.com_vel,
                "dcm": c.dcm,
                "e_cmd": e_d,
                "e_nom": e_d,
                "e_ankle_xy": e_d[:2],
                "e_realized": e_d,
                "tau_c_cmd": np.zeros(3),
                "phase": 0,
                "push_force": np.zeros(3),
                "push_point": np.zeros(3),
                "other_contacts": 0,
            }
            soles: Mapping[str, Pose] = est.soles
            active = {s: True for s in (*SOLES, "right_hand")}
        else:
            row = {k: v[-1] for k, v in rec.items() if k not in _SKIP}
            q = row["q"]
            soles = {s: (row[f"{s}_pos"], row[f"{s}_R"]) for s in SOLES}
            active = {}
            for s in SOLES:
                w = row[f"wrench_{s}"]
                active[s] = bool(w[:3] @ row[f"{s}_R"][:, 2] > ACTIVE_FORCE_N)
            active["right_hand"] = True  # the grasp holds both ways
        contacts = tuple(
            c
            for c in sim.controller.world_contacts(soles, sim.controller.active_tasks())
            if active.get(c.name, True)
        )
        f_push = np.asarray(row["push_force"], float)
        push = self._shown_push(rec)
        com = np.asarray(row["com"], float)
        # the fall rule of the autopsy and the simulation's outcome (one definition)
        base = np.array([q[6], q[3], q[4], q[5]])
        low, over = fall_rule_mask(
            com[2:3], self._com0_z, base_tilt_deg(base[None], self._base0_wxyz)
        )
        unsupported = self._unsupported(rec, row)  # every snapshot: it keeps the last ż
        unheld = bool(low[0] or over[0]) and unsupported
        if not unheld:
            self._unheld_since = None
        elif self._unheld_since is None:
            self._unheld_since = self.t
        fallen = bool(row["other_contacts"]) or (
            self._unheld_since is not None and self.t - self._unheld_since >= PERSIST_S - 1e-9
        )
        self.fallen = self.fallen or fallen
        touchdown = {}
        if rec is not None and "touchdown_xy" in row and np.any(row.get("step_phase", 0)):
            adj = np.asarray(row["touchdown_xy"], float)
            touchdown = {"adjusted": adj, "planned": adj - row.get("step_delta_pt_xy", 0.0)}
        return LiveSnapshot(
            t_s=self.t,
            scenario=cfg.name,
            strategies=cfg.strategies.names,
            mu=cfg.mu,
            base_position=np.asarray(q[:3], float),
            base_wxyz=np.array([q[6], q[3], q[4], q[5]], float),
            joints=dict(zip(sim.robot.joint_names, (float(x) for x in q[7:]))),
            com=com,
            com_vel=np.asarray(row["com_vel"], float),
            dcm=np.asarray(row["dcm"], float),
            dcm_desired=sim.controller.dcm_desired.copy(),
            ecmp_desired=sim.controller.ecmp_desired.copy(),
            e_cmd=np.asarray(row["e_cmd"], float),
            e_nom=np.asarray(row["e_nom"], float),
            e_ankle_xy=np.asarray(row["e_ankle_xy"], float),
            e_realized=np.asarray(row["e_realized"], float),
            tau_c_cmd=np.asarray(row["tau_c_cmd"], float),
            phase=_PHASE_NAMES.get(int(row["phase"]), "nominal"),
            push=push,
            contacts=contacts,
            mass=float(sim.robot.mass),
            b=float(sim.b),
            fallen=self.fallen,
            touchdown=touchdown,
            k_nom=float(cfg.k_nom),
            push_force_now=f_push,
            tau_c_law=None if "tau_c_law" not in row else np.asarray(row["tau_c_law"], float),
            e_z_law=_finite_or_none(row.get("e_z_law")),
        )

    def _unsupported(self, rec: dict | None, row: Mapping[str, Any]) -> bool:
        """The end effectors' Σ f_z (last tick) < SUPPORT_FRAC m (g + z̈), z̈ from the
        CoM's ż since the last snapshot (the fall rule's clause 2; False before a tick)."""
        t, vz = self.t, float(np.asarray(row["com_vel"], float)[2])
        prev, self._prev_vz = self._prev_vz, (t, vz)
        if rec is None:
            return False
        zdd = 0.0 if prev is None or t <= prev[0] else (vz - prev[1]) / (t - prev[0])
        fz = sum(float(row[f"wrench_{e}"][2]) for e in END_EFFECTORS if f"wrench_{e}" in row)
        m = float(self.sim.robot.mass)
        need = m * (GRAVITY_MPS2 + zdd)
        return need >= SUPPORT_MIN_FRAC * m * GRAVITY_MPS2 and fz < SUPPORT_FRAC * need

    def _shown_push(self, rec: dict | None) -> tuple[np.ndarray, np.ndarray] | None:
        """(point, peak force) of the push to draw: while it acts and shortly after."""
        p = self.sim.config.push
        if rec is not None and p is not None and p.start_s <= self.t:
            forces = np.asarray(rec["push_force"], float)
            acting = np.flatnonzero(np.any(forces != 0.0, axis=1))
            if len(acting):
                self._push_point = np.asarray(rec["push_point"][acting[-1]], float).copy()
        if p is None or self._push_point is None:
            return None
        if not p.start_s <= self.t <= p.start_s + p.duration_s + PUSH_SHOWN_AFTER_S:
            return None
        a = np.radians(p.direction_deg)
        return self._push_point, p.peak_N * np.array([np.cos(a), np.sin(a), 0.0])


__all__ = [
    "LIVE_BASE_SCENARIO",
    "LIVE_SCENARIOS",
    "LIVE_WALK_STEPS",
    "PUSH_SHOWN_AFTER_S",
    "LiveSession",
    "LiveSnapshot",
    "merge_records",
]
