"""The legend, keyboard, click-to-seek, zoom, hover and camera presets in headless Chromium.

The real page (viser's client plus our script, server/client_js/client.js)
is driven with the keyboard and the mouse; the server's state decides
(frame index, playing, window), the DOM and the pixels confirm. Screenshots
go to ECMP_VIZ_SHOTS (default: pytest's tmp dir).
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import (
    browser_context,
    canvas_shot,
    hide_notifications,
    near,
    open_page,
    pixels,
    require_browser,
    running_app,
    until,
)

_, sync_api = require_browser()  # under CI: fails when missing (tests/helpers.py)

from ecmp_viz import colors  # noqa: E402
from server.app import DEMO_DIR  # noqa: E402
from server.legend import MAIN_LAYERS, layer_labels  # noqa: E402
from server.playback_gui import PLOT_AXES  # noqa: E402

VIEWPORT = {"width": 1200, "height": 760}
LOG = "balance-push.mcap"


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    if not (DEMO_DIR / LOG).exists():
        pytest.skip(f"no {LOG} in assets/demo")
    with running_app(30, out_dir=tmp_path_factory.mktemp("out")) as a:
        yield a


@pytest.fixture(scope="module")
def page(app):
    with browser_context(VIEWPORT) as ctx:
        pg = open_page(ctx, app.url, timeout_ms=60_000)
        hide_notifications(pg)
        until(lambda: pg.evaluate("!!window.__ecmpSession"), what="the tab's session")
        pg.wait_for_timeout(1000)
        yield pg


def _rgb(css: str) -> tuple[int, int, int]:
    vals = css[css.index("(") + 1 : css.index(")")].split(",")
    return int(vals[0]), int(vals[1]), int(vals[2])


def test_legend_rows_are_visible_without_opening_a_folder(page, app, shots):
    page.get_by_text("Legend", exact=True).first.wait_for(timeout=20_000)
    labels = layer_labels()
    for k in MAIN_LAYERS:
        sw = page.locator(f'.ecmp-swatch[data-layer="{labels[k]}"]')
        sw.first.wait_for(state="visible", timeout=20_000)
        box = sw.first.bounding_box()
        assert box is not None and box["width"] > 5
    # a set's swatch has the set's colour; the checkbox sits on the same row
    cop = page.locator('.ecmp-swatch[data-layer="CoP"] span').first
    assert (
        _rgb(cop.evaluate("e => getComputedStyle(e).backgroundColor")) == colors.SET_COLORS["cop"]
    )
    row_y = page.locator('.ecmp-swatch[data-layer="CoP"]').first.bounding_box()["y"]
    cb = page.get_by_label("CoP", exact=True)
    cb_box = cb.bounding_box()
    assert cb_box is not None and abs(cb_box["y"] - row_y) < 20
    assert cb.is_checked()
    cb.click()
    until(lambda: not app.view.visible["cop"], what="the CoP layer hidden")
    cb.click()
    until(lambda: app.view.visible["cop"], what="the CoP layer shown")
    page.screenshot(path=str(shots / "legend_explorer.png"))


def _load_log(page, app):
    """The demo log's playback (loaded once; later calls reuse it)."""
    if app.session is None or app.session.name != LOG:
        app.open_log(LOG)
        assert app.wait_idle(timeout=30)
    until(lambda: page.locator("[data-ecmp-bar]").count() > 0, 60, "the phase bar")
    page.wait_for_timeout(500)
    return app.session


def _box(page, selector: str) -> dict[str, float]:
    """The on-screen box of the first match, scrolled into view (retried: the server
    replaces the phase bar's HTML while it moves)."""
    for _ in range(20):
        loc = page.locator(selector).first
        try:
            loc.scroll_into_view_if_needed(timeout=5000)
            b = loc.bounding_box(timeout=5000)
        except sync_api.Error:
            b = None
        if b is not None:
            return b
        page.wait_for_timeout(100)
    raise AssertionError(f"no box for {selector}")


def _focus_scene(page) -> None:
    """Put the keyboard focus on the page body (not on a GUI input)."""
    page.evaluate("document.activeElement && document.activeElement.blur()")


