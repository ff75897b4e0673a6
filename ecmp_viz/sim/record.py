"""The per-tick record of a simulation run: preallocated numpy arrays, one row per tick.

:class:`Recorder` fills one row per tick from the controller's
:class:`~ecmp_viz.control.state.TickRecord` (cheap: array slot writes) and
:meth:`Recorder.finish` adds the vectorised, derived quantities:

- the measured rate of change of the centroidal momentum from Newton–Euler
  for the whole robot, with the measured end-effector wrenches w_i (world
  axes, about the end-effector point x_i) and the push f_p at p_p:

      m (ẍ − g) = Σ f_i + f_p,    τ_c = l̇_c = Σ ((x_i − x) × f_i + τ_i) + (p_p − x) × f_p

  (eq. 59 with the external push added; pushes on the roller board do not act
  on the robot);
- the sole positions relative to what they stand on (the board frame on the
  roller board, the world otherwise), for the slip criterion.

Wrenches are those of the robot's end effectors only: once another body
touches the world (a fall) τ_c and ẍ miss that contact.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from ecmp_viz.control.state import LAW_PHASES, SOLES, STEP_PHASES, Pose, TickRecord
from ecmp_viz.model.robot import RobotModel
from ecmp_viz.spatial import GRAVITY_MPS2

if TYPE_CHECKING:
    from ecmp_viz.sim.bridge import ContactReading

END_EFFECTORS = ("left_sole", "right_sole", "right_hand")
PHASE_CODES = {name: i for i, name in enumerate(LAW_PHASES)}

#: Per-tick record fields: name -> shape of one tick (nq/nv/nj filled at run time).
_SHAPES: dict[str, tuple[int, ...]] = {
    "time_ns": (),
    "base_pos": (3,),
    "base_quat_wxyz": (4,),
    "q": (-1,),
    "v": (-2,),
    "com": (3,),
    "com_vel": (3,),
    "dcm": (3,),
    "dcm_desired": (3,),
    "ecmp_desired": (3,),
    "e_cmd": (3,),
    "e_nom": (3,),
    "e_ankle_xy": (2,),
    "vdot": (4,),
    "phase": (),
    "fallback": (),
    "e_realized": (3,),
    "f_cmd": (3,),
    "f_realized": (3,),
    "tau_c_cmd": (3,),
    "tau_c_realized": (3,),
    # what the ankle QP (64) and eq. 22 saw, before the realisation QP (NaN: the law
    # does not report them): BalanceOutput.tau_c_law / e_z_law
    "tau_c_law": (3,),
    "e_z_law": (),
    "l_c": (3,),
    "push_force": (3,),
    "push_point": (3,),
    "tau": (-3,),
    "qp_status": (),
    "qp_held": (),  # failed ticks in a row the last QP solution has been held for (0: solved)
    "qp_time_s": (),
    "wrench_left_sole": (6,),
    "wrench_right_sole": (6,),
    "wrench_right_hand": (6,),
    "qp_wrench_left_sole": (6,),
    "qp_wrench_right_sole": (6,),
    "other_contacts": (),
    "left_sole_pos": (3,),
    "right_sole_pos": (3,),
    "right_hand_pos": (3,),
    "left_sole_R": (3, 3),
    "right_sole_R": (3, 3),
    "left_sole_tilt": (),
    "right_sole_tilt": (),
    "support_pos": (3,),
    "support_R": (3, 3),
    # walking (standing scenarios: both feet in contact, the rest zero)
    "in_contact": (2,),
    "swing_ref": (3,),
    "touchdown_xy": (2,),
    "swing_t_remaining_s": (),
    "step_phase": (),
    "step_delta_e1_xy": (2,),
    "step_delta_e2_xy": (2,),
    "step_delta_pt_xy": (2,),
    "step_delta_e_ankle_xy": (2,),
    "step_delta_e1_required_xy": (2,),  # Δξ / C_ξ,1 (eq. 76) before the ankle clamp (fig. 34)
}
RECORD_FIELDS = tuple(_SHAPES)
#: Fields that start as NaN ("not reported"), not 0.
_NAN_FIELDS = ("tau_c_law", "e_z_law")
#: Derived in :meth:`Recorder.finish`.
DERIVED_FIELDS = ("tau_c_measured", "com_acc", "left_sole_rel", "right_sole_rel")
_INT_FIELDS = (
    "time_ns",
    "qp_status",
    "qp_held",
    "other_contacts",
    "phase",
    "fallback",
    "in_contact",
    "step_phase",
)
#: Step-strategy phase codes of ``step_phase`` (eqs. 75–78).
STEP_PHASE_CODES = {name: i for i, name in enumerate(STEP_PHASES)}
#: Phase names of a walking log (fig. 34): the law's phases and the step strategy's.
LOG_PHASES = ("nominal", "ankle_saturated", "hip_height", "step_adjusting", "step_saturated")


#: Per-tick record keys, looked up once (not formatted every tick).
_WRENCH_KEY = {e: f"wrench_{e}" for e in END_EFFECTORS}
_SOLE_KEYS = {s: (f"qp_wrench_{s}", f"{s}_pos", f"{s}_R", f"{s}_tilt") for s in SOLES}
_ZERO6 = np.zeros(6)
_ZERO6.setflags(write=False)


def record_until(record: dict, t_end_s: float) -> dict:
    """The record's ticks up to ``t_end_s`` [s] (per-tick arrays sliced, the rest kept)."""
    n = len(record["time_ns"])
    k = int(np.searchsorted(record["time_ns"] * 1e-9, t_end_s + 1e-9))
    return {
        key: (v[:k] if isinstance(v, np.ndarray) and v.ndim and len(v) == n else v)
        for key, v in record.items()
    }


