"""Playback of precomputed analysis results (``ecmp-viz analyze`` → ``DIR/analysis.mcap``).

An analysis file holds, per analysed instant, the sets (ankle set at the
law's e_z/τ_c, else the commanded ones, modulated feasible set at the realised ones, the four
per-constraint sets, the recovering set), the limiting constraint and the
phase, but not the robot or its contacts: those come from the log it was
computed from. :func:`frames_with_analysis` reads the log at exactly the
analysed instants and attaches the analysis sets, so playback draws them
without recomputing anything.

Finding the pair (no path comes from the browser):

- ``find_source_log(DIR/analysis.mcap)``: the log path the analysis records
  (relative to ``DIR`` first, then as recorded; :mod:`server.analysis_log`),
  then ``DIR.mcap`` next to ``DIR``
  (the live session's convention), then the other ``*.mcap`` in ``DIR`` and in
  its parent, the first whose frame times contain the analysed ones;
- ``find_analysis(LOG.mcap)``: ``LOG/analysis.mcap`` (same stem), then
  ``analysis.mcap`` beside the log, checked the same way.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ecmp_viz.geometry.constraints import KINDS
from ecmp_viz.geometry.sets import FrameSets, compute_sets, dcm_halfplane
from server.analysis_log import missing_log_message, recorded_log_candidates
from server.autopsy_data import capture_margin_ankle, read_summary_autopsy
from server.playback import PlaybackFrame
from server.sources import LazyFrames, LoadedLog, frames_from_log, open_log

ANALYSIS_NAME = "analysis.mcap"
#: Per-frame autopsy fields of an analysis record (docs/INTERFACE-11, SCHEMA.md).
AUTOPSY_FIELDS = ("contact_states", "capture_margin_ankle_m", "capture_margin_modulated_m")
#: A polygon vertex farther than this from the CoM marks a clipped (unbounded) set [m].
_UNBOUNDED_M = 5.0


def read_analysis(path: str | Path) -> list[dict[str, Any]]:
    """The per-frame analysis records (see :func:`ecmp_viz.pipeline.analyze.read_analysis_mcap`)."""
    from ecmp_viz.pipeline.analyze import read_analysis_mcap  # only when an analysis is opened

    return read_analysis_mcap(path)


def is_analysis(path: str | Path) -> bool:
    """Whether ``path`` is an analysis file (not a log)."""
    try:
        return len(read_analysis(path)) > 0
    except Exception:  # noqa: BLE001 - anything unreadable is not an analysis
        return False


def _log_times(path: Path) -> np.ndarray | None:
    from loaders.reader import LogReader

    try:  # lazy: the index only (no chunk decoded), the times are all that is needed
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the real open reports them
            with LogReader(path, lazy=True) as log:
                return np.asarray(log.times_ns)
    except Exception:  # noqa: BLE001 - not a log
        return None


def _covers(log: Path, t_ns: Sequence[int]) -> bool:
    times = _log_times(log)
    if times is None or len(times) == 0 or not len(t_ns):
        return False
    probe = np.asarray([t_ns[0], t_ns[len(t_ns) // 2], t_ns[-1]])
    i = np.searchsorted(times, probe).clip(0, len(times) - 1)
    return bool(np.all(times[i] == probe))


def find_source_log(analysis: str | Path) -> Path | None:
    """The log an analysis file was computed from, or None (see the module docstring)."""
    a = Path(analysis).resolve()
    records = read_analysis(a)
    t_ns = [int(r["t_ns"]) for r in records]
    d = a.parent
    # the path the analysis records (relative to it first), then the conventions
    candidates = [p.resolve() for p in recorded_log_candidates(a)]
    candidates += [d.parent / f"{d.name}.mcap"]
    for folder in (d, d.parent):
        candidates += sorted(p for p in folder.glob("*.mcap") if p.name != ANALYSIS_NAME)
    seen: set[Path] = set()
    for c in candidates:
        if c in seen or not c.is_file():
            continue
        seen.add(c)
        if _covers(c, t_ns):
            return c
    return None


def find_analysis(log: str | Path, times: np.ndarray | None = None) -> Path | None:
    """The analysis file of a log, or None (see the module docstring).

    ``times``: the log's frame times [ns] if already read (else the log is opened).
    """
    p = Path(log).resolve()
    times = _log_times(p) if times is None else times
    if times is None:
        return None
    for c in (p.with_suffix("") / ANALYSIS_NAME, p.parent / ANALYSIS_NAME):
        if not c.is_file():
            continue
        try:
            t = [int(r["t_ns"]) for r in read_analysis(c)]
        except Exception:  # noqa: BLE001 - a broken analysis is ignored
            continue
        if t and np.isin([t[0], t[-1]], times).all():
            return c
    return None


def _poly(v: object) -> np.ndarray:
    a = np.asarray(v if v is not None else [], dtype=float)
    return a.reshape(-1, 2)


def analysis_sets(pf: PlaybackFrame, record: dict[str, Any]) -> FrameSets:
    """The frame's sets from one analysis record (no projection is computed).

    ``feasible`` is the modulated set (realised e_z, τ_c), ``ankle`` the ankle set
    (the law's e_z, τ_c when logged, else the commanded: ``ankle_section_source``);
    the per-constraint sets are the ankle set's when the log has controller data.
    Polygons are drawn at the frame's e_z (``LogFrame.scenario_dict``: the ankle set's).
    A record without per-constraint sets (``per_kind: null``: an analysis above
    ``PER_KIND_MAX_HZ``) gives sets whose ``extra["complete"]`` computes them at the
    record's ``per_kind_section`` (:class:`~server.playback.SetsCache` calls it once).
    """
    frame = pf.scenario.frame
    kinds = record.get("per_kind")
    polys: dict[str, np.ndarray | None] = (
        {k: _poly(kinds.get(k)) for k in KINDS} if isinstance(kinds, dict) else {}
    )
    polys["feasible"] = _poly(record.get("feasible"))
    if record.get("ankle") is not None:
        polys["ankle"] = _poly(record["ankle"])
    rec = record.get("recovering")
    polys["recovering"] = None if rec is None else _poly(rec)
    c = frame.com[:2]
    unbounded = {
        k: bool(v is not None and len(v) and np.abs(v - c).max() > _UNBOUNDED_M)
        for k, v in polys.items()
    }
    sets = FrameSets(
        polygons=polys,
        unbounded=unbounded,
        dcm_halfplane=dcm_halfplane(frame),
        constraints=pf.scenario.constraints,
        e_z=frame.e_z,
        tau_c=frame.tau_c.copy(),
        method="analysis",
        extra={"analysis": record},
    )
    if not isinstance(kinds, dict):
        sets.extra["complete"] = lambda: _with_kinds(sets, pf, record)
    return sets


def _with_kinds(sets: FrameSets, pf: PlaybackFrame, record: dict[str, Any]) -> FrameSets:
    """``sets`` with the per-constraint sets computed at the record's section (what the
    analysis computes at its PER_KIND_MAX_HZ frames: ``analyze_frame``'s ``per_kind``)."""
    frame = pf.scenario.frame
    sec = record.get("per_kind_section") or {}
    try:
        e_z = float(sec.get("e_z", frame.e_z))
        tau = np.asarray(sec.get("tau_c", frame.tau_c), dtype=float).reshape(3)
    except (TypeError, ValueError):
        e_z, tau = frame.e_z, frame.tau_c
    got = compute_sets(
        frame.replace(e_z=e_z, tau_c=tau),
        constraints=pf.scenario.constraints,
        recovering=False,
    )
    polys = {**{k: got.polygons[k] for k in KINDS}, **sets.polygons}
    unbounded = {**{k: got.unbounded[k] for k in KINDS}, **sets.unbounded}
    unknown = frozenset(k for k in KINDS if k in got.unknown)
    extra = {k: v for k, v in sets.extra.items() if k != "complete"}
    return replace(sets, polygons=polys, unbounded=unbounded, unknown=unknown, extra=extra)