def test_keyboard_play_pause_and_stepping(page, app):
    s = _load_log(page, app)
    c = s.clock
    c.seek_index(0)
    _focus_scene(page)
    page.keyboard.press("ArrowRight")
    until(lambda: c.index == 1, what="→: frame 1")
    page.keyboard.press("Shift+ArrowRight")
    until(lambda: c.index == 11, what="Shift+→: frame 11")
    page.keyboard.press("ArrowLeft")
    until(lambda: c.index == 10, what="←: frame 10")
    page.keyboard.press("Shift+ArrowLeft")
    until(lambda: c.index == 0, what="Shift+←: frame 0")
    page.keyboard.press("End")
    until(lambda: c.index == len(c) - 1, what="End: last frame")
    page.keyboard.press("Home")
    until(lambda: c.index == 0, what="Home: first frame")
    page.keyboard.press("Space")
    until(lambda: c.playing, what="Space: playing")
    until(lambda: c.index > 3, what="the clock advances")
    page.keyboard.press("Space")
    until(lambda: not c.playing, what="Space: paused")
    i = c.index
    page.wait_for_timeout(400)
    assert c.index == i
    # the status line in the page follows the frame
    page.get_by_text(f"frame {i + 1}/{len(c)}", exact=False).first.wait_for(timeout=10_000)
    # typing into a number box does not step the playback
    box = page.locator("input[type=text]").first
    box.click()
    page.keyboard.press("ArrowRight")
    page.wait_for_timeout(400)
    assert c.index == i


def _frac_index(c, f: float, window) -> int:
    t = window.a + f * (window.b - window.a)
    return int(np.searchsorted(c.times, t, side="right")) - 1


def test_click_and_drag_on_a_plot_and_the_phase_bar_seek(page, app, shots):
    s = _load_log(page, app)
    c, panel = s.clock, app.playback_panel
    b = _box(page, ".uplot .u-over")
    page.mouse.click(b["x"] + 0.5 * b["width"], b["y"] + 0.5 * b["height"])
    until(lambda: abs(c.index - _frac_index(c, 0.5, panel.window)) <= 1, what="plot click")
    # the plots' "now" line is drawn there, as an element, not a series
    page.wait_for_timeout(500)
    left = page.locator(".uplot .u-over .ecmp-now").first.evaluate("e => e.style.left")
    frac = (c.t - panel.window.a) / (panel.window.b - panel.window.a)
    assert (
        f"{100 * frac:.1f}" in left
        or abs(float(left.split("(")[1].split("%")[0]) - 100 * frac) < 0.6
    )
    assert "now" not in page.locator(".uplot .u-legend").first.inner_text()
    bb = _box(page, "[data-ecmp-bar]")
    y = bb["y"] + bb["height"] / 2
    page.mouse.move(bb["x"] + 0.2 * bb["width"], y)
    page.mouse.down()
    page.mouse.move(bb["x"] + 0.8 * bb["width"], y, steps=10)
    page.mouse.up()
    until(lambda: abs(c.index - _frac_index(c, 0.8, panel.window)) <= 1, what="bar drag")
    assert not c.playing
    page.screenshot(path=str(shots / "playback_seek.png"))


def test_no_plot_tick_label_is_cut_at_the_plot_edges(page, app, shots):
    """Every y tick label of the playback plots lies whole inside its canvas.

    uPlot draws the axes into the canvas: ink in the canvas's top three rows or two
    leftmost columns, left of the y axis, is a glyph cut by the edge (anti-aliasing
    lightens the very first row). With viser's default padding, 0 px at the top, the
    top label of |Δξ|, "0.1", lost its upper half and this test failed. Ink: darker
    than 160 on every channel (dark grey labels on the white panel).
    """
    _load_log(page, app)
    canvases = page.locator(".uplot canvas:visible")
    until(lambda: canvases.count() >= 3, 30, "three plots drawn")  # they follow the panel
    for k in range(canvases.count()):
        cv = canvases.nth(k)
        cv.scroll_into_view_if_needed(timeout=5000)
        img = pixels(cv.screenshot())
        ink = np.all(img < 160, axis=-1)
        labels = ink[:, : round(0.8 * PLOT_AXES[1].get("size", 50))]  # left of the y axis
        assert labels.any(), f"plot {k}: no y tick labels found"
        assert not labels[:3].any(), f"plot {k}: a y tick label is cut at the top edge"
        assert not labels[:, :2].any(), f"plot {k}: a y tick label is cut at the left edge"
    page.screenshot(path=str(shots / "playback_plots.png"))


