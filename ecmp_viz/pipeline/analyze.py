"""``ecmp-viz analyze``: a log in; summary.json, analysis.mcap and report.html out.

Streams the log (one chunk in memory at a time): cheap per-tick series for
every frame (bounded: at most MAX_SERIES samples), and the exact sets of the
frames at ``rate_hz`` computed in worker processes that each open the log
themselves and receive only frame indices (nothing from the log crosses a
process boundary as a pickle of untrusted data; results are our own objects).
"""

from __future__ import annotations

import dataclasses
import json
import math
import warnings as _warnings
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from ecmp_viz.analysis.autopsy import Autopsy, autopsy_from
from ecmp_viz.analysis.contact_series import ContactTrack, track_states
from ecmp_viz.analysis.contact_state import ContactState
from ecmp_viz.analysis.frame_analysis import (
    ControllerInfo,
    FrameAnalysis,
    FrameInput,
    analyze_frame,
)
from ecmp_viz.analysis.report import render_report, series_sections
from ecmp_viz.analysis.summary import Series, SupportSeries, fall_support, summarize
from ecmp_viz.errors import EcmpVizError, InvalidContactError, InvalidFrameError
from ecmp_viz.geometry.coherent import CoherentProjector
from ecmp_viz.geometry.contacts import Contact, PointContact, SurfaceContact
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.pipeline.blas import single_threaded_blas
from ecmp_viz.scenario import LIMITS, MAX_CONTACTS, MAX_NAME_CHARS, scenario_from_dict
from ecmp_viz.spatial import GRAVITY_MPS2
from loaders.errors import LoaderError, LogFormatError, LogWarning
from loaders.foxglove import foxglove_for_analysis
from loaders.frames import LogFrame
from loaders.reader import LogReader
from loaders.schema import ANALYSIS_TOPIC, LogMeta, schema_bytes

ANALYSIS_SCHEMA = "ecmp_viz.Analysis"
ANALYSIS_VERSION = "ecmp_viz_analysis/1.0"
#: Longest per-tick series kept in memory (a 1-hour 1 kHz log is decimated).
MAX_SERIES = 200_000
#: Default rate of the set computations [Hz].
DEFAULT_RATE_HZ = 100.0
#: Highest rate of the Foxglove channels of analysis.mcap [Hz] (/ecmp/analysis: every frame).
FOXGLOVE_MAX_HZ = 100.0
#: Highest rate of the per-constraint sets [Hz]: above it (an analysis at every frame of
#: a 1 kHz log) they are computed at the first analysed frame of each 1/PER_KIND_MAX_HZ
#: bin of log time (the frames Foxglove's scene shows), and the other records carry
#: ``per_kind: null`` with their ``per_kind_section`` (the viewer computes them there on
#: demand). Every other set, the limiting constraint and the margins: every frame.
PER_KIND_MAX_HZ = FOXGLOVE_MAX_HZ
#: ``json.dumps``' encoding of the records without its check for cycles (a record is a
#: tree built by :func:`analysis_record`): the same text, ~15 % less time
_RECORD_JSON = json.JSONEncoder(check_circular=False)


class AnalysisError(LoaderError, ValueError):
    """A log cannot be analysed (names the file and what is wrong)."""


def frame_input(
    lf: LogFrame, meta: LogMeta, source: str, prev_active: set[str] | None
) -> FrameInput:
    """The analysis input of one logged frame.

    Raises:
        ScenarioError: the frame's contact/centroidal data do not form a valid frame
            (the message names the file and frame).
    """
    frame = _checked_frame(lf, meta)
    if frame is None:  # a value out of range (or no valid frame): the validating path
        d = lf.scenario_dict(meta)
        if "dcm_desired" not in d:
            d.pop("dcm", None)  # a DCM error needs a desired DCM
        frame = scenario_from_dict(d, f"{source}: frame {lf.index}").frame
    active = [c for c in lf.contacts if c.active]
    wrenches = tuple(
        None if c.wrench_N_Nm is None else np.asarray(c.wrench_N_Nm, float) for c in active
    )
    ctl = None
    if lf.controller is not None:
        c = lf.controller
        ctl = ControllerInfo(
            e_nom_xy=c.ecmp_nominal_xy_m,
            e_cmd_xy=c.ecmp_cmd_xy_m,
            e_z_cmd=c.e_z_cmd_m,
            tau_c_cmd=c.tau_c_cmd_Nm,
            phase=c.phase,
            k_nom=meta.gains.get("k_nom"),
            e_z_law=c.e_z_law_m,
            tau_c_law=c.tau_c_law_Nm,
        )
    names = {c.name for c in active}
    new_contact = prev_active is not None and bool(names - prev_active)
    return FrameInput(
        t_ns=lf.log_time_ns,
        frame=frame,
        wrenches=wrenches,
        com_acc=lf.centroidal.com_acceleration_mps2,
        controller=ctl,
        new_contact=new_contact,
        dcm=lf.centroidal.dcm_m,
    )


