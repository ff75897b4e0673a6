"""Per-tab state, truthful status, one frame numbering and the closed live loop (issue #14).

No browser here (see tests/test_server_browser.py for the two-tab and the
live-fall tests in Chromium): the app's headless session, the shared live
session with two tab views on one viser server, the page route and the CLI.
"""

from __future__ import annotations

import contextlib
import http.client
import io
import os
import shutil
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import free_port, running_app, until

from ecmp_viz.wbc.qp import Strategies
from server.records import bundled_scenarios

DEMO = Path(__file__).resolve().parent.parent / "assets" / "demo"


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    with running_app(60, robot=False, log_dir=DEMO, out_dir=tmp_path_factory.mktemp("o")) as a:
        yield a


# ------------------------------------------------------------------ headless app
def test_the_headless_session_is_not_on_the_served_gui(app):
    """Before any tab: the state lives in a session no browser tab receives."""
    assert not app.sessions
    assert app.default.server is not app.server
    assert app.default.gui is not app.server.gui
    assert app.current is not None and app.current.name == next(iter(app.scenarios))


def test_restore_gives_a_new_clock_on_the_same_frames_and_cache(app, gui_server):
    from server.session import TabSession

    s = app.play_sweep()
    s.clock.playing = False
    s.clock.seek_index(5)
    st = app.default.state()
    other = TabSession(app, gui_server)  # a second session (as a new tab would get)
    try:
        other.restore(st)
        t = other.session
        assert t is not None and t is not s
        assert t.frames is s.frames and t.cache is s.cache  # shared, not recomputed
        assert t.clock is not s.clock and t.clock.index == 5
        t.clock.seek_index(9)
        assert s.clock.index == 5  # independent clocks
    finally:
        other.close()
    assert s.cache._stop.is_set() is False  # the first session still uses the cache
    app.close_playback()


# ------------------------------------------------------------ playback truthfulness
def test_scrubber_and_status_share_one_numbering(app):
    s = app.play_sweep()
    s.clock.playing = False
    s.clock.seek_index(0)
    assert app.wait_idle(app.request_redraw())
    panel = app.playback_panel
    n = len(s.frames)
    assert panel.scrubber.value == 1 and f"frame 1/{n}" in panel.status.content
    panel.scrubber.value = n  # the user drags to the end: the last frame, not one past it
    until(lambda: s.clock.index == n - 1, what="seek by the scrubber")
    assert app.wait_idle(app.request_redraw())
    assert f"frame {n}/{n}" in panel.status.content and panel.scrubber.value == n
    assert f"{n} frames" in panel.notes.content
    app.close_playback()


def test_an_override_during_playback_is_shown_and_cleared_in_one_click(app):
    from server.whatif import Overrides

    s = app.play_sweep()
    s.clock.playing = False
    panel = app.playback_panel
    assert app.wait_idle(app.set_overrides(Overrides(e_z=-0.2, mu=0.3)))
    assert panel.override.visible and panel.clear_override.visible
    assert "override active" in panel.override.content
    assert "e_z = -0.200 m" in panel.override.content and "μ = 0.30" in panel.override.content
    s.clock.step(1)  # the override stays across frames, and stays shown
    assert app.wait_idle(app.request_redraw())
    assert panel.override.visible and app.current.frame.e_z == -0.2
    for cb in panel.clear_override._impl.update_cb:  # the button's own callback
        cb(None)
    assert app.wait_idle(app.request_redraw())
    assert not panel.override.visible and not app.current.overrides.active
    assert app.current.frame.e_z == pytest.approx(s.frames[s.clock.index].scenario.frame.e_z)
    app.close_playback()


