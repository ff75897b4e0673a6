"""Regenerate the README screenshots of the viewer in this directory.

Starts the app on a free 127.0.0.1 port, opens it in headless Chromium
(/usr/bin/chromium, no network) and saves one PNG per view. viser's
"software WebGL" toast is hidden with a style rule; nothing else is staged.

Run: ``python docs/img/screenshots.py``.
"""

from __future__ import annotations

import shutil
import socket
import sys
import tempfile
import time
from pathlib import Path

from playwright.sync_api import sync_playwright

from ecmp_viz.pipeline.analyze import analyze_log
from server.app import DEMO_DIR, start
from server.headless import launch_context
from server.whatif import Overrides

OUT = Path(__file__).resolve().parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def main() -> int:
    app = start(port=_free_port())
    try:
        with sync_playwright() as p:
            ctx = launch_context(p, {"width": 1400, "height": 850})
            page = ctx.new_page()
            page.goto(app.url)
            page.wait_for_selector("canvas", timeout=30_000)
            page.get_by_text("Connected").first.wait_for(timeout=30_000)
            page.add_style_tag(content=".mantine-Notifications-root{display:none !important}")

            def shot(name: str) -> None:
                app.wait_idle()
                time.sleep(2.0)
                page.screenshot(path=str(OUT / name))
                print(OUT / name)

            for layer in ("cone_cop", "cone_friction", "cone_torsion_upper", "cone_torsion_lower"):
                app.set_layer(layer, False)
            shot("explorer.png")
            app.set_layer("volume", True)
            shot("explorer_volume.png")
            app.set_layer("volume", False)
            app.select_scenario("uneven_terrain")
            shot("explorer_uneven_terrain.png")
            app.select_scenario("multi_contact")
            shot("explorer_multi_contact.png")
            app.select_scenario("single_support")
            app.set_overrides(Overrides(e_z=-0.3, tau_c=(0.0, 0.0, 8.0)))
            shot("explorer_whatif.png")
            app.select_scenario("double_support")
            s = app.play_sweep()
            time.sleep(1.0)
            s.clock.playing = False
            s.clock.seek_index(28)
            app.request_redraw()
            shot("playback_sweep.png")
            if "balance-push.mcap" in app.log_names:
                s = app.open_log("balance-push.mcap")
                s.clock.seek_time(1.0)  # hip / height strategy (② 0.70 s to ③ 1.18 s)
                app.request_redraw()
                shot("playback_balance_push.png")
                # the same log with its analysis: ankle set dashed grey, modulated black
                with tempfile.TemporaryDirectory() as tmp:
                    log = Path(tmp) / "balance-push.mcap"
                    shutil.copy(DEMO_DIR / "balance-push.mcap", log)
                    analyze_log(log, Path(tmp) / "balance-push", workers=1)
                    s = app.play_file(Path(tmp) / "balance-push" / "analysis.mcap")
                    s.clock.seek_time(1.0)
                    app.request_redraw()
                    shot("playback_analysis.png")
                app.close_playback()
            if "walk-push.mcap" in app.log_names:
                # exp. #3: the step strategy moved the touchdown (planned black, adjusted blue)
                s = app.open_log("walk-push.mcap")
                s.clock.seek_time(5.44)
                app.request_redraw()
                shot("playback_walk_push.png")
                app.close_playback()
            # teaching mode: lesson 1 (analytic cones of one foot) and the roller-board lesson
            page.get_by_text("Teaching (guided lessons)", exact=True).first.click()
            app.teaching.show(0)
            shot("teaching_cones.png")
            app.teaching.show(7)
            shot("teaching_roller_board.png")
            page.get_by_text("Teaching (guided lessons)", exact=True).first.click()
            # live session: push the robot and catch the push arrow and the moving sets
            page.get_by_text("Live simulation (MuJoCo)", exact=True).first.click()
            app.live.start("balance-push")
            time.sleep(1.5)
            app.live.push(160.0, 180.0, 0.4)
            time.sleep(0.22)
            app.wait_idle()
            page.screenshot(path=str(OUT / "live_push.png"))
            print(OUT / "live_push.png")
            app.live.stop()
            ctx.close()
    finally:
        app.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
