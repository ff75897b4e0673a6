"""Video and screenshot export rendered by a real headless browser (Chromium via Playwright).

A 0.5 s range of the bundled balance-push demo at 10 fps is exported; the MP4
is decoded with PyAV and checked: 5 frames, even size, the 3D view changes
over time, the legend's swatches have the viewer's colours. Frames land in
pytest's tmp dir; set ECMP_VIZ_SHOTS=DIR to keep them (PNG).
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from helpers import browser_context, decode_video, open_page, require_browser, running_app, until

PIL_Image, _ = require_browser()  # under CI: fails when missing (tests/helpers.py)

from ecmp_viz import colors  # noqa: E402
from server.compose import panel_width  # noqa: E402
from server.video import VIDEO_HEIGHT, export_lessons, export_video  # noqa: E402

DEMO = "balance-push.mcap"


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """(app, page, tab session) with the demo log playing in the tab."""
    with running_app(None, out_dir=tmp_path_factory.mktemp("out")) as app:
        if DEMO not in app.log_names:
            pytest.skip("no demo log in assets/demo")
        with browser_context({"width": 1000, "height": 620}, accept_downloads=True) as ctx:
            page = open_page(ctx, app.url, timeout_ms=60_000)
            until(lambda: app.sessions, what="the tab's session")
            tab = app.session_of(max(app.sessions))
            tab.open_log(DEMO)
            assert tab.wait_idle(timeout=60)
            page.wait_for_timeout(1000)
            yield app, page, tab


def test_export_half_a_second_at_10_fps(served, shots):
    app, _page, tab = served
    clock = tab.session.clock
    before = clock.index
    t0 = time.perf_counter()
    # 1.0-1.5 s of balance-push: the hip phase ends, the robot and the sets move
    r = export_video(tab, 1.0, 1.5, 10.0, out_path=app.out_dir / "videos" / "range.mp4", height=360)
    wall = time.perf_counter() - t0
    print(
        f"video export: {r.frames} frames {r.width}x{r.height} in {wall:.1f} s, "
        f"{r.seconds_per_frame:.2f} s per frame"
    )
    assert r.path == app.out_dir / "videos" / "range.mp4" and r.path.exists()
    assert not list(r.path.parent.glob("*.part.mp4"))
    assert clock.index == before
    frames, codec, fmt = decode_video(r.path)
    assert (codec, fmt) == ("h264", "yuv420p")
    assert len(frames) == 5 == r.frames
    h, w = frames[0].shape[:2]
    assert (h, w) == (r.height, r.width) and h % 2 == 0 and w % 2 == 0 and h == 360
    for k in (0, 4):
        PIL_Image.fromarray(frames[k]).save(shots / f"video_frame{k}.png")
    view = [f[:, : r.view_width].astype(np.int16) for f in frames]
    panel = [f[:, r.view_width :].astype(np.int16) for f in frames]
    assert view[0].std() > 10.0, "the 3D view looks blank"
    # the 3D view changes over the push (robot, sets), not only the cursor
    assert np.abs(view[4] - view[0]).mean() > 0.3
    assert all(np.abs(view[k + 1] - view[k]).max() > 40 for k in range(4))
    # the legend: the friction and CoP swatches in the viewer's colours (yuv420p: ±40)
    for label, key in (("translational friction", "friction"), ("CoP", "cop")):
        x0, y0, x1, y1 = r.swatches[label]
        px = frames[2][(y0 + y1) // 2, (x0 + x1) // 2].astype(int)
        assert np.abs(px - np.array(colors.SET_COLORS[key])).max() <= 40, (label, px)
    # the plots' cursor moves: the panel differs between the frames
    assert np.abs(panel[4] - panel[0]).max() > 100


def test_gui_button_exports_and_shows_the_path(served):
    app, page, tab = served
    vc = tab.video
    assert vc is not None
    vc.start.value = 2.0
    vc.end.value = 2.1  # 2 frames at 10 fps (the end is included)
    page.get_by_text("Export video", exact=True).first.click()
    with page.expect_download(timeout=300_000) as dl:
        page.get_by_role("button", name="export video (MP4)").click()
        until(lambda: vc.runner.result is not None or vc.runner.error, 300, "the export")
    assert not vc.runner.error, vc.runner.error
    r = vc.runner.result
    assert r is not None and r.frames == 2 and r.path.parent == app.out_dir / "videos"
    assert dl.value.suggested_filename == r.path.name
    assert r.path.name in vc.status.content.replace("\\", "")
    page.get_by_text("Saved", exact=False).first.wait_for(timeout=10_000)
    assert len(decode_video(r.path)[0]) == 2


def test_cancel_button_in_the_page_stops_the_export(served):
    app, page, tab = served
    vc = tab.video
    assert vc is not None
    vc.start.value = 0.0
    vc.end.value = 3.0  # 31 frames: the cancel comes long before the end
    if not page.get_by_role("button", name="export video (MP4)").is_visible():
        page.get_by_text("Export video", exact=True).first.click()
    before = set((app.out_dir / "videos").glob("*")) if (app.out_dir / "videos").exists() else set()
    page.get_by_role("button", name="export video (MP4)").click()
    cancel = page.get_by_role("button", name="cancel export")
    cancel.wait_for(state="visible", timeout=60_000)
    until(lambda: "Exporting … 1/" in vc.status.content, 120, "the first frame")
    cancel.click()
    until(lambda: not vc.runner.busy, 120, "the export to stop")
    assert vc.runner.cancelled and vc.runner.result is None
    assert "cancelled after" in vc.status.content and "removed" in vc.status.content
    after = set((app.out_dir / "videos").glob("*")) if (app.out_dir / "videos").exists() else set()
    assert after == before  # no new file, no .part.mp4 left
    page.get_by_text("the partial file was removed", exact=False).first.wait_for(timeout=10_000)
    cancel.wait_for(state="hidden", timeout=10_000)


def test_screenshot_has_the_legend_and_plots(served, shots):
    app, _page, tab = served
    path = app.screenshot(tab.server)
    img = np.asarray(PIL_Image.open(path).convert("RGB"), dtype=np.int16)
    PIL_Image.fromarray(img.astype(np.uint8)).save(shots / "screenshot_with_legend.png")
    assert img.shape[0] % 2 == 0 and img.shape[0] <= VIDEO_HEIGHT * 2
    # the panel is to the right of the view: the legend's swatches in its top part (PNG: exact)
    pw = panel_width(img.shape[0])
    assert img.shape[1] > pw + 100
    legend = img[: img.shape[0] // 3, -pw:]
    for key in ("friction", "cop", "torsion_upper"):
        hits = np.all(legend == np.array(colors.SET_COLORS[key]), axis=-1).sum()
        assert hits >= 100, (key, hits)
    # the plots below it: the e_z line in the eCMP colour
    plots = img[img.shape[0] // 3 :, -pw:]
    assert np.all(np.abs(plots - np.array(colors.ECMP)) <= 30, axis=-1).sum() >= 50


def test_lessons_video(served, shots):
    app, _page, tab = served
    name = tab.session.name
    r = export_lessons(
        tab,
        seconds_per_lesson=0.5,
        fps=4.0,
        lessons=[0, 1],
        height=300,
        out_path=app.out_dir / "videos" / "lessons.mp4",
    )
    frames, codec, _ = decode_video(r.path)
    assert len(frames) == 4 == r.frames and codec == "h264"
    PIL_Image.fromarray(frames[2]).save(shots / "video_lesson2.png")
    v = [f[:, : r.view_width].astype(np.int16) for f in frames]
    assert np.abs(v[1] - v[0]).mean() < 2.0  # one lesson held
    assert np.abs(v[2] - v[1]).mean() > 1.0  # the next lesson's scene
    assert tab.session is not None and tab.session.name == name  # the playback is back
