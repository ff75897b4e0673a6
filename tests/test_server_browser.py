"""The viewer in a real headless browser (Chromium via Playwright, sync API).

One app on a free 127.0.0.1 port and one browser for the whole module; the
tests drive the real page (the e_z slider is dragged with the mouse, the
scenario picked from the dropdown) and check both the pixels and the server's
state. Screenshots land in pytest's tmp dir; set ECMP_VIZ_SHOTS=DIR to keep them.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest
from helpers import (
    browser_context,
    canvas_shot,
    expand,
    near,
    open_page,
    pick,
    require_browser,
    running_app,
    settle,
    until,
)

PIL_Image, _ = require_browser()  # under CI: fails when missing (tests/helpers.py)

VIEWPORT = {"width": 1000, "height": 620}
FRICTION_RED = (220, 30, 30)


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    with running_app(30, host="127.0.0.1", out_dir=tmp_path_factory.mktemp("out")) as a:
        yield a


@pytest.fixture(scope="module")
def context():
    with browser_context(VIEWPORT, accept_downloads=True) as ctx:
        requests: list[str] = []
        ctx.on("request", lambda r: requests.append(r.url))
        ctx.requests = requests  # type: ignore[attr-defined]
        yield ctx


@pytest.fixture(scope="module")
def page(context, app) -> Iterator[object]:
    pg = open_page(context, app.url)
    settle(pg)
    yield pg
    pg.close()


def _select_scenario(page, app, name: str) -> None:
    """Pick a scenario in the page's dropdown (the real widget) and wait for the server."""
    pick(page, "scenario", name)
    until(lambda: app.current is not None and app.current.name == name, what=f"scenario {name}")
    assert app.wait_idle()


def _drag_slider(page, index: int, fraction: float) -> None:
    """Drag the index-th slider's thumb to a fraction of its track with the mouse."""
    root = page.locator(".mantine-Slider-root").nth(index)
    box = root.bounding_box()
    assert box is not None
    y = box["y"] + box["height"] / 2
    now = float(root.locator("[role=slider]").get_attribute("aria-valuenow"))
    lo = float(root.locator("[role=slider]").get_attribute("aria-valuemin"))
    hi = float(root.locator("[role=slider]").get_attribute("aria-valuemax"))
    x0 = box["x"] + box["width"] * (now - lo) / (hi - lo)
    page.mouse.move(x0, y)
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] * fraction, y, steps=12)
    page.mouse.up()


def test_page_renders_the_scene(page, app, shots):
    img = canvas_shot(page)
    PIL_Image.fromarray(img.astype(np.uint8)).save(shots / "explorer_default.png")
    assert img.std() > 10.0, "the WebGL canvas looks blank"
    # The paper's colours are on screen: friction red and the recovering purple fill.
    assert near(img, FRICTION_RED).sum() > 200
    assert app.current.name == "double_support"


def test_only_local_requests(page, context, app):
    port = str(app.server.get_port())
    bad = [
        u
        for u in context.requests
        if not (u.startswith(("blob:", "data:")) or f"127.0.0.1:{port}" in u)
    ]
    assert not bad, f"the page fetched from outside the server: {bad[:5]}"


def test_dragging_e_z_moves_the_friction_polygon(page, app, shots):
    _select_scenario(page, app, "single_support")
    page.wait_for_timeout(800)
    before_img = canvas_shot(page)
    before = app.view.state.segments["sets/friction"].copy()
    x_z = app.current.frame.com[2]
    mu_t = 0.4 / math.sqrt(2.0)
    assert np.ptp(before[..., 0]) == pytest.approx(2 * mu_t * x_z, abs=1e-5)

    _drag_slider(page, 0, fraction=(-0.30 + 0.5) / 0.8)  # e_z slider: -0.5 ... 0.3
    until(lambda: abs(app.current.frame.e_z + 0.30) < 0.015, what="e_z near -0.30")
    assert app.wait_idle()
    e_z = app.current.frame.e_z
    assert app.current.overrides.e_z == pytest.approx(e_z)
    after = app.view.state.segments["sets/friction"]
    # eq. (53): the single-support friction section is a square of edge 2 μ~ (x_z − e_z).
    assert np.ptp(after[..., 0]) == pytest.approx(2 * mu_t * (x_z - e_z), abs=1e-5)
    assert np.ptp(after[..., 1]) == pytest.approx(2 * mu_t * (x_z - e_z), abs=1e-5)
    assert np.allclose(after[..., 2], e_z, atol=3e-3)
    page.wait_for_timeout(800)
    after_img = canvas_shot(page)
    PIL_Image.fromarray(after_img.astype(np.uint8)).save(shots / "explorer_ez.png")
    assert np.abs(after_img - before_img).mean() > 0.5, "the picture did not change"
    # The slider in the page and the numbers panel show the new value (waited for: the
    # panel's text reaches the page after the scene, seen late once in a loaded suite).
    page.get_by_text(f"e_z = {e_z:+.3f} m").first.wait_for(timeout=15_000)

    page.get_by_role("button", name="reset to scenario").click()
    until(lambda: app.current.frame.e_z == 0.0 and not app.current.overrides.active, what="reset")


