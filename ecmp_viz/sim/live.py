"""A live simulation session: the scenario runner stepped in small chunks at wall-clock speed.

:class:`LiveSession` owns one :class:`~ecmp_viz.sim.runner.Simulation` and
advances it with :meth:`Simulation.run` over short chunks (a few ms of
simulated time), so every tick runs exactly the scenario runner's loop
(estimate → contacts → balance law → whole-body QP → torques → push →
``mj_step`` → record). Between chunks it applies what the user asked for: a
push starting now, other strategies, another controller μ, a reset. After each
chunk it publishes a :class:`LiveSnapshot` (robot pose, CoM/DCM/eCMP, the
active contacts in the world, the commanded e_z and τ_c, the push).

:class:`LiveRunner` runs a session in a background thread and paces it to the
wall clock without locking to it: when behind it simulates a longer chunk to
catch up (at most :data:`MAX_CHUNK_S` per chunk); when more than
:data:`MAX_LAG_S` behind it drops the missed wall time (counted in
:attr:`LiveStats.dropped_s`) instead of spiralling. Snapshots go to a callback
at most :data:`SNAPSHOT_HZ` times per second.

Recording: :meth:`LiveSession.start_recording` keeps every chunk's record;
:meth:`LiveSession.stop_recording` joins them into one record of the same form
as :meth:`Simulation.run` returns (``loaders.sim_log.write_log`` writes it).

Nothing here imports viser or the loaders; the server draws the snapshots.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from ecmp_viz.geometry.contacts import Contact
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.sim.balance_law import RecoveryBalance, RecoveryBalanceGains
from ecmp_viz.sim.record import PHASE_CODES, SOLES
from ecmp_viz.sim.runner import ScenarioConfig, Simulation, scenario
from ecmp_viz.sim.world import Push
from ecmp_viz.wbc.qp import Strategies

#: Scenarios offered by the live session (exp. #1, #2, #4 and quiet standing).
LIVE_SCENARIOS = ("stand", "balance-push", "roller-board", "multi-contact")
#: Longest chunk simulated between two snapshots when catching up [s].
MAX_CHUNK_S = 0.05
#: Lag behind the wall clock beyond which the missed time is dropped [s].
MAX_LAG_S = 0.25
#: Snapshot callback rate [Hz].
SNAPSHOT_HZ = 30.0
#: Measured normal force above which a contact counts as active [N] (as in the logs).
ACTIVE_FORCE_N = 1.0
#: A CoM below this fraction of its initial height means the robot fell.
FALL_COM_FRACTION = 0.6
_PHASE_NAMES = {v: k for k, v in PHASE_CODES.items()}
#: Commands of :meth:`LiveRunner.call`.
COMMANDS = (
    "push",
    "set_strategies",
    "set_mu",
    "start_recording",
    "stop_recording",
    "reset",
    "set_paused",
    "stats",
)
_SKIP = ("meta", "touched_bodies")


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
        phase: "nominal", "ankle_saturated" or "hip_height".
        push: (point [m], force [N]) of the push acting now, or None.
        contacts: the active contacts in the world (measured normal force > 1 N).
        mass: [kg]; b: DCM time constant [s].
        fallen: the robot fell (another body touched the world or the CoM dropped).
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

    def frame(self) -> Frame:
        """The geometric frame at the commanded e_z and τ_c (the sets the controller had)."""
        return Frame(
            mass=self.mass,
            com=self.com,
            b=self.b,
            e_z=float(self.e_cmd[2]),
            tau_c=self.tau_c_cmd,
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
    mutators (:class:`LiveRunner` does, through its command queue).

    Args:
        name: scenario (one of :data:`LIVE_SCENARIOS`, or any runner scenario).
        strategies: enabled strategies (default: all but step).
        mu: controller friction coefficient (default: the scenario's).
    """

    def __init__(
        self, name: str = "stand", strategies: Strategies | None = None, mu: float | None = None
    ) -> None:
        base = scenario(name, push=None, duration_s=3600.0)
        self.default_push: Push | None = scenario(name).push
        cfg = replace(
            base,
            strategies=strategies or base.strategies,
            mu=base.mu if mu is None else float(mu),
        )
        self.sim = Simulation(cfg)
        self._com0_z = float(self.sim.com_desired[2])
        self._recording: list[dict] | None = None
        self._last: dict | None = None
        self.fallen = False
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
        """
        if body == "roller_board" and not self.config.world.roller_board:
            body = "pelvis"
        start = self.t + self.timestep
        p = Push(float(peak_N), float(direction_deg), float(duration_s), start, body=body)
        self.sim.config = replace(self.sim.config, push=p)

    def set_strategies(self, strategies: Strategies) -> None:
        """Switch the hip / height / step strategies (the ankle strategy is always on)."""
        cfg = self.sim.config
        self.sim.config = replace(cfg, strategies=strategies)
        if isinstance(self.sim.balance, RecoveryBalance):
            self.sim.balance = RecoveryBalance(
                RecoveryBalanceGains(k_nom_per_s=cfg.k_nom, k_hhv_per_s=cfg.k_hhv),
                hhv_enabled=strategies.hhv,
            )

    def set_mu(self, mu: float) -> None:
        """Change the friction coefficient the controller assumes for the feet."""
        self.sim.config = replace(self.sim.config, mu=float(mu))
        self.sim._make_contacts()

    # --------------------------------------------------------------- record
    def start_recording(self) -> None:
        """Keep every following chunk (restarts a recording in progress)."""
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
        rec = self.sim.run(n * self.timestep)
        if self._recording is not None:
            self._recording.append(rec)
        self._last = rec
        self.snapshot = self._snapshot(rec)
        return self.snapshot

    def _snapshot(self, rec: dict | None) -> LiveSnapshot:
        sim, cfg = self.sim, self.sim.config
        if rec is None:  # before the first tick: the initial state
            q, _v = sim.smap.to_pinocchio(sim.d)
            est = sim.estimate(q, _v)
            row = {
                "q": q,
                "com": est["com"],
                "com_vel": est["com_vel"],
                "dcm": est["dcm"],
                "e_cmd": sim.ecmp_desired,
                "e_nom": sim.ecmp_desired,
                "e_ankle_xy": sim.ecmp_desired[:2],
                "e_realized": sim.ecmp_desired,
                "tau_c_cmd": np.zeros(3),
                "phase": 0,
                "push_force": np.zeros(3),
                "push_point": np.zeros(3),
                "other_contacts": 0,
            }
            soles = est["soles"]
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
            c for c in sim.world_contacts({"soles": soles}) if active.get(c.name, True)
        )
        f_push = np.asarray(row["push_force"], float)
        push = (np.asarray(row["push_point"], float), f_push) if np.any(f_push) else None
        com = np.asarray(row["com"], float)
        fallen = bool(row["other_contacts"]) or com[2] < FALL_COM_FRACTION * self._com0_z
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
            dcm_desired=sim.dcm_desired.copy(),
            ecmp_desired=sim.ecmp_desired.copy(),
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
        )


@dataclass
class LiveStats:
    """Pacing statistics of a :class:`LiveRunner` since its (re)start.

    Attributes:
        sim_s: simulated seconds.
        wall_s: wall seconds while running (not paused).
        busy_s: wall seconds spent simulating.
        cpu_s: CPU seconds of the runner thread spent simulating (robust to other
            processes' load: ``sim_s / cpu_s`` is the real-time factor one free core gives).
        dropped_s: wall seconds dropped because the simulation fell behind.
        chunks: chunks simulated.
        snapshots: snapshots delivered to the callback.
    """

    sim_s: float = 0.0
    wall_s: float = 0.0
    busy_s: float = 0.0
    cpu_s: float = 0.0
    dropped_s: float = 0.0
    chunks: int = 0
    snapshots: int = 0

    @property
    def rtf(self) -> float:
        """Real-time factor: simulated over wall time (1.0 when keeping up)."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else 0.0

    @property
    def capacity(self) -> float:
        """Simulated over busy time: how much faster than real time it could run."""
        return self.sim_s / self.busy_s if self.busy_s > 0 else 0.0

    @property
    def cpu_rtf(self) -> float:
        """Simulated over CPU time: the real-time factor on an otherwise idle core."""
        return self.sim_s / self.cpu_s if self.cpu_s > 0 else 0.0


class LiveRunner:
    """Steps a :class:`LiveSession` in a daemon thread at wall-clock speed.

    Every user action goes through :meth:`call` (a queue the thread drains
    between chunks, commands by name with plain-data arguments), so the
    session is only touched by its thread.

    Args:
        session: the session to step (swap it with :meth:`replace_session`).
        on_snapshot: called in the runner thread with each new snapshot (≤ 30 Hz).
        speed: simulated seconds per wall second.
    """

    def __init__(
        self,
        session: LiveSession,
        on_snapshot: Callable[[LiveSnapshot], None] | None = None,
        speed: float = 1.0,
    ) -> None:
        self.session = session
        self._on_snapshot = on_snapshot
        self.speed = float(speed)
        self.paused = False
        self.stats = LiveStats()
        self.last_error: BaseException | None = None
        self._commands: queue.Queue[tuple[Callable[[LiveSession], object], queue.Queue]] = (
            queue.Queue()
        )
        self._stop = threading.Event()
        self._reset_clock = True
        self._thread = threading.Thread(target=self._run, name="ecmp-live", daemon=True)
        self._thread.start()

    def call(self, method: str, *args: object, wait: bool = True, timeout: float = 60.0):
        """Run a command in the runner thread between chunks; its result if ``wait``.

        Args:
            method: one of :data:`COMMANDS`: a :class:`LiveSession` method, ``"reset"``
                (args of :class:`LiveSession`: a new session replaces the old one;
                returns its first snapshot) or ``"set_paused"``.
            args: its arguments (plain data: the same calls go to a child process in
                ``server.live_process``).

        Raises:
            KeyError: unknown command.
            TimeoutError: the thread did not get to it in ``timeout`` seconds.
            Exception: whatever the command raised (when waiting).
        """
        if method not in COMMANDS:
            raise KeyError(f"unknown live command {method!r}; valid: {', '.join(COMMANDS)}")
        box: queue.Queue = queue.Queue(maxsize=1)
        self._commands.put((method, args, box))
        if not wait:
            return None
        try:
            ok, value = box.get(timeout=timeout)
        except queue.Empty:
            raise TimeoutError("the live session did not answer") from None
        if not ok:
            raise value
        return value

    def replace_session(self, session: LiveSession) -> None:
        """Swap the session (in the runner thread: use ``call("reset", ...)`` from others)."""
        self.session = session
        self.stats = LiveStats()
        self._reset_clock = True

    def set_paused(self, paused: bool) -> None:
        """Pause or resume stepping (the wall clock restarts on resume)."""
        self.paused = bool(paused)
        self._reset_clock = True

    def stop(self) -> None:
        """Stop the thread."""
        self._stop.set()
        self._thread.join(timeout=10.0)

    @property
    def alive(self) -> bool:
        """Whether the thread is running."""
        return self._thread.is_alive()

    def _drain(self) -> None:
        while True:
            try:
                method, args, box = self._commands.get_nowait()
            except queue.Empty:
                return
            try:
                box.put((True, self._dispatch(method, args)))
            except Exception as exc:  # noqa: BLE001 - handed back to the caller
                box.put((False, exc))
            self._reset_clock = True  # a reset or rebuild must not count as lag
            self._publish()

    def _dispatch(self, method: str, args: tuple) -> object:
        if method == "reset":
            self.replace_session(LiveSession(*args))
            return self.session.snapshot
        if method == "set_paused":
            self.set_paused(*args)  # type: ignore[arg-type]
            return self.paused
        if method == "stats":
            return replace(self.stats)
        return getattr(self.session, method)(*args)

    def _publish(self) -> None:
        if self._on_snapshot is None:
            return
        self.stats.snapshots += 1
        try:
            self._on_snapshot(self.session.snapshot)
        except Exception as exc:  # noqa: BLE001 - drawing must not stop the physics
            self.last_error = exc

    def _run(self) -> None:
        wall0 = sim0 = 0.0
        last = time.monotonic()
        while not self._stop.is_set():
            self._drain()
            s = self.session
            now = time.monotonic()
            if self._reset_clock:
                wall0, sim0, last = now, s.t, now
                self._reset_clock = False
            if self.paused or s.fallen:
                self._stop.wait(1.0 / SNAPSHOT_HZ)
                last = time.monotonic()
                wall0, sim0 = last, s.t
                continue
            self.stats.wall_s += now - last
            last = now
            lag = sim0 + (now - wall0) * self.speed - s.t
            if lag > MAX_LAG_S:  # drop: the missed wall time is not simulated
                self.stats.dropped_s += (lag - MAX_CHUNK_S) / self.speed
                wall0 += (lag - MAX_CHUNK_S) / self.speed
                lag = MAX_CHUNK_S
            if lag < s.timestep:
                self._stop.wait(min(1.0 / SNAPSHOT_HZ, (s.timestep - lag) / self.speed + 1e-4))
                continue
            chunk = min(lag, MAX_CHUNK_S, 1.0 / SNAPSHOT_HZ * self.speed)
            t0, c0, before = time.monotonic(), time.thread_time(), s.t
            try:
                s.advance(chunk)
            except Exception as exc:  # noqa: BLE001 - keep the thread, show the error
                self.last_error = exc
                s.fallen = True
            self.stats.busy_s += time.monotonic() - t0
            self.stats.cpu_s += time.thread_time() - c0
            self.stats.sim_s += s.t - before
            self.stats.chunks += 1
            self._publish()


__all__ = [
    "LIVE_SCENARIOS",
    "LiveRunner",
    "LiveSession",
    "LiveSnapshot",
    "LiveStats",
    "merge_records",
]
