"""The video export without a browser: the compositor, the encoder and the frame loop.

The frame loop runs against a fake tab whose "browser" paints each frame in
a colour derived from the frame index, so the decoded MP4 shows whether every
frame was drawn before it was grabbed, in order, and once.
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest
import viser
from helpers import decode_video, free_port

from ecmp_viz import colors
from server.compose import LegendRow, Overlay, PlotSpec, compose, flatten
from server.playback import sweep_frames
from server.playback_gui import PlaybackSession
from server.records import Rendered, bundled_scenarios
from server.video import (
    NoBrowserError,
    VideoExportError,
    _Mp4,
    export_video,
    frame_times,
    legend_rows,
)


def _series(n: int = 50) -> dict[str, np.ndarray]:
    t = np.linspace(0.0, 2.0, n)
    return {"t": t, "a": np.sin(t), "b": np.cos(t)}


def test_legend_swatches_have_the_viewer_colours():
    rows = legend_rows()
    ov = Overlay(320, 400, rows)
    img = ov.render(None, "x")
    by_label = {r.label: r for r in rows}
    checked = 0
    for label, (x0, y0, x1, y1) in ov.swatch_boxes.items():
        row = by_label[label]
        if row.style != "line":
            continue
        px = img[(y0 + y1) // 2, (x0 + x1) // 2]
        assert tuple(int(v) for v in px) == row.colors[0], label
        checked += 1
    assert checked >= 5
    # the paper's set colours, from the one colour module
    assert by_label["translational friction"].colors == (colors.SET_COLORS["friction"],)
    assert by_label["CoP"].colors == (colors.SET_COLORS["cop"],)


def test_hidden_layers_have_no_row():
    rows = legend_rows({"cop": True, "friction": False, "points": True})
    assert [r.label for r in rows][:1] == ["CoP"]
    assert all("friction" not in r.label for r in rows)
    assert len(rows) == 2


def test_cursor_is_a_vertical_line_at_the_frame_time():
    specs = [
        PlotSpec("sin", (("a", "a", (200, 0, 0)),)),
        PlotSpec("cos", (("b", "b", (0, 0, 200)),)),
    ]
    ov = Overlay(400, 500, legend_rows({"cop": True}), _series(), specs)
    for t in (0.25, 1.5):
        img = ov.render(t, "h")
        for k, ax in enumerate(ov.axes):
            bb = ax.get_window_extent()  # display pixels, origin bottom-left
            lo, hi = ax.get_xlim()
            x_expected = bb.x0 + (t - lo) / (hi - lo) * bb.width
            # rows in the middle of the axes, away from the data lines
            rows = np.arange(int(500 - bb.y1) + 3, int(500 - bb.y0) - 3)
            inside = np.arange(int(bb.x0) + 3, int(bb.x1) - 3)  # not the spines
            dark = (img[rows][:, inside].astype(int).sum(axis=-1) < 400).mean(axis=0)
            cols = inside[dark > 0.9]
            assert 1 <= len(cols) <= 3, (t, k, cols)
            # pixel column c covers [c, c + 1)
            assert abs(cols.mean() + 0.5 - x_expected) < 1.0, (t, k, cols, x_expected)
    # outside the plotted range: no cursor, the panel equals the background render
    assert np.array_equal(ov.render(5.0, "h"), ov.render(None, "h"))


def test_header_text_from_a_log_is_not_mathtext():
    ov = Overlay(300, 300, [LegendRow("$\\frac{", ((1, 2, 3),))])  # bad mathtext would raise
    a = ov.render(None, "log $\\frac{$ <b>&\nt = 1 s")
    b = ov.render(None, "")
    assert not np.array_equal(a, b)  # the header was drawn


def test_compose_is_even_and_flattens_alpha():
    view = np.zeros((101, 151, 4), np.uint8)
    view[..., 0] = 200
    view[:, :50, 3] = 255
    view[:, 50:100, 3] = 0
    view[:, 100:, 3] = 128
    out = compose(view, np.zeros((101, 60, 3), np.uint8))
    assert out.shape == (100, 210, 3)
    assert tuple(out[0, 10]) == (200, 0, 0)
    assert tuple(out[0, 60]) == (255, 255, 255)
    a = 128 / 255
    assert tuple(out[0, 120]) == tuple(
        int(round(v)) for v in (200 * a + 255 * (1 - a), 255 * (1 - a), 255 * (1 - a))
    )
    with pytest.raises(ValueError):
        compose(view, np.zeros((50, 60, 3), np.uint8))
    with pytest.raises(ValueError):
        flatten(np.zeros((4, 4)))


def test_frame_times():
    t = frame_times(1.0, 1.5, 10.0)
    assert np.allclose(t, [1.0, 1.1, 1.2, 1.3, 1.4])
    assert len(frame_times(0.0, 2.0, 24.0)) == 48
    for bad in ((1.0, 1.0, 10.0), (0.0, 1.0, 0.0), (0.0, 1.0, 500.0), (0.0, float("nan"), 10.0)):
        with pytest.raises(ValueError):
            frame_times(*bad)
    with pytest.raises(ValueError, match="more than"):
        frame_times(0.0, 1000.0, 30.0)


def test_mp4_roundtrip_and_abort(tmp_path):
    mp4 = _Mp4(tmp_path / "a.mp4", 10.0, 64, 48)
    for k in range(4):
        mp4.write(np.full((48, 64, 3), 60 * k, np.uint8))
    mp4.write(np.full((48, 64, 3), 250, np.uint8), repeat=3)
    assert not (tmp_path / "a.mp4").exists()  # only the .part file until closed
    mp4.close()
    frames, codec, fmt = decode_video(tmp_path / "a.mp4")
    assert (codec, fmt) == ("h264", "yuv420p")
    assert len(frames) == 7 and frames[0].shape == (48, 64, 3)
    means = [f.mean() for f in frames]
    assert np.allclose(means, [0, 60, 120, 180, 250, 250, 250], atol=4)
    bad = _Mp4(tmp_path / "b.mp4", 10.0, 64, 48)
    bad.write(np.zeros((48, 64, 3), np.uint8))
    bad.abort()
    assert list(tmp_path.iterdir()) == [tmp_path / "a.mp4"]


# --------------------------------------------------------- the frame loop, faked
class _Client(viser.ClientHandle):
    """A browser that paints the frame the fake tab shows (index -> grey level)."""

    def __init__(self, tab: _Tab, fail_at: int | None = None) -> None:  # noqa: D107
        self.client_id = 7
        self.tab = tab
        self.camera = type("Cam", (), {"image_width": 400, "image_height": 300, "aspect": 4 / 3})()
        self.fail_at = fail_at
        self.renders = 0

    def get_render(self, height, width, **kw):  # type: ignore[override]
        self.renders += 1
        if self.fail_at is not None and self.renders > self.fail_at:
            raise TimeoutError("render timed out")
        i = self.tab.current.index
        return np.full((height, width, 3), 10 * (i % 25), np.uint8)


class _Tab:
    """The part of a TabSession the export uses."""

    def __init__(self, tmp_path: Path, n_frames: int = 41) -> None:
        sc = bundled_scenarios()["double_support"]
        self._session = PlaybackSession.create(
            "sweep", sweep_frames(sc, np.linspace(0.3, -0.5, n_frames))
        )
        self.closed = False
        self.error: str | None = None
        self.version = 0
        self.current: Rendered | None = None
        self.panel = type("P", (), {"layers": {"cop": _Cb(True), "friction": _Cb(True)}})()
        self.client_id = 7
        self.app = type("A", (), {"out_dir": tmp_path})()
        self.server: viser.ClientHandle = _Client(self)
        self.app.server = type("S", (), {"get_clients": lambda _: {7: None}})()  # type: ignore[attr-defined]

    @property
    def session(self) -> PlaybackSession:
        return self._session

    def request_redraw(self) -> int:
        self.version += 1
        self.current = Rendered(
            name="sweep",
            frame=None,
            sets=None,
            summary=None,
            overrides=None,  # type: ignore[arg-type]
            version=self.version,
            compute_s=0.0,
            draw_s=0.0,
            index=self._session.clock.index,
        )
        return self.version

    def wait_idle(self, ticket=None, timeout=10.0) -> bool:
        return True


class _Cb:
    def __init__(self, v: bool) -> None:
        self.value = v


def test_export_video_frames_in_order_and_clock_restored(tmp_path):
    tab = _Tab(tmp_path)
    clock = tab.session.clock  # 41 frames over 4 s: one per 0.1 s
    clock.seek_index(3)
    clock.playing = True
    seen: list[tuple[int, int]] = []
    r = export_video(
        tab,
        1.0,
        1.5,
        10.0,
        out_path=tmp_path / "v.mp4",
        height=300,  # type: ignore[arg-type]
        progress=lambda k, n: seen.append((k, n)),
    )
    assert seen == [(k, 5) for k in range(1, 6)]
    assert (clock.index, clock.playing) == (3, True)
    frames, codec, fmt = decode_video(r.path)
    assert (codec, fmt, len(frames)) == ("h264", "yuv420p", 5)
    assert frames[0].shape == (r.height, r.width, 3) == (300, 700, 3)
    assert r.width % 2 == 0 and r.height % 2 == 0 and r.view_width == 400
    # frame k shows playback frame 10 + k (t = 1.0 + 0.1 k): grey 10 * index
    greys = [float(np.median(f[:, : r.view_width])) for f in frames]
    assert np.allclose(greys, [10 * (10 + k) for k in range(5)], atol=3), greys
    # the legend swatch of the CoP set, in the decoded video (yuv420p: a tolerance)
    x0, y0, x1, y1 = r.swatches["CoP"]
    px = frames[0][(y0 + y1) // 2, (x0 + x1) // 2].astype(int)
    assert np.abs(px - np.array(colors.SET_COLORS["cop"])).max() < 40, px


def test_a_failing_frame_leaves_no_file(tmp_path):
    tab = _Tab(tmp_path)
    tab.server = _Client(tab, fail_at=2)
    with pytest.raises(VideoExportError, match="did not render"):
        export_video(tab, 0.0, 0.5, 10.0, out_path=tmp_path / "v.mp4", height=300)  # type: ignore[arg-type]
    assert list(tmp_path.iterdir()) == []


def test_cancel_leaves_no_file(tmp_path):
    tab = _Tab(tmp_path)
    stop = threading.Event()
    with pytest.raises(VideoExportError, match="cancelled"):
        export_video(
            tab,
            0.0,
            1.0,
            10.0,
            out_path=tmp_path / "v.mp4",
            height=300,  # type: ignore[arg-type]
            progress=lambda k, n: k == 2 and stop.set(),
            cancel=stop,
        )
    assert list(tmp_path.iterdir()) == []


def test_headless_app_raises_no_browser(tmp_path):
    from server.app import start

    app = start(port=free_port(), robot=False, log_dir=None, out_dir=tmp_path)
    try:
        app.play_sweep()
        with pytest.raises(NoBrowserError, match="no browser"):
            export_video(app.default, 0.0, 0.5, 10.0)
    finally:
        app.stop()
    assert not (tmp_path / "videos").exists()


class _Md:
    content = ""


class _Button:
    disabled = False
    visible = False

    def __init__(self) -> None:
        self.clicked = None

    def on_click(self, fn):
        self.clicked = fn
        return fn


def test_gui_runner_says_no_browser_and_fails_cleanly():
    from server.video_gui import _Runner

    md, b, cancel = _Md(), _Button(), _Button()
    r = _Runner(md, b, cancel)  # type: ignore[arg-type]

    def job(progress, stop):
        progress(1, 3)
        raise NoBrowserError("no browser connected: <b>x</b>")

    assert r.start(None, job)  # type: ignore[arg-type]
    r.thread.join(5)
    assert "No browser" in md.content and "<b>" not in md.content and "&lt;b&gt;" in md.content
    assert r.result is None and not b.disabled and not cancel.visible

    def bad(progress, stop):
        raise VideoExportError("frame 3 failed")

    assert r.start(None, bad)  # type: ignore[arg-type]
    r.thread.join(5)
    assert "Export failed" in md.content and "no file written" in md.content
    assert not r.cancel()  # nothing runs: nothing to cancel


def test_gui_cancel_button_stops_the_export_and_removes_the_partial_file(tmp_path):
    """The real export loop (faked browser), stopped by the cancel button's callback."""
    from server.video_gui import _Runner

    tab = _Tab(tmp_path)
    md, b, cancel = _Md(), _Button(), _Button()
    r = _Runner(md, b, cancel)  # type: ignore[arg-type]
    seen = []

    def progress(k, n):
        seen.append(k)
        if k == 3:
            assert cancel.visible  # shown while the export runs
            cancel.clicked(None)  # the browser's click on "cancel export"

    def job(p, stop):
        def both(k, n):
            p(k, n)
            progress(k, n)

        return export_video(
            tab, 0.0, 3.0, 10.0, out_path=tmp_path / "v.mp4", height=300, progress=both, cancel=stop
        )  # type: ignore[arg-type]

    assert r.start(tab, job)  # type: ignore[arg-type]
    r.thread.join(30)
    assert r.cancelled and r.result is None
    assert seen == [1, 2, 3]  # stopped at the next frame, of 30
    assert "cancelled after 3 of 30 frames" in md.content and "removed" in md.content
    assert list(tmp_path.iterdir()) == []  # neither v.mp4 nor v.part.mp4
    assert not b.disabled and not cancel.visible
    assert tab.session.clock.index == 0  # the tab's clock is put back