def frames_with_analysis(log: str | Path, analysis: str | Path) -> LoadedLog:
    """The log's frames at the analysed instants, each carrying its analysis sets.

    Raises:
        loaders errors: the log or the analysis cannot be read.
        ValueError: no analysed instant is in the log.
    """
    records = read_analysis(analysis)
    by_t = {int(r["t_ns"]): r for r in records}
    loaded = frames_from_log(log, times_ns=sorted(by_t), autopsy=False)
    frames = []
    for pf, i_log in zip(loaded.frames, loaded.log_indices):
        r = by_t.get(loaded.times_ns[i_log])
        if r is None:
            frames.append(pf)
            continue
        # the raw frame's facts (wrenches, ...), then the analysis's; "limiting" may be the
        # autopsy's dict {constraint, contact, margin_m} (shown by playback_gui)
        info = dict(pf.info)
        info.update(
            {
                "limiting": r.get("limiting"),
                "limiting_distance": r.get("limiting_distance"),
                "in_feasible": r.get("in_feasible"),
                "analysis_phase": r.get("phase"),
            }
        )
        for k in AUTOPSY_FIELDS:
            if k in r:
                info[k] = r[k]
        if "capture_margin_ankle_m" not in r:  # an analysis from before the autopsy
            info["capture_margin_ankle_m"] = capture_margin_ankle(pf.scenario)
        markers = dict(pf.markers)
        if r.get("e_real") is not None:
            markers["ecmp_real"] = np.asarray(r["e_real"], float)
        pf2 = PlaybackFrame(
            t_s=pf.t_s,
            scenario=pf.scenario,
            phase=pf.phase or str(r.get("phase") or ""),
            sets=None,
            base_position=pf.base_position,
            base_wxyz=pf.base_wxyz,
            joints=pf.joints,
            markers=markers,
            push=pf.push,
            info=info,
        )
        frames.append(_with_sets(pf2, analysis_sets(pf2, r)))
    if not any(f.sets is not None for f in frames):
        raise ValueError(f"{analysis}: none of its instants is in {log}")
    autopsy, events = read_summary_autopsy(analysis)
    return LoadedLog(
        name=f"{Path(log).name} + {Path(analysis).parent.name}/{Path(analysis).name}",
        frames=frames,
        log_indices=loaded.log_indices,
        skipped=loaded.skipped,
        warnings=loaded.warnings,
        model_path=loaded.model_path,
        times_ns=loaded.times_ns,
        unusable=loaded.unusable,
        model=loaded.model,
        picked=loaded.picked,
        autopsy=autopsy,
        events=None if events is None else tuple(events),
        scenario=loaded.scenario,
    )


