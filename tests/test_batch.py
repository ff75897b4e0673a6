"""Batch analysis of many logs (issue 8): local pool vs Ray, bad logs as rows, resume, table."""

from __future__ import annotations

import argparse
import csv
import io
import json
import os
import sys

import numpy as np
import pytest
from synthetic import synthetic_meta, synthetic_tick
from test_coherent import _close as close_json  # JSON equal to the engine tolerance

from ecmp_viz.pipeline.analyze import read_analysis_mcap
from ecmp_viz.pipeline.batch import (
    MARKER,
    BatchError,
    LogJob,
    Progress,
    analyze_many,
    batch_command,
    expand_inputs,
    result_names,
    run_job,
)
from loaders.writer import LogWriter

RATE = 20.0
N_TICKS = 300
#: (file stem, tags, falls) of the good logs; the 6th log of the set is corrupt.
LOGS = (
    ("a_seed0", {"policy": "ppo", "seed": 0}, False),
    ("a_seed1", {"policy": "ppo", "seed": 1}, True),
    ("b_seed0", {"policy": "<b>sac</b>", "seed": 0, "push_N": 330.0}, False),
    ("b_seed1", {"policy": "<b>sac</b>", "seed": 1, "push_N": 330.0}, False),
    ("c_seed7", {"seed": 7}, False),
)
CORRUPT = "corrupt"


def write_log(path, tags, falls=False, n=N_TICKS):
    with LogWriter(path, synthetic_meta(**tags)) as w:
        for i in range(n):
            tk = synthetic_tick(i)
            if falls and i >= 150:  # the CoM drops to a third of its height
                tk["centroidal"]["com_m"] = tk["centroidal"]["com_m"] * [1.0, 1.0, 0.33]
            w.write_tick(i * 1_000_000, **tk)


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("logs")
    for stem, tags, falls in LOGS:
        write_log(d / f"{stem}.mcap", tags, falls)
    # MCAP magic, then garbage: no chunk can be read.
    (d / f"{CORRUPT}.mcap").write_bytes(b"\x89MCAP0\r\n" + np.random.default_rng(1).bytes(4000))
    (d / "notes.txt").write_text("not a log: not picked up")
    return d


@pytest.fixture(scope="module")
def local_run(logs, tmp_path_factory):
    out = tmp_path_factory.mktemp("out_local")
    err = io.StringIO()
    res = analyze_many([logs], out, workers=2, rate_hz=RATE, stream=err)
    return out, res, err.getvalue()


def _rows_without_timing(res):
    return [{k: v for k, v in r.items() if k != "elapsed_s"} for r in res.rows]


def test_local_batch_rows_come_from_each_logs_summary(logs, local_run):
    out, res, _ = local_run
    names = [r["log"] for r in res.rows]
    assert names == sorted([s for s, _, _ in LOGS] + [CORRUPT])
    assert (res.computed, res.skipped, res.failed) == (6, 0, 1)
    by = {r["log"]: r for r in res.rows}
    for stem, tags, falls in LOGS:
        r = by[stem]
        s = json.loads((out / stem / "summary.json").read_text())
        assert r["status"] == "ok" and r["error"] is None
        assert r["robot"] == "toro-synthetic" and r["seed"] == tags["seed"]
        assert r["policy"] == tags.get("policy")
        assert r["fell"] is falls is s["fell"]
        assert r["max_dcm_error_m"] == s["max_dcm_error_m"]
        assert r["time_outside_feasible_s"] == s["time_outside_feasible_s"]
        assert r["recovery_time_s"] == s["recovery_time_s"]
        for k, v in s["limiting_constraint"].items():
            assert r[f"limiting_{k}_s"] == v
        # Phases tile the log: their seconds add up to its duration.
        ph = sum(v for k, v in r.items() if k.startswith("phase_"))
        assert ph == pytest.approx(s["duration_s"], abs=1e-9)
        assert r["phase_nominal_s"] == pytest.approx(0.2, abs=1e-9)  # ticks 0-199
        assert (out / stem / MARKER).is_file()
    assert by["b_seed0"]["tag_push_N"] == 330.0
    bad = by[CORRUPT]
    assert bad["status"] == "error" and f"{CORRUPT}.mcap" in bad["error"]
    assert "\n" not in bad["error"] and not (out / CORRUPT / MARKER).exists()