def test_range_export_plots_only_the_range(tmp_path, monkeypatch):
    import server.video as video

    built = []
    real = video.playback_overlay

    def spy(*a, **kw):
        ov = real(*a, **kw)
        built.append((kw.get("frames"), ov))
        return ov

    monkeypatch.setattr(video, "playback_overlay", spy)
    tab = _Tab(tmp_path)  # 41 frames, one per 0.1 s
    export_video(tab, 1.0, 1.5, 10.0, out_path=tmp_path / "v.mp4", height=300)  # type: ignore[arg-type]
    ((frames, ov),) = built
    t = np.asarray(tab.session.clock.times)
    assert frames == (10, 14)  # the frames the video shows (t = 1.0 ... 1.4 s)
    for ax in ov.axes:
        assert ax.get_xlim() == pytest.approx((t[10], t[14]))
        for line in ax.lines:
            x = np.asarray(line.get_xdata(), float)
            if x.size > 1:  # a data line (the cursor is one x twice)
                assert x.min() >= t[10] - 1e-9 and x.max() <= t[14] + 1e-9
    # the e_z plot's y-range is that of the range's e_z values, not of the whole sweep
    ez = np.array([f.scenario.frame.e_z for f in tab.session.frames])
    ax = next(a for a in ov.axes if a.get_title(loc="left").startswith("e_z"))
    lo, hi = ax.get_ylim()
    assert lo > ez.min() and hi < ez.max()
    assert lo <= ez[10:15].min() and hi >= ez[10:15].max()


