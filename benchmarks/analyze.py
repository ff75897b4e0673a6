"""Analysis of a 1 kHz log at every frame (issue 17.1): coherent path vs frame by frame.

1. **Per frame** (one process): the frames of a 1 kHz log (``--log``, else
   ``balance-push`` simulated for ``--sim-s`` seconds at 1 kHz) are analysed with
   every set and the autopsy (``analyze_frame``) by three paths, interleaved frame
   by frame so the machine's load hits all alike:

   - *new*: this checkout as ``analyze_log`` runs it, one
     :class:`~ecmp_viz.geometry.coherent.CoherentProjector` for the run (the previous
     frame's walks replayed under their certificate), the per-constraint sets at
     ``PER_KIND_MAX_HZ`` (the first frame of each 10 ms);
   - *coherent, per-kind every frame*: the same with every set at every frame;
   - *frame by frame, this checkout*: ``projector=None``;
   - *previous, as analyze_log*, *previous coherent* and *today's path*:
     ``analyze_frame`` with its geometry and analysis modules of ``--baseline-rev``
     (default: the merge-base with ``main``) loaded from git into this process, as
     the pipeline runs it (per-kind at ``PER_KIND_MAX_HZ``), with every set at every
     frame, and frame by frame.

   Printed: median and mean CPU per frame, the ratios, and how the sets were
   answered (replayed / walked / fell back). Reading the frames is timed apart:
   the workers' lazy open + sequential reads vs the eager open per task and the
   re-read of the previous frame of today's workers.
2. **Wall time vs log duration** on ``--workers`` processes: ``analyze_log`` at
   every frame (``rate_hz=None``) of simulated logs of ``--durations`` seconds, new
   (coherent, per-kind at 100 Hz) vs this checkout's frame-by-frame path with every
   set at every frame (``coherent=False``), and
   the ratio of each to the log's own duration (< 1: faster than real time); and
   ``analyze_log`` of ``--parent-rev`` (same workers; its parent reads the series
   before starting them and writes analysis.mcap after all of them).

3. **The parent's cost** (``--parent-tree-rev REV``): ``analyze_log`` at every frame of
   ``--parent-logs`` (default ``--log``) by this checkout and by commit ``REV``'s whole
   tree (``ecmp_viz`` + ``loaders``: the series, analysis.mcap with Foxglove's scene,
   the report), in alternated subprocesses: the parent process's CPU per log frame,
   its workers', the wall time vs the log's duration, and whether the two outputs agree
   (analysis.mcap's decoded messages and metadata, summary.json, report.html).
   ``--parent-parts``: each part of the parent timed alone in one process per tree
   (series, contact states, records, Foxglove's scene, series plots, rest of the report).

4. **A worker's task by parts** (``--worker-split REV``): every task of the log as
   ``analyze_log`` cuts it at every frame, in one process: opening, reading (decode +
   LogFrame), the frame input, the sets + limiting + autopsy inputs, pickling the result;
   the same frames' analysis on inputs in memory (the per-frame method of part 1); the
   whole ``_run_task``; then the tasks on a pool (its workers' CPU, the wall time, the idle
   tail of the last task). This checkout vs ``REV``'s tree, alternated subprocesses.

    python benchmarks/analyze.py [--log LOG.mcap] [--frames 300] [--start 500]
                                 [--durations 0.5,1,2] [--workers 2] [--no-wall] [--no-per-frame]
                                 [--parent-rev REV] [--parent-tree-rev REV --parent-logs A,B]
                                 [--parent-parts] [--parent-rounds N]
                                 [--worker-split REV --worker-rounds N]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ecmp_viz.analysis.frame_analysis import analyze_frame  # noqa: E402
from ecmp_viz.geometry.coherent import CoherentProjector  # noqa: E402
from ecmp_viz.pipeline.analyze import (  # noqa: E402
    PER_KIND_MAX_HZ,
    _open_for_task,
    _Task,
    analyze_log,
    frame_input,
)
from ecmp_viz.pipeline.blas import blas_threads  # noqa: E402
from loaders.reader import LogReader  # noqa: E402

#: The modules of today's per-frame path, loaded from the baseline commit in this order.
BASELINE = (
    "geometry.constraints",
    "geometry.wrench",
    "geometry.projection",
    "geometry.fallback",
    "geometry.shadow",
    "geometry.coherent",
    "geometry.sets",
    "analysis.capture",
    "analysis.limiting",
    "analysis.frame_analysis",
)


def load_baseline(rev: str):
    """The modules of commit ``rev`` (``BASELINE``, by name), or None without git."""
    tmp = Path(tempfile.mkdtemp(prefix="ecmp-analyze-baseline-"))
    sources = {}
    try:
        for name in BASELINE:
            path = "ecmp_viz/" + name.replace(".", "/") + ".py"
            sources[name] = subprocess.run(
                ["git", "-C", str(ROOT), "show", f"{rev}:{path}"],
                check=True,
                capture_output=True,
                text=True,
            ).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        print(f"no baseline ({rev}): {exc}")
        return None
    current = {n: sys.modules[f"ecmp_viz.{n}"] for n in BASELINE if f"ecmp_viz.{n}" in sys.modules}
    mods = {}
    try:
        for name in BASELINE:
            alias = "baseline_" + name.replace(".", "_")
            (tmp / f"{alias}.py").write_text(sources[name])
            spec = importlib.util.spec_from_file_location(alias, tmp / f"{alias}.py")
            assert spec is not None and spec.loader is not None
            mod = importlib.util.module_from_spec(spec)
            sys.modules[alias] = mod  # dataclasses look their module up
            spec.loader.exec_module(mod)
            mods[name] = mod
            sys.modules[f"ecmp_viz.{name}"] = mod  # the next old module imports this one
    finally:
        for n in BASELINE:
            if n in current:
                sys.modules[f"ecmp_viz.{n}"] = current[n]
    return mods


def simulate(seconds: float, out: Path) -> Path:
    cmd = [sys.executable, "-m", "ecmp_viz.cli", "simulate", "balance-push"]
    cmd += ["--duration", f"{seconds:g}", "--out", str(out)]
    subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
    return out


def per_frame(path: Path, start: int, frames: int, rev: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with LogReader(path) as log:
            stop = min(len(log), start + frames)
            inputs = [
                frame_input(log.frame(i), log.meta, str(path), None) for i in range(start, stop)
            ]
    mods = load_baseline(rev)
    old = None if mods is None else mods["analysis.frame_analysis"].analyze_frame
    old_proj = None if mods is None else mods["geometry.coherent"].CoherentProjector()
    old_proj_k = None if mods is None else mods["geometry.coherent"].CoherentProjector()
    proj, proj_all = CoherentProjector(), CoherentProjector()
    # the pipeline's rule (analyze_log above PER_KIND_MAX_HZ): per-constraint sets at the
    # first frame of each bin of log time
    bins = [(inp.t_ns - inputs[0].t_ns) // round(1e9 / PER_KIND_MAX_HZ) for inp in inputs]
    kinds_at = {inp.t_ns for k, inp in enumerate(inputs) if k == 0 or bins[k] != bins[k - 1]}
    fns = {
        f"new (per-kind at {PER_KIND_MAX_HZ:g} Hz)": lambda inp: analyze_frame(
            inp, projector=proj, per_kind=inp.t_ns in kinds_at
        ),
        "coherent, per-kind every frame": lambda inp: analyze_frame(inp, projector=proj_all),
        "frame by frame, this checkout": lambda inp: analyze_frame(inp),
    }
    if old is not None:
        fns[f"previous, as analyze_log ({rev[:10]})"] = lambda inp: old(
            inp, projector=old_proj_k, per_kind=inp.t_ns in kinds_at
        )
        fns[f"previous coherent ({rev[:10]})"] = lambda inp: old(inp, projector=old_proj)
        fns[f"today's path ({rev[:10]})"] = old
    for f in fns.values():  # warm up (imports, HiGHS); the projector starts afresh below
        f(inputs[0])
    proj.__init__()  # type: ignore[misc]
    proj_all.__init__()  # type: ignore[misc]
    if old_proj is not None:
        old_proj.__init__()
        old_proj_k.__init__()
    names = list(fns)
    cpu = {k: [] for k in names}
    for i, inp in enumerate(inputs):
        order = names if i % 2 == 0 else names[::-1]
        for k in order:
            t = time.process_time()
            fns[k](inp)
            cpu[k].append(time.process_time() - t)
    base = names[-1]
    print(
        f"{path.name}: frames {start}..{stop - 1} ({len(inputs)} at 1 kHz), every set + autopsy;"
        f" OpenBLAS threads {blas_threads()}, load average {os.getloadavg()[0]:.1f}"
    )
    for k in names:
        a = np.array(cpu[k]) * 1e3
        ratio = np.mean(cpu[base]) / np.mean(cpu[k])
        line = (
            f"  {k:<52} median {np.median(a):7.2f} ms  mean {a.mean():7.2f} ms CPU/frame"
            f"   x{ratio:5.2f} vs {base.split(' (')[0]}"
        )
        if len(names) > 3 and k == names[0]:  # the same path of the baseline commit
            prev = np.array(cpu[names[3]])
            line += f", x{prev.mean() / np.mean(cpu[k]):5.2f} vs {names[3].split(' (')[0]}"
            line += f" (median x{np.median(prev / np.array(cpu[k])):.2f} per frame)"
        print(line)
    s = proj.stats
    print(
        f"  sets of the new path: {s.replayed} replayed, {s.walked} walked, "
        f"{s.fell_back} fell back (of {s.total})"
    )
    read_cost(path, start, len(inputs))


def read_cost(path: Path, start: int, frames: int) -> None:
    """A worker task's reading: lazy open + sequential frames vs today's eager open + re-reads."""
    idx = tuple(range(start, start + frames))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        n = len(LogReader(path))
        rounds = []
        for _ in range(3):
            t = time.process_time()
            with _open_for_task(_Task(str(path), idx, n_frames=n)) as log:
                for i in idx:
                    log.frame(i)
            t_new = time.process_time() - t
            t = time.process_time()
            with LogReader(path) as log:
                for i in idx:
                    log.frame(i)
                    log.frame(i - 1)
            rounds.append((t_new, time.process_time() - t))
    t_new, t_old = np.median(np.array(rounds), axis=0)
    print(
        f"  reading a task of {frames} frames: {t_new * 1e3:.0f} ms (lazy open) vs "
        f"{t_old * 1e3:.0f} ms (eager open, previous frame re-read): x{t_old / t_new:.1f}"
    )


def load_parent(rev: str):
    """``ecmp_viz.pipeline.analyze`` of commit ``rev`` (its ``analyze_log``: the parent's
    order of work there), or None without git. The workers are forked: the module is
    found in their ``sys.modules`` under its alias."""
    try:
        src = subprocess.run(
            ["git", "-C", str(ROOT), "show", f"{rev}:ecmp_viz/pipeline/analyze.py"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        print(f"no parent baseline ({rev}): {exc}")
        return None
    tmp = Path(tempfile.mkdtemp(prefix="ecmp-analyze-parent-")) / "baseline_pipeline_analyze.py"
    tmp.write_text(src)
    spec = importlib.util.spec_from_file_location("baseline_pipeline_analyze", tmp)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["baseline_pipeline_analyze"] = mod
    spec.loader.exec_module(mod)
    return mod


def _cpu() -> float:
    """CPU time of this process and its reaped children (the pool's workers) [s]."""
    me, ch = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + ch.ru_utime + ch.ru_stime


def wall(durations: list[float], workers: int, tmp: Path, parent_rev: str | None) -> None:
    print(f"wall time of analyze_log at every frame on {workers} workers:")
    old = None if parent_rev is None else load_parent(parent_rev)
    for d in durations:
        log = simulate(d, tmp / f"bp_{d:g}.mcap")
        runs = [("frame by frame", analyze_log, False), ("new", analyze_log, True)]
        if old is not None:  # the same workers, the parent's serial order of that commit
            runs.insert(1, (f"parent of {parent_rev}", old.analyze_log, True))
        row, cpu = {}, {}
        for name, fn, coherent in runs:
            t = time.perf_counter()
            c0 = _cpu()
            fn(log, tmp / f"out_{d:g}_{len(row)}", rate_hz=None, workers=workers, coherent=coherent)
            row[name] = time.perf_counter() - t
            cpu[name] = _cpu() - c0
        frames = round(d * 1000)
        line = f"  {d:5.2f} s log:"
        for name in row:
            line += (
                f" {name} {row[name]:6.1f} s wall ({row[name] / d:4.2f}x its duration),"
                f" {cpu[name] / frames * 1e3:5.2f} ms CPU/frame (parent + workers);"
            )
        line += f" ratio x{row['frame by frame'] / row['new']:.2f} vs frame by frame"
        if old is not None:
            line += f", x{row[f'parent of {parent_rev}'] / row['new']:.2f} vs {parent_rev}"
        print(line)


def tree_of(rev: str, tmp: Path) -> Path | None:
    """The package trees (ecmp_viz, loaders) of commit ``rev`` in ``tmp``, or None."""
    out = tmp / f"tree-{rev}"
    if out.exists():
        return out
    try:
        out.mkdir()
        tar = subprocess.run(
            ["git", "-C", str(ROOT), "archive", rev, "ecmp_viz", "loaders"],
            check=True,
            capture_output=True,
        ).stdout
        subprocess.run(["tar", "-x", "-C", str(out)], input=tar, check=True)
    except (OSError, subprocess.CalledProcessError) as exc:
        print(f"no tree for {rev}: {exc}")
        return None
    (out / "assets").symlink_to(ROOT / "assets")  # the robot models (Foxglove's /tf)
    return out


#: One ``analyze_log`` at every frame in a subprocess: its own CPU (the parent), its
#: workers' (reaped children) and the wall time, as JSON on stdout.
_PARENT_RUN = """
import json, resource, sys, time
t = time.perf_counter()
from ecmp_viz.pipeline.analyze import analyze_log
analyze_log(sys.argv[1], sys.argv[2], rate_hz=None, workers=int(sys.argv[3]))
me = resource.getrusage(resource.RUSAGE_SELF)
ch = resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps({"wall": time.perf_counter() - t, "parent": me.ru_utime + me.ru_stime,
                  "workers": ch.ru_utime + ch.ru_stime}))
"""


#: The parent's parts, each timed alone (CPU) in one process after the workers' results
#: are in: reading the series, the contact states, analysis.mcap's records (JSON + MCAP)
#: and Foxglove's scene, the report's series plots and the rest of the report.
_PARTS_RUN = """
import json, sys, time, warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
import numpy as np
import ecmp_viz.pipeline.analyze as A
from ecmp_viz.analysis import report as R
from loaders.reader import LogReader
warnings.simplefilter("ignore")
src, out = sys.argv[1], Path(sys.argv[2])
out.mkdir(parents=True, exist_ok=True)
cpu = {}
def timed(name, fn, *a):
    c = time.process_time()
    r = fn(*a)
    cpu[name] = time.process_time() - c
    return r
with LogReader(src) as log:
    n, t0 = len(log), int(log.times_ns[0])
    series, finite, _, tracks = timed("series", A._series, log, 1)
states = timed("contact states", A._contact_states, series, tracks)
plan = A._Plan(src, n, 1, 1e-3, 2, A.SEGMENT_FRAMES, True, True, [])
with ProcessPoolExecutor(2, initializer=A.single_threaded_blas) as pool:
    results = [r for f in plan.submit(pool, tuple(finite)) for r in f.result()[0]]
at = A._states_at(series, states, results)
def write(fox):
    w = A.AnalysisWriter(out / f"a{fox}.mcap", src)
    if not fox:
        w._fox.close()
        w._fox = None
    for r, st in zip(results, at):
        w.add(r, st)
    w.finish({})
timed("records", write, False)
timed("records + Foxglove", write, True)
cpu["Foxglove scene"] = cpu.pop("records + Foxglove") - cpu["records"]
summary = A.summarize(series, results, 1e-3, warnings=[], skipped_frames=0)
summary["autopsy"] = A._autopsy(src, series, states, results).to_json()
html = timed("series plots", R.series_sections, series)
def rest():
    picks = A._with_per_kind(src, A._key_instants(results, summary, t0))
    snaps = [(title, r, series.com[0]) for title, r in picks]
    ft = np.array([(r.t_ns - t0) * 1e-9 for r in results])
    cm = np.array([np.nan if r.capture_margin_ankle is None else r.capture_margin_ankle
                   for r in results])
    return R.render_report(summary, series, snaps, src, (ft, cm, cm), html)
timed("rest of the report", rest)
print(json.dumps(cpu))
"""


def parent_parts(log: Path, rev: str, tmp: Path) -> None:
    """The parent's parts (:data:`_PARTS_RUN`) of this checkout and of ``rev``'s tree,
    each in its own subprocess: CPU per part, per log frame."""
    old = tmp / f"tree-{rev}"
    if not old.exists() and tree_of(rev, tmp) is None:
        return
    with LogReader(log) as lr:
        n = len(lr)
    rows = {}
    for name, tree in (("this checkout", ROOT), (rev, old)):
        cmd = [sys.executable, "-c", _PARTS_RUN, str(log), str(tmp / f"parts-{len(rows)}")]
        env = {**os.environ, "PYTHONPATH": str(tree)}
        res = subprocess.run(cmd, check=True, capture_output=True, cwd=tree, env=env)
        rows[name] = json.loads(res.stdout.splitlines()[-1])
    print(f"parent's parts on {log.name} ({n} frames), CPU, load {os.getloadavg()[0]:.1f}:")
    for part in rows["this checkout"]:
        a, b = rows["this checkout"][part], rows[rev][part]
        print(
            f"  {part:<20} {a:6.2f} s ({a / n * 1e3:5.3f} ms/frame) vs {b:6.2f} s"
            f" ({b / n * 1e3:5.3f} ms/frame) for {rev}: x{b / a:.2f}"
        )


def same_outputs(a: Path, b: Path) -> str:
    """Whether two analyze outputs agree: analysis.mcap's messages decoded (every topic,
    times, sequence numbers) and its metadata, summary.json and report.html byte for byte."""
    from mcap.reader import make_reader

    def read(p: Path):
        with open(p / "analysis.mcap", "rb") as f:
            r = make_reader(f)
            msgs = [
                (ch.topic, m.log_time, m.publish_time, m.sequence, json.loads(m.data))
                for _s, ch, m in r.iter_messages(log_time_order=True)
            ]
            return sorted(msgs, key=lambda x: (x[1], x[0], x[3])), list(r.iter_metadata())

    (ma, da), (mb, db) = read(a), read(b)
    same = {
        "analysis.mcap messages": ma == mb,
        "analysis.mcap metadata": [(x.name, x.metadata) for x in da]
        == [(x.name, x.metadata) for x in db],
        "summary.json": (a / "summary.json").read_bytes() == (b / "summary.json").read_bytes(),
        "report.html": (a / "report.html").read_bytes() == (b / "report.html").read_bytes(),
    }
    return ", ".join(f"{k} {'identical' if v else 'DIFFER'}" for k, v in same.items())


def parent_cost(logs: list[Path], rev: str, workers: int, rounds: int, tmp: Path) -> None:
    """``analyze_log`` at every frame of each log by this checkout vs commit ``rev`` (its
    whole tree: the parent's series, analysis.mcap with Foxglove's scene, report), in
    alternated subprocesses: the parent's CPU per log frame, the workers', the wall time
    vs the log's duration, and whether the outputs agree."""
    old = tree_of(rev, tmp)
    if old is None:
        return
    trees = {"this checkout": ROOT, rev: old}
    for log in logs:
        with LogReader(log) as lr:
            n = len(lr)
            dur = (lr.times_ns[-1] - lr.times_ns[0]) * 1e-9 + 1e-3
        print(
            f"analyze_log at every frame of {log.name} ({n} frames, {dur:.2f} s), {workers} workers:"
        )
        rows: dict[str, list[dict[str, float]]] = {k: [] for k in trees}
        for r in range(rounds):
            for name in trees if r % 2 == 0 else list(trees)[::-1]:
                tree = trees[name]
                out = tmp / f"parent-{log.stem}-{name.replace(' ', '_')}-{r}"
                cmd = [sys.executable, "-c", _PARENT_RUN, str(log), str(out), str(workers)]
                env = {**os.environ, "PYTHONPATH": str(tree)}
                res = subprocess.run(cmd, check=True, capture_output=True, cwd=tree, env=env)
                rows[name].append(json.loads(res.stdout.splitlines()[-1]))
            print(f"  round {r + 1}: load average {os.getloadavg()[0]:.1f}")
        for name, v in rows.items():
            a = {k: np.array([x[k] for x in v]) for k in v[0]}
            print(
                f"  {name:<14} parent CPU {np.median(a['parent']) / n * 1e3:5.2f} ms/frame"
                f" ({np.min(a['parent']):.1f}-{np.max(a['parent']):.1f} s), workers"
                f" {np.median(a['workers']) / n * 1e3:5.2f} ms/frame, wall"
                f" {np.median(a['wall']):6.1f} s ({np.median(a['wall']) / dur:4.2f}x the log's"
                f" duration; {' '.join(f'{w:.1f}' for w in a['wall'])}) (median of {len(v)})"
            )
        a, b = rows["this checkout"], rows[rev]
        pa = np.median([x["parent"] for x in a])
        pb = np.median([x["parent"] for x in b])
        wa = np.median([x["wall"] for x in a])
        wb = np.median([x["wall"] for x in b])
        print(f"  ratio {rev} / this checkout: parent CPU x{pb / pa:.2f}, wall x{wb / wa:.2f}")
        new_out = tmp / f"parent-{log.stem}-this_checkout-0"
        print(f"  outputs: {same_outputs(tmp / f'parent-{log.stem}-{rev}-0', new_out)}")


#: A worker's task by parts (``--worker-split``), in one process: every task of the
#: log as ``analyze_log`` cuts it at every frame, each run twice in alternated order:
#: (1) by parts as ``_run_task`` does them (open, read + decode + LogFrame, frame input,
#: sets + limiting + autopsy inputs, pickling the result), then the same frames' analysis
#: again on the inputs already in memory (the per-frame benchmark's method); (2) the
#: whole ``_run_task``. Then the same tasks on a pool of ``workers`` processes: their
#: CPU (rusage), the CPU inside the tasks, the wall time and the idle tail (a worker
#: done while another still runs its last task). CPU seconds as JSON on stdout.
_WORKER_RUN = """
import json, os, pickle, resource, sys, time, warnings
from concurrent.futures import ProcessPoolExecutor
import ecmp_viz.pipeline.analyze as A
from ecmp_viz.analysis.frame_analysis import analyze_frame
from ecmp_viz.geometry.coherent import CoherentProjector
from ecmp_viz.pipeline.blas import single_threaded_blas
from loaders.reader import LogReader
warnings.simplefilter("ignore")
single_threaded_blas()
src, workers = sys.argv[1], int(sys.argv[2])
with LogReader(src) as log:
    n = len(log)
plan = A._Plan(src, n, 1, 1e-3, workers, A.SEGMENT_FRAMES, True, True, [])
tasks = plan.tasks(tuple(range(n)), True)
pt = time.process_time
keys = ("open", "read", "frame input", "sets", "result pickle", "whole task", "sets, in memory")
cpu = dict.fromkeys(keys, 0.0)
def parts(task):
    c = pt()
    log = A._open_for_task(task)
    kinds = A._per_kind_frames(log.times_ns, task)
    cpu["open"] += pt() - c
    proj, out, inps, last = CoherentProjector(), [], [], None
    for i in task.indices:
        c0 = pt()
        lf = log.frame(i)
        c1 = pt()
        names = {x.name for x in lf.contacts if x.active}
        prev = None
        if i > 0:
            prev = last[1] if last is not None and last[0] == i - 1 else {
                x.name for x in log.frame(i - 1).contacts if x.active}
        last = (i, names)
        inp = A.frame_input(lf, log.meta, src, prev)
        c2 = pt()
        out.append(analyze_frame(inp, projector=proj, per_kind=i in kinds))
        c3 = pt()
        cpu["read"] += c1 - c0
        cpu["frame input"] += c2 - c1
        cpu["sets"] += c3 - c2
        inps.append((i, inp))
    c = pt()
    pickle.dumps((out, []))
    cpu["result pickle"] += pt() - c
    log.close()
    proj = CoherentProjector()
    c = pt()
    for i, inp in inps:
        analyze_frame(inp, projector=proj, per_kind=i in kinds)
    cpu["sets, in memory"] += pt() - c
def whole(task):
    c = pt()
    A._run_task(task)
    cpu["whole task"] += pt() - c
A._run_task(tasks[0])  # warm-up: imports, HiGHS
for k, task in enumerate(tasks):
    for f in (parts, whole) if k % 2 == 0 else (whole, parts):
        f(task)
def timed(task):
    c, t0 = time.process_time(), time.time()
    r = A._run_task(task)
    return r, time.process_time() - c, t0, time.time(), os.getpid()
ch = resource.getrusage(resource.RUSAGE_CHILDREN)
c0 = ch.ru_utime + ch.ru_stime
t = time.time()
with ProcessPoolExecutor(workers, initializer=single_threaded_blas) as pool:
    got = [f.result() for f in [pool.submit(timed, x) for x in tasks]]
wall = time.time() - t
ch = resource.getrusage(resource.RUSAGE_CHILDREN)
last = {}
for _r, _c, _t0, t1, pid in got:
    last[pid] = max(last.get(pid, 0.0), t1)
cpu["pool workers"] = ch.ru_utime + ch.ru_stime - c0
cpu["pool, inside tasks"] = sum(g[1] for g in got)
cpu["pool wall"] = wall
cpu["idle tail"] = max(last.values()) - min(last.values()) if len(last) > 1 else 0.0
cpu["frames"], cpu["tasks"] = n, len(tasks)
print(json.dumps(cpu))
"""


def worker_split(logs: list[Path], rev: str, workers: int, rounds: int, tmp: Path) -> None:
    """A worker's task by parts (:data:`_WORKER_RUN`), this checkout vs commit ``rev``'s
    tree, in alternated subprocesses: CPU per log frame of each part, the whole task,
    the analysis on inputs in memory, and the same tasks on a pool."""
    old = tree_of(rev, tmp)
    if old is None:
        return
    trees = {"this checkout": ROOT, rev: old}
    for log in logs:
        rows: dict[str, list[dict[str, float]]] = {k: [] for k in trees}
        loads = []
        for r in range(rounds):
            for name in trees if r % 2 == 0 else list(trees)[::-1]:
                cmd = [sys.executable, "-c", _WORKER_RUN, str(log), str(workers)]
                env = {**os.environ, "PYTHONPATH": str(trees[name])}
                res = subprocess.run(cmd, check=True, capture_output=True, cwd=trees[name], env=env)
                rows[name].append(json.loads(res.stdout.splitlines()[-1]))
                loads.append(os.getloadavg()[0])
        n = int(rows["this checkout"][0]["frames"])
        tasks = int(rows["this checkout"][0]["tasks"])
        print(
            f"a worker's task by parts, {log.name} ({n} frames, {tasks} tasks), CPU per log"
            f" frame, median of {rounds}, load {min(loads):.1f}-{max(loads):.1f}:"
        )
        med = {k: {p: float(np.median([x[p] for x in v])) for p in v[0]} for k, v in rows.items()}
        for part in med["this checkout"]:
            if part in ("frames", "tasks"):
                continue
            a, b = med["this checkout"][part], med[rev][part]
            unit = "s" if part in ("pool wall", "idle tail") else "ms"
            fa, fb = (a, b) if unit == "s" else (a / n * 1e3, b / n * 1e3)
            print(f"  {part:<20} {fa:7.3f} {unit} vs {fb:7.3f} {unit} for {rev}: x{b / a:.2f}")


def cli_wall(log: Path, rev: str, workers: int, rounds: int, tmp: Path) -> None:
    """``ecmp-viz analyze --rate 0`` of this checkout vs commit ``rev`` (its whole tree,
    in a subprocess each, alternated): wall time, CPU of the run (the CLI process and
    its workers) per frame, and each vs the log's duration."""
    old = tree_of(rev, tmp)
    trees = {"this checkout": ROOT} | ({} if old is None else {rev: old})
    with LogReader(log) as lr:
        n = len(lr)
        dur = (lr.times_ns[-1] - lr.times_ns[0]) * 1e-9 + 1e-3
    print(f"ecmp-viz analyze --rate 0 --workers {workers} of {log.name} ({n} frames, {dur:.2f} s):")
    rows: dict[str, list[tuple[float, float]]] = {k: [] for k in trees}
    for r in range(rounds):
        for name in trees if r % 2 == 0 else list(trees)[::-1]:
            tree = trees[name]
            cmd = [sys.executable, "-m", "ecmp_viz.cli", "analyze", str(log), "--rate", "0"]
            cmd += ["--workers", str(workers), "--out", str(tmp / f"cli-{len(rows[name])}")]
            env = {**os.environ, "PYTHONPATH": str(tree)}
            c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            t = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True, cwd=tree, env=env)
            wall_s = time.perf_counter() - t
            c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu_s = c1.ru_utime + c1.ru_stime - c0.ru_utime - c0.ru_stime
            rows[name].append((wall_s, cpu_s))
        print(f"  round {r + 1}: load average {os.getloadavg()[0]:.1f}")
    for name, v in rows.items():
        a = np.array(v)
        w, c = np.median(a[:, 0]), np.median(a[:, 1])
        print(
            f"  {name:<14} wall {w:6.2f} s ({w / dur:4.2f}x the log's duration), "
            f"CPU {c / n * 1e3:5.2f} ms/frame (median of {len(v)})"
        )
    if old is not None:
        a, b = np.array(rows["this checkout"]), np.array(rows[rev])
        print(
            f"  ratio {rev} / this checkout: wall x{np.median(b[:, 0]) / np.median(a[:, 0]):.2f},"
            f" CPU x{np.median(b[:, 1]) / np.median(a[:, 1]):.2f}"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log", default=None, help="a 1 kHz log (default: simulate one)")
    ap.add_argument("--sim-s", type=float, default=1.5)
    ap.add_argument("--start", type=int, default=500)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--baseline-rev", default=None, help="default: merge-base with main")
    ap.add_argument("--durations", default="0.5,1,2")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-wall", action="store_true")
    ap.add_argument("--no-per-frame", action="store_true")
    ap.add_argument(
        "--parent-rev",
        default="f0b4998",
        help="commit whose analyze_log (parent: series, then workers, then writing) is the "
        "wall-time baseline (default: integ before analysis-speed-2); 'none': skip",
    )
    ap.add_argument(
        "--cli-rev",
        default=None,
        help="also time `ecmp-viz analyze --rate 0` of the log against this commit's tree",
    )
    ap.add_argument("--cli-rounds", type=int, default=4)
    ap.add_argument(
        "--parent-tree-rev",
        default=None,
        help="also time analyze_log at every frame (parent CPU, workers, wall) of this "
        "checkout vs this commit's whole tree, alternated subprocesses, and compare outputs",
    )
    ap.add_argument("--parent-logs", default=None, help="logs for --parent-tree-rev (a,b,...)")
    ap.add_argument("--parent-rounds", type=int, default=2)
    ap.add_argument(
        "--worker-split",
        default=None,
        metavar="REV",
        help="a worker's task by parts (read, frame input, sets, result) in-process and on a "
        "pool, this checkout vs this commit's tree, alternated subprocesses (--parent-logs)",
    )
    ap.add_argument("--worker-rounds", type=int, default=2)
    ap.add_argument(
        "--parent-parts",
        action="store_true",
        help="with --parent-tree-rev: also each part of the parent timed alone, both trees",
    )
    ap.add_argument(
        "--blas-threads",
        type=int,
        default=1,
        help="OpenBLAS threads of this process (the per-frame part; 1: as analyze_log's "
        "workers run since ecmp_viz/pipeline/blas.py; 0: the library's default)",
    )
    args = ap.parse_args()
    rev = args.baseline_rev or (
        subprocess.run(
            ["git", "-C", str(ROOT), "merge-base", "HEAD", "main"], capture_output=True, text=True
        ).stdout.strip()
        or "main"
    )
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        log = Path(args.log) if args.log else simulate(args.sim_s, tmp / "bp.mcap")
        if args.cli_rev:
            cli_wall(log, args.cli_rev, args.workers, args.cli_rounds, tmp)
        if args.worker_split:
            logs = [Path(x) for x in args.parent_logs.split(",")] if args.parent_logs else [log]
            worker_split(logs, args.worker_split, args.workers, args.worker_rounds, tmp)
        if args.parent_tree_rev:
            logs = [Path(x) for x in args.parent_logs.split(",")] if args.parent_logs else [log]
            if args.parent_parts:
                for lg in logs:
                    parent_parts(lg, args.parent_tree_rev, tmp)
            if args.parent_rounds > 0:
                parent_cost(logs, args.parent_tree_rev, args.workers, args.parent_rounds, tmp)
        if not args.no_per_frame:
            default = max(blas_threads() or [0])
            if args.blas_threads > 0:  # for the whole part (set per call, it costs ms)
                blas_threads(args.blas_threads)
            per_frame(log, args.start, args.frames, rev)
            if default:
                blas_threads(default)  # the wall-time part's pools inherit it
        if not args.no_wall:
            prev = None if args.parent_rev == "none" else args.parent_rev
            wall([float(x) for x in args.durations.split(",")], args.workers, tmp, prev)


if __name__ == "__main__":
    main()