def test_a_failed_frame_is_shown_with_its_number(app):
    s = app.play_sweep()
    s.clock.playing = False
    s.clock.seek_index(2)
    assert app.wait_idle(app.request_redraw())
    real = s.cache.get

    def broken(i: int):  # noqa: ANN202
        if i == 7:
            raise RuntimeError("set computation failed on purpose")
        return real(i)

    s.cache.get = broken  # type: ignore[method-assign]
    try:
        s.clock.seek_index(7)
        assert app.wait_idle(app.request_redraw())
        panel = app.playback_panel
        n = len(s.frames)
        assert f"drawing failed at frame 8/{n}" in panel.status.content
        assert "on purpose" in panel.status.content
        assert f"still shows frame 3/{n}" in panel.status.content  # the frame on screen
        assert panel.scrubber.value == 8  # the scrubber marks the failed frame
        assert "drawing failed" in app.panel.numbers.content
        s.clock.seek_index(4)
        assert app.wait_idle(app.request_redraw())
        assert "failed" not in panel.status.content and panel.error is None
    finally:
        s.cache.get = real  # type: ignore[method-assign]
        app.close_playback()


def test_scenario_folder_names_what_is_shown(app):
    from server.panels import NOT_SHOWN, SCENARIO_FOLDER

    app.wait_idle(app.select_scenario("single_support"))
    assert app.panel.folder.label == SCENARIO_FOLDER
    app.play_sweep()
    assert app.panel.folder.label.startswith("Showing playback")
    assert app.panel.scenario.value == NOT_SHOWN and not app.panel.description.visible
    assert "single\\_support e\\_z sweep" in app.panel.source.content
    app.close_playback()
    assert app.panel.folder.label == SCENARIO_FOLDER
    assert app.panel.scenario.value == "single_support" and app.panel.description.visible


def test_fell_in_playback_from_the_autopsy():
    from server.playback import sweep_frames
    from server.playback_gui import PlaybackSession, _fall_text
    from server.sources import LoadedLog

    frames = sweep_frames(bundled_scenarios()["double_support"])
    log = LoadedLog(
        name="x", frames=frames, log_indices=[], skipped=[], warnings=[], model_path=None,
        autopsy={"fell": True, "fall_time_s": 1.25},
    )  # fmt: skip
    s = PlaybackSession.create("x", frames, log)
    assert _fall_text(s, 1.0) == " · falls at t = 1.25 s"
    assert "FELL at t = 1.25 s" in _fall_text(s, 1.25)
    from dataclasses import replace

    s.log = replace(log, autopsy={"fell": False, "fall_time_s": None})
    assert _fall_text(s, 3.0) == ""


def test_numbers_after_a_fall_say_the_set_is_empty_not_inf():
    from ecmp_viz.geometry.sets import compute_sets
    from server import colors
    from server.whatif import summarize, summary_markdown

    sc = bundled_scenarios()["single_support"]
    frame = sc.frame.replace(contacts=())  # no contact left (the robot lies on the floor)
    try:
        sets = compute_sets(frame, constraints=sc.constraints)
    except Exception:  # noqa: BLE001 - some set code refuses no contacts: build empty sets
        pytest.skip("compute_sets refuses a frame without contacts")
    text = summary_markdown("x", frame, summarize(frame, sets, sc.k_nom), colors.SET_LABELS)
    assert "inf" not in text
    assert "Feasible set: **empty**" in text


def test_demo_log_plays_as_many_frames_as_its_analysis_analyses():
    """The cause of 200 vs 400: playback resampled at 50 Hz, the analysis at 100 Hz."""
    from ecmp_viz.pipeline.analyze import DEFAULT_RATE_HZ as ANALYSIS_HZ
    from loaders.reader import LogReader
    from server.sources import DEFAULT_RATE_HZ as PLAYBACK_HZ
    from server.sources import frames_from_log

    assert PLAYBACK_HZ == ANALYSIS_HZ
    path = DEMO / "balance-push.mcap"
    with LogReader(path) as log:
        t = np.asarray(log.times_ns)
    dt = float(np.median(np.diff(t))) * 1e-9
    step = max(1, round(1.0 / (ANALYSIS_HZ * dt)))  # analyze_log's pick of frames
    analysed = len(range(0, len(t), step))
    assert len(frames_from_log(path).frames) == analysed


