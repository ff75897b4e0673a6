"""Batch analysis of many logs (``ecmp-viz analyze DIR|LOG... --out DIR``), locally or on Ray.

One task per log: :func:`run_job` calls :func:`ecmp_viz.pipeline.analyze.analyze_log` with
``workers=1`` on a log path and returns the log's row of the dataset table (plain
str/number/bool values). Nothing read from a log crosses a process boundary
except these rows of our own making; tasks receive only paths and numbers.

Layout of ``out_dir``::

    out_dir/<name>/summary.json, analysis.mcap, report.html   (per log, analyze_log)
    out_dir/<name>/batch.json     the row + the source fingerprint, written last
                                  (atomic rename): a rerun skips the log if it is there
    out_dir/summary.csv           one row per log (and summary.parquet with pyarrow)
    out_dir/index.html            distributions (inline SVG) and links to each report

``<name>`` is the log's stem, or ``<stem>-<8 hex of the path's hash>`` when two
logs of the batch share a stem (case-insensitively). A failing log (corrupt,
foreign MCAP, empty) becomes a row with ``status="error"`` and its error; the
batch goes on, and a rerun tries it again.

Executors: ``"local"``, a process pool over all cores (``workers=1`` runs in
this process); ``"ray"``, the same tasks as Ray tasks (``ray.init(address=...)``,
or the Ray runtime already initialised in this process, or a local one). Ray
does the distribution and retries (``max_retries`` on worker death); the
driver keeps at most a few tasks per CPU in flight (Ray's documented
``ray.wait`` pattern) for back-pressure. On a cluster the logs and ``out_dir``
must be on a filesystem every node sees at the same path; a row says so when not.
On Ray, a long log's set computations are split further into nested segment
tasks of ``LogJob.segment_frames`` analysed frames (each receives the log's
path and frame indices); the per-log task gathers them and writes the results.
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import sys
import time
import warnings as _warnings
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TextIO

from ecmp_viz.errors import EcmpVizError
from ecmp_viz.geometry.constraints import KINDS
from ecmp_viz.pipeline.analyze import DEFAULT_RATE_HZ, analyze_log
from ecmp_viz.pipeline.batch_report import (
    SUMMARY_COLUMNS,
    render_index,
    table_columns,
    write_csv,
    write_parquet,
)
from loaders.errors import LoaderError, LogWarning
from loaders.reader import LogReader

#: Version of the per-log marker (batch.json); another version is recomputed.
BATCH_VERSION = "ecmp_viz_batch/1"
MARKER = "batch.json"
RESULT_FILES = ("summary.json", "analysis.mcap", "report.html")
#: File names of the dataset level (a log named like one gets a hashed folder name).
RESERVED = frozenset({"index.html", "summary.csv", "summary.parquet"})
#: Ray: a task is retried this many times when its worker dies (not on analysis errors).
RAY_MAX_RETRIES = 3
#: Ray: tasks in flight per cluster CPU (back-pressure on the driver).
RAY_IN_FLIGHT_PER_CPU = 2


class BatchError(LoaderError, ValueError):
    """A batch cannot start (missing input, no logs, unknown executor, ray not installed)."""


@dataclass(frozen=True)
class LogJob:
    """One per-log task: only paths and numbers (what crosses to a worker).

    Attributes:
        path: the log (absolute).
        out_dir: the log's result folder (absolute).
        name: the folder's name (the row's ``log``).
        rate_hz: rate of the set computations (None: every frame).
        segments_on_ray: split a long log's set computations into nested Ray tasks
            of ``segment_frames`` analysed frames each (set for the Ray executor).
        segment_frames: analysed frames per Ray segment task.
    """

    path: str
    out_dir: str
    name: str
    rate_hz: float | None
    segments_on_ray: bool = False
    segment_frames: int = 1000


@dataclass
class DatasetSummary:
    """What :func:`analyze_many` returns.

    Attributes:
        rows: one dict per log, in input order (keys: :attr:`columns`).
        columns: the table's columns.
        csv_path, parquet_path (None without pyarrow), html_path: dataset files.
        computed, skipped, failed: logs analysed now, reused from a previous run, failed.
        elapsed_s: wall time of the batch.
    """

    rows: list[dict[str, Any]]
    columns: list[str]
    csv_path: Path
    parquet_path: Path | None
    html_path: Path
    computed: int = 0
    skipped: int = 0
    failed: int = 0
    elapsed_s: float = 0.0
    executor: str = "local"
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The one-line JSON the CLI prints."""
        return {
            "logs": len(self.rows),
            "computed": self.computed,
            "skipped": self.skipped,
            "failed": self.failed,
            "fell": sum(1 for r in self.rows if r.get("fell") is True),
            "elapsed_s": round(self.elapsed_s, 3),
            "executor": self.executor,
            "csv": str(self.csv_path),
            "parquet": None if self.parquet_path is None else str(self.parquet_path),
            "html": str(self.html_path),
        }


