"""Lazy opening of long logs (issue 17.2): the reader, the viewer's frames, the prefetch order.

``LogReader(path, lazy=True)`` indexes from the summary's message indexes and
decodes (and CRC-checks) a chunk only when one of its frames is read; it must give
the same frames as the eager reader, fall back to the eager reader where it cannot
trust the file (no summary: a cut file), and a damaged chunk found late must fail
only its own frames, with a warning. The reference is the eager reader, itself
held against the stock ``mcap`` reader by test_fuzz_mcap.py.
"""

from __future__ import annotations

import json
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from synthetic import synthetic_meta, synthetic_tick

from loaders.errors import LogFormatError
from loaders.reader import LogReader
from loaders.writer import LogWriter
from server.playback import NearestFirst, PlaybackFrame, SetsCache
from server.sources import LazyFrames, frames_from_log, open_log
from tests.test_fuzz_mcap import _chunks

DEMO = Path(__file__).resolve().parents[1] / "assets" / "demo"
N_TICKS, PER_CHUNK = 400, 40


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("lazy") / "log.mcap"
    with LogWriter(p, synthetic_meta(), max_ticks_per_chunk=PER_CHUNK) as w:
        for i in range(N_TICKS):
            w.write_tick(i * 1_000_000, **synthetic_tick(i))
    return p


def _state(f) -> str:  # noqa: ANN001
    return json.dumps([f.state.base_position_m.tolist(), f.state.joint_positions.tolist()])


@pytest.mark.parametrize("name", ["balance-push.mcap", "walk-push.mcap", "multi-contact.mcap"])
def test_lazy_reader_reads_the_same_frames_as_the_eager_one(name):
    with LogReader(DEMO / name) as eager, LogReader(DEMO / name, lazy=True) as lazy:
        assert lazy.lazy
        assert np.array_equal(eager.times_ns, lazy.times_ns)
        assert eager.meta == lazy.meta
        for i in [0, 1, len(eager) // 2, len(eager) - 1]:
            a, b = eager.frame(i), lazy.frame(i)
            assert a.scenario_dict(eager.meta) == b.scenario_dict(lazy.meta)
            assert _state(a) == _state(b)


def test_lazy_open_decodes_no_chunk_but_the_metadata_one(synthetic, monkeypatch):
    import loaders._index as mx

    decoded = []
    real = mx.read_chunk
    monkeypatch.setattr(mx, "read_chunk", lambda f, c, p: decoded.append(c.offset) or real(f, c, p))
    with LogReader(synthetic, lazy=True) as r:
        assert r.lazy and len(r) == N_TICKS
        assert len(decoded) == 1  # the chunk with /ecmp/meta
        r.frame(N_TICKS - 1)
        assert len(decoded) == 2
    decoded.clear()
    with LogReader(synthetic) as r:
        assert len(decoded) >= r.chunk_count  # eager: every chunk at open


def test_a_cut_file_opens_eagerly_and_keeps_its_complete_frames(synthetic, tmp_path):
    data = synthetic.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])  # no summary
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with LogReader(cut) as eager, LogReader(cut, lazy=True) as lazy:
            assert not lazy.lazy  # nothing to index lazily from: the eager reader's way
            assert np.array_equal(eager.times_ns, lazy.times_ns) and len(lazy) > 0


@pytest.mark.parametrize("k", [2, 6])
def test_a_damaged_chunk_found_late_fails_only_its_frames(synthetic, tmp_path, k):
    data = synthetic.read_bytes()
    spans = _chunks(data)
    s = spans[k]
    bad = bytearray(data)
    bad[s.end - 7] ^= 0x5A  # a byte of the chunk's compressed records: CRC or codec fails
    p = tmp_path / "damaged.mcap"
    p.write_bytes(bytes(bad))
    with LogReader(synthetic) as ref, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with LogReader(p, lazy=True) as r:
            assert r.lazy and len(r) == N_TICKS  # the summary is intact: damage not seen yet
            failed, read = [], 0
            for i, t in enumerate(r.times_ns):
                try:
                    f = r.frame(i)
                except LogFormatError:
                    failed.append(int(t))
                    continue
                assert _state(f) == _state(ref.frame(i))
                read += 1
        assert set(failed) == set(s.frames)  # exactly the damaged chunk's frames
        assert read == N_TICKS - len(s.frames)  # every frame before (and after) it
        damage = [str(w.message) for w in caught if "damaged chunk" in str(w.message)]
        assert len(damage) == 1, damage  # one warning per chunk, not per frame