def log_phase_codes(record: dict) -> np.ndarray:
    """Per tick, an index into :data:`LOG_PHASES`: ``hip_height`` (eq. 74) wins, then
    the step strategy's phase (eqs. 75–78) when it adjusts, then the law's phase."""
    law = np.asarray(record["phase"])
    step = np.asarray(record.get("step_phase", np.zeros_like(law)))
    return np.where(law == 2, 2, np.where(step > 0, step + 2, law))


class Recorder:
    """Preallocated per-tick arrays for ``n`` ticks."""

    def __init__(self, n: int, robot: RobotModel, sole_init: Mapping[str, Pose]) -> None:
        sizes = {-1: robot.nq, -2: robot.nv, -3: robot.nv - 6}
        self.a: dict[str, np.ndarray] = {}
        for name, shape in _SHAPES.items():
            shp = tuple(sizes.get(s, s) for s in shape)
            dtype = np.int64 if name in _INT_FIELDS else float
            self.a[name] = np.zeros((n, *shp), dtype=dtype)
        for name in _NAN_FIELDS:
            self.a[name].fill(np.nan)
        self.touched: set[str] = set()
        self.mass = robot.mass
        self.sole_init = sole_init
        self._sole_n0 = {s: sole_init[s][1][:, 2] for s in SOLES}

    def put(
        self,
        k: int,
        tick: TickRecord,
        push: tuple[np.ndarray, np.ndarray],
        reading: ContactReading,
    ) -> None:
        """Fill row k from the controller's tick record, the push (force, point) and
        the contact wrenches measured after the step."""
        a = self.a
        est, ref, bal, res = tick.estimate, tick.reference, tick.balance, tick.wbc
        q, v, c = tick.measurement.q, tick.measurement.v, est.centroidal
        a["time_ns"][k] = int(round(tick.t_s * 1e9))
        a["base_pos"][k] = q[:3]
        a["base_quat_wxyz"][k] = (q[6], q[3], q[4], q[5])
        a["q"][k], a["v"][k] = q, v
        a["com"][k], a["com_vel"][k], a["dcm"][k] = c.com, c.com_vel, c.dcm
        a["dcm_desired"][k], a["ecmp_desired"][k] = ref.dcm_desired, ref.ecmp_desired
        a["e_cmd"][k], a["f_cmd"][k], a["tau_c_cmd"][k] = bal.e_cmd, bal.f_cmd, bal.tau_c_cmd
        a["e_nom"][k] = bal.e_nom
        if bal.tau_c_law is not None:
            a["tau_c_law"][k] = bal.tau_c_law
        a["e_z_law"][k] = bal.e_z_law
        a["e_ankle_xy"][k] = bal.e_ankle_xy
        a["vdot"][k] = bal.vdot
        a["phase"][k] = PHASE_CODES.get(bal.phase, 0)
        a["fallback"][k] = bool(bal.fallback)
        a["f_realized"][k], a["tau_c_realized"][k] = res.f_realized, res.tau_c_realized
        a["e_realized"][k] = c.com - (ref.b**2 / self.mass) * res.f_realized
        a["l_c"][k], a["tau"][k] = c.l_c, res.tau
        a["push_force"][k], a["push_point"][k] = push
        a["qp_status"][k], a["qp_time_s"][k] = res.status, res.solve_time_s
        a["qp_held"][k] = res.held_ticks
        for s, w in reading.wrenches.items():
            a[_WRENCH_KEY[s]][k] = w
        wr = res.wrenches
        for s, (k_qp, k_pos, k_R, k_tilt) in _SOLE_KEYS.items():
            w_qp = wr.get(s)
            a[k_qp][k] = _ZERO6 if w_qp is None else w_qp
            p, R = est.soles[s]
            a[k_pos][k], a[k_R][k] = p, R
            # min/max: np.clip of a scalar, without its overhead
            n0 = self._sole_n0[s]
            a[k_tilt][k] = np.arccos(min(max(float(R[:, 2] @ n0), -1.0), 1.0))
        if est.right_hand is not None:
            a["right_hand_pos"][k] = est.right_hand
        a["support_pos"][k], a["support_R"][k] = est.support
        a["other_contacts"][k] = len(reading.other_contacts)
        self.touched.update(reading.other_contacts)
        walk = tick.gait
        if walk is None:
            a["in_contact"][k] = (1, 1)
        else:
            a["in_contact"][k] = walk.in_contact
            a["swing_ref"][k] = walk.swing_ref
            a["touchdown_xy"][k] = walk.touchdown_xy
            a["swing_t_remaining_s"][k] = walk.swing_t_remaining_s
            a["step_phase"][k] = STEP_PHASE_CODES[walk.step_phase]
            a["step_delta_e1_xy"][k] = walk.delta_e1_xy
            a["step_delta_e2_xy"][k] = walk.delta_e2_xy
            a["step_delta_pt_xy"][k] = walk.delta_pt_xy
            a["step_delta_e_ankle_xy"][k] = walk.delta_e_ankle_xy
            a["step_delta_e1_required_xy"][k] = walk.delta_e1_required_xy

    def truncate(self, n: int) -> None:
        """Keep the first n ticks (a run stopped early)."""
        self.a = {name: arr[:n] for name, arr in self.a.items()}

    def finish(self, push_on_robot: bool) -> dict:
        """The record: the arrays, the derived fields and ``touched_bodies``."""
        out: dict[str, Any] = dict(self.a)
        com = out["com"]
        f_sum = np.zeros_like(com)
        tau = np.zeros_like(com)
        for e in END_EFFECTORS:
            w = out[f"wrench_{e}"]
            f_sum += w[:, :3]
            tau += np.cross(out[f"{e}_pos"] - com, w[:, :3]) + w[:, 3:]
        if push_on_robot:
            f_sum += out["push_force"]
            tau += np.cross(out["push_point"] - com, out["push_force"])
        out["com_acc"] = f_sum / self.mass + np.array([0.0, 0.0, -GRAVITY_MPS2])
        out["tau_c_measured"] = tau
        Rs, ps = out["support_R"], out["support_pos"]
        for s in SOLES:
            out[f"{s}_rel"] = np.einsum("nji,nj->ni", Rs, out[f"{s}_pos"] - ps)
        out["touched_bodies"] = sorted(self.touched)
        return out


