"""An imported G1 log in a real headless browser: G1's STL meshes drawn at its pose.

The G1 rollout pushed over its toes (tests/g1_sim.py, case ``tip_forward``) is
simulated in MuJoCo, imported with the feet TOML a user writes and opened from
the page's "log" dropdown. Pixels decide: the robot layer changes the picture,
and it covers the part of the view where the robot stands. ECMP_VIZ_SHOTS=DIR
keeps the screenshot ``playback_g1.png``.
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

from g1_sim import CASES, FOOT_LINKS, G1, simulate  # noqa: E402

if not G1.is_file():
    pytest.skip("example-robot-data G1 not installed", allow_module_level=True)

VIEWPORT = {"width": 1200, "height": 800}
#: Camera: front-right of the robot (G1 is 1.3 m tall) [m].
CAMERA = ((1.6, -1.8, 1.1), (0.1, 0.0, 0.5))


def test_g1_log_in_the_browser(tmp_path_factory, shots):
    from loaders.rollout import import_rollout

    d = tmp_path_factory.mktemp("g1")
    r = simulate(CASES["tip_forward"])
    feet = {n: {"frame": link} for n, link in FOOT_LINKS.items()}
    import_rollout(r.save(d), G1, d / "g1.mcap", feet=feet)
    with (
        running_app(None, log_dir=d, out_dir=tmp_path_factory.mktemp("out")) as app,
        browser_context(VIEWPORT) as ctx,
    ):
        page = open_page(ctx, app.url, timeout_ms=60_000)
        hide_notifications(page)
        pick(page, "log", "g1.mcap")
        until(lambda: app.session is not None and app.session.name == "g1.mcap", 60)
        session = app.session
        page.get_by_text("g1_29dof_rev_1_0.urdf", exact=False).first.wait_for(timeout=30_000)
        assert app.log_robot is not None and app.log_robot.note == ""
        for c in app.server.get_clients().values():
            c.camera.position, c.camera.look_at = CAMERA
        i = int(np.searchsorted([f.t_s for f in session.frames], 0.6))  # on its toes
        app.playback_panel._seek(i)
        assert app.wait_idle(timeout=30)
        page.wait_for_timeout(2500)
        with_robot = canvas_shot(page)
        page.screenshot(path=str(shots / "playback_g1.png"))
        app.set_layer("robot", False)
        app.wait_idle()
        page.wait_for_timeout(1500)
        no_robot = canvas_shot(page)
        app.set_layer("robot", True)
    h, w, _ = with_robot.shape
    robot_px = np.abs(with_robot - no_robot).max(axis=-1) > 40
    assert robot_px.mean() > 0.02, robot_px.mean()  # G1's meshes cover part of the view
    ys, xs = np.nonzero(robot_px)
    # a standing robot: its pixels span a good part of the view's height
    assert np.ptp(ys) > 0.3 * h, (ys.min(), ys.max(), h)