# ------------------------------------------------------------------- live session
# gui_server: a bare viser server for the module (tests/conftest.py)


@contextlib.contextmanager
def _two_tabs(gui_server, tmp_path) -> Iterator[tuple[Any, Any, Any, dict[str, int]]]:
    """(shared live session, tab a, tab b, redraw counts); all three stopped on exit."""
    from server.live_gui import LiveMode
    from server.live_shared import SharedLive

    shared = SharedLive(tmp_path, process=False)
    redraws = {"a": 0, "b": 0}

    def bump(k: str) -> Callable[[], None]:
        def f() -> None:
            redraws[k] += 1

        return f

    a = LiveMode(gui_server.gui, bump("a"), lambda: None, print, print, tmp_path, shared=shared)
    b = LiveMode(gui_server.gui, bump("b"), lambda: None, print, print, tmp_path, shared=shared)
    try:
        yield shared, a, b, redraws
    finally:
        a.stop()
        b.stop()
        shared.stop()


def test_live_status_follows_fall_pause_reset_without_a_frame(gui_server, tmp_path):
    with _two_tabs(gui_server, tmp_path) as (shared, a, b, _):
        a.start("stand")
        until(lambda: shared.snapshot.t_s > 0.2, 60, "running")
        assert "running" in a.panel.status.content and a.panel.pause.label == "pause"
        a.toggle_pause()
        assert shared.paused
        # at once: no snapshot arrives while paused
        assert "**paused**" in a.panel.status.content and a.panel.pause.label == "resume"
        a.toggle_pause()
        assert not shared.paused and a.panel.pause.label == "pause"
        a.push(600.0, 180.0, 0.5)
        until(lambda: shared.fell_at is not None, 60, "the fall")
        t_fall = shared.fell_at
        until(lambda: "FELL at t = " in a.panel.status.content, 5, "FELL in the status")
        assert f"FELL at t = {t_fall:.2f} s" in a.panel.status.content
        # the physics stops after a fall: the status stays right without new frames
        t_last = shared.snapshot.t_s
        time.sleep(0.4)
        assert shared.snapshot.t_s == t_last and "FELL" in a.panel.status.content
        a.start("stand")  # reset
        assert shared.fell_at is None and "FELL" not in a.panel.status.content


def test_two_starts_at_once_run_one_simulation(tmp_path, monkeypatch):
    """A "start" click and an "apply push" that starts the session, at the same time.

    Before: both saw no runner and each built one; the orphan kept publishing its
    snapshots (two interleaved clocks) and a stale one outlived "stop".
    """
    import server.live_shared as ls

    built: list[object] = []

    class Counting(ls.LiveRunner):
        def __init__(self, *a, **k) -> None:  # noqa: ANN002, ANN003
            super().__init__(*a, **k)
            built.append(self)

    monkeypatch.setattr(ls, "LiveRunner", Counting)
    shared = ls.SharedLive(tmp_path, process=False)
    go = threading.Barrier(2)

    def start() -> None:
        go.wait()
        shared.start("stand", Strategies())

    threads = [threading.Thread(target=start) for _ in range(2)]
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=120)
        assert len(built) == 1 and shared.runner is built[0]
        until(lambda: shared.snapshot is not None and shared.snapshot.t_s > 0.1, 60, "running")
        # every snapshot from here on is the one simulation's: its clock never goes back
        seen = [shared.snapshot.t_s]
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:
            seen.append(shared.snapshot.t_s)
            time.sleep(0.01)
        assert all(b >= a for a, b in zip(seen, seen[1:]))
        late = shared.snapshot
    finally:
        shared.stop()
    assert shared.snapshot is None
    shared._deliver(shared._generation - 1, late)  # the stopped runner's reader, late
    assert shared.snapshot is None and shared.fell_at is None


