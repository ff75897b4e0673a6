"""Outcome of a simulated run: the issue's definition of "recovered".

Recovered means: the robot did not fall (:func:`fall`: no robot body but the feet
and the grasping hand touches anything, and the CoM and trunk pass the log
autopsy's fall rule), the soles slip < 5 mm (relative to their support: the floor, the
wedge or the roller board) and tilt < 2°, and the horizontal DCM error is
back under 1 cm within 3 s after the push ends (or by the end of the run).
Simulation #1 has two criteria: ours (:func:`push_outcome`: :func:`walk_outcome`
over the whole horizon and no divergence, stricter) and the paper's
(:func:`paper_outcome`: the push does not make the robot fall).

The DCM error Δξ = ξ − ξ^d (:func:`dcm_error_xy`) is always the one against the
reference the law tracked that tick, i.e. the *current* support's: while a swing's
touchdown is adjusted (eqs. 75–78) ξ^d has e_2 at the adjusted touchdown, and at
touchdown the plan is re-anchored at the landed sole
(:class:`ecmp_viz.control.scheduler.GaitScheduler`), so a robot that stepped and
walks on (or stands) at the new place has Δξ → 0 there.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ecmp_viz.analysis.autopsy import fall_time
from ecmp_viz.sim.record import END_EFFECTORS

#: |Δξ| (horizontal, against the current support's ξ^d) past which a pushed walking run
#: has diverged [m]: with ξ̇ = (ξ − v)/b (eq. 13) the error grows once it exceeds how
#: far the eCMP can still be moved (the sole is 0.19 m × 0.095 m; the hip adds τ_c/f_z)
#: and a step did not absorb it. Checked in MuJoCo (tests/test_sim_push_criterion.py:
#: a run past it falls 0.75 s later); recovered runs near the sweep's boundary peak
#: at 0.09–0.15 m.
DIVERGED_DCM_M = 0.3


def dcm_error_xy(record: dict) -> np.ndarray:
    """Horizontal |ξ − ξ^d| per tick [m] (ξ^d: the reference the law tracked)."""
    return np.asarray(np.linalg.norm((record["dcm"] - record["dcm_desired"])[:, :2], axis=1))


def diverged(dcm: np.ndarray, dcm_desired: np.ndarray, bound_m: float = DIVERGED_DCM_M) -> bool:
    """One tick's test of :data:`DIVERGED_DCM_M` (a run's early stop)."""
    d = dcm[:2] - dcm_desired[:2]
    return bool(float(np.hypot(d[0], d[1])) > bound_m)


@dataclass(frozen=True)
class Outcome:
    """Summary of a run.

    Attributes:
        recovered: all criteria below hold.
        fell: the robot fell (:func:`fall`).
        max_slip_m: largest horizontal sole displacement from its start, relative to
            what the sole stands on (the roller board's frame, else the world) [m].
        max_tilt_rad: largest sole tilt from its start [rad].
        max_dcm_error_m: largest horizontal |ξ − ξ^d| [m].
        final_dcm_error_m: horizontal |ξ − ξ^d| at the end [m].
        settle_time_s: time after the push end when the DCM error stayed < 1 cm
            (None if never) [s].
        qp_failures: ticks where the whole-body QP did not solve.
        fall_time_s: when the robot fell (None: it did not) [s].
        fall_rule: what made it a fall: ``body_contact`` (a body other than the end
            effectors touched the world) or the autopsy's fall rule
            (:func:`ecmp_viz.analysis.autopsy.fall_verdict`: its pose criterion
            ``com_height`` or ``trunk_tilt``); the earliest of them.
    """

    recovered: bool
    fell: bool
    max_slip_m: float
    max_tilt_rad: float
    max_dcm_error_m: float
    final_dcm_error_m: float
    settle_time_s: float | None
    qp_failures: int
    fall_time_s: float | None = None
    fall_rule: str | None = None


def support_inputs(record: dict) -> dict:
    """The fall rule's support inputs of a run (keywords of
    :func:`ecmp_viz.analysis.autopsy.fall_verdict`): Σ f_z of MuJoCo's end-effector
    contact wrenches, the mass, the CoM's ż; empty when the record lacks them."""
    keys = [f"wrench_{e}" for e in END_EFFECTORS if f"wrench_{e}" in record]
    mass = record.get("meta", {}).get("mass_kg")
    if not keys or mass is None or "com_vel" not in record:
        return {}
    fz = np.sum([np.asarray(record[k], float)[:, 2] for k in keys], axis=0)
    return {"support_fz_N": fz, "mass_kg": float(mass), "com_vz": record["com_vel"][:, 2]}