# ---------------------------------------------------------------- inputs


def expand_inputs(paths_or_dirs: Iterable[str | Path]) -> list[Path]:
    """Files as given and each directory's ``*.mcap`` (sorted), absolute, without duplicates.

    Raises:
        BatchError: a path does not exist, or there is no log at all.
    """
    out: list[Path] = []
    seen: set[Path] = set()
    given = [Path(p) for p in paths_or_dirs]
    for p in given:
        if p.is_dir():
            found = sorted(q for q in p.glob("*.mcap") if q.is_file())
        elif p.exists():
            found = [p]
        else:
            raise BatchError(p, "no such file or directory")
        for q in found:
            r = q.resolve()
            if r not in seen:
                seen.add(r)
                out.append(r)
    if not out:
        raise BatchError(given[0] if given else "<none>", "no .mcap logs to analyse")
    return out


def result_names(paths: Sequence[Path]) -> list[str]:
    """Folder names: the stem, or stem-<hash of the path> where stems collide (case-blind)."""
    count: dict[str, int] = {}
    for p in paths:
        count[p.stem.lower()] = count.get(p.stem.lower(), 0) + 1
    names = []
    for p in paths:
        s = p.stem
        if count[s.lower()] > 1 or s.lower() in RESERVED or s.startswith("."):
            s = f"{s}-{hashlib.sha1(str(p).encode()).hexdigest()[:8]}"
        names.append(s)
    return names


def _fingerprint(job: LogJob) -> dict[str, Any]:
    st = os.stat(job.path)
    return {
        "version": BATCH_VERSION,
        "source": job.path,
        "size": st.st_size,
        "mtime_ns": st.st_mtime_ns,
        "rate_hz": job.rate_hz,
    }


def completed_row(job: LogJob) -> dict[str, Any] | None:
    """The row of a previous run if its results are complete and the log is unchanged."""
    d = Path(job.out_dir)
    try:
        mark = json.loads((d / MARKER).read_text())
        fp = _fingerprint(job)
    except (OSError, ValueError):
        return None
    if not isinstance(mark, dict) or not isinstance(mark.get("row"), dict):
        return None
    if any(mark.get(k) != v for k, v in fp.items()):
        return None
    if not all((d / f).is_file() for f in RESULT_FILES):
        return None
    return mark["row"]


# ---------------------------------------------------------------- the per-log task


def _one_line(exc: BaseException) -> str:
    msg = " ".join(str(exc).split())
    return msg if isinstance(exc, EcmpVizError) else f"{type(exc).__name__}: {msg}"


def _phase_seconds(phases: Sequence[dict[str, Any]]) -> dict[str, float]:
    """Seconds per phase: a run lasts until the next run starts (the last one: its t_end)."""
    out: dict[str, float] = {}
    for i, p in enumerate(phases):
        end = phases[i + 1]["t_start"] if i + 1 < len(phases) else p["t_end"]
        out[str(p["phase"])] = out.get(str(p["phase"]), 0.0) + float(end) - float(p["t_start"])
    return out