def load_any(path: str | Path, analysis: str | Path | None = None) -> LoadedLog:
    """A log, an analysis file with its log, or a log with its analysis next to it.

    Raises:
        ValueError: an analysis file whose log cannot be found (the message says where
            it was looked for); loaders errors for unreadable files.
    """
    p = Path(path)
    if analysis is not None:
        return frames_with_analysis(p, analysis)
    lazy = None if p.name == ANALYSIS_NAME else _lazy_frames(p)
    if lazy is not None:  # a log, its index read once (the lazy open)
        a = find_analysis(p, times=lazy.times_ns)
        if a is None:
            return open_log(p, frames=lazy)  # a long log lazily
        lazy.close()
        return frames_with_analysis(p, a)
    if p.name == ANALYSIS_NAME or is_analysis(p):
        src = find_source_log(p)
        if src is None:
            raise ValueError(
                missing_log_message(
                    p, f"no log at {p.parent}.mcap, in {p.parent} or in {p.parent.parent}"
                )
            )
        return frames_with_analysis(src, p)
    return frames_from_log(p)  # not a log: the reader's error


def _lazy_frames(path: Path) -> LazyFrames | None:
    """The log opened lazily (index only), or None when it is not a readable log."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the eager open of a short log reports them
            return LazyFrames(path)
    except Exception:  # noqa: BLE001 - not a log (an analysis file, garbage): see the caller
        return None


def _with_sets(pf: PlaybackFrame, sets: FrameSets) -> PlaybackFrame:
    from dataclasses import replace

    return replace(pf, sets=sets)