def test_a_short_panel_with_every_row_still_fits():
    s = _series()
    specs = [PlotSpec("sin", (("a", "a", (200, 0, 0)),))] * 3
    ov = Overlay(300, 420, legend_rows(), s, specs)  # 15 rows in 420 px: rows shrink
    assert ov.render(1.0, "h").shape == (420, 300, 3)
    boxes = sorted(ov.swatch_boxes.values(), key=lambda b: b[1])
    assert len(ov.axes) == 3
    top_of_plots = 420 - ov.axes[0].get_window_extent().y1  # image rows from the top
    assert boxes[-1][3] < top_of_plots  # the legend above the plots, not over them
    tiny = Overlay(300, 60, legend_rows(), s, specs)  # no room for plots at all
    assert tiny.axes == [] and tiny.render(1.0, "h").shape == (60, 300, 3)


def test_a_click_that_moves_the_clock_mid_export_is_undone(tmp_path):
    tab = _Tab(tmp_path)
    real = tab.request_redraw
    moved = []

    def redraw_then_click() -> int:
        v = real()
        if len(moved) < 2 and tab.session.clock.index == 12:
            moved.append(1)
            tab.session.clock.seek_index(30)  # the user steps away meanwhile
            return real()
        return v

    tab.request_redraw = redraw_then_click  # type: ignore[method-assign]
    r = export_video(tab, 1.0, 1.5, 10.0, out_path=tmp_path / "v.mp4", height=300)  # type: ignore[arg-type]
    frames, _, _ = decode_video(r.path)
    greys = [float(np.median(f[:, : r.view_width])) for f in frames]
    assert moved and np.allclose(greys, [10 * (10 + k) for k in range(5)], atol=3), greys