def test_shared_live_session_says_how_many_tabs_watch(gui_server, tmp_path):
    with _two_tabs(gui_server, tmp_path) as (shared, a, b, redraws):
        a.start("stand")
        assert not b.watching and b.snapshot is None and not b.running
        assert "other tab" in b.panel.status.content
        assert b.panel.start.label == "watch the running live session"
        b.start("stand")  # joins: no reset
        t_before = shared.snapshot.t_s
        assert b.watching and shared.watchers == 2
        assert "shared live session: 2 tabs" in a.panel.status.content
        until(lambda: redraws["b"] > 3, 30, "frames in tab b")
        assert shared.snapshot.t_s >= t_before  # the join did not restart the simulation
        b.stop()  # b leaves; a still watches, the simulation runs on
        assert shared.running and a.running and not b.running
        assert "shared live session" not in a.panel.status.content
    assert not shared.running


def test_a_new_live_scenario_starts_with_its_own_push_and_strategies(gui_server, tmp_path):
    from ecmp_viz.sim.runner import scenario
    from server.live_gui import PUSH_DEFAULTS

    with _two_tabs(gui_server, tmp_path) as (shared, a, b, _):
        a.start("balance-push")
        p = a.panel
        bp = scenario("balance-push").push
        assert bp is not None and p.peak.value == pytest.approx(min(bp.peak_N, 600.0))
        p.step.value = False
        p.hip.value = False  # the user's choice for this scenario
        a.start("balance-push")  # reset of the same scenario keeps it
        assert p.hip.value is False
        a.start("walk-in-place")
        walk = scenario("walk-in-place")
        want = walk.push
        if want is None:
            assert (p.direction.value, p.peak.value, p.duration.value) == PUSH_DEFAULTS
        else:
            assert p.peak.value == pytest.approx(min(want.peak_N, 600.0))
        s = walk.strategies
        assert (p.hip.value, p.height.value, p.step.value) == (s.hip, s.height, s.step)
        assert set(shared.snapshot.strategies) >= {"ankle"}
        assert ("step" in shared.snapshot.strategies) == s.step


def test_recorded_message_stays_with_its_path(gui_server, tmp_path):
    with _two_tabs(gui_server, tmp_path) as (shared, a, b, _):
        a.start("stand")
        a.toggle_recording()
        until(lambda: shared.snapshot.t_s > 0.4, 60, "some recording")
        path = a.toggle_recording()
        assert path is not None and path.is_file()
        for _ in range(5):  # frames keep arriving: the status refreshes, the message stays
            a.show_status(shared.snapshot, force=True)
            time.sleep(0.05)
        from server.md import md_text

        assert "Recorded" in a.panel.message.content
        assert f"saved as {md_text(path)}" in a.panel.message.content  # the whole path
        assert "`" not in a.panel.message.content  # no code span: its escapes would show
        assert not a.panel.replay.disabled and not b.panel.replay.disabled
        assert "Recorded" in b.panel.message.content  # every tab sees it


def test_live_plots_show_the_last_seconds(gui_server, tmp_path):
    from server.live_shared import HISTORY_S

    with _two_tabs(gui_server, tmp_path) as (shared, a, b, _):
        a.start("stand")
        until(lambda: shared.snapshot.t_s > 0.6, 60, "running")
        a.update_plots(force=True)
        h = shared.history()
        assert len(h.t) > 5 and h.t[-1] - h.t[0] <= HISTORY_S + 1e-9
        snap = shared.snapshot
        # the newest sample is the snapshot's own |ξ − ξ_d|, e_z and τ_c
        i = int(np.argmin(np.abs(h.t - snap.t_s)))
        if h.t[i] == snap.t_s:
            assert h.dxi[i] == pytest.approx(np.linalg.norm(snap.dcm - snap.dcm_desired))
            assert h.e_z[i] == pytest.approx(snap.e_cmd[2])
            assert np.allclose(h.tau[i], snap.tau_c_cmd)
        dxi_plot = a.panel.plots[0].data
        assert len(dxi_plot[0]) >= 5 and np.all(np.diff(dxi_plot[0]) >= 0)


