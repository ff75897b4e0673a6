"""``ecmp-viz simulate`` streams its log, refuses absurd pushes and stops a diverged run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import warnings
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import ecmp_viz.sim.cli as sim_cli
from ecmp_viz.cli import main
from ecmp_viz.pipeline.sim_log import LiveLog, write_log
from ecmp_viz.sim.runner import scenario
from ecmp_viz.sim.walking import simulation_for
from ecmp_viz.sim.world import Push
from loaders.reader import LogReader

ROOT = Path(__file__).resolve().parents[1]


def _args(**kw):
    base = {"name": "stand", "strategies": "all", "push": None, "duration": None, "out": "x.mcap"}
    base.update(kw)
    return SimpleNamespace(**base)


@pytest.mark.parametrize(
    "argv",
    [
        ["--push", "1e12,180,0.1,0.05"],
        ["--push", "1e300,180,0.1,0.05"],
        ["--push", "100,180,1e9,0.05"],
        ["--push", "100,180,0.1,1e9"],
        ["--duration", "1e-9"],
        ["--duration", "inf"],
    ],
)
def test_absurd_options_exit_2_with_one_line(argv, tmp_path, capsys):
    assert main(["simulate", "balance-push", *argv, "--out", str(tmp_path / "x.mcap")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ecmp-viz: error: --")
    assert not (tmp_path / "x.mcap").exists()


def test_streamed_log_equals_the_log_written_after_the_run(tmp_path):
    """The live hook writes, tick for tick, what write_log writes from the finished record."""
    cfg = replace(scenario("balance-push"), push=Push(150.0, 180.0, 0.1, 0.05), duration_s=0.25)
    sim = simulation_for(cfg)
    hook = LiveLog(sim, tmp_path / "live.mcap")
    try:
        rec = sim.run(tick_hook=hook)
    finally:
        hook.finish()
    write_log(rec, tmp_path / "after.mcap")
    with LogReader(tmp_path / "live.mcap") as a, LogReader(tmp_path / "after.mcap") as b:
        assert len(a) == len(b) == 250
    assert _messages(tmp_path / "live.mcap") == _messages(tmp_path / "after.mcap")


def _messages(path: Path) -> list[tuple[str, int, bytes]]:
    """(topic, log time, payload) of every message, read by the stock mcap reader."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return [(c.topic, m.log_time, m.data) for _s, c, m in make_reader(f).iter_messages()]


def test_a_diverged_run_stops_keeps_its_log_and_is_not_recovered(tmp_path, capsys, monkeypatch):
    # beyond the CLI bound on purpose: 1 MN on the pelvis blows MuJoCo's state up
    monkeypatch.setattr(sim_cli, "MAX_PUSH_N", float("inf"))
    out = tmp_path / "div.mcap"
    args = _args(name="balance-push", push="1e6,180,0.1,0.05", duration=0.6, out=str(out))
    assert sim_cli.simulate_command(args, LiveLog) == 0
    cap = capsys.readouterr()
    res = json.loads(cap.out)
    assert res["recovered"] is False and res["diverged"] is not None
    assert 0.05 < res["diverged"]["t_s"] < 0.6 and res["frames"] < 600
    err = cap.err.strip().splitlines()
    assert len(err) == 1 and "diverged" in err[0]
    with LogReader(out) as log:  # finished properly: no truncation warning
        assert len(log) == res["frames"] and not log.truncated
        last = log.frame(-1)
        assert np.all(np.isfinite(last.state.joint_positions))
        assert np.all(np.isfinite(last.centroidal.com_m))


def test_runner_marks_divergence_and_records_only_sound_ticks():
    cfg = replace(scenario("balance-push"), push=Push(1e12, 180.0, 0.1, 0.02), duration_s=0.2)
    sim = simulation_for(cfg)
    rec = sim.run()
    div = sim.diverged
    assert div is not None and div.tick == len(rec["time_ns"])
    assert np.all(np.diff(rec["time_ns"]) > 0)  # MuJoCo's reset (time back to 0) is not recorded
    assert np.isfinite(rec["q"]).all() and np.abs(rec["v"]).max() <= 1e3


def _wait_for_frames(path: Path, proc: subprocess.Popen, frames: int, timeout_s: float) -> None:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        if path.exists() and path.stat().st_size > 0:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    with LogReader(path) as log:
                        if len(log) >= frames:
                            return
                except Exception:  # noqa: BLE001, S112 - not yet a readable log
                    pass
        time.sleep(0.3)
    pytest.fail(f"no {frames} frames in {path} after {timeout_s} s")


@pytest.mark.parametrize("kill", ["group", "parent"])
def test_a_killed_simulate_leaves_a_readable_log(kill, tmp_path):
    """SIGKILL mid-run: the frames of every complete chunk are in the log.

    ``group`` kills the run and its log-writer child (the file is cut; the
    reader recovers every complete chunk); ``parent`` kills the run only (the
    writer child sees the pipe close and finishes the file).
    """
    out = tmp_path / "killed.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "ecmp_viz.cli", "simulate", "balance-push", "--duration", "30",
         "--out", str(out)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
    )  # fmt: skip
    try:
        _wait_for_frames(out, proc, 1000, timeout_s=120)
        time.sleep(0.5)
    finally:
        if kill == "group":
            os.killpg(proc.pid, signal.SIGKILL)
        else:
            os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    if kill == "parent":  # wait for the writer child to close the file and exit
        t_end = time.monotonic() + 60
        while time.monotonic() < t_end:
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                break
            time.sleep(0.2)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with LogReader(out) as log:
            n = len(log)
            assert n >= 1000 and n < 30000
            # contiguous 1 kHz ticks from the start: nothing before the cut is missing
            assert np.array_equal(np.diff(log.times_ns), np.full(n - 1, 1_000_000))
            assert np.all(np.isfinite(log.frame(-1).centroidal.com_m))
            truncated = log.truncated
    if kill == "group":
        assert truncated and any("truncated" in str(w.message) for w in caught)
    else:  # the writer child finished the file (summary and all) and exited
        assert not truncated
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            pass
        else:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail("the log writer child did not exit after its parent died")