def test_play_advances_frames(page, app, shots):
    _select_scenario(page, app, "double_support")
    page.get_by_role("button", name="play an e_z sweep").click()
    until(lambda: app.session is not None, what="sweep loaded")
    session = app.session
    until(lambda: session.clock.index >= 3, timeout=20, what="playback advancing")
    until(lambda: (app.current.index or 0) >= 3, what="scene follows the clock")
    page.get_by_role("button", name="pause").click()
    until(lambda: not session.clock.playing, what="paused")
    assert app.wait_idle()
    i = session.clock.index
    page.get_by_role("button", name="1 ▶").click()
    until(lambda: app.current.index == (i + 1) % len(session.frames), what="stepped")
    # e_z of the shown frame follows the sweep; the panel shows its time.
    assert app.current.frame.e_z == pytest.approx(
        session.frames[app.current.index].scenario.frame.e_z
    )
    page.get_by_text(f"frame {app.current.index + 1}/{len(session.frames)}").first.wait_for(
        timeout=10_000
    )
    page.wait_for_timeout(500)
    PIL_Image.fromarray(canvas_shot(page).astype(np.uint8)).save(shots / "playback_sweep.png")
    page.get_by_role("button", name="close playback").click()
    until(lambda: app.session is None and app.current.name == "double_support", what="closed")
    assert app.current.index is None


def test_demo_log_plays_with_the_robot(page, app, shots):
    if "balance-push.mcap" not in app.log_names:
        pytest.skip("no demo log in assets/demo")
    pick(page, "log", "balance-push.mcap")
    until(lambda: app.session is not None and app.session.name == "balance-push.mcap", 30)
    session = app.session
    page.get_by_role("button", name="▶|").click()
    until(lambda: app.current.index == len(session.frames) - 1, what="last frame")
    assert app.robot is not None
    q_end = app.robot.q.copy()
    page.get_by_role("button", name="|◀").click()
    until(lambda: app.current.index == 0, what="first frame")
    assert not np.array_equal(app.robot.q, q_end)  # the robot is posed from the log
    page.wait_for_timeout(500)
    PIL_Image.fromarray(canvas_shot(page).astype(np.uint8)).save(shots / "playback_log.png")
    page.get_by_role("button", name="close playback").click()
    until(lambda: app.session is None, what="closed")


def _new_client(app, before: set[int]) -> int:
    """The id of a tab opened after ``before``: once viser lists it AND its app session exists.

    viser lists the client before the app's connect callback has built its session
    (seen on a loaded machine: ``session_of`` of a listed client raised KeyError).
    """
    ids: list[int] = []

    def check() -> bool:
        ids[:] = [c for c in sorted(set(app.server.get_clients()) - before) if c in app.sessions]
        return bool(ids)

    until(check, what="a new client with its session")
    return ids[0]


def _gone(app, cid: int) -> None:
    """Wait until the closed tab ``cid`` is neither viser's client nor has an app session.

    viser drops the client before the app's disconnect callback removes the session;
    until then the API's calls still go to the closing tab (the newest session).
    """
    until(lambda: cid not in app.server.get_clients(), what="the closed tab's client gone")
    until(lambda: cid not in app.sessions, what="the closed tab's session gone")