def test_local_batch_writes_csv_parquet_and_html(local_run):
    out, res, progress = local_run
    with open(out / "summary.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert [t["log"] for t in table] == [r["log"] for r in res.rows]
    for t, r in zip(table, res.rows):
        assert t["status"] == r["status"] and t["policy"] == (
            "" if r.get("policy") is None else r["policy"]
        )
        if r["status"] == "ok":
            assert float(t["max_dcm_error_m"]) == r["max_dcm_error_m"]
            assert t["fell"] == str(r["fell"])
    assert {"tag_push_N", "limiting_cop_s", "phase_ankle_saturated_s"} <= set(table[0])
    if res.parquet_path is not None:
        import pyarrow.parquet as pq

        pt = pq.read_table(res.parquet_path).to_pylist()
        assert [p["log"] for p in pt] == [r["log"] for r in res.rows]
        assert [p["max_dcm_error_m"] for p in pt] == [r.get("max_dcm_error_m") for r in res.rows]
        assert [p["fell"] for p in pt] == [r.get("fell") for r in res.rows]
    page = (out / "index.html").read_text()
    assert "<script" not in page and "http://" not in page.replace('xmlns="http://www.w3', "")
    assert page.count("<svg") >= 4
    for stem, _, _ in LOGS:
        assert f'href="{stem}/report.html"' in page and (out / stem / "report.html").is_file()
    assert "<b>sac</b>" not in page and "&lt;b&gt;sac&lt;/b&gt;" in page  # log text escaped
    assert "truncated before the first complete chunk" in page  # the corrupt log's error
    assert "6/6 logs, 1 failed" in progress.splitlines()[-1] and "ETA" in progress


def test_rerun_skips_completed_logs_and_redoes_changed_ones(logs, local_run, tmp_path, capsys):
    out, first, _ = local_run
    marks = {s: (out / s / MARKER).stat().st_mtime_ns for s, _, _ in LOGS}
    args = argparse.Namespace(
        log=[str(logs)], out=str(out), rate=RATE, executor="local", ray_address=None, workers=2
    )
    assert batch_command(args) == 0
    cap = capsys.readouterr()
    info = json.loads(cap.out)
    assert (info["computed"], info["skipped"], info["failed"]) == (1, 5, 1)  # the corrupt one
    assert f"{CORRUPT}.mcap" in cap.err and "warning" in cap.err
    assert {s: (out / s / MARKER).stat().st_mtime_ns for s in marks} == marks
    # A changed log, a result folder that lost a file, a folder whose marker is missing
    # (a crash after analyze_log): exactly these three are redone.
    work = tmp_path / "logs"
    work.mkdir()
    for p in logs.glob("*.mcap"):
        os.link(p, work / p.name)
    out2 = tmp_path / "out"
    r1 = analyze_many([work], out2, workers=2, rate_hz=RATE, progress=False)
    (work / "a_seed0.mcap").unlink()
    write_log(work / "a_seed0.mcap", LOGS[0][1], falls=True)  # it now falls
    (out2 / "b_seed0" / "report.html").unlink()
    (out2 / "c_seed7" / MARKER).unlink()
    r2 = analyze_many([work], out2, workers=2, rate_hz=RATE, progress=False)
    assert (r2.computed, r2.skipped) == (4, 2)
    assert _rows_without_timing(r2)[1:] == _rows_without_timing(r1)[1:]
    assert r1.rows[0]["fell"] is False and r2.rows[0]["fell"] is True


def test_ray_gives_the_same_per_log_results_as_the_local_pool(logs, local_run, tmp_path):
    ray = pytest.importorskip("ray", reason="ray is not installed (pip install 'ecmp-viz[ray]')")
    out_l, res_l, _ = local_run
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        res_r = analyze_many([logs], tmp_path, executor="ray", rate_hz=RATE, progress=False)
    finally:
        ray.shutdown()
    assert res_r.executor == "ray" and (res_r.computed, res_r.failed) == (6, 1)
    assert _rows_without_timing(res_r) == _rows_without_timing(res_l)
    for stem, _, _ in LOGS:
        a = json.loads((out_l / stem / "summary.json").read_text())
        b = json.loads((tmp_path / stem / "summary.json").read_text())
        assert a == b
        assert read_analysis_mcap(out_l / stem / "analysis.mcap") == read_analysis_mcap(
            tmp_path / stem / "analysis.mcap"
        )
    tables = []
    for d in (out_l, tmp_path):
        with open(d / "summary.csv", newline="") as f:
            tables.append(
                [{k: v for k, v in t.items() if k != "elapsed_s"} for t in csv.DictReader(f)]
            )
    assert tables[0] == tables[1]


def test_empty_foreign_and_missing_logs_are_error_rows(tmp_path):
    from mcap.writer import Writer

    (tmp_path / "empty.mcap").write_bytes(b"")
    with open(tmp_path / "foreign.mcap", "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("x", "jsonschema", b"{}")
        cid = w.register_channel("/camera", "json", sid)
        w.add_message(cid, log_time=1, publish_time=1, data=b"{}")
        w.finish()
    for name, what in (
        ("empty", "empty"),
        ("foreign", "missing channel"),
        ("gone", "not visible on host"),
    ):
        p = tmp_path / f"{name}.mcap"
        row = run_job(LogJob(str(p), str(tmp_path / "o" / name), name, RATE))
        assert row["status"] == "error" and what in row["error"] and str(p) in row["error"]
        assert not (tmp_path / "o" / name / MARKER).exists()


def test_result_names_are_collision_safe_and_stable(tmp_path):
    for d in ("x", "y"):
        (tmp_path / d).mkdir()
        (tmp_path / d / "run.mcap").write_bytes(b"")
    (tmp_path / "y" / "Run.MCAP").write_bytes(b"")  # not *.mcap: not picked up
    (tmp_path / "y" / "other.mcap").write_bytes(b"")
    (tmp_path / "index.html.mcap").write_bytes(b"")
    paths = expand_inputs(
        [tmp_path / "x", tmp_path / "y", tmp_path / "x" / "run.mcap", tmp_path / "index.html.mcap"]
    )
    assert [p.name for p in paths] == ["run.mcap", "other.mcap", "run.mcap", "index.html.mcap"]
    names = result_names(paths)
    assert len(set(names)) == 4 and names[1] == "other"
    assert names[0].startswith("run-") and names[2].startswith("run-")
    assert names[3].startswith("index.html-")
    assert result_names(paths) == names


def test_bad_batch_arguments_are_typed_errors(tmp_path, monkeypatch):
    with pytest.raises(BatchError, match="no such file"):
        analyze_many([tmp_path / "missing"], tmp_path / "o")
    with pytest.raises(BatchError, match="no .mcap logs"):
        analyze_many([tmp_path], tmp_path / "o")
    with pytest.raises(BatchError, match="unknown executor"):
        analyze_many([tmp_path], tmp_path / "o", executor="dask")
    monkeypatch.setitem(sys.modules, "ray", None)  # as if ray were not installed
    with pytest.raises(BatchError, match="ecmp-viz\\[ray\\]"):
        analyze_many([tmp_path], tmp_path / "o", executor="ray")


def test_progress_line_without_a_tty():
    s = io.StringIO()
    p = Progress(20, s)
    for i in range(20):
        p.update({"status": "ok" if i % 5 else "error"}, computed=i >= 10)
    lines = s.getvalue().splitlines()
    assert len(lines) == 11  # first log, then one per 10 %
    assert lines[-1].startswith("[" + "#" * 24 + "] 20/20 logs, 4 failed")
    assert "ETA ?" in lines[0] and "ETA 0:00:00" in lines[-1]


def test_without_pyarrow_the_table_is_csv_only(tmp_path, monkeypatch):
    from ecmp_viz.pipeline.batch_report import write_parquet

    monkeypatch.setitem(sys.modules, "pyarrow", None)
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    assert write_parquet(tmp_path / "t.parquet", [{"log": "x"}], ["log"]) is False
    assert not (tmp_path / "t.parquet").exists()


def test_a_long_log_split_into_ray_segments_matches_one_local_task(logs, local_run, tmp_path):
    """Per-segment Ray tasks (nested in the per-log task) give the same analysis."""
    ray = pytest.importorskip("ray", reason="ray is not installed (pip install 'ecmp-viz[ray]')")
    out_l, _, _ = local_run
    stem = LOGS[0][0]
    job = LogJob(
        str(logs / f"{stem}.mcap"),
        str(tmp_path / stem),
        stem,
        RATE,
        segments_on_ray=True,
        segment_frames=2,
    )
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        row = ray.get(ray.remote(run_job).remote(job))
    finally:
        ray.shutdown()
    assert row["status"] == "ok", row["error"]
    recs = read_analysis_mcap(tmp_path / stem / "analysis.mcap")
    assert len(recs) == 6  # 300 ticks at 20 Hz: three segments of two frames
    # each segment starts its coherent replay afresh (geometry/coherent.py): the same sets
    # to the engine's tolerance, the limiting contact free only at a double-stance tie
    ref = read_analysis_mcap(out_l / stem / "analysis.mcap")
    assert len(ref) == len(recs)
    for i, (r, s) in enumerate(zip(ref, recs, strict=True)):
        if r["limiting"]["contact"] != s["limiting"]["contact"]:
            assert r["limiting"]["constraint"] == s["limiting"]["constraint"], i
            s = {**s, "limiting": {**s["limiting"], "contact": r["limiting"]["contact"]}}
        close_json(r, s, f"record {i}")
    a = json.loads((out_l / stem / "summary.json").read_text())
    b = json.loads((tmp_path / stem / "summary.json").read_text())
    close_json(a, b, "summary")
