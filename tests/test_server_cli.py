"""``ecmp-viz serve`` as a user runs it: a subprocess that serves until Ctrl-C."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import time
import urllib.request

import pytest
from helpers import free_port


def _serve(*args: str) -> tuple[subprocess.Popen, int]:
    port = free_port()
    # faulthandler: a SIGABRT after a timeout prints every thread's stack to stderr
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "PYTHONFAULTHANDLER": "1"}
    p = subprocess.Popen(
        [sys.executable, "-m", "ecmp_viz.cli", "serve", *args, "--port", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        # Ctrl-C as in a terminal: a job started in the background by a non-interactive
        # shell (as CI may run the suite) inherits SIGINT ignored, and Python then
        # installs no KeyboardInterrupt handler (seen: the server never stopped)
        preexec_fn=_sigint_default,
    )
    return p, port


def _sigint_default() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _wait_http(port: int, p: subprocess.Popen, timeout: float = 60.0) -> str:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if p.poll() is not None:
            raise AssertionError(f"server exited early: {p.communicate()}")
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2) as r:
                return r.read().decode("utf-8", "replace")
        except OSError:
            time.sleep(0.2)
    raise AssertionError("server did not answer")


def _first_line(p: subprocess.Popen, timeout: float = 60.0) -> str:
    """The server's first stdout line, or an AssertionError after ``timeout`` (no hang)."""
    ready, _, _ = select.select([p.stdout], [], [], timeout)
    if not ready:
        raise AssertionError(f"no stdout line within {timeout} s")
    return p.stdout.readline()


def _interrupt(p: subprocess.Popen) -> tuple[str, str]:
    """Ctrl-C; on a hang after 30 s, SIGABRT makes faulthandler print every stack."""
    p.send_signal(signal.SIGINT)
    try:
        return p.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        p.send_signal(signal.SIGABRT)
        _out, err = p.communicate(timeout=30)
        raise AssertionError(f"no exit 30 s after SIGINT; stacks:\n{err[-8000:]}") from None


@pytest.mark.parametrize("with_log", [False, True])
def test_serve_blocks_until_ctrl_c_and_exits_0(tmp_path, with_log):
    args: list[str] = []
    if with_log:
        from synthetic import synthetic_meta, synthetic_tick

        from loaders.writer import LogWriter

        path = tmp_path / "run.mcap"
        with LogWriter(path, synthetic_meta()) as w:
            for i in range(100):
                w.write_tick(i * 1_000_000, **synthetic_tick(i))
        args = [str(path)]
    p, port = _serve(*args)
    try:
        html = _wait_http(port, p)
        assert "<html" in html.lower()
        first = _first_line(p)  # printed once the app is fully up
        assert first.startswith(f"ecmp-viz: serving on http://127.0.0.1:{port}"), first
        assert p.poll() is None  # still serving
        out, err = _interrupt(p)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, err


def test_serve_bad_log_is_one_line_and_exit_2(tmp_path):
    bad = tmp_path / "nope.mcap"
    bad.write_bytes(b"not an mcap file")
    p, _ = _serve(str(bad))
    out, err = p.communicate(timeout=60)
    assert p.returncode == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("ecmp-viz: error:") and "nope.mcap" in lines[0]


def _synthetic_log(path) -> None:  # noqa: ANN001
    from synthetic import synthetic_meta, synthetic_tick

    from loaders.writer import LogWriter

    with LogWriter(path, synthetic_meta()) as w:
        for i in range(100):
            w.write_tick(i * 1_000_000, **synthetic_tick(i))


def test_serve_analysis_mcap_finds_its_log_and_serves(tmp_path):
    from ecmp_viz.pipeline.analyze import analyze_log

    log = tmp_path / "run.mcap"
    _synthetic_log(log)
    analyze_log(log, tmp_path / "run", workers=1)
    p, port = _serve(str(tmp_path / "run" / "analysis.mcap"))
    try:
        _wait_http(port, p)
        first = _first_line(p)
        assert first.startswith("ecmp-viz: serving on"), first
        out, err = _interrupt(p)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, err


def test_serve_analysis_without_its_log_is_one_line_and_exit_2(tmp_path):
    from ecmp_viz.pipeline.analyze import analyze_log

    log = tmp_path / "run.mcap"
    _synthetic_log(log)
    analyze_log(log, tmp_path / "elsewhere" / "out", workers=1)
    log.unlink()
    p, _ = _serve(str(tmp_path / "elsewhere" / "out" / "analysis.mcap"))
    out, err = p.communicate(timeout=60)
    assert p.returncode == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "analysis without its log" in lines[0], lines