def _within(kind: str, values: Iterable[Any]) -> bool:
    """Every value a number within ``LIMITS[kind]`` (NaN and None are not)."""
    lo, hi = LIMITS[kind]
    return all(isinstance(v, float) and lo <= v <= hi for v in values)


def _checked_frame(lf: LogFrame, meta: LogMeta) -> Frame | None:
    """The :class:`Frame` that ``scenario_from_dict(lf.scenario_dict(meta))`` builds (the
    DCM dropped without a desired one), from the frame's arrays, when every number is
    within the scenario's ``LIMITS`` and the contacts and frame accept them; else None
    (the validating path then raises its own error). The same values reach the same
    constructors: the same frame, without the per-number checks of the generic parser."""
    gains = [float(meta.gains[k]) for k in ("k_nom", "k_hhv") if k in meta.gains]
    mass, dz = meta.mass_kg, meta.delta_z_m
    ce, ctl = lf.centroidal, lf.controller
    sec = None if ctl is None else ctl.ankle_section()
    e_z = float(sec.e_z) if sec is not None else 0.0
    tau = np.asarray(sec.tau_c if sec is not None else ce.tau_c_Nm, dtype=float)
    opt = {} if ctl is None else {"dcm": ce.dcm_m, "dcm_desired": ctl.dcm_desired_m}
    if ctl is not None:
        opt["ecmp_desired"] = ctl.ecmp_desired_m
    lengths = [e_z, *ce.com_m.tolist()]
    for v in opt.values():
        lengths += v.tolist()
    if not (
        _within("mass", [mass])
        and _within("delta_z", [dz])
        and _within("gain", gains)
        and _within("torque", tau.tolist())
        and tau.shape == (3,)
    ):
        return None
    specs = {c.name: c for c in meta.contacts}
    active = [c for c in lf.contacts if c.active]
    if len(active) > MAX_CONTACTS:
        return None
    contacts: list[Contact] = []
    try:
        for c in active:
            lengths += c.position_m.tolist()
            if len(c.name) > MAX_NAME_CHARS:
                return None
            if c.type == "surface":
                R = c.R_world_contact
                spec = specs.get(c.name)
                cb = None if spec is None else spec.cop_bounds_m
                if not (
                    _within("direction", R.ravel().tolist())
                    and _within("half_length", [c.half_length_x_m, c.half_length_y_m])
                    and _within("mu", [c.mu])
                    and _within("force", [c.f_min_N])
                    and (cb is None or (len(cb) == 4 and _within("half_length_signed", cb)))
                ):
                    return None
                contacts.append(
                    SurfaceContact(
                        name=c.name,
                        position=c.position_m,
                        R_world_contact=R,
                        half_length_x=c.half_length_x_m,  # type: ignore[arg-type]
                        half_length_y=c.half_length_y_m,  # type: ignore[arg-type]
                        mu=c.mu,  # type: ignore[arg-type]
                        f_min=c.f_min_N,  # type: ignore[arg-type]
                        cop_bounds=None if cb is None else tuple(cb),  # type: ignore[arg-type]
                    )
                )
            else:
                if not (
                    _within("direction", c.normal.tolist())
                    and _within("force", [c.f_n_min_N, c.f_n_max_N, c.f_t_max_N])
                    and (c.mu is None or _within("mu", [c.mu]))
                ):
                    return None
                contacts.append(
                    PointContact(
                        name=c.name,
                        position=c.position_m,
                        normal=c.normal,
                        f_n_min=c.f_n_min_N,  # type: ignore[arg-type]
                        f_n_max=c.f_n_max_N,  # type: ignore[arg-type]
                        mu=c.mu,
                        f_t_max=c.f_t_max_N,  # type: ignore[arg-type]
                    )
                )
        if not _within("length", lengths):
            return None
        return Frame(
            mass=mass,
            com=ce.com_m,
            b=math.sqrt(dz / GRAVITY_MPS2),
            e_z=e_z,
            tau_c=tau,
            contacts=tuple(contacts),
            **opt,
        )
    except (InvalidContactError, InvalidFrameError):
        return None


@dataclass(frozen=True)
class _Task:
    path: str
    indices: tuple[int, ...]
    autopsy: bool = True
    coherent: bool = True
    n_frames: int = -1  # frames of the log as the parent indexed it (-1: unknown)
    per_kind_bin_ns: int = 0  # per-constraint sets once per bin of log time (0: every frame)
    prev_index: int = -1  # the analysed frame before indices[0] (-1: none)


def _open_for_task(task: _Task) -> LogReader:
    """The log, opened lazily (message indexes only) when that indexes the same frames."""
    if task.n_frames >= 0:
        log = LogReader(task.path, lazy=True)
        if log.lazy and len(log) == task.n_frames:
            return log
        log.close()
    return LogReader(task.path)