def test_two_tabs_are_independent(context, page, app, shots):
    """Tab B loads a log and pauses it; tab A's sweep plays on, its panels unchanged."""
    (a_id,) = set(app.server.get_clients())
    tab_a = app.session_of(a_id)
    _select_scenario(page, app, "double_support")
    page.get_by_role("button", name="play an e_z sweep").click()
    until(lambda: tab_a.session is not None and tab_a.session.clock.playing, what="A plays")
    before = set(app.server.get_clients())
    second = open_page(context, app.url)
    try:
        cid = _new_client(app, before)
        tab_b = app.session_of(cid)
        assert tab_b is not tab_a and app.default is tab_b
        settle(second)
        second.wait_for_function("() => true", timeout=180_000)  # the page's JS is free
        # B starts from the app's first state (the explorer), not from A's sweep.
        until(lambda: tab_b.current is not None, what="B drawn")
        assert tab_b.session is None
        pick(second, "scenario", "roller_board")
        until(lambda: tab_b.current.name == "roller_board", what="B shows roller_board")
        if "balance-push.mcap" in app.log_names:
            pick(second, "log", "balance-push.mcap")
            until(lambda: tab_b.session is not None, 30, what="B plays the log")
            second.get_by_role("button", name="play", exact=True).click()
            until(lambda: tab_b.session.clock.playing, what="B playing")
            second.get_by_role("button", name="pause", exact=True).click()
            until(lambda: not tab_b.session.clock.playing, what="B paused")
        # A is untouched: its sweep still plays, its dropdown and panel title are its own.
        assert tab_a.session is not None and tab_a.session.name == "double_support e_z sweep"
        assert tab_a.session.clock.playing
        i = tab_a.session.clock.index
        until(lambda: tab_a.session.clock.index != i, what="A's sweep advancing")
        page.get_by_text("Playback: double_support e_z sweep").first.wait_for(timeout=10_000)
        assert page.get_by_text("Playback: balance-push.mcap").count() == 0
        assert second.get_by_text("Playback: double_support e_z sweep").count() == 0
        second.screenshot(path=str(shots / "tab_b.png"))
        page.screenshot(path=str(shots / "tab_a.png"))
    finally:
        second.close()
    _gone(app, cid)
    assert app.default is tab_a
    page.get_by_role("button", name="close playback").click()
    until(lambda: tab_a.session is None, what="A closed its playback")


def test_client_disconnect_leaves_server_healthy(context, page, app):
    from server.whatif import Overrides

    before = set(app.server.get_clients())
    extra = open_page(context, app.url)
    cid = _new_client(app, before)
    extra.close()
    _gone(app, cid)
    v = app.current.version
    assert app.wait_idle(app.set_overrides(Overrides(mu=0.2)))
    assert app.current.version > v and app._worker.last_error is None
    assert app.current.frame.contacts[0].mu == 0.2
    # The remaining tab still gets updates: its numbers panel shows the new μ.
    page.get_by_text("μ = 0.20").first.wait_for(timeout=10_000)
    before = set(app.server.get_clients())
    again = open_page(context, app.url)
    try:
        cid = _new_client(app, before)
    finally:
        again.close()
    _gone(app, cid)
    app.wait_idle(app.reset_overrides())


def test_live_push_button_pushes_the_robot(page, app, shots):
    expand(page, "Live simulation (MuJoCo)")
    # Keep every snapshot, not only the latest: the DCM is off by > 3 cm for only ~0.3 s
    # of simulated time (the law brings it back), and on a loaded machine the push
    # button's click can return later than that (seen: 2.4 s).
    snaps: list = []
    on_snapshot = app.live_shared._on_snapshot

    def keep(snap, *generation) -> None:  # noqa: ANN001
        snaps.append(snap)
        on_snapshot(snap, *generation)

    app.live_shared._on_snapshot = keep  # the runner is handed it when the session starts
    page.get_by_role("button", name="start live session").click()
    until(
        lambda: app.live.snapshot is not None and app.live.snapshot.t_s > 0.5,
        timeout=90,
        what="the live session running",
    )
    until(lambda: app.current.name == "live: stand", what="the scene shows the live session")
    assert app.robot is not None
    before = app.live.snapshot
    q0 = app.robot.q.copy()

    def arrow_dx() -> float:
        segs = app.view.state.segments["push"]
        return float(segs[0, 1, 0] - segs[0, 0, 0]) if len(segs) else 0.0

    # the arrow is drawn for 0.7 s of simulated time: watch for it while the click runs
    arrow = threading.Event()
    done = threading.Event()

    def watch() -> None:
        while not done.is_set():
            if arrow_dx() < -0.2:  # drawn along -x, its length ∝ force (0.6 m at the 150 N peak)
                arrow.set()
                return
            time.sleep(0.01)

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    # The push panel's defaults: 150 N for 0.2 s towards 180° (-x).
    page.get_by_role("button", name="apply push").click()

    def moved():  # noqa: ANN202
        late = [s for s in list(snaps) if s.t_s > before.t_s]
        return next((s for s in late if s.dcm[0] - before.dcm[0] < -0.03), None)

    try:
        until(arrow.is_set, timeout=10, what="the push arrow")
    finally:
        done.set()
    until(moved, timeout=30, what="the DCM moving in the push direction")
    page.wait_for_timeout(300)
    m, after = moved(), app.live.snapshot
    d = m.dcm - before.dcm
    assert abs(d[1]) < 0.5 * abs(d[0])  # along the push, not sideways
    assert m.com[0] < before.com[0]
    assert not after.fallen
    assert not np.array_equal(app.robot.q, q0)  # the robot in the scene follows the simulation
    assert app.current.sets.polygons["feasible"].shape[0] >= 3
    PIL_Image.fromarray(canvas_shot(page).astype(np.uint8)).save(shots / "live_push.png")
    page.get_by_role("button", name="stop", exact=True).click()
    until(
        lambda: (
            not app.live.running
            and not app.current.name.startswith("live")
            and app.live.panel.status.content == "Not running."
        ),  # the stop callback is done
        what="back to the explorer",
    )
    del app.live_shared._on_snapshot  # the class's method again