def fall(record: dict) -> tuple[float | None, str | None]:
    """(fall time [s], rule) of a run: the first body contact or the pose rule's fall.

    One definition with the log autopsy (:func:`ecmp_viz.analysis.autopsy.fall_verdict`:
    a run of the pose condition that lasts to the end of the record, or during which
    MuJoCo's end-effector contacts carry less than half of m (g + z̈)), plus the
    contact test only a simulation can make. A deep posture the robot comes back
    from, with no other body touching the world, is no fall.
    """
    t = record["time_ns"] * 1e-9
    hits: list[tuple[float, str]] = []
    touched = np.nonzero(np.asarray(record["other_contacts"]) > 0)[0]
    if touched.size:
        hits.append((float(t[touched[0]]), "body_contact"))
    t_pose, rule = fall_time(
        t, record["com"][:, 2], record.get("base_quat_wxyz"), **support_inputs(record)
    )
    if t_pose is not None and rule is not None:
        hits.append((t_pose, rule))
    return min(hits) if hits else (None, None)


def _settle_time(t: np.ndarray, err: np.ndarray, tol_m: float, t_end_push: float) -> float | None:
    """Seconds after the push until the DCM error stays below ``tol_m`` (None: never)."""
    outside = np.nonzero(err >= tol_m)[0]
    if outside.size == 0:
        return 0.0
    if outside[-1] == len(err) - 1:
        return None
    return max(0.0, float(t[outside[-1] + 1] - t_end_push))


def outcome(
    record: dict,
    slip_m: float = 0.005,
    tilt_deg: float = 2.0,
    dcm_tol_m: float = 0.01,
    settle_s: float = 3.0,
) -> Outcome:
    """Evaluate a record of :meth:`ecmp_viz.sim.runner.Simulation.run`."""
    t = record["time_ns"] * 1e-9
    err = dcm_error_xy(record)
    slip = 0.0
    for s in ("left_sole", "right_sole"):
        p = record.get(f"{s}_rel", record[f"{s}_pos"])  # relative to what the foot stands on
        slip = max(slip, float(np.max(np.linalg.norm(p[:, :2] - p[0, :2], axis=1))))
    tilt = max(float(np.max(record[f"{s}_tilt"])) for s in ("left_sole", "right_sole"))
    t_fall, fall_rule = fall(record)
    fell = t_fall is not None
    push = record["meta"].get("push")
    t_end_push = (push["start_s"] + push["duration_s"]) if push else 0.0
    settle = _settle_time(t, err, dcm_tol_m, t_end_push)
    ok = (
        not fell
        and slip < slip_m
        and tilt < np.radians(tilt_deg)
        and settle is not None
        and settle <= settle_s
    )
    return Outcome(
        ok,
        fell,
        slip,
        tilt,
        float(err.max()),
        float(err[-1]),
        settle,
        int(np.sum(record["qp_status"] != 1)),
        t_fall,
        fall_rule,
    )


def _contact_slip(record: dict, settle_s: float) -> float:
    """Largest horizontal sole displacement within a contact interval [m].

    Each interval of ``in_contact`` is measured from ``settle_s`` after its
    touchdown (the impact) to its lift-off; an interval open at the start of
    the record is measured from its first tick.
    """
    t = record["time_ns"] * 1e-9
    slip = 0.0
    for col, s in enumerate(("left_sole", "right_sole")):
        on = record["in_contact"][:, col].astype(bool)
        p = record.get(f"{s}_rel", record[f"{s}_pos"])[:, :2]
        k = 0
        n = len(on)
        while k < n:
            if not on[k]:
                k += 1
                continue
            j = k
            while j < n and on[j]:
                j += 1
            k0 = k
            if k > 0:  # a touchdown inside the record: skip the impact
                k0 = int(np.searchsorted(t, t[k] + settle_s))
            if k0 < j:
                slip = max(slip, float(np.max(np.linalg.norm(p[k0:j] - p[k0], axis=1))))
            k = j
    return slip


