"""An imported Talos log in a real headless browser: Talos's meshes and the sets at its feet.

The Talos rollout (pushed forward 600 N for 0.1 s, it tips over its toes and falls) is
simulated in MuJoCo and imported (tests/talos_sim.py), then opened from
the page's "log" dropdown. Pixels decide: the robot layer and the feasible-set
layer each change the picture where they should. Set ECMP_VIZ_SHOTS=docs/img to
refresh the README picture ``playback_talos.png``.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import (
    browser_context,
    canvas_shot,
    hide_notifications,
    open_page,
    pick,
    require_browser,
    running_app,
    until,
)

require_browser()  # under CI: fails when missing (tests/helpers.py)

from talos_sim import TALOS, talos_log  # noqa: E402

if not TALOS.is_file():
    pytest.skip("example-robot-data not installed", allow_module_level=True)

VIEWPORT = {"width": 1400, "height": 850}
#: Camera for the shot: front-right, the whole robot and its feet [m].
CAMERA = ((2.2, -2.45, 1.55), (0.15, 0.0, 0.62))


def test_talos_log_in_the_browser(tmp_path_factory, shots):
    d = tmp_path_factory.mktemp("talos")
    talos_log(d, steps=600, push_N=600.0)
    with (
        running_app(None, log_dir=d, out_dir=tmp_path_factory.mktemp("out")) as app,
        browser_context(VIEWPORT) as ctx,
    ):
        page = open_page(ctx, app.url, timeout_ms=60_000)
        hide_notifications(page)
        pick(page, "log", "talos.mcap")
        until(lambda: app.session is not None and app.session.name == "talos.mcap", 60)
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
        with_all = canvas_shot(page)
        page.screenshot(path=str(shots / "playback_talos.png"))
        app.set_layer("robot", False)
        app.wait_idle()
        page.wait_for_timeout(1500)
        no_robot = canvas_shot(page)
        app.set_layer("robot", True)
        app.set_layer("feasible", False)
        app.wait_idle()
        page.wait_for_timeout(1500)
        no_feasible = canvas_shot(page)
        app.set_layer("feasible", True)
    h, w, _ = with_all.shape
    robot_px = np.abs(with_all - no_robot).max(axis=-1) > 40
    assert robot_px.mean() > 0.03, robot_px.mean()  # Talos covers a good part of the view
    # the feasible set (black outline) lies around the feet: in the lower half of the view
    gone = (np.abs(with_all - no_feasible).max(axis=-1) > 60) & (with_all.max(axis=-1) < 80)
    ys = np.nonzero(gone)[0]
    assert len(ys) > 100 and np.median(ys) > h / 2
