"""Live session, analysis playback, analytic cones, teaching lessons, PNG export (no browser)."""

from __future__ import annotations

import io
import time

import numpy as np
import pytest
from helpers import free_port

from ecmp_viz.geometry import polygon as poly
from ecmp_viz.geometry.analytic import cone_of
from ecmp_viz.geometry.sets import compute_sets
from ecmp_viz.sim.live import SNAPSHOT_HZ, LiveSession, merge_records
from ecmp_viz.wbc.qp import Strategies
from server.live_runner import LiveRunner
from server.records import bundled_scenarios


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A 0.4 s live recording with a push, written as a log and analysed."""
    from ecmp_viz.pipeline.analyze import analyze_log
    from ecmp_viz.pipeline.sim_log import write_log

    s = LiveSession("stand")
    s.advance(0.05)
    s.start_recording()
    s.push(150.0, 90.0, 0.15)
    for _ in range(8):
        s.advance(0.05)
    rec = s.stop_recording()
    d = tmp_path_factory.mktemp("live")
    log = d / "live-stand.mcap"
    write_log(rec, log, stride=10)
    analyze_log(log, d / "live-stand", workers=1)
    return s, rec, log, d / "live-stand" / "analysis.mcap"


def test_live_session_push_moves_the_dcm_along_it(recorded):
    s, rec, _log, _a = recorded
    dcm = rec["dcm"]
    assert len(rec["time_ns"]) == 400  # 8 chunks of 50 ticks, nothing lost between chunks
    assert np.all(np.diff(rec["time_ns"]) == 1_000_000)
    # 90° = +y: the DCM moves along +y, hardly along x
    k = int(np.argmax(np.abs(dcm[:, 1] - dcm[0, 1])))
    dy, dx = dcm[k, 1] - dcm[0, 1], dcm[k, 0] - dcm[0, 0]
    assert dy > 0.03 and abs(dx) < 0.3 * dy
    assert rec["meta"]["push"]["direction_deg"] == 90.0
    assert np.any(rec["push_force"][:, 1] > 100.0)
    snap = s.snapshot
    assert not snap.fallen and len(snap.contacts) == 2
    f = snap.frame()  # the ankle set's section: the law's e_z, τ_c (the balance law reports them)
    assert snap.e_z_law is not None and snap.tau_c_law is not None
    assert f.e_z == pytest.approx(snap.e_z_law) and np.allclose(f.tau_c, snap.tau_c_law)


def test_live_push_arrow_is_shown_at_peak_force_and_held_after_the_push():
    """A 0.1 s push stays drawable for PUSH_SHOWN_AFTER_S after it ends (any frame rate)."""
    from ecmp_viz.sim.live import PUSH_SHOWN_AFTER_S

    s = LiveSession("stand")
    s.advance(0.02)
    assert s.snapshot.push is None
    s.push(120.0, 180.0, 0.1)
    shown, acting = [], []
    for _ in range(int((0.1 + PUSH_SHOWN_AFTER_S + 0.2) / 0.02)):
        snap = s.advance(0.02)
        shown.append(snap.push is not None)
        acting.append(bool(np.any(snap.push_force_now)))
        if snap.push is not None:
            point, force = snap.push
            # the peak force of the push towards 180° (-x), at the pelvis
            assert force == pytest.approx([-120.0, 0.0, 0.0], abs=1e-9)
            assert abs(point[2] - snap.base_position[2]) < 0.3
    t_shown = 0.02 * sum(shown)
    assert sum(acting) >= 3  # the force itself acts only while the push lasts
    assert 0.1 + PUSH_SHOWN_AFTER_S - 0.03 <= t_shown <= 0.1 + PUSH_SHOWN_AFTER_S + 0.03
    assert not shown[-1]


def test_live_snapshot_without_recording_equals_the_full_record():
    """Not recording, a chunk keeps only its last tick (and its pushes): the snapshots
    must be those a full per-tick record gives."""
    from dataclasses import fields

    light, full = LiveSession("balance-push"), LiveSession("balance-push")
    full.start_recording()
    for s in (light, full):
        s.advance(0.02)
        s.push(150.0, 180.0, 0.1)
    for _ in range(12):
        a, b = light.advance(0.03), full.advance(0.03)
        for f in fields(a):
            x, y = getattr(a, f.name), getattr(b, f.name)
            if f.name == "push":
                assert (x is None) == (y is None)
                if x is not None:
                    np.testing.assert_array_equal(x[0], y[0])
                    np.testing.assert_array_equal(x[1], y[1])
            elif f.name == "contacts":
                assert [c.name for c in x] == [c.name for c in y]
                for c, d in zip(x, y, strict=True):
                    np.testing.assert_array_equal(c.position, d.position)
                    np.testing.assert_array_equal(c.R_world_contact, d.R_world_contact)
            elif isinstance(x, np.ndarray):
                np.testing.assert_array_equal(x, y)
            else:
                assert x == y, f.name
    assert light.snapshot.push is not None or light.t > 0.02 + 0.1 + 0.5
    rec = full.stop_recording()
    assert len(rec["time_ns"]) == 380  # every tick of the recording kept


def test_live_stand_steps_when_the_step_strategy_is_switched_on():
    """Standing live: with "step" on, a large push triggers a step in place (sec. 5.2.2)."""
    s = LiveSession("stand")
    assert not s.config.strategies.step  # standing's own default
    s.set_strategies(Strategies(step=True))
    s.advance(0.2)
    s.push(550.0, 180.0, 0.1)
    feet0 = {c.name: c.position.copy() for c in s.snapshot.contacts}
    single = touchdown = False
    for _ in range(30):  # 1.5 s
        snap = s.advance(0.05)
        single = single or len(snap.contacts) == 1
        touchdown = touchdown or "adjusted" in snap.touchdown
    assert s.sim.controller.gait.state.triggers and single and touchdown
    moved = [float(np.linalg.norm(c.position[:2] - feet0[c.name][:2])) for c in snap.contacts]
    assert max(moved) > 0.05  # a foot landed somewhere else
    assert not snap.fallen


def test_live_walk_in_place_walks_and_switching_step_off_keeps_walking():
    s = LiveSession("walk-in-place")
    assert s.config.strategies.step and s.config.walk.n_steps >= 20
    n_contacts = []
    for _ in range(12):  # 1.8 s: the first steps
        n_contacts.append(len(s.advance(0.15).contacts))
    s.set_strategies(Strategies(step=False))
    for _ in range(8):
        n_contacts.append(len(s.advance(0.15).contacts))
    assert 1 in n_contacts[:12] and 1 in n_contacts[12:]  # single support: it walks
    assert not s.snapshot.fallen


def test_live_strategies_and_mu_reach_the_controller():
    s = LiveSession("balance-push")
    s.set_strategies(Strategies(hip=False, height=False))
    assert s.config.strategies.names == ("ankle",)
    assert not s.sim.controller.law.law_gains.hhv_enabled
    s.set_mu(0.2)
    assert all(t.contact.mu == 0.2 for t in s.sim.controller.contact_tasks)
    snap = s.advance(0.01)
    assert snap.strategies == ("ankle",) and snap.mu == 0.2
    assert all(c.mu == 0.2 for c in snap.contacts)


def test_merge_records_joins_chunks():
    a = {"time_ns": np.arange(3), "q": np.zeros((3, 2)), "touched_bodies": ["x"]}
    b = {"time_ns": np.arange(3, 5), "q": np.ones((2, 2)), "touched_bodies": ["y"]}
    meta = {"push": None, "timing_s": {"wbc": np.zeros(3)}}
    a["meta"], b["meta"] = meta, {"push": {"peak_N": 1.0}, "timing_s": {"wbc": np.ones(2)}}
    m = merge_records([a, b])
    assert list(m["time_ns"]) == [0, 1, 2, 3, 4] and m["q"].shape == (5, 2)
    assert m["touched_bodies"] == ["x", "y"] and m["meta"]["push"] == {"peak_N": 1.0}
    assert len(m["meta"]["timing_s"]["wbc"]) == 5
    with pytest.raises(ValueError):
        merge_records([])


def test_runner_never_runs_ahead_of_the_wall_clock():
    snaps = []
    r = LiveRunner(LiveSession("stand"), on_snapshot=lambda sn: snaps.append(sn.t_s))
    try:
        t0 = time.monotonic()
        time.sleep(1.0)
        assert r.call("push", 100.0, 0.0, 0.1) is None
        sim_t = r.session.t
        wall = time.monotonic() - t0
        assert 0.0 < sim_t <= wall + 0.06  # paced: at most one chunk ahead
        st = r.call("stats")
        # one chunk per snapshot period, not one per tick of lag (each chunk has a fixed cost)
        assert 0 < st.chunks <= st.sim_s * SNAPSHOT_HZ + 2
        assert snaps and snaps == sorted(snaps)
        with pytest.raises(KeyError):
            r.call("not_a_command")
        snap = r.call("reset", "multi-contact", Strategies())
        assert snap.scenario == "multi-contact" and snap.t_s == 0.0
        assert r.call("set_paused", True) is True
    finally:
        r.stop()
    assert not r.alive


def test_analysis_playback_uses_the_precomputed_sets(recorded):
    from ecmp_viz.pipeline.analyze import read_analysis_mcap
    from server.analysis_source import find_analysis, find_source_log, load_any

    _s, _rec, log, analysis = recorded
    assert find_source_log(analysis) == log.resolve()
    assert find_analysis(log) == analysis.resolve()
    records = read_analysis_mcap(analysis)
    for path in (analysis, log):  # the analysis file, or the log with its analysis next to it
        loaded = load_any(path)
        assert len(loaded.frames) == len(records)
        f = loaded.frames[10]
        assert f.sets is not None and f.sets.method == "analysis"
        r = records[10]
        assert np.allclose(f.sets.polygons["feasible"], np.asarray(r["feasible"]).reshape(-1, 2))
        assert np.allclose(f.sets.polygons["ankle"], np.asarray(r["ankle"]).reshape(-1, 2))
        lim = r["limiting"]  # {constraint, contact, margin_m} (INTERFACE-11)
        assert f.info["limiting"] == lim and f.phase  # drawn by playback_gui._limiting_text


def test_app_plays_an_analysis_without_recomputing(recorded):
    from server.app import start

    _s, _rec, _log, analysis = recorded
    app = start(port=free_port(), robot=False, log_dir=None)
    try:
        session = app.play_file(analysis)
        session.cache.stop()
        for i in (0, 5, len(session.frames) - 1):
            session.clock.seek_index(i)
            assert app.wait_idle(app.request_redraw())
            assert app.current.index == i and app.current.compute_s == 0.0
        assert session.cache.computed == 0
        ankle = app.view.state.segments["sets/ankle"]
        feas = app.view.state.segments["sets/feasible"]
        assert len(ankle) > len(feas)  # dashed: many short pieces
        lengths = np.linalg.norm(ankle[:, 1] - ankle[:, 0], axis=1)
        assert lengths.max() <= 0.0201
        assert "limiting" in app.playback_panel.status.content
    finally:
        app.stop()


def test_analytic_cone_mesh_cuts_to_the_numeric_section():
    from server.cones_view import ConesView, cone_mesh

    s = bundled_scenarios()["single_support"]
    frame = s.frame.replace(e_z=-0.2, tau_c=np.array([0.0, 10.0, 0.0]))
    c = frame.contacts[0]
    for kind in ("cop", "friction"):
        v, faces = cone_mesh(cone_of(frame, c, kind).truncated(-0.3))
        apex, base = v[0].astype(float), v[1:].astype(float)
        t = (frame.e_z - apex[2]) / (base[:, 2] - apex[2])
        section = poly.convex_hull(apex[:2] + t[:, None] * (base[:, :2] - apex[:2]))
        numeric = compute_sets(frame, constraints=(kind,)).polygons[kind]
        assert abs(poly.area(section)) == pytest.approx(abs(poly.area(numeric)), rel=1e-4)
        assert len(faces) == 2 * len(base) - 2
    view = ConesView(_FakeScene())  # type: ignore[arg-type]
    view.set_visible("friction", True)
    view.draw("k", frame, compute_sets(frame))
    assert view.status["friction"] == "analytic"
    two = bundled_scenarios()["double_support"].frame
    view.set_visible("torsion_upper", True)
    view.draw("k2", two, compute_sets(two))
    assert view.status["friction"] == "volume" and view.status["torsion_upper"] == "unbounded"


class _FakeScene:
    def add_mesh_simple(self, *a, **k):  # noqa: ANN002, ANN003
        return type("H", (), {"visible": True})()


def test_every_lesson_caption_holds():
    from server.teaching import LESSONS, lesson_scenarios
    from server.whatif import apply_overrides, summarize

    bundled = bundled_scenarios()
    scenes = lesson_scenarios(bundled)
    assert len(scenes) == len(LESSONS)
    for i, lesson in enumerate(LESSONS):
        sc = scenes[lesson.scene_name(i)]
        frame = apply_overrides(sc.frame, lesson.overrides)
        summary = summarize(frame, compute_sets(frame, constraints=sc.constraints))
        if lesson.recovering is not None:
            assert summary.recovering_empty is (not lesson.recovering), lesson.title
    step = scenes[LESSONS[5].scene_name(5)].frame
    assert step.contacts[1].position[0] == pytest.approx(0.25)


def test_png_encoder_round_trips():
    Image = pytest.importorskip("PIL.Image")
    from server.export import png_bytes

    rng = np.random.default_rng(0)
    for c in (3, 4):
        img = rng.integers(0, 255, (7, 5, c), dtype=np.uint8)
        back = np.asarray(Image.open(io.BytesIO(png_bytes(img))))
        assert back.shape == img.shape and np.array_equal(back, img)
    with pytest.raises(ValueError):
        png_bytes(np.zeros((4, 4)))


def test_dashed_pattern_is_continuous_along_a_loop():
    from server.shapes import dashed, loop_segments

    square = np.array([[0.0, 0.0], [0.1, 0.0], [0.1, 0.1], [0.0, 0.1]])
    d = dashed(loop_segments(square, 0.0), dash=0.02, gap=0.01)
    total = np.linalg.norm(d[:, 1] - d[:, 0], axis=1).sum()
    assert total == pytest.approx(0.4 * 2 / 3, abs=0.011)


def test_live_child_priority_follows_the_setting():
    """The child's niceness moves by ECMP_VIZ_LIVE_NICE (here +3: allowed for anyone)."""
    import os
    import subprocess
    import sys

    code = "import os; from server.live_process import _raise_priority as r; print(os.nice(0), r())"
    env = {**os.environ, "ECMP_VIZ_LIVE_NICE": "3"}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    ).stdout.split()
    assert int(out[1]) == int(out[0]) + 3