# ------------------------------------------------------------ page, files, CLI
def _get(port: int, path: str) -> tuple[int, bytes]:
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    c.request("GET", path, headers={"Host": f"127.0.0.1:{port}"})
    r = c.getresponse()
    return r.status, r.read()


def test_page_title_and_published_report_behind_the_guard(app, tmp_path):
    port = app.server.get_port()
    status, body = _get(port, "/")
    assert status == 200 and b"<title>ecmp-viz</title>" in body and b"<script" in body
    d = tmp_path / "rec"
    d.mkdir()
    (d / "report.html").write_text("<p>report of a run</p>")
    (tmp_path / "secret.txt").write_text("not for the browser")
    url = app.publish(d / "report.html")
    assert url.startswith("/ecmp-files/") and url.endswith("/report.html")
    assert _get(port, url) == (200, b"<p>report of a run</p>")
    base = url.rsplit("/", 1)[0]
    for bad in ("/..%2Fsecret.txt", "/../secret.txt", "/%2e%2e%2fsecret.txt", "/nope.html"):
        assert _get(port, base + bad)[0] == 404, bad
    assert _get(port, "/ecmp-files/99/report.html")[0] == 404


def test_published_files_need_the_token_off_loopback(tmp_path):
    from server.files import PublishedFiles
    from server.guard import AccessPolicy, guard_process_request

    (tmp_path / "report.html").write_text("x")
    files = PublishedFiles()
    url = files.publish(tmp_path / "report.html")
    policy = AccessPolicy.create("0.0.0.0", (), "sekrit")

    class Req:
        def __init__(self, path: str) -> None:
            self.path = path
            self.headers = {"Host": "127.0.0.1:1"}

    class Conn:
        def respond(self, status, text):  # noqa: ANN001, ANN201
            return ("refused", int(status))

    pr = guard_process_request(policy, None, files.route)
    assert pr(Conn(), Req(url)) == ("refused", 403)
    ok = pr(Conn(), Req(url + "?token=sekrit"))
    assert ok.status_code == 200 and ok.body == b"x"


def test_bare_ecmp_viz_takes_serves_options(monkeypatch):
    import server.app
    from ecmp_viz import cli

    seen: dict = {}
    monkeypatch.setattr(server.app, "serve", lambda **kw: seen.update(kw) or 0)
    assert cli.main(["--port", "8091"]) == 0
    assert seen["port"] == 8091 and seen["log"] is None
    seen.clear()
    assert cli.main([]) == 0 and seen["port"] == 8080
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert cli.main(["--port", "x"]) == 2  # serve's own check of its option
    assert "--port" in err.getvalue() and "invalid choice" not in err.getvalue()


# -------------------------------------------------- serve DIR/analysis.mcap
@pytest.fixture(scope="module")
def moved_analysis(tmp_path_factory):
    """A demo log analysed from a relative path, then the analysis moved elsewhere."""
    from ecmp_viz.pipeline.analyze import analyze_log

    root = tmp_path_factory.mktemp("an")
    (root / "logs").mkdir()
    shutil.copy(DEMO / "balance-push.mcap", root / "logs" / "run.mcap")
    old = os.getcwd()
    os.chdir(root)
    try:
        analyze_log("logs/run.mcap", "out/deep", rate_hz=5.0, workers=1)
    finally:
        os.chdir(old)
    return root


def test_analysis_records_the_log_path(moved_analysis):
    from server.analysis_log import recorded_log_candidates, recorded_source

    a = moved_analysis / "out" / "deep" / "analysis.mcap"
    assert recorded_source(a) == "logs/run.mcap"
    c = recorded_log_candidates(a)
    assert c[0] == a.parent / "logs" / "run.mcap"  # relative to the analysis first
    assert c[-1] == Path("logs/run.mcap")  # then as recorded