def summary_row(summary: dict[str, Any]) -> dict[str, Any]:
    """The analysis columns of a row, from a per-log summary.json dict."""
    row: dict[str, Any] = {k: summary.get(k) for k in SUMMARY_COLUMNS}
    row["pushes"] = len(summary.get("pushes") or [])
    row["warnings"] = "; ".join(summary.get("warnings") or []) or None
    lim = summary.get("limiting_constraint") or {}
    for k in (*KINDS, *sorted(set(lim) - set(KINDS))):
        row[f"limiting_{k}_s"] = float(lim.get(k, 0.0))
    for k, v in sorted(_phase_seconds(summary.get("phases") or []).items()):
        row[f"phase_{k}_s"] = v
    return row


def _meta_columns(path: str) -> dict[str, Any]:
    with _warnings.catch_warnings():
        _warnings.simplefilter("ignore", LogWarning)
        with LogReader(path) as log:
            meta = log.meta
    tags = dict(meta.tags)
    row: dict[str, Any] = {
        "robot": meta.robot_name,
        "policy": tags.pop("policy", None),
        "seed": tags.pop("seed", None),
    }
    for k in sorted(tags):
        row[f"tag_{k}"] = tags[k]
    return row


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _ray_segment_map(fn: Any, tasks: list[Any]) -> list[Any]:
    """Run a log's segment tasks as nested Ray tasks (the per-log task waits for them)."""
    import ray

    remote = ray.remote(num_cpus=1, max_retries=RAY_MAX_RETRIES, retry_exceptions=False)(fn)
    return ray.get([remote.remote(t) for t in tasks])


def run_job(job: LogJob) -> dict[str, Any]:
    """Analyse one log into job.out_dir; its row (status "ok" or "error"). Never raises
    for a bad log: any error of the analysis is the row's ``error``."""
    t0 = time.perf_counter()
    out = Path(job.out_dir)
    row: dict[str, Any] = {"log": job.name, "path": job.path, "result_dir": job.name}
    try:
        if not os.path.exists(job.path):
            raise BatchError(job.path, f"not visible on host {socket.gethostname()}")
        (out / MARKER).unlink(missing_ok=True)
        fp = _fingerprint(job)
        row.update(_meta_columns(job.path))
        with _warnings.catch_warnings():
            _warnings.simplefilter("ignore", LogWarning)
            if job.segments_on_ray:
                summary = analyze_log(
                    job.path,
                    out,
                    rate_hz=job.rate_hz,
                    map_segments=_ray_segment_map,
                    segment_frames=job.segment_frames,
                )
            else:
                summary = analyze_log(job.path, out, rate_hz=job.rate_hz, workers=1)
        row.update(summary_row(summary))
        row["status"], row["error"] = "ok", None
        row["elapsed_s"] = time.perf_counter() - t0
        _write_atomic(out / MARKER, json.dumps({**fp, "row": row}, indent=1))
    except Exception as exc:  # a bad log must not stop the batch; the row names it
        row["status"], row["error"] = "error", _one_line(exc)
        row["elapsed_s"] = time.perf_counter() - t0
    return row


# ---------------------------------------------------------------- progress


class Progress:
    """A plain-text progress bar with an ETA (stderr; one line per 10 % when not a TTY).

    The ETA uses the rate of the logs computed so far (skipped ones are free).
    """

    def __init__(self, total: int, stream: TextIO | None = None, enabled: bool = True) -> None:
        self.total, self.done, self.failed, self.computed = total, 0, 0, 0
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self._last_decile = -1

    def update(self, row: dict[str, Any], computed: bool = True) -> None:
        """Count one finished log."""
        self.done += 1
        self.computed += int(computed)
        self.failed += int(row.get("status") != "ok")
        self._draw()

    def line(self) -> str:
        """The current progress line."""
        el = time.perf_counter() - self.t0
        left = self.total - self.done
        eta = "?" if not self.computed else _hms(el / self.computed * left)
        n = 24
        k = n * self.done // max(1, self.total)
        return (
            f"[{'#' * k}{'.' * (n - k)}] {self.done}/{self.total} logs, {self.failed} failed, "
            f"elapsed {_hms(el)}, ETA {eta}"
        )

    def _draw(self) -> None:
        if not self.enabled:
            return
        if self.tty:
            end = "\n" if self.done == self.total else ""
            self.stream.write("\r" + self.line() + end)
        else:
            dec = 10 * self.done // max(1, self.total)
            if dec == self._last_decile and self.done != self.total:
                return
            self._last_decile = dec
            self.stream.write(self.line() + "\n")
        self.stream.flush()