def test_nearest_first_visits_every_index_once_around_a_moving_cursor():
    o = NearestFirst(11)
    o.focus(5)
    got = [o.next() for _ in range(3)]
    assert got == [5, 4, 6]
    o.focus(0)
    got += [o.next() for _ in range(2)]
    assert got[3:] == [0, 1]
    o.mark(2)
    rest = []
    while (i := o.next()) is not None:
        rest.append(i)
    assert sorted(got + rest + [2]) == list(range(11))
    assert rest[0] == 3  # nearest undone to the cursor at 0


def test_sets_prefetch_follows_the_cursor(double_support):
    """The prefetch computes the frames nearest the last one asked for first."""
    from ecmp_viz.scenario import Scenario

    sc = Scenario(frame=double_support, constraints=("cop", "friction", "torsion"))
    frames = [PlaybackFrame(t_s=0.01 * i, scenario=sc) for i in range(200)]
    order: list[int] = []
    lock = threading.Lock()

    def compute(s):  # noqa: ANN001, ANN202
        time.sleep(0.001)
        return "sets"

    cache = SetsCache(frames, compute=compute)
    real_get = cache.get

    def spy(i):  # noqa: ANN001, ANN202
        if threading.current_thread().name == "ecmp-prefetch":
            with lock:
                order.append(i)
        return real_get(i)

    cache.get = spy  # type: ignore[method-assign]
    cache.get(150)  # the viewer shows frame 150
    cache.prefetch()
    deadline = time.time() + 20
    while len(order) < 20 and time.time() < deadline:
        time.sleep(0.01)
    cache.stop()
    first = order[:20]
    assert all(abs(i - 150) <= 12 for i in first), first


def test_lazy_frames_equal_the_eager_playback_frames():
    p = DEMO / "walk-push.mcap"
    eager = frames_from_log(p)
    lazy = LazyFrames(p)
    try:
        assert len(lazy) == len(eager.frames)
        assert list(lazy.log_indices) == eager.log_indices
        lazy[120]
        lazy.start_derived()
        deadline = time.time() + 60
        while lazy.derived_done < len(lazy) and time.time() < deadline:
            time.sleep(0.05)
        assert lazy.derived_done == len(lazy)
        for i, ef in enumerate(eager.frames):
            lf = lazy[i]
            assert lf.t_s == ef.t_s and lf.phase == ef.phase
            assert np.array_equal(lf.scenario.frame.com, ef.scenario.frame.com)
            a, b = ef.info.get("capture_margin_ankle_m"), lazy.margin(i)
            assert (a is None and b is None) or abs(a - b) <= 1e-12, i
    finally:
        lazy.close()


# --------------------------------------------------------------- the viewer's lazy path
def _port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def long_log(tmp_path_factory) -> Path:
    """3 s at 1 kHz: 300 playback frames at 100 Hz (a long log once LAZY_MIN_FRAMES is low)."""
    p = tmp_path_factory.mktemp("long") / "long.mcap"
    ticks = [synthetic_tick(i) for i in range(200)]
    with LogWriter(p, synthetic_meta(rate_hz=1000.0), max_ticks_per_chunk=100) as w:
        for i in range(3000):
            w.write_tick(i * 1_000_000, **ticks[i % 200])
    return p


@pytest.fixture
def lazy_app(monkeypatch):
    import server.sources as src
    from server.app import start

    monkeypatch.setattr(src, "LAZY_MIN_FRAMES", 100)
    app = start(port=_port(), log_dir=None)
    yield app
    app.stop()


def test_opening_a_long_log_builds_only_the_frames_it_shows(lazy_app, long_log, monkeypatch):
    """``play_file`` of a long log keeps the frames lazy: the clock has every time, but
    only the first frame is built (the panel, the overview) until the workers start."""
    built: list[int] = []
    real = LazyFrames._build
    monkeypatch.setattr(LazyFrames, "_build", lambda self, i: built.append(i) or real(self, i))
    monkeypatch.setattr(LazyFrames, "start_derived", lambda self: None)
    monkeypatch.setattr(SetsCache, "prefetch", lambda self, order=None: None)
    session = lazy_app.play_file(long_log)
    assert isinstance(session.frames, LazyFrames)
    eager = frames_from_log(long_log)
    assert len(session.clock) == len(eager.frames) == 300
    assert np.allclose(session.clock.times, [f.t_s for f in eager.frames], atol=1e-12)
    assert set(built) <= {0, 299}, built  # frame 0 (panel, overview), the last (status line)
    assert lazy_app.wait_idle(lazy_app.request_redraw(), timeout=30)
    assert lazy_app.current.index == 0
    assert len(set(built)) <= 2