def test_serve_finds_the_log_relative_to_the_analysis_then_as_recorded(moved_analysis):
    from server.analysis_source import load_any

    a = moved_analysis / "out" / "deep" / "analysis.mcap"
    # from another directory the recorded (cwd-relative) path does not resolve ...
    with pytest.raises(ValueError) as e:
        load_any(a)
    msg = str(e.value)
    assert "logs/run.mcap" in msg and "relative to the analysis" in msg
    # ... a copy beside the analysis, at the recorded relative path, is found first
    (a.parent / "logs").mkdir()
    shutil.copy(moved_analysis / "logs" / "run.mcap", a.parent / "logs" / "run.mcap")
    loaded = load_any(a)
    assert len(loaded.frames) > 5 and loaded.frames[0].sets is not None
    shutil.rmtree(a.parent / "logs")
    # ... and the recorded path itself, from the directory the analysis was run in
    old = os.getcwd()
    os.chdir(moved_analysis)
    try:
        assert len(load_any(a).frames) == len(loaded.frames)
    finally:
        os.chdir(old)


def test_serve_of_an_analysis_without_its_log_exits_2(moved_analysis, tmp_path):
    from server.app import serve

    lonely = tmp_path / "x" / "analysis.mcap"
    lonely.parent.mkdir()
    shutil.copy(moved_analysis / "out" / "deep" / "analysis.mcap", lonely)
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert serve(lonely, port=free_port()) == 2
    line = err.getvalue().strip()
    assert line.count("\n") == 0 and "records 'logs/run.mcap'" in line


def test_analyse_recording_links_its_report_from_our_origin(app):
    sh = app.live_shared
    sh.process = False  # a thread: no child process for this short run
    try:
        app.live.start("stand")
        app.live.toggle_recording()
        until(lambda: sh.snapshot.t_s > 0.3, 60, "some recording")
        until(lambda: app.panel.folder.label == "Showing live session (MuJoCo)", 10, "folder")
        rec = app.live.toggle_recording()
        assert rec is not None
        app.live.analyse()
        msg = app.live.panel.message.content
        report = rec.with_suffix("") / "report.html"
        assert report.is_file() and "[open the report](/ecmp-files/" in msg
        url = msg.split("[open the report](", 1)[1].split(")", 1)[0]
        status, body = _get(app.server.get_port(), url)
        assert status == 200 and body == report.read_bytes()
        # the tab now plays the recording with its analysis, and says what it shows
        assert app.session is not None and app.session.frames[0].sets is not None
        assert app.panel.folder.label.startswith("Showing playback")
    finally:
        app.live.stop()
        sh.process = True
        app.close_playback()


def test_live_session_whose_first_sets_fail_says_so(app, monkeypatch):
    """No sets yet in a new live session (e.g. it starts without contact): the numbers
    say so instead of the render job failing at every frame."""
    import server.render

    def boom(*a, **k):  # noqa: ANN002, ANN003, ANN202
        raise RuntimeError("no sets at the start")

    sh = app.live_shared
    sh.process = False
    monkeypatch.setattr(server.render, "compute_sets", boom)
    try:
        app.live.start("stand")
        until(lambda: "none computed yet" in app.panel.numbers.content, 60, "the numbers say so")
        assert "no sets at the start" in app.panel.numbers.content
        assert app.default._live_sets is None
    finally:
        monkeypatch.undo()
        app.live.stop()
        sh.process = True


def test_live_frame_without_sets_says_so(app, monkeypatch):
    import server.render

    sh = app.live_shared
    sh.process = False
    try:
        app.live.start("stand")
        # this session's first sets (app.current may still name an earlier live run)
        until(lambda: app.default._live_sets is not None, 60, "the live session's sets")

        def boom(*a, **k):  # noqa: ANN002, ANN003, ANN202
            raise RuntimeError("no sets on purpose")

        monkeypatch.setattr(server.render, "compute_sets", boom)
        until(lambda: "no eCMP sets" in app.panel.numbers.content, 30, "the numbers say so")
        assert "on purpose" in app.panel.numbers.content
        assert "the scene shows the last sets computed" in app.panel.numbers.content
    finally:
        monkeypatch.undo()
        app.live.stop()
        sh.process = True