def _run_task(task: _Task) -> tuple[list[FrameAnalysis], list[str]]:
    """Worker: analyse the given frames of one log (opens the log itself).

    With ``task.coherent`` the frames share one
    :class:`~ecmp_viz.geometry.coherent.CoherentProjector` (each set replays the
    previous frame's walk when its certificate holds: the same sets to rounding).
    """
    out, errors = [], []
    projector = CoherentProjector() if task.coherent else None
    with _warnings.catch_warnings():
        _warnings.simplefilter("ignore", LogWarning)
        with _open_for_task(task) as log:
            last: tuple[int, set[str]] | None = None  # (index, active contacts) read last
            kinds_at = _per_kind_frames(log.times_ns, task)
            for i in task.indices:
                try:
                    lf = log.frame(i)
                    names = {c.name for c in lf.contacts if c.active}
                    prev = None
                    if i > 0:
                        if last is not None and last[0] == i - 1:
                            prev = last[1]
                        else:
                            prev = {c.name for c in log.frame(i - 1).contacts if c.active}
                    last = (i, names)
                    if not lf.is_finite:
                        continue
                    inp = frame_input(lf, log.meta, task.path, prev)
                    out.append(
                        analyze_frame(
                            inp, autopsy=task.autopsy, projector=projector, per_kind=i in kinds_at
                        )
                    )
                except EcmpVizError as exc:
                    errors.append(" ".join(str(exc).split()))
    return out, errors


