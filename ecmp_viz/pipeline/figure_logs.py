"""A log as :class:`ecmp_viz.figures.data.LogSeries` (the input of ``ecmp-viz figures``)."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ecmp_viz.errors import EcmpVizError
from ecmp_viz.figures.data import LogSeries
from ecmp_viz.pipeline.analyze import AnalysisError, frame_input
from loaders.errors import LogWarning
from loaders.reader import LogReader


def _xy(v: Any) -> list[float]:
    if v is None:
        return [np.nan, np.nan]
    a = np.asarray(v, float).ravel()
    return [float(a[0]), float(a[1])]


def read_log_series(path: Path) -> LogSeries:
    """Every frame of a log with a controller channel, as arrays.

    Raises:
        AnalysisError: the log has no frame or no controller channel (naming the file),
            or a frame's data do not form a valid analysis frame (naming the frame).
    """
    nan3 = [np.nan] * 3
    rows: dict[str, list[Any]] = {}

    def put(key: str, value: Any) -> None:
        rows.setdefault(key, []).append(value)

    inputs = []
    feet: dict[str, list[np.ndarray]] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LogWarning)
        with LogReader(path) as log:
            meta = log.meta
            if len(log) == 0:
                raise AnalysisError(path, "the log has no complete frame")
            t0 = int(log.times_ns[0])
            b2m = (meta.delta_z_m / meta.gravity_mps2) / meta.mass_kg
            for lf in log.iter_frames():
                ctl = lf.controller
                if ctl is None:
                    raise AnalysisError(path, f"frame {lf.index}: no controller channel")
                if not lf.is_finite:
                    continue
                try:
                    inputs.append(frame_input(lf, meta, str(path), None))
                except EcmpVizError as exc:
                    raise AnalysisError(path, f"frame {lf.index}: {exc}") from None
                ce = lf.centroidal
                f = np.zeros(3)
                for c in lf.contacts:
                    if c.active and c.wrench_N_Nm is not None:
                        f += np.asarray(c.wrench_N_Nm, float)[:3]
                for c in lf.contacts:
                    feet.setdefault(c.name, []).append(np.asarray(c.position_m, float))
                put("t", (lf.log_time_ns - t0) * 1e-9)
                put("com", ce.com_m)
                put("dcm", ce.dcm_m)
                put("tau_real", ce.tau_c_Nm)
                put("l_c", ce.angular_momentum_Nms)
                put("f_real", f)
                put("e_real", ce.com_m - b2m * f)
                put("dcm_d", ctl.dcm_desired_m)
                put("ecmp_d", ctl.ecmp_desired_m)
                put("e_nom", ctl.ecmp_nominal_xy_m)
                put("e_ankle", ctl.ecmp_ankle_xy_m)
                put("e_cmd", ctl.ecmp_cmd_xy_m)
                put("e_z_cmd", ctl.e_z_cmd_m)
                put("tau_cmd", ctl.tau_c_cmd_Nm)
                put("e_z_law", np.nan if ctl.e_z_law_m is None else ctl.e_z_law_m)
                put("tau_law", nan3 if ctl.tau_c_law_Nm is None else ctl.tau_c_law_Nm)
                for k in ("nom", "ankle", "hhv", "cmd"):
                    put(f"v_{k}", ctl.vdot.get(k, np.nan))
                put("phase", ctl.phase)
                d = lf.disturbance
                put("push", nan3 if d is None else d.force_N)
                st = ctl.step or {}
                put("foot", str(st.get("foot", "")) if st else "")
                put("td", _xy(st.get("target_m")))
                put("planned", _xy(st.get("planned_m")))
                put("de1_req", _xy(st.get("delta_e1_required_xy_m")))
                put("de1", _xy(st.get("delta_e1_xy_m")))
                put("de_ankle", _xy(st.get("delta_e_ankle_xy_m")))
    if not inputs:
        raise AnalysisError(path, "no finite frame")

    def arr(k: str) -> np.ndarray:
        return np.asarray(rows[k], float)

    push = np.nan_to_num(arr("push"))
    return LogSeries(
        name=Path(path).name,
        t_s=arr("t"),
        mass=float(meta.mass_kg),
        b=float(np.sqrt(meta.delta_z_m / meta.gravity_mps2)),
        com=arr("com"),
        dcm=arr("dcm"),
        dcm_desired=arr("dcm_d"),
        ecmp_desired=arr("ecmp_d"),
        e_nom_xy=arr("e_nom"),
        e_ankle_xy=arr("e_ankle"),
        e_cmd_xy=arr("e_cmd"),
        e_z_cmd=arr("e_z_cmd"),
        tau_c_cmd=arr("tau_cmd"),
        e_z_law=arr("e_z_law"),
        tau_c_law=arr("tau_law"),
        e_real=arr("e_real"),
        f_real=arr("f_real"),
        tau_c_real=arr("tau_real"),
        l_c=arr("l_c"),
        vdot={k: arr(f"v_{k}") for k in ("nom", "ankle", "hhv", "cmd")},
        phase=tuple(rows["phase"]),
        push=push,
        touchdown_xy=arr("td"),
        planned_xy=arr("planned"),
        swing_foot=tuple(rows["foot"]),
        delta_e1_required_xy=arr("de1_req"),
        delta_e1_xy=arr("de1"),
        delta_e_ankle_step_xy=arr("de_ankle"),
        foot_pos={k: np.asarray(v) for k, v in feet.items() if len(v) == len(inputs)},
        gains={k: float(v) for k, v in meta.gains.items()},
        hhv_enabled=_hhv_enabled(meta.tags.get("strategies")),
        inputs=tuple(inputs),
    )


def _hhv_enabled(strategies: Any) -> bool:
    """The ``strategies`` tag (``"ankle,hip,height,step"``) names hip or height; True
    when the log has no such tag."""
    if not isinstance(strategies, str):
        return True
    names = {x.strip() for x in strategies.split(",")}
    return bool(names & {"hip", "height"})


def simulate_to_log(name: str, duration_s: float, path: Path) -> Path:
    """Run scenario ``name`` with all strategies for duration_s and log it at 100 Hz."""
    from dataclasses import replace

    from ecmp_viz.pipeline.sim_log import write_log
    from ecmp_viz.sim.runner import scenario
    from ecmp_viz.sim.walking import simulation_for
    from ecmp_viz.sim.world import silence_mujoco_warnings

    silence_mujoco_warnings()
    cfg = replace(scenario(name), duration_s=float(duration_s))
    rec = simulation_for(cfg).run()
    write_log(rec, path, stride=10)
    return path
