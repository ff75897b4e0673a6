"""Playback model (no browser): clock, per-frame sets cache, sweeps, app playback mode."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import free_port

from server.app import bundled_scenarios
from server.playback import Clock, PlaybackFrame, SetsCache, phase_segments, sweep_frames


def test_clock_plays_at_speed_and_loops():
    c = Clock(np.arange(11) * 0.1)  # 0 .. 1 s
    assert not c.tick(0.5)  # paused
    c.playing = True
    assert c.tick(0.25) and c.index == 2
    c.speed = 2.0
    c.tick(0.2)
    assert c.index == 6
    c.speed = 50.0
    assert c.speed == 2.0  # clamped to 2x
    c.speed = 0.0
    assert c.speed == 0.1
    c.speed = 1.0
    c.tick(0.6)  # 1.25 s: past the end, wraps to 0.25 s
    assert c.playing and c.index == 2
    c.loop = False
    c.tick(5.0)
    assert c.index == 10 and not c.playing


def test_clock_step_and_seek():
    c = Clock([0.0, 0.1, 0.2, 0.4])
    c.playing = True
    assert c.step(1) == 1 and not c.playing
    assert c.step(-2) == 3  # loops backwards
    c.loop = False
    assert c.step(5) == 3
    assert c.seek_time(0.3) == 2
    assert c.seek_time(-1.0) == 0
    with pytest.raises(ValueError):
        Clock([0.2, 0.1])


def test_cache_computes_each_frame_once():
    s = bundled_scenarios()["single_support"]
    frames = sweep_frames(s, e_z=[0.0, -0.1, -0.2])
    calls = []

    def compute(sc):
        calls.append(sc.frame.e_z)
        from ecmp_viz.geometry.sets import compute_sets

        return compute_sets(sc.frame, constraints=sc.constraints)

    cache = SetsCache(frames, compute)
    a, dt = cache.get(1)
    b, dt2 = cache.get(1)
    assert a is b and dt > 0 and dt2 == 0.0 and calls == [-0.1]
    cache.prefetch()
    cache.stop()
    cache.get(0), cache.get(2)
    assert sorted(calls) == [-0.2, -0.1, 0.0]
    logged = PlaybackFrame(t_s=0.0, scenario=s, sets=a)
    assert SetsCache([logged], compute).get(0) == (a, 0.0)


def test_phase_segments():
    s = bundled_scenarios()["single_support"]
    fs = [PlaybackFrame(t, s, p) for t, p in [(0, "a"), (1, "a"), (2, "b"), (3, "a")]]
    assert phase_segments(fs) == [("a", 0, 2), ("b", 2, 3), ("a", 3, 3)]


def test_app_playback_uses_cached_sets_and_overrides():
    from server.app import start
    from server.whatif import Overrides

    app = start(port=free_port(), robot=False)
    try:
        sc = app.scenarios["single_support"]
        session = app.load_playback(sweep_frames(sc, e_z=[0.1, 0.0, -0.1, -0.2]), "sweep")
        session.cache.stop()
        for i in (3, 1, 3):
            session.clock.seek_index(i)
            assert app.wait_idle(app.request_redraw())
            assert (
                app.current.index == i
                and app.current.frame.e_z == sc.frame.replace(e_z=[0.1, 0.0, -0.1, -0.2][i]).e_z
            )
        computed = session.cache.computed
        session.clock.seek_index(1)
        app.wait_idle(app.request_redraw())
        assert session.cache.computed == computed and app.current.compute_s == 0.0
        # What-if on top of the frame, then back to the logged values.
        app.wait_idle(app.set_overrides(Overrides(e_z=-0.3)))
        assert app.current.frame.e_z == -0.3 and app.current.index == 1
        assert app.panel.e_z.value == -0.3  # the slider follows an override set from code
        app.wait_idle(app.reset_overrides())
        assert app.current.frame.e_z == 0.0
        assert (
            app.playback_panel is not None and app.playback_panel.scrubber.value == 2
        )  # 1-based: frame 2/n
        app.wait_idle(app.select_scenario("double_support"))
        assert app.session is None and app.playback_panel is None
        assert app._worker.last_error is None
    finally:
        app.stop()


def test_frames_from_a_log_subsampled(tmp_path):
    from synthetic import synthetic_meta, synthetic_tick

    from loaders.writer import LogWriter
    from server.sources import frames_from_log

    path = tmp_path / "run.mcap"
    with LogWriter(path, synthetic_meta()) as w:
        for i in range(400):  # 0.4 s at 1 kHz, push during ticks 200-299
            w.write_tick(i * 1_000_000, **synthetic_tick(i))
    log = frames_from_log(path, rate_hz=50.0)
    assert len(log.frames) == 20 and log.log_indices[:3] == [0, 20, 40]
    ts = [f.t_s for f in log.frames]
    assert ts[0] == 0.0 and np.allclose(np.diff(ts), 0.02)
    f = log.frames[12]  # t = 0.24 s: pushed
    assert f.push is not None and f.phase
    assert {"ecmp_cmd", "ecmp_ankle", "ecmp_nominal"} <= set(f.markers)
    assert f.joints and f.base_wxyz.shape == (4,)
    assert log.frames[0].push is None
    sets, _seconds = SetsCache(log.frames).get(12)  # a valid contract-2 scenario
    feasible = sets.polygons["feasible"]  # a polygon (the robot stands), not unknown/empty
    assert feasible is not None and feasible.shape[1] == 2 and len(feasible) >= 3


def test_volume_layer_is_computed_once_and_only_when_on():
    from server.app import start

    app = start(port=free_port(), robot=False)
    try:
        app.wait_idle()
        assert app.volume.shown_key is None  # off by default
        app.set_layer("volume", True)
        assert app.panel.layers["volume"].value is True
        assert app.wait_idle(app.request_redraw())
        key = app.volume.shown_key
        assert key is not None
        v, f = app.volume.mesh(key, app.current.frame, app.current.sets.constraints)
        com_z = app.current.frame.com[2]
        assert v[:, 2].max() <= com_z and v[:, 2].min() >= -0.5 - 1e-6 and len(f) > 0
        app.wait_idle(app.select_scenario("uneven_terrain"))  # bounded feasible set
        assert app.volume.shown_key is not None and app.volume.shown_key != key
        app.set_layer("volume", False)
        assert app._worker.last_error is None
    finally:
        app.stop()


def test_log_dropdown_offers_only_the_served_directory(tmp_path):
    from synthetic import synthetic_meta, synthetic_tick

    from loaders.writer import LogWriter
    from server.app import start

    with LogWriter(tmp_path / "a.mcap", synthetic_meta()) as w:
        for i in range(60):
            w.write_tick(i * 1_000_000, **synthetic_tick(i))
    (tmp_path / "notes.txt").write_text("not a log")
    app = start(port=free_port(), robot=False, log_dir=tmp_path)
    try:
        assert app.log_names == ["a.mcap"]
        assert app.panel.log is not None and "a.mcap" in app.panel.log.options
        for bad in ("../a.mcap", str(tmp_path / "a.mcap"), "notes.txt"):
            with pytest.raises(KeyError):
                app.open_log(bad)
        app.panel.log.value = "a.mcap"  # as if picked in the browser
        assert app.session is not None and app.session.name == "a.mcap"
        assert app.wait_idle(app.request_redraw())
        assert app.current.index == 0 and app._worker.last_error is None
        app.close_playback()
        assert app.panel.log.value == "(none)" and app.session is None
    finally:
        app.stop()


def test_robot_fast_joint_update_matches_viser_urdf():
    import contextlib
    import io

    import viser

    from server.robot import TORO_URDF, RobotView

    if not TORO_URDF.exists():
        pytest.skip("no TORO URDF")
    with contextlib.redirect_stdout(io.StringIO()):
        srv = viser.ViserServer(host="127.0.0.1", port=free_port())
    try:
        fast = RobotView(srv, root="/fast")
        ref = RobotView(srv, root="/ref")
        assert fast._fast is not None and len(fast._fast) == 25
        q = np.random.default_rng(3).uniform(-1.0, 1.0, len(fast.joint_names))
        fast._apply(q)
        ref.viser_urdf.update_cfg(q)
        for a, b in zip(fast.viser_urdf._joint_frames, ref.viser_urdf._joint_frames):
            assert np.allclose(a.position, b.position, atol=1e-9)
            assert min(np.abs(a.wxyz - b.wxyz).max(), np.abs(a.wxyz + b.wxyz).max()) < 1e-9
    finally:
        srv.stop()


def test_a_long_playback_title_is_cut_and_given_in_full_below():
    """A title that wraps lies over the status line; the notes give the full name."""
    from server.playback_gui import TITLE_CHARS, folder_title

    long = "balance-push.mcap + balance-push/analysis.mcap"
    t = folder_title(long)
    assert len(t) == TITLE_CHARS and "…" in t
    assert t.startswith("Playback: balance-push") and t.endswith("analysis.mcap")
    assert folder_title("walk-push.mcap") == "Playback: walk-push.mcap"  # short: whole
    for n in range(60):
        name = "x" * n
        assert len(folder_title(name)) <= TITLE_CHARS
