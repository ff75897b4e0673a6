"""Option values checked once at the CLI's edge: exit 2 and one stderr line, never a hang."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from ecmp_viz.cli import main

ROOT = Path(__file__).resolve().parents[1]
DEMO = str(ROOT / "assets" / "demo" / "balance-push.mcap")
SCENARIO = str(ROOT / "assets" / "scenarios" / "double_support.json")


def _one_error_line(capsys) -> str:  # noqa: ANN001
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("ecmp-viz: error: "), err
    return err[0]


@pytest.mark.parametrize("rate", ["nan", "1e-320", "-1", "inf", "1e300"])
def test_bad_rates(rate, tmp_path, capsys):
    assert main(["analyze", DEMO, "--out", str(tmp_path / "o"), "--rate", rate]) == 2
    assert "--rate" in _one_error_line(capsys)


def test_out_that_is_a_file_or_unwritable(tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("x")
    assert main(["analyze", DEMO, "--out", str(f)]) == 2
    assert "not a directory" in _one_error_line(capsys)
    assert main(["analyze", DEMO, "--out", "/proc/no/such"]) == 2
    assert "not a writable directory" in _one_error_line(capsys)
    assert main(["simulate", "stand", "--out", str(tmp_path)]) == 2
    assert "is a directory" in _one_error_line(capsys)
    assert main(["simulate", "stand", "--out", str(f / "x.mcap")]) == 2
    assert "does not exist" in _one_error_line(capsys)
    assert main(["simulate", "stand", "--out", "/proc/x.mcap"]) == 2
    assert "not writable" in _one_error_line(capsys)


def test_directions_and_workers_are_bounded(tmp_path, capsys):
    assert main(["sets", SCENARIO, "--method", "qp", "--directions", "1000000"]) == 2
    assert "--directions" in _one_error_line(capsys)
    assert main(["analyze", DEMO, "--out", str(tmp_path / "o"), "--workers", "0"]) == 2
    assert "--workers" in _one_error_line(capsys)


def _busy_port() -> tuple[socket.socket, int]:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    return s, s.getsockname()[1]


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--port", "99999"], "--port"),
        (["--port", "-1"], "--port"),
        (["--host", "256.1.1.1"], "--host"),
        (["--host", "::1::"], "--host"),
        (["--host", "1.2.3"], "--host"),
        (["--host", "bad_name!"], "--host"),
        (["--host", "127.0.0.1", "--port", "BUSY"], "cannot bind"),
    ],
)
def test_serve_bad_host_or_port_exits_2_at_once(args, needle):
    """As a subprocess with a timeout: these used to leave ``serve`` waiting forever."""
    busy, port = _busy_port()
    try:
        args = [str(port) if a == "BUSY" else a for a in args]
        r = subprocess.run(
            [sys.executable, "-m", "ecmp_viz.cli", "serve", *args],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=60,
        )
    finally:
        busy.close()
    assert r.returncode == 2, r.stderr
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr


def test_sets_into_a_closed_pipe_exits_quietly(tmp_path):
    """``ecmp-viz sets … | head -c1``: more output than a pipe buffers, reader gone."""
    many = [json.loads(Path(SCENARIO).read_text())] * 80
    p = tmp_path / "many.json"
    p.write_text(json.dumps(many))
    r = subprocess.run(
        f"set -o pipefail; {sys.executable} -m ecmp_viz.cli sets {p} | head -c1",
        shell=True,
        executable="/bin/bash",
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.stdout == "[" and r.stderr == "" and r.returncode == 0, r.stderr


def test_broken_stdout_in_process(monkeypatch, capsys):
    class Closed:
        def write(self, _s: str) -> int:
            raise BrokenPipeError(32, "Broken pipe")

        def flush(self) -> None:
            raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(sys, "stdout", Closed())
    assert main(["sets", SCENARIO]) == 0
    assert capsys.readouterr().err == ""


def test_a_runtime_warning_does_not_add_lines_to_an_error(monkeypatch, capsys):
    import warnings

    import ecmp_viz.scenario as scenario
    from ecmp_viz.errors import ScenarioError

    def warn_then_fail(path):  # noqa: ANN001, ANN202
        warnings.warn("overflow encountered in multiply", RuntimeWarning, stacklevel=1)
        raise ScenarioError(str(path), "mass", "is wrong")

    monkeypatch.setattr(scenario, "load_scenarios", warn_then_fail)

    def to_stderr(msg, cat, filename, lineno, file=None, line=None):  # noqa: ANN001, ANN202
        sys.stderr.write(warnings.formatwarning(msg, cat, filename, lineno, line))

    with warnings.catch_warnings():
        warnings.simplefilter("always")  # as under python -W always: still one line
        warnings.showwarning = to_stderr  # as outside pytest (which records warnings)
        assert main(["sets", SCENARIO]) == 2
    assert "mass: is wrong" in _one_error_line(capsys)