class LastTickRecorder:
    """A record of the last tick only, plus every tick's push (for live snapshots).

    Same interface as :class:`Recorder`; per tick it keeps the push and references
    to the tick's objects (each tick makes new ones), and :meth:`finish` records the
    last tick with a one-row :class:`Recorder`, so those values are exactly what a
    full record's last row holds. The result's per-tick fields have one row, except
    ``push_force`` and ``push_point`` (all ticks, for the push arrow);
    ``touched_bodies`` covers all ticks. Not for logs or ``tick_hook``.
    """

    def __init__(self, n: int, robot: RobotModel, sole_init: Mapping[str, Pose]) -> None:
        self.robot, self.sole_init = robot, sole_init
        self.push_force = np.zeros((n, 3))
        self.push_point = np.zeros((n, 3))
        self.touched: set[str] = set()
        self._last: tuple[TickRecord, tuple[np.ndarray, np.ndarray], ContactReading] | None = None

    def put(
        self,
        k: int,
        tick: TickRecord,
        push: tuple[np.ndarray, np.ndarray],
        reading: ContactReading,
    ) -> None:
        """Keep tick k's push and its objects (see :meth:`Recorder.put`)."""
        self.push_force[k], self.push_point[k] = push
        if reading.other_contacts:
            self.touched.update(reading.other_contacts)
        self._last = (tick, push, reading)

    def truncate(self, n: int) -> None:
        """Keep the first n ticks' pushes (a run stopped early)."""
        self.push_force, self.push_point = self.push_force[:n], self.push_point[:n]

    def finish(self, push_on_robot: bool) -> dict:
        """The last tick as a one-row record, with all ticks' pushes."""
        if self._last is None:
            raise ValueError("no tick recorded")
        last = Recorder(1, self.robot, self.sole_init)
        last.put(0, *self._last)
        out = last.finish(push_on_robot)
        out["push_force"], out["push_point"] = self.push_force, self.push_point
        out["touched_bodies"] = sorted(self.touched)
        return out