def _hms(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


# ---------------------------------------------------------------- executors


def _run_local(jobs: list[LogJob], workers: int, prog: Progress) -> dict[int, dict[str, Any]]:
    rows: dict[int, dict[str, Any]] = {}
    if workers <= 1:
        for i, job in enumerate(jobs):
            rows[i] = run_job(job)
            prog.update(rows[i])
        return rows
    ex = ProcessPoolExecutor(max_workers=workers)
    try:
        futs = {ex.submit(run_job, job): i for i, job in enumerate(jobs)}
        for fut in as_completed(futs):
            i = futs[fut]
            try:
                rows[i] = fut.result()
            except Exception as exc:  # the worker process died (BrokenProcessPool, ...)
                rows[i] = _crash_row(jobs[i], exc)
            prog.update(rows[i])
    except BaseException:  # Ctrl-C: do not wait for the queued logs
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    ex.shutdown()
    return rows


def _cores() -> int:
    """CPUs this process may use (affinity), else os.cpu_count()."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _crash_row(job: LogJob, exc: BaseException) -> dict[str, Any]:
    return {
        "log": job.name,
        "path": job.path,
        "result_dir": job.name,
        "status": "error",
        "error": f"worker failed: {_one_line(exc)}",
    }


def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise BatchError(
            "--executor ray", "ray is not installed (pip install 'ecmp-viz[ray]')"
        ) from None
    return ray


def _run_ray(
    jobs: list[LogJob],
    workers: int | None,
    address: str | None,
    prog: Progress,
) -> dict[int, dict[str, Any]]:
    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        kw: dict[str, Any] = {"address": address, "log_to_driver": False}
        if address is None:
            kw.update(include_dashboard=False, num_cpus=workers)
        ray.init(**kw)
        started = True
    pending: dict[Any, int] = {}
    try:
        task = ray.remote(num_cpus=1, max_retries=RAY_MAX_RETRIES, retry_exceptions=False)(run_job)
        cpus = int(ray.cluster_resources().get("CPU", 1))
        # workers: the CPUs of a runtime we start here, else a limit on tasks in flight
        own_runtime = started and address is None
        cap = workers if workers and not own_runtime else max(1, RAY_IN_FLIGHT_PER_CPU * cpus)
        rows: dict[int, dict[str, Any]] = {}
        queue = list(enumerate(jobs))[::-1]
        while queue or pending:
            while queue and len(pending) < cap:
                i, job = queue.pop()
                pending[task.remote(replace(job, segments_on_ray=True))] = i
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                i = pending.pop(ref)
                try:
                    rows[i] = ray.get(ref)
                except ray.exceptions.RayError as exc:  # retries exhausted
                    rows[i] = _crash_row(jobs[i], exc)
                prog.update(rows[i])
        return rows
    except BaseException:  # Ctrl-C: cancel what was submitted
        for ref in pending:
            ray.cancel(ref)
        raise
    finally:
        if started:
            ray.shutdown()


# ---------------------------------------------------------------- analyze_many


def analyze_many(
    paths_or_dirs: Iterable[str | Path],
    out_dir: str | Path,
    executor: str = "local",
    ray_address: str | None = None,
    workers: int | None = None,
    rate_hz: float | None = DEFAULT_RATE_HZ,
    progress: bool = True,
    resume: bool = True,
    stream: TextIO | None = None,
) -> DatasetSummary:
    """Analyse many logs; per-log result folders plus summary.csv/.parquet and index.html.

    Args:
        paths_or_dirs: log files and/or directories (their ``*.mcap``, sorted).
        out_dir: output folder (created).
        executor: ``"local"`` (process pool) or ``"ray"``.
        ray_address: Ray cluster address (None: the runtime already initialised in
            this process, else a new local one; ignored when one is initialised).
        workers: local: processes (default: all usable cores; 1: in this process);
            ray: the CPUs of a local runtime started here, else the most tasks in
            flight on the cluster (default: RAY_IN_FLIGHT_PER_CPU per cluster CPU).
        rate_hz: rate of the set computations (None: every frame).
        progress: draw a progress bar with an ETA on ``stream`` (default stderr).
        resume: skip logs whose results are complete from a previous run.

    Raises:
        BatchError: no input, a missing input path, an unknown executor, ray not installed.
    """
    t0 = time.perf_counter()
    if executor not in ("local", "ray"):
        raise BatchError("--executor", f"unknown executor {executor!r} (local, ray)")
    if executor == "ray":
        _import_ray()
    if workers is not None and workers < 1:
        raise BatchError("--workers", f"must be at least 1, got {workers}")
    paths = expand_inputs(paths_or_dirs)
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    jobs = [LogJob(str(p), str(out / n), n, rate_hz) for p, n in zip(paths, result_names(paths))]
    prog = Progress(len(jobs), stream, enabled=progress)
    rows: dict[int, dict[str, Any]] = {}
    todo: list[int] = []
    for i, job in enumerate(jobs):
        prev = completed_row(job) if resume else None
        if prev is None:
            todo.append(i)
        else:
            rows[i] = prev
            prog.update(prev, computed=False)
    sub = [jobs[i] for i in todo]
    if executor == "local":
        n = workers or _cores()
        got = _run_local(sub, min(n, max(1, len(sub))), prog)
    else:
        got = _run_ray(sub, workers, ray_address, prog) if sub else {}
    for k, i in enumerate(todo):
        r = got[k]
        if r.get("status") == "ok" and not (Path(jobs[i].out_dir) / MARKER).is_file():
            r["status"] = "error"
            r["error"] = (
                f"results written on a worker are not visible here ({jobs[i].out_dir}): "
                "out_dir must be on a filesystem shared by all nodes"
            )
        rows[i] = r
    ordered = [rows[i] for i in range(len(jobs))]
    cols = table_columns(ordered)
    res = DatasetSummary(
        rows=ordered,
        columns=cols,
        csv_path=out / "summary.csv",
        parquet_path=out / "summary.parquet",
        html_path=out / "index.html",
        computed=len(todo),
        skipped=len(jobs) - len(todo),
        failed=sum(1 for r in ordered if r.get("status") != "ok"),
        executor=executor,
    )
    write_csv(res.csv_path, ordered, cols)
    if not write_parquet(out / "summary.parquet", ordered, cols):
        res.parquet_path = None
    res.elapsed_s = time.perf_counter() - t0
    _write_atomic(res.html_path, render_index(ordered, res.to_json()))
    return res


def batch_command(args: Any) -> int:
    """CLI glue: ``ecmp-viz analyze DIR|LOG... --out DIR [--rate HZ] [--executor local|ray]
    [--ray-address ADDR] [--workers N]``. Prints the dataset's one-line JSON; exit 0
    even when some logs failed (they are rows with their error; each is named on stderr)."""
    rate = getattr(args, "rate", DEFAULT_RATE_HZ)
    res = analyze_many(
        args.log,
        args.out,
        executor=getattr(args, "executor", None) or "local",
        ray_address=getattr(args, "ray_address", None),
        workers=getattr(args, "workers", None),
        rate_hz=None if rate == 0 else rate,
        progress=True,
    )
    for r in res.rows:
        if r.get("status") != "ok":
            print(f"ecmp-viz: warning: {r['path']}: {r['error']}", file=sys.stderr)
    print(json.dumps(res.to_json()))
    return 0
