"""What the figures read: a log's series as plain arrays, and where the inputs come from.

``ecmp_viz`` does not read MCAP itself (DESIGN.md layering): the command line
hands :class:`Sources` to :func:`ecmp_viz.figures.build.build_figures`, with a
log reader (:func:`ecmp_viz.pipeline.figure_logs.read_log_series`) and a simulation runner.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ecmp_viz.analysis.ankle_section import ankle_section
from ecmp_viz.analysis.frame_analysis import FrameInput


@dataclass(frozen=True)
class LogSeries:
    """Per-frame series of one log (N frames; NaN where a value is not logged).

    Attributes:
        name: the log's file name.
        t_s: (N,) time since the first frame [s].
        mass, b: total mass [kg], DCM time constant [s].
        com, dcm, dcm_desired, ecmp_desired: (N, 3) [m], world.
        e_nom_xy, e_ankle_xy, e_cmd_xy: (N, 2) nominal (eq. 63), ankle (eq. 64) and
            commanded (eq. 74) eCMP [m].
        e_z_cmd: (N,) commanded vertical eCMP [m]; tau_c_cmd (N, 3) [N·m].
        e_z_law, tau_c_law: (N,), (N, 3) the e_z and τ_c the ankle QP (64) and the
            law saw, before the realisation QP made the command realisable
            (``controller.law``, schema 1.2); NaN where the log does not carry them.
        e_real: (N, 3) realised eCMP from the measured wrenches (eq. 58) [m].
        f_real: (N, 3) Σ measured contact forces [N].
        tau_c_real: (N, 3) logged τ_c = dL/dt (eq. 59) [N·m].
        l_c: (N, 3) centroidal angular momentum about the CoM [N·m·s].
        vdot: "nom", "ankle", "hhv", "cmd" → (N,) [m²/s].
        phase: (N,) controller phase names.
        push: (N, 3) external push [N].
        touchdown_xy, planned_xy: (N, 2) adjusted / planned touchdown of the swing
            foot (NaN while both feet are down).
        swing_foot: (N,) name of the swing foot ("" while both feet are down).
        delta_e1_required_xy, delta_e1_xy, delta_e_ankle_step_xy: (N, 2) step
            strategy (eqs. 76, 75, 66/77); NaN when the log does not carry them.
        foot_pos: contact name → (N, 3) position [m], also while not in contact.
        gains: the log's controller gains (``k_nom``, ``k_hhv`` [1/s]).
        hhv_enabled: the law's hip/height branch (eq. 74) was on (the ``strategies`` tag
            names hip or height; True when the log does not say).
        inputs: per frame, the analysis input (contacts, DCM state, wrenches).
    """

    name: str
    t_s: np.ndarray
    mass: float
    b: float
    com: np.ndarray
    dcm: np.ndarray
    dcm_desired: np.ndarray
    ecmp_desired: np.ndarray
    e_nom_xy: np.ndarray
    e_ankle_xy: np.ndarray
    e_cmd_xy: np.ndarray
    e_z_cmd: np.ndarray
    tau_c_cmd: np.ndarray
    e_z_law: np.ndarray
    tau_c_law: np.ndarray
    e_real: np.ndarray
    f_real: np.ndarray
    tau_c_real: np.ndarray
    l_c: np.ndarray
    vdot: dict[str, np.ndarray]
    phase: tuple[str, ...]
    push: np.ndarray
    touchdown_xy: np.ndarray
    planned_xy: np.ndarray
    swing_foot: tuple[str, ...]
    delta_e1_required_xy: np.ndarray
    delta_e1_xy: np.ndarray
    delta_e_ankle_step_xy: np.ndarray
    foot_pos: dict[str, np.ndarray] = field(default_factory=dict)
    gains: dict[str, float] = field(default_factory=dict)
    hhv_enabled: bool = True
    inputs: tuple[FrameInput, ...] = field(repr=False, default=())

    def __len__(self) -> int:
        return len(self.t_s)

    def index_at(self, t_s: float) -> int:
        """The frame nearest to time t_s [s]."""
        return int(np.argmin(np.abs(self.t_s - t_s)))

    def law_section(self, i: int) -> tuple[float, np.ndarray, bool]:
        """(e_z, τ_c, from_law) of the ankle set the law used at frame i (sec. 5.1.1):
        the law's own (``e_z_law``, ``tau_c_law``, from_law True) when logged, else the
        commanded ones (older logs; they are the realisation QP's since issue #15.2):
        :func:`ecmp_viz.analysis.ankle_section.ankle_section`, the one definition."""
        sec = ankle_section(self.e_z_cmd[i], self.tau_c_cmd[i], self.e_z_law[i], self.tau_c_law[i])
        return sec.e_z, sec.tau_c, sec.from_law

    @property
    def dcm_error_xy(self) -> np.ndarray:
        """(N, 2) Δξ = ξ − ξ^d, horizontal [m]."""
        return (self.dcm - self.dcm_desired)[:, :2]

    @property
    def f_cmd(self) -> np.ndarray:
        """(N, 3) commanded CoM force (m/b²)(x − e_cmd) (eq. 94) [N]."""
        e = np.column_stack([self.e_cmd_xy, self.e_z_cmd])
        return (self.mass / self.b**2) * (self.com - e)

    @property
    def f_nom(self) -> np.ndarray:
        """(N, 3) nominal CoM force (m/b²)(x − e_nom), e_nom,z = e_z_cmd [N]."""
        e = np.column_stack([self.e_nom_xy, self.e_z_cmd])
        return (self.mass / self.b**2) * (self.com - e)

    @property
    def f_ankle(self) -> np.ndarray:
        """(N, 3) CoM force of the ankle eCMP [N]."""
        e = np.column_stack([self.e_ankle_xy, self.e_z_cmd])
        return (self.mass / self.b**2) * (self.com - e)

    @property
    def push_window(self) -> tuple[float, float] | None:
        """(start, end) of the pushes [s], or None."""
        on = np.linalg.norm(self.push, axis=1) > 0
        if not on.any():
            return None
        idx = np.flatnonzero(on)
        return float(self.t_s[idx[0]]), float(self.t_s[idx[-1]])


@dataclass(frozen=True)
class Sources:
    """Where the figures' inputs come from.

    Attributes:
        assets: the bundled ``assets/`` folder (scenarios/, demo/).
        sweep_json: Simulation #1's result (``benchmarks/results/push_sweep.json``).
        load_log: reads a log into a :class:`LogSeries`.
        simulate: ``simulate(name, duration_s, out_path)`` runs a scenario with all
            strategies and writes its log (None: no new runs; the figures that need
            one are skipped with a note).
    """

    assets: Path
    sweep_json: Path
    load_log: Callable[[Path], LogSeries]
    simulate: Callable[[str, float, Path], Path] | None = None