def test_live_status_after_a_fall_pause_and_reset(page, app, shots):
    """A fall, a pause and a reset show in the status line at once, without a new frame."""
    if not page.get_by_role("button", name="start live session").is_visible():
        expand(page, "Live simulation (MuJoCo)")
    sh = app.live_shared
    assert sh.running or sh.snapshot is None  # a stopped session leaves no stale snapshot
    page.get_by_role("button", name="start live session").click()
    until(
        lambda: sh.running and sh.snapshot is not None and sh.snapshot.t_s > 0.3,
        180,
        "live running",
    )
    p = app.live.panel
    p.peak.value = 600.0  # the panel's sliders, set from the server
    p.duration.value = 0.5
    page.get_by_role("button", name="apply push").click()
    until(lambda: sh.fell_at is not None, 240, "the robot falling")  # slow when loaded
    t_fall = sh.fell_at
    assert sh.snapshot.fallen and sh.snapshot.t_s >= t_fall
    page.get_by_text(f"FELL at t = {t_fall:.2f} s").first.wait_for(timeout=10_000)
    page.screenshot(path=str(shots / "live_fell.png"))
    # no frame arrives after the fall: the status must still be right, and stay so
    n = sh.snapshot.t_s
    page.wait_for_timeout(600)
    assert sh.snapshot.t_s == n and "FELL" in p.status.content
    page.get_by_role("button", name="reset", exact=True).click()
    until(lambda: sh.fell_at is None and not sh.snapshot.fallen, 120, "reset")
    until(lambda: "FELL" not in p.status.content, what="FELL gone after reset")
    page.get_by_role("button", name="pause", exact=True).click()
    until(lambda: sh.paused, what="paused")
    page.get_by_role("button", name="resume", exact=True).wait_for(timeout=10_000)
    assert "**paused**" in p.status.content
    page.get_by_text("paused", exact=True).first.wait_for(timeout=10_000)
    page.screenshot(path=str(shots / "live_paused.png"))
    page.get_by_role("button", name="resume", exact=True).click()
    until(lambda: not sh.paused, what="resumed")
    page.get_by_role("button", name="pause", exact=True).wait_for(timeout=10_000)
    page.get_by_role("button", name="stop", exact=True).click()
    until(lambda: not sh.running and p.status.content == "Not running.", what="stopped")


def test_teaching_next_and_previous(page, app):
    expand(page, "Teaching (guided lessons)")
    page.get_by_role("button", name="next ▶").click()
    first = app.lessons[0].scene_name(0)
    until(lambda: app.current.name == first, what="lesson 1")
    page.get_by_role("button", name="next ▶").click()
    until(lambda: app.current.name == app.lessons[1].scene_name(1), what="lesson 2")
    page.get_by_text(app.lessons[1].title, exact=False).first.wait_for(timeout=10_000)
    page.get_by_role("button", name="◀ previous").click()
    until(lambda: app.current.name == first, what="back to lesson 1")
    # lesson 1 turns the analytic cones on
    assert app.cones.visible["cop"] and app.cones.status.get("cop") == "analytic"


def test_screenshot_button_saves_a_png(page, app):
    expand(page, "Export")
    with page.expect_download(timeout=60_000) as dl:
        page.get_by_role("button", name="save screenshot (PNG)").click()
    until(lambda: app.last_screenshot is not None, timeout=30, what="the screenshot file")
    img = np.asarray(PIL_Image.open(app.last_screenshot).convert("RGB"), dtype=np.int16)
    assert img.shape[0] >= 100 and img.std() > 10.0
    assert dl.value.suggested_filename == app.last_screenshot.name