def test_a_click_on_an_event_seeks_to_its_first_frame(page, app, shots):
    s = _load_log(page, app)
    c = s.clock
    assert s.events, "the demo log's analysis lists contact events"
    c.seek_index(len(c) - 1)
    ev = page.locator("[data-ecmp-seek-t]").first
    ev.scroll_into_view_if_needed(timeout=10_000)
    t_ev = float(ev.get_attribute("data-ecmp-seek-t"))
    assert min(abs(e.t_start_s - t_ev) for e in s.events) < 1e-5  # it is an event's start
    ev.click()
    want = int(np.argmin(np.abs(np.asarray(c.times) - t_ev)))
    until(lambda: c.index == want, what=f"the event's frame {want}")
    assert not c.playing
    # elsewhere on the row: the time under the pointer (the window as on the phase bar)
    row = _box(page, '[data-ecmp-bar="events"]')
    page.mouse.click(row["x"] + 0.9 * row["width"], row["y"] + row["height"] - 1)
    panel = app.playback_panel
    until(lambda: abs(c.index - _frac_index(c, 0.9, panel.window)) <= 1, what="row click")
    page.screenshot(path=str(shots / "playback_event_seek.png"))


def test_wheel_zooms_the_phase_bar_and_the_plots(page, app, shots):
    s = _load_log(page, app)
    panel = app.playback_panel
    bb = _box(page, "[data-ecmp-bar]")
    page.mouse.move(bb["x"] + 0.25 * bb["width"], bb["y"] + bb["height"] / 2)
    for _ in range(4):
        page.mouse.wheel(0, -120)
        page.wait_for_timeout(150)
    until(lambda: panel.window.zoomed, what="the window zoomed")
    w = panel.window
    assert w.b - w.a < 0.8 * (w.t1 - w.t0)
    assert all(h.scales["x"]["range"] == (w.a, w.b) for h in panel.plots)
    page.get_by_text("showing", exact=False).first.wait_for(timeout=10_000)
    # a click now seeks inside the zoomed window
    bb = _box(page, "[data-ecmp-bar]")
    page.mouse.click(bb["x"] + 0.5 * bb["width"], bb["y"] + bb["height"] / 2)
    until(lambda: w.a <= s.clock.t <= w.b, what="seek inside the window")
    page.screenshot(path=str(shots / "playback_zoomed.png"))
    page.mouse.dblclick(bb["x"] + 0.5 * bb["width"], bb["y"] + bb["height"] / 2)
    until(lambda: not panel.window.zoomed, what="double click: the whole log")
    app.close_playback()
    assert app.wait_idle()


def test_top_down_preset_and_hover_read_out(page, app, shots):
    app.select_scenario("double_support")
    assert app.wait_idle()
    page.get_by_role("button", name="top-down").click()
    cl = next(iter(app.server.get_clients().values()))
    until(lambda: cl.camera.position[2] > 2.5, what="the camera above the robot")
    page.wait_for_timeout(1500)
    canvas = page.locator("canvas[data-engine]").first
    cb = canvas.bounding_box()
    # the canvas centre looks at the support centre: inside the feasible set
    page.mouse.move(cb["x"] + cb["width"] / 2 + 3, cb["y"] + cb["height"] / 2 + 3)
    until(lambda: "feasible" in app.panel.legend.readout.content, what="the read-out")
    text = app.panel.legend.readout.content
    assert "feasible (all): inside" in text.replace("\\", "")
    page.get_by_text("under the pointer", exact=False).first.wait_for(timeout=10_000)
    img = canvas_shot(page, "canvas[data-engine]")
    # from above the black feasible outline and the blue CoP edges are in view
    assert near(img, colors.SET_COLORS["cop"], tol=44).sum() > 200
    page.screenshot(path=str(shots / "explorer_top_down.png"))
    page.get_by_role("button", name="default").click()
    until(lambda: cl.camera.position[2] < 2.0, what="back to the default view")