def walk_outcome(
    record: dict,
    check_from_s: float | None = None,
    dcm_tol_m: float = 0.02,
    slip_m: float = 0.005,
    settle_after_touchdown_s: float = 0.03,
) -> Outcome:
    """Outcome of a walking / stepping run (issue 5, Simulation #1's criterion).

    Recovered: no robot body but the feet touches anything, no sole slips more
    than ``slip_m`` within a contact interval (feet move on purpose between
    them; :func:`_contact_slip`), and the horizontal DCM error w.r.t. the
    (replanned) reference stays under ``dcm_tol_m`` from ``check_from_s`` to the
    end of the run (default: the last 0.3 s), i.e. walking resumed on its plan.
    ``max_tilt_rad`` is the largest sole tilt while in contact (reported only).
    """
    t = record["time_ns"] * 1e-9
    err = dcm_error_xy(record)
    t_fall, fall_rule = fall(record)
    fell = t_fall is not None
    slip = _contact_slip(record, settle_after_touchdown_s)
    tilt = 0.0
    for col, s in enumerate(("left_sole", "right_sole")):
        on = record["in_contact"][:, col].astype(bool)
        if on.any():
            tilt = max(tilt, float(np.max(record[f"{s}_tilt"][on])))
    t_check = (t[-1] - 0.3) if check_from_s is None else float(check_from_s)
    window = t >= t_check - 1e-9
    ok_end = bool(window.any()) and float(err[window].max()) < dcm_tol_m
    push = record["meta"].get("push")
    t_end_push = (push["start_s"] + push["duration_s"]) if push else float(t[0])
    settle = _settle_time(t, err, dcm_tol_m, t_end_push)
    return Outcome(
        (not fell) and slip < slip_m and ok_end,
        fell,
        slip,
        tilt,
        float(err.max()),
        float(err[-1]),
        settle,
        int(np.sum(record["qp_status"] != 1)),
        t_fall,
        fall_rule,
    )


def paper_outcome(record: dict, until_s: float, fall_dcm_m: float = 0.5) -> bool:
    """The paper's Simulation #1 criterion (sec. 6.1: "the maximum recoverable push",
    i.e. the largest push that does not make the robot fall): True when the robot did
    not fall (:func:`fall`: no body contact, no pose-rule fall) up to ``until_s`` and the
    run got there.

    A run whose horizontal DCM error exceeded ``fall_dcm_m`` (half the leg length:
    no step or hip motion brings that back) counts as a fall even if it was stopped
    before a body touched the ground. Foot slip and the DCM error at the end do not
    matter here (they do in :func:`walk_outcome`).
    """
    t = record["time_ns"] * 1e-9
    err = dcm_error_xy(record)
    return (
        fall(record)[0] is None
        and float(t[-1]) >= until_s - 2e-3
        and float(err.max()) <= fall_dcm_m
    )


def push_outcome(
    record: dict,
    check_from_s: float,
    until_s: float,
    dcm_tol_m: float = 0.02,
    diverged_m: float = DIVERGED_DCM_M,
) -> Outcome:
    """Simulation #1's criterion ("ours"): :func:`walk_outcome` from ``check_from_s``,
    the run reached ``until_s`` (a run stopped early, by a fall or by :func:`diverged`,
    is not recovered) and |Δξ| never exceeded ``diverged_m``.

    Δξ is against the current support's reference (module docstring), so a robot that
    took a large step and walks on in place is recovered, one whose DCM runs away from
    its feet is not.
    """
    out = walk_outcome(record, check_from_s, dcm_tol_m=dcm_tol_m)
    t_last = float(record["time_ns"][-1]) * 1e-9
    ok = out.recovered and t_last >= until_s - 2e-3 and out.max_dcm_error_m <= diverged_m
    return replace(out, recovered=bool(ok))