def test_a_long_log_seeks_and_fills_its_sets_nearest_the_cursor(lazy_app, long_log):
    """Through the app: any frame is drawn on a seek (the eager frames' data), and the
    sets and margins of every frame fill in in the background."""
    session = lazy_app.play_file(long_log)
    frames = session.frames
    assert isinstance(frames, LazyFrames)
    eager = frames_from_log(long_log)
    for i in (len(frames) - 1, 137, 0):
        session.clock.seek_index(i)
        assert lazy_app.wait_idle(lazy_app.request_redraw(), timeout=30)
        assert lazy_app.current is not None and lazy_app.current.index == i
        assert np.array_equal(frames[i].scenario.frame.com, eager.frames[i].scenario.frame.com)
    deadline = time.time() + 180
    while time.time() < deadline and (
        session.cache.computed < len(frames) or frames.derived_done < len(frames)
    ):
        time.sleep(0.1)
    assert session.cache.computed == len(frames) and frames.derived_done == len(frames)
    assert not session.cache.errors and not frames.errors
    for i in (0, 150, 299):
        a, b = eager.frames[i].info.get("capture_margin_ankle_m"), frames.margin(i)
        assert (a is None and b is None) or abs(a - b) <= 1e-12, i
        assert session.cache.status(i) == "ok"
    assert len(session.overview) == len(frames)  # 300 < OVERVIEW_FRAMES: every frame
    panel = lazy_app.playback_panel  # its plots follow the overview (at most every 2 s)
    panel._refreshed = 0.0
    assert lazy_app.wait_idle(lazy_app.request_redraw(), timeout=30)
    assert len(panel.plots[0].data[0]) == len(frames)


def test_one_bad_frame_does_not_stop_the_background_worker(long_log, monkeypatch):
    """A frame whose margin raises is marked (``errors``, its ``info``); the rest fill in."""
    import server.sources as src

    real = src.capture_margin_ankle
    bad_t = 0.5

    def flaky(sc):  # noqa: ANN001, ANN202
        if abs(float(sc.frame.com[0]) - bad_com) < 1e-15:
            raise RuntimeError("boom")
        return real(sc)

    lazy = LazyFrames(long_log)
    try:
        k = int(np.argmin(np.abs(lazy.times_s - bad_t)))
        bad_com = float(lazy[k].scenario.frame.com[0])
        same = [i for i in range(len(lazy)) if float(lazy[i].scenario.frame.com[0]) == bad_com]
        monkeypatch.setattr(src, "capture_margin_ankle", flaky)
        lazy.start_derived()
        deadline = time.time() + 60
        while lazy.derived_done < len(lazy) and time.time() < deadline:
            time.sleep(0.05)
        assert lazy.derived_done == len(lazy)
        assert sorted(lazy.errors) == same and k in same
        assert "boom" in lazy.errors[k] and "boom" in str(lazy[k].info.get("derived_error"))
        from server.playback_gui import _info_text

        assert "capture margin failed: RuntimeError: boom" in _info_text(lazy[k].info)
        good = next(i for i in range(len(lazy)) if i not in same)
        assert lazy.margin(good) is not None
    finally:
        lazy.close()


def test_a_long_log_whose_first_chunk_is_damaged_opens_at_its_first_good_frame(synthetic, tmp_path):
    """The lazy path finds the damage when frame 0 is shown: it plays the next playable
    frame there and lists the damaged ones (the eager path drops them at open)."""
    from server.sources import open_log

    data = synthetic.read_bytes()
    s = _chunks(data)[1]  # [0] holds the metadata; [1] the first ticks
    bad = bytearray(data)
    bad[s.end - 7] ^= 0x5A
    p = tmp_path / "first_damaged.mcap"
    p.write_bytes(bytes(bad))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        loaded = open_log(p, lazy_min=10)
        frames = loaded.frames
        assert isinstance(frames, LazyFrames)
        try:
            first = frames[0]
            with LogReader(synthetic) as ref:
                good = ref.frame(len(s.frames))  # the first tick after the damaged chunk
            assert np.array_equal(first.scenario.frame.com, np.asarray(good.centroidal.com_m))
            assert first.t_s == 0.0  # shown at frame 0's time
            lost = {j for j, li in enumerate(frames.log_indices) if li < len(s.frames)}
            assert lost and set(frames.unusable) == lost  # playback indices (100 Hz)
        finally:
            frames.close()


def test_a_long_log_keeps_its_scenario_tag_for_the_props():
    # the props (bar, board) of a simulated log follow tags.scenario: the lazy path
    # must carry it like the eager one
    p = DEMO / "multi-contact.mcap"
    eager = frames_from_log(p)
    loaded = open_log(p, lazy_min=10)
    try:
        assert isinstance(loaded.frames, LazyFrames)
        assert eager.scenario == loaded.scenario == "multi-contact"
    finally:
        loaded.frames.close()
