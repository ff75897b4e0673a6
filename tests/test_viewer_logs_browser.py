"""An imported Talos log in a real headless browser: Talos's meshes and the sets at its feet.

The Talos rollout (pushed forward 600 N for 0.1 s, it tips over its toes and falls) is
simulated in MuJoCo and imported (tests/talos_sim.py), then opened from
the page's "log" dropdown. Pixels decide: the robot layer and the feasible-set
layer each change the picture where they should. Set ECMP_VIZ_SHOTS=docs/img to
refresh the README picture ``playback_talos.png``.
"""

from __future__ import annotations

import io
import os
import socket
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import require_browser

PIL_Image, sync_api = require_browser()  # under CI: fails when missing (tests/conftest.py)

from talos_sim import TALOS, talos_log  # noqa: E402

from server.headless import launch_context  # noqa: E402

if not TALOS.is_file():
    pytest.skip("example-robot-data not installed", allow_module_level=True)

VIEWPORT = {"width": 1400, "height": 850}
#: Camera for the shot: front-right, the whole robot and its feet [m].
CAMERA = ((2.2, -2.45, 1.55), (0.15, 0.0, 0.62))


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _until(cond, timeout: float = 30.0, what: str = "condition") -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def _canvas(page) -> np.ndarray:
    png = page.locator("canvas").first.screenshot()
    return np.asarray(PIL_Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def test_talos_log_in_the_browser(tmp_path_factory):
    from server.app import start

    d = tmp_path_factory.mktemp("talos")
    talos_log(d, steps=600, push_N=600.0)
    shots = Path(os.environ.get("ECMP_VIZ_SHOTS") or tmp_path_factory.mktemp("shots"))
    shots.mkdir(parents=True, exist_ok=True)
    app = start(port=_port(), log_dir=d, out_dir=tmp_path_factory.mktemp("out"))
    try:
        with sync_api.sync_playwright() as p:
            ctx = launch_context(p, VIEWPORT)
            page = ctx.new_page()
            page.goto(app.url)
            page.wait_for_selector("canvas", timeout=30_000)
            page.get_by_text("Connected").first.wait_for(timeout=30_000)
            page.add_style_tag(content=".mantine-Notifications-root{display:none !important}")
            combo = page.get_by_label("log", exact=True)
            if combo.evaluate("e => e.tagName") == "SELECT":
                combo.select_option("talos.mcap")
            else:
                combo.click()
                page.get_by_role("option", name="talos.mcap", exact=True).click()
            _until(lambda: app.session is not None and app.session.name == "talos.mcap", 60)
            session = app.session
            # the page says which model is drawn, and plots the capture margin
            page.get_by_text("talos_reduced_box.urdf", exact=False).first.wait_for(timeout=30_000)
            page.get_by_text("capture margin [m]", exact=False).first.wait_for(timeout=30_000)
            for c in app.server.get_clients().values():
                c.camera.position, c.camera.look_at = CAMERA
            assert session.cause is not None  # the autopsy's cause is drawn from its instant on
            i = int(np.searchsorted([f.t_s for f in session.frames], 0.75))  # tipping forward
            app.playback_panel._seek(i)
            assert app.wait_idle(timeout=30)
            page.wait_for_timeout(2500)
            assert any(d[2] for d in app.autopsy_view.drawn)
            with_all = _canvas(page)
            page.screenshot(path=str(shots / "playback_talos.png"))
            app.set_layer("robot", False)
            app.wait_idle()
            page.wait_for_timeout(1500)
            no_robot = _canvas(page)
            app.set_layer("robot", True)
            app.set_layer("feasible", False)
            app.wait_idle()
            page.wait_for_timeout(1500)
            no_feasible = _canvas(page)
            app.set_layer("feasible", True)
            ctx.close()
    finally:
        app.stop()
    h, w, _ = with_all.shape
    robot_px = np.abs(with_all - no_robot).max(axis=-1) > 40
    assert robot_px.mean() > 0.03, robot_px.mean()  # Talos covers a good part of the view
    # the feasible set (black outline) lies around the feet: in the lower half of the view
    gone = (np.abs(with_all - no_feasible).max(axis=-1) > 60) & (with_all.max(axis=-1) < 80)
    ys = np.nonzero(gone)[0]
    assert len(ys) > 100 and np.median(ys) > h / 2