def _per_kind_frames(times: np.ndarray, task: _Task) -> set[int]:
    """The task's frames whose per-constraint sets are computed: every one, or (with
    ``per_kind_bin_ns``) those in another bin of log time than the analysed frame
    before them (the same frames however the log is cut into tasks)."""
    if task.per_kind_bin_ns <= 0:
        return set(task.indices)
    t = np.asarray(times, np.int64)
    idx = np.asarray(task.indices, np.int64)
    prev = np.concatenate([[task.prev_index], idx[:-1]])
    b = (t[idx] - t[0]) // task.per_kind_bin_ns
    pb = np.where(prev >= 0, (t[np.maximum(prev, 0)] - t[0]) // task.per_kind_bin_ns, -1)
    return {int(i) for i, new in zip(idx, b != pb) if new}


class _Tracks:
    """Per-contact records over the series rows (for :class:`ContactTrack`)."""

    def __init__(self, meta: LogMeta) -> None:
        self.meta = meta
        self.rows: dict[str, dict[int, Any]] = {}
        self.first: dict[str, Any] = {}

    def add(self, row: int, lf: LogFrame) -> None:
        for c in lf.contacts:
            self.rows.setdefault(c.name, {})[row] = c
            self.first.setdefault(c.name, lf)

    def _contact(self, name: str) -> Contact | None:
        lf = self.first[name]
        d = lf.scenario_dict(self.meta)
        if "dcm_desired" not in d:
            d.pop("dcm", None)  # only the contact's geometry is wanted here
        c0 = next(c for c in lf.contacts if c.name == name)
        entry = c0.scenario_dict()
        spec = next((c for c in d["contacts"] if c["name"] == name), None)
        if spec is not None:
            entry = spec  # carries cop_bounds
        try:
            fr = scenario_from_dict({**d, "contacts": [entry]}, f"contact {name}").frame
        except EcmpVizError:
            return None
        return fr.contacts[0]

    def tracks(self, n: int) -> list[ContactTrack]:
        out = []
        for name, rows in self.rows.items():
            c = self._contact(name)
            if c is None:
                continue
            present = np.zeros(n, bool)
            active = np.zeros(n, bool)
            pos = np.full((n, 3), np.nan)
            R = np.tile(np.eye(3), (n, 1, 1))
            wr = np.full((n, 6), np.nan)
            for k, cs in rows.items():
                present[k], active[k] = True, cs.active
                pos[k] = cs.position_m
                R[k] = cs.R_world_contact
                if cs.wrench_N_Nm is not None:
                    wr[k] = cs.wrench_N_Nm
            out.append(ContactTrack(c, present, active, pos, R, wr))
        return out


def _support_reference_error(xi: np.ndarray, centre: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """|(ξ − c) − (ξ − c)(t0)| [m]: the DCM error without a desired DCM (SCHEMA.md)."""
    d = xi - centre
    first = t_s <= (t_s[0] + 0.1 if len(t_s) else 0.0)
    ok = first & np.all(np.isfinite(d), axis=1)
    if not ok.any():
        return np.full(len(xi), np.nan)
    return np.linalg.norm(d - np.median(d[ok], axis=0), axis=1)


def _wrench_sums(
    com: np.ndarray, rows: list[int], wrenches: list[Any], at: list[Any]
) -> tuple[np.ndarray, np.ndarray]:
    """Per series row, Σ f and Σ (f × (x − p) + m) over its contacts' wrenches (f, m) at p
    (``rows[j]``: the row of ``wrenches[j]`` applied at ``at[j]``), summed contact after
    contact in the log's order (the same sums as one row at a time)."""
    f, tau = np.zeros((len(com), 3)), np.zeros((len(com), 3))
    if rows:
        idx = np.asarray(rows, np.intp)
        w = np.asarray(wrenches, float).reshape(-1, 6)
        np.add.at(f, idx, w[:, :3])
        np.add.at(tau, idx, np.cross(w[:, :3], com[idx] - np.asarray(at, float)) + w[:, 3:6])
    return f, tau


def _mean_positions(n: int, counts: list[int], positions: list[Any]) -> np.ndarray:
    """Per row, the mean (x, y) of its ``counts[row]`` consecutive ``positions`` (NaN: none)."""
    c = np.asarray(counts, np.intp)
    s = np.zeros((n, 3))
    if positions:
        np.add.at(s, np.repeat(np.arange(n), c), np.asarray(positions, float).reshape(-1, 3))
    with np.errstate(invalid="ignore", divide="ignore"):
        return (s / c[:, None])[:, :2]


def _series(log: LogReader, stride: int) -> tuple[Series, list[int], int, _Tracks]:
    """Per-tick series (every ``stride``-th frame), the indices of finite frames, contacts."""
    meta = log.meta
    b2m = (meta.delta_z_m / meta.gravity_mps2) / meta.mass_kg
    rows: dict[str, list[Any]] = {
        k: []
        for k in (
            "t",
            "com",
            "vel",
            "err",
            "tau",
            "push",
            "phase",
            "e_cmd",
            "e_nom",
            "e_ankle",
            "vnom",
            "vankle",
            "vhhv",
            "vcmd",
            "contacts",
            "quat",
            "xi",
            "ez_cmd",
            "tau_cmd",
        )
    }
    tracks = _Tracks(meta)
    finite, skipped = [], 0
    # per active contact of the series rows: its row, wrench (rows with all wrenches), position
    contact_rows: list[int] = []
    wrenches: list[Any] = []
    wrench_at: list[Any] = []
    positions: list[Any] = []
    counts: list[int] = []
    oks: list[bool] = []
    has_ctl = has_push = False
    have_wrench = True
    for lf in log.iter_frames():
        if not lf.is_finite:
            skipped += 1
            continue
        finite.append(lf.index)
        if lf.index % stride:
            continue
        ce = lf.centroidal
        row = len(rows["t"])
        act = [c for c in lf.contacts if c.active]
        ok = all(c.wrench_N_Nm is not None for c in act)
        have_wrench &= ok
        if ok:  # the wrench sums of every row at once, after the loop (_wrench_sums)
            contact_rows += [row] * len(act)
            wrenches += [c.wrench_N_Nm for c in act]
            wrench_at += [c.position_m for c in act]
        positions += [c.position_m for c in act]
        counts.append(len(act))
        oks.append(ok)
        ctl = lf.controller
        tracks.add(row, lf)
        rows["xi"].append(ce.dcm_m[:2])
        rows["quat"].append(lf.state.base_quat_wxyz)
        rows["t"].append(lf.log_time_ns)
        rows["contacts"].append(SupportSeries.row(lf.contacts))
        rows["com"].append(ce.com_m)
        rows["vel"].append(ce.com_velocity_mps)
        rows["tau"].append(ce.tau_c_Nm)  # the logged τ_c where a wrench is missing
        if ctl is not None:
            has_ctl = True
            rows["err"].append(float(np.linalg.norm((ce.dcm_m - ctl.dcm_desired_m)[:2])))
            rows["phase"].append(ctl.phase)
            rows["e_cmd"].append(ctl.ecmp_cmd_xy_m)
            rows["e_nom"].append(ctl.ecmp_nominal_xy_m)
            rows["e_ankle"].append(ctl.ecmp_ankle_xy_m)
            rows["ez_cmd"].append(ctl.e_z_cmd_m)
            rows["tau_cmd"].append(ctl.tau_c_cmd_Nm)
            for k in ("nom", "ankle", "hhv", "cmd"):
                rows["v" + k].append(float(ctl.vdot.get(k, math.nan)))
        else:
            rows["err"].append(math.nan)
        d = lf.disturbance
        if d is not None:
            has_push = True
        rows["push"].append(np.zeros(3) if d is None else d.force_N)
    arr = lambda k, w: np.array(rows[k], float).reshape(-1, w)  # noqa: E731
    t_ns = np.array(rows["t"], np.int64)
    com = arr("com", 3)
    ok_rows = np.array(oks, bool)
    f, tau = _wrench_sums(com, contact_rows, wrenches, wrench_at)
    tau = np.where(ok_rows[:, None], tau, arr("tau", 3))
    f[~ok_rows] = np.nan
    e_real = com - b2m * f
    centre = _mean_positions(len(t_ns), counts, positions)
    err = np.array(rows["err"], float)
    ref = "desired"
    if not has_ctl and len(t_ns):
        err = _support_reference_error(arr("xi", 2), centre, (t_ns - t_ns[0]) * 1e-9)
        ref = "support_centre_t0"
    s = Series(
        t_ns=t_ns,
        com=com,
        com_vel=arr("vel", 3),
        dcm_error=err,
        e_z=e_real[:, 2].copy(),
        tau_c=tau,
        mass=meta.mass_kg,
        push_force=arr("push", 3) if has_push else None,
        contact_force=f if have_wrench else None,
        phase=rows["phase"] if has_ctl else None,
        b=math.sqrt(meta.delta_z_m / meta.gravity_mps2),
        support=SupportSeries.from_rows(rows["contacts"]),
        base_quat=arr("quat", 4),
        dcm_error_reference=ref,
    )
    s.ecmp["e_real"] = e_real[:, :2].copy()
    if has_ctl:
        for k in ("e_cmd", "e_nom", "e_ankle"):
            s.ecmp[k] = arr(k, 2)
        s.vdot = {f"V̇_{k}": np.array(rows["v" + k]) for k in ("nom", "ankle", "hhv", "cmd")}
        if len(rows["ez_cmd"]) == len(t_ns):  # the commanded e_z, τ_c (the report's labels)
            s.e_z_cmd = np.array(rows["ez_cmd"], float)
            s.tau_c_cmd = arr("tau_cmd", 3)
    return s, finite, skipped, tracks


def _poly(p: np.ndarray | None) -> list[list[float]] | None:
    return None if p is None else np.round(np.asarray(p), 9).tolist()


def _num(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def analysis_record(r: FrameAnalysis, states: Sequence[ContactState] = ()) -> dict[str, Any]:
    """One /ecmp/analysis message (INTERFACE-11: contact states, capture margins, limiting)."""
    vec = lambda v: None if v is None else [float(x) for x in v]  # noqa: E731
    lim = r.limiting_info
    return {
        "contact_states": [s.to_json() for s in states],
        "capture_margin_ankle_m": _num(r.capture_margin_ankle),
        "capture_margin_modulated_m": _num(r.capture_margin_modulated),
        "limiting": {
            "constraint": lim.constraint,
            "contact": lim.contact,
            "margin_m": _num(lim.margin_m),
        },
        "limiting_constraint": r.limiting,
        "dcm": vec(r.xi),
        "t_ns": r.t_ns,
        "per_kind": {k: _poly(v) for k, v in r.per_kind.items()} if r.per_kind else None,
        "per_kind_section": None
        if r.per_kind_section is None
        else {"e_z": r.per_kind_section[0], "tau_c": vec(r.per_kind_section[1])},
        "feasible": _poly(r.feasible),
        "ankle": _poly(r.ankle),
        "recovering": _poly(r.recovering),
        "e_real": vec(r.e_real),
        "tau_real": vec(r.tau_real),
        "probe": vec(r.probe),
        "in_feasible": r.in_feasible,
        "feasible_distance": r.feasible_distance
        if r.feasible_distance is None or math.isfinite(r.feasible_distance)
        else None,
        "limiting_distance": r.limiting_distance,
        "phase": r.phase,
        "dcm_error": r.dcm_error,
        "ankle_section_source": r.ankle_section_source,
    }


class AnalysisWriter:
    """analysis.mcap written as the records come: one JSON message per analysed frame on
    /ecmp/analysis (and Foxglove's scene), the summary metadata last (:meth:`finish`).

    The file is written as ``<path>.tmp`` and renamed by :meth:`finish`, so a run that
    stops early leaves no partial analysis.mcap.
    """

    def __init__(self, path: Path, source: str) -> None:
        self.path = Path(path)
        self._tmp = self.path.with_name(self.path.name + ".tmp")
        self._f = open(self._tmp, "wb")
        w = self._w = Writer(self._f, compression=CompressionType.ZSTD)
        w.start(profile="", library="ecmp_viz")
        sid = w.register_schema(ANALYSIS_SCHEMA, "jsonschema", schema_bytes(ANALYSIS_TOPIC))
        self._cid = w.register_channel(ANALYSIS_TOPIC, "json", sid, {"version": ANALYSIS_VERSION})
        self._source = source
        self._fox = foxglove_for_analysis(w, source)  # Foxglove's 3D scene and links (or None)
        # Foxglove's scene at most at FOXGLOVE_MAX_HZ: at 1 kHz its forward kinematics and
        # JSON cost more than the analysis itself (/ecmp/analysis keeps every frame)
        self._min_dt = int(0.99e9 / FOXGLOVE_MAX_HZ)
        self._last_fox: int | None = None
        self._seq = 0

    def add(self, r: FrameAnalysis, states: Sequence[ContactState] = ()) -> None:
        """One frame's record (``states``: the contact states at its time)."""
        rec = analysis_record(r, states)
        self._w.add_message(
            self._cid,
            log_time=r.t_ns,
            publish_time=r.t_ns,
            sequence=self._seq,
            data=_RECORD_JSON.encode(rec).encode(),
        )
        self._seq += 1
        if (
            self._fox is not None
            and rec["per_kind"] is not None  # every one unless PER_KIND_MAX_HZ is exceeded
            and (self._last_fox is None or r.t_ns - self._last_fox >= self._min_dt)
        ):
            self._fox.write(rec)
            self._last_fox = r.t_ns

    def finish(self, summary: dict[str, Any]) -> None:
        """The summary metadata, the index, and the file renamed into place."""
        self._w.add_metadata(
            "ecmp_viz_analysis",
            {"version": ANALYSIS_VERSION, "source": self._source, "summary": json.dumps(summary)},
        )
        if self._fox is not None:
            self._fox.close()
        self._w.finish()
        self._f.close()
        self._tmp.replace(self.path)

    def abort(self) -> None:
        """Close and remove the partial file."""
        self._f.close()
        self._tmp.unlink(missing_ok=True)


def write_analysis_mcap(
    path: Path,
    results: Sequence[FrameAnalysis],
    summary: dict[str, Any],
    source: str,
    states: Sequence[Sequence[ContactState]] | None = None,
) -> None:
    """analysis.mcap of all ``results`` at once (:class:`AnalysisWriter`).

    ``states[i]``: the contact states at results[i] (all contacts of the log).
    """
    w = AnalysisWriter(path, source)
    try:
        for i, r in enumerate(results):
            w.add(r, states[i] if states else ())
    except BaseException:
        w.abort()
        raise
    w.finish(summary)


def recorded_log_source(analysis: str | Path) -> str | None:
    """The log path an analysis.mcap records in its ``ecmp_viz_analysis`` metadata
    (``source``, as given to ``analyze``); None: no such record, or the file is unreadable."""
    try:
        with open(analysis, "rb") as f:
            for rec in make_reader(f).iter_metadata():
                if rec.name == "ecmp_viz_analysis":
                    src = rec.metadata.get("source")
                    return src if isinstance(src, str) and src else None
    except Exception:  # noqa: BLE001 - a file without the record: None
        return None
    return None


def read_analysis_mcap(path: str | Path) -> list[dict[str, Any]]:
    """The per-frame records of an analysis.mcap (for the viewer)."""
    p = Path(path)
    try:
        with open(p, "rb") as f:
            out = []
            for _s, ch, msg in make_reader(f).iter_messages(topics=[ANALYSIS_TOPIC]):
                if ch.metadata.get("version", "").split("/")[-1].split(".")[0] != "1":
                    raise LogFormatError(p, f"unsupported analysis version {ch.metadata}")
                out.append(json.loads(msg.data))
            return out
    except FileNotFoundError:
        raise AnalysisError(p, "no such file") from None
    except (json.JSONDecodeError, Exception) as exc:
        if isinstance(exc, LoaderError):
            raise
        raise LogFormatError(p, f"not an analysis log ({type(exc).__name__}: {exc})") from None


def _key_instants(results: Sequence[FrameAnalysis], summary: dict[str, Any], t0_ns: int):
    if not results:
        return []
    ts = np.array([(r.t_ns - t0_ns) * 1e-9 for r in results])
    picks = [("start", 0)]
    for p in summary.get("pushes", [])[:2]:
        picks.append((f"push end t={p['t_end_s']:.2f}s", int(np.argmin(np.abs(ts - p["t_end_s"])))))
    errs = [(-1.0 if r.dcm_error is None else r.dcm_error) for r in results]
    k = int(np.argmax(errs))
    picks.append((f"max DCM error t={ts[k]:.2f}s", k))
    picks.append(("end", len(results) - 1))
    seen, out = set(), []
    for title, i in picks:
        if i not in seen:
            seen.add(i)
            out.append((title, results[i]))
    return out


def _contact_states(series: Series, tracks: _Tracks) -> dict[str, Sequence[ContactState]]:
    """Per contact of the log, its state at every series sample."""
    n = len(series.t_s)
    return {tr.contact.name: track_states(series.t_s, tr, series.mass) for tr in tracks.tracks(n)}


def _states_at(
    series: Series, states: dict[str, Sequence[ContactState]], results: Sequence[FrameAnalysis]
) -> list[list[ContactState]]:
    """Per analysed frame, the contact states at its time (the series sample at or after)."""
    n = len(series.t_ns)
    if not n:
        return [[] for _ in results]
    idx = np.clip(np.searchsorted(series.t_ns, [r.t_ns for r in results]), 0, n - 1)
    return [[st[k] for st in states.values()] for k in idx]


def _autopsy(
    src: str,
    series: Series,
    states: dict[str, Sequence[ContactState]],
    results: Sequence[FrameAnalysis],
) -> Autopsy:
    """The autopsy of the log (``states``: :func:`_contact_states`)."""
    t = series.t_s
    n = len(t)
    t0 = int(series.t_ns[0]) if n else 0
    ft = np.array([(r.t_ns - t0) * 1e-9 for r in results])
    cm = [r.capture_margin_ankle for r in results]
    with _warnings.catch_warnings():
        _warnings.simplefilter("ignore", LogWarning)
        with LogReader(src, lazy=True) as log:  # frames found by time, not by index
            times = np.asarray(log.times_ns)

            def frame_at(t_s: float) -> tuple[Any, np.ndarray] | None:
                i = int(np.argmin(np.abs(times - (t0 + round(t_s * 1e9)))))
                try:
                    lf = log.frame(i)
                    inp = frame_input(lf, log.meta, src, None)
                except EcmpVizError:
                    return None
                return inp.frame, np.asarray(lf.centroidal.dcm_m, float)[:2]

            return autopsy_from(
                t,
                series.com[:, 2],
                series.base_quat,
                states,
                ft,
                cm,
                frame_at=frame_at,
                **fall_support(series),
            )


def _with_per_kind(
    src: str, picks: list[tuple[str, FrameAnalysis]]
) -> list[tuple[str, FrameAnalysis]]:
    """The report's key instants, each with its per-constraint sets (recomputed for the
    few whose frame did not compute them, see PER_KIND_MAX_HZ)."""
    if all(r.per_kind for _, r in picks):
        return picks
    out = []
    with _warnings.catch_warnings():
        _warnings.simplefilter("ignore", LogWarning)
        with LogReader(src, lazy=True) as log:
            times = np.asarray(log.times_ns)
            for title, r in picks:
                if not r.per_kind:
                    i = int(np.clip(np.searchsorted(times, r.t_ns), 0, len(times) - 1))
                    try:
                        full = analyze_frame(frame_input(log.frame(i), log.meta, src, None))
                        r = dataclasses.replace(r, per_kind=full.per_kind)
                    except EcmpVizError:
                        pass  # the snapshot shows the combined sets only
                out.append((title, r))
    return out


@dataclass(frozen=True)
class _Plan:
    """How :func:`analyze_log` cuts the picked frames into worker tasks."""

    src: str
    n: int
    step: int
    dt: float
    workers: int
    segment_frames: int
    autopsy: bool
    coherent: bool
    warn: list[str]

    def tasks(self, picked: tuple[int, ...], parallel: bool = False) -> list[_Task]:
        seg = max(1, int(self.segment_frames))
        if self.coherent and parallel:
            # longer runs of consecutive frames per task (each task walks its first frame),
            # still 4 tasks per worker to balance the load
            seg = max(seg, math.ceil(len(picked) / (4 * self.workers)))
        chunks = [picked[i : i + seg] for i in range(0, len(picked), seg)]
        lazy_n = self.n if not self.warn else -1  # workers may open lazily: the same frames
        fast = self.coherent and 1.0 / (self.step * self.dt) > 1.01 * PER_KIND_MAX_HZ
        bin_ns = round(1e9 / PER_KIND_MAX_HZ) if fast else 0  # baseline: every set every frame
        return [
            _Task(
                self.src,
                c,
                self.autopsy,
                self.coherent,
                lazy_n,
                bin_ns,
                picked[k * seg - 1] if k else -1,
            )
            for k, c in enumerate(chunks)
        ]

    def submit(self, pool: ProcessPoolExecutor, picked: tuple[int, ...]) -> list[Future[Any]]:
        return [pool.submit(_run_task, task) for task in self.tasks(picked, parallel=True)]


SegmentMap = Callable[[Callable[[Any], Any], list[Any]], Iterable[Any]]
#: Frames per segment task (a segment is analysed by one process or Ray task).
SEGMENT_FRAMES = 50


def analyze_log(
    path: str | Path,
    out_dir: str | Path,
    rate_hz: float | None = DEFAULT_RATE_HZ,
    workers: int = 2,
    map_segments: SegmentMap | None = None,
    segment_frames: int = SEGMENT_FRAMES,
    autopsy: bool = True,
    coherent: bool = True,
) -> dict[str, Any]:
    """Analyse one log; write summary.json, analysis.mcap and report.html into out_dir.

    Args:
        path: the log.
        out_dir: output folder (created).
        rate_hz: rate of the set computations (None: every frame).
        workers: processes for the set computations (1: in this process).
        map_segments: ``map_segments(fn, tasks) -> results`` to run the per-segment
            tasks elsewhere (e.g. as Ray tasks, see :mod:`ecmp_viz.pipeline.batch`); overrides
            ``workers``. Each task holds only the log's path and frame indices.
        segment_frames: analysed frames per segment task.
        autopsy: compute the fall autopsy (contact states and events, capture margins,
            limiting constraint, summary "autopsy"); False is the benchmark baseline.
        coherent: consecutive frames of a task replay each other's set computations
            (:mod:`ecmp_viz.geometry.coherent`; same results to rounding), and above
            PER_KIND_MAX_HZ the per-constraint sets are kept at that rate; False: every
            set of every frame from scratch (the baseline of ``benchmarks/analyze.py``).

    Returns:
        The summary dict.
    """
    src = str(path)
    with _warnings.catch_warnings(record=True) as caught:
        _warnings.simplefilter("always", LogWarning)
        log = LogReader(path)
    warn = [str(w.message) for w in caught if issubclass(w.category, LogWarning)]
    out = Path(out_dir)
    pool: ProcessPoolExecutor | None = None
    try:
        with log:
            n = len(log)
            if n == 0:
                raise AnalysisError(path, "the log has no complete frame")
            t = log.times_ns
            dt = float(np.median(np.diff(t))) * 1e-9 if n > 1 else 1e-3
            step = 1 if rate_hz is None else max(1, round(1.0 / (rate_hz * dt)))
            plan = _Plan(src, n, step, dt, workers, segment_frames, autopsy, coherent, warn)
            # The workers start on the frames as if all were finite (the tasks are then
            # the same as after the series) while this process reads the series.
            guess = tuple(range(0, n, step))
            pending = None
            if map_segments is None and workers > 1 and len(plan.tasks(guess, True)) > 1:
                pool = ProcessPoolExecutor(max_workers=workers, initializer=single_threaded_blas)
                pending = plan.submit(pool, guess)
            stride = max(1, math.ceil(n / MAX_SERIES))
            series, finite, skipped, tracks = _series(log, stride)
        if skipped:
            warn.append(f"{skipped} frame(s) with NaN values skipped")
        picked = tuple(finite[::step])
        if pending is not None and picked != guess:  # NaN frames: the tasks differ
            for f in pending:
                f.cancel()
            pending = None
        if pool is not None and pending is None and len(plan.tasks(picked, True)) > 1:
            pending = plan.submit(pool, picked)
        states = _contact_states(series, tracks) if autopsy else None
        # the report's series plots need no analysed frame: rendered while the workers run
        series_html = series_sections(series) if pending is not None else None
        out.mkdir(parents=True, exist_ok=True)
        writer = AnalysisWriter(out / "analysis.mcap", src)
        results: list[FrameAnalysis] = []
        errors: list[str] = []
        try:
            if pending is not None:
                chunks: Iterable[tuple[list[FrameAnalysis], list[str]]] = (
                    f.result() for f in pending
                )
            elif map_segments is not None:
                chunks = map_segments(_run_task, plan.tasks(picked))
            else:
                par = map_segments is None and workers > 1  # one task: run here
                chunks = (_run_task(task) for task in plan.tasks(picked, par))
            for res, errs in chunks:  # written as they come: overlaps the workers
                at = _states_at(series, states, res) if states else [()] * len(res)
                for r, st in zip(res, at):
                    writer.add(r, st)
                results.extend(res)
                errors.extend(errs)
        except BaseException:
            writer.abort()
            raise
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    frame_dt = step * dt
    if errors:
        warn.append(f"{len(errors)} frame(s) could not be analysed, first: {errors[0]}")
    summary = summarize(series, results, frame_dt, warnings=warn, skipped_frames=skipped)
    summary["set_rate_hz"] = 1.0 / frame_dt
    if autopsy and states is not None:
        ap = _autopsy(src, series, states, results)
        summary["autopsy"] = ap.to_json()
        summary["contact_events"] = [
            {k: e.to_json()[k] for k in ("contact", "event", "t_start_s", "t_end_s")}
            | {"constraint": e.constraint, "source": e.source}
            for e in ap.events
        ]
        summary["fell"] = ap.fell
    writer.finish(summary)
    snaps = [
        (title, r, series.com[min(int(np.searchsorted(series.t_ns, r.t_ns)), len(series.t_ns) - 1)])
        for title, r in _with_per_kind(src, _key_instants(results, summary, int(t[0])))
    ]
    capture = None
    if autopsy and results:
        nan = float("nan")
        capture = (
            np.array([(r.t_ns - int(t[0])) * 1e-9 for r in results]),
            np.array(
                [nan if r.capture_margin_ankle is None else r.capture_margin_ankle for r in results]
            ),
            np.array(
                [
                    nan if r.capture_margin_modulated is None else r.capture_margin_modulated
                    for r in results
                ]
            ),
        )
    report = render_report(summary, series, snaps, src, capture, series_html)
    (out / "report.html").write_text(report, encoding="utf-8")
    tmp = out / "summary.json.tmp"
    tmp.write_text(json.dumps(summary, indent=1))
    tmp.replace(out / "summary.json")  # written last and atomically: marks a complete result
    return summary
