"""The cheap material of the flat surfaces (server/flat_material.py) looks as the standard one did.

In headless Chromium (software WebGL): the explorer's double_support scene at
e_z = 0.3 m; the section plane, the recovering fill and a sole are each drawn
alone and opaque (server.flat_material.PROBE_JS) with a three.js
MeshStandardMaterial of the colour they had before and with the toon material
they have now. The pixels must agree within what the toon material can reach
(≤ 12 levels of 255 per channel opaque), and within 4 levels once blended at the
opacity the scene draws them with (the difference scales with the opacity).
Both cameras (default, top-down).
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import free_port, require_browser, until

require_browser()  # under CI: fails when missing (tests/helpers.py)

from server.flat_material import (  # noqa: E402
    FLAT_MATERIAL,
    PROBE_JS,
    PROBE_NODES,
    TOON_EQUIVALENT,
    flat_ok,
)
from server.headless import launch_context  # noqa: E402

#: The opacity each probed node is drawn with (server/scene.py, server/contacts_view.py).
OPACITY = {"/ecmp/section": 0.08, "/ecmp/sets/recovering_fill": 0.35}
SOLE_OPACITY = 0.9


def test_flat_ok_by_tilt():
    up = np.array([0.0, 0.0, 1.0])
    assert flat_ok(up)
    for deg, ok in ((30.0, True), (44.0, True), (46.0, False), (90.0, False), (180.0, False)):
        a = np.radians(deg)
        assert flat_ok(np.array([np.sin(a), 0.0, np.cos(a)])) is ok, deg
    assert FLAT_MATERIAL == "toon3"


def test_flat_surfaces_render_like_the_standard_material():
    from playwright.sync_api import sync_playwright

    from server.app import App
    from server.whatif import Overrides

    app = App(port=free_port(), robot=True)
    try:
        with sync_playwright() as p:
            ctx = launch_context(p, {"width": 1000, "height": 620})
            try:
                page = ctx.new_page()
                page.goto(app.url)
                page.wait_for_selector("canvas[data-engine]", timeout=60_000)
                page.get_by_text("Connected").first.wait_for(timeout=60_000)
                until(lambda: app.sessions, 60, "the tab's session")
                app.select_scenario("double_support")
                assert app.wait_idle(app.set_overrides(Overrides(e_z=0.3)), timeout=30)
                for cam in ("default", "top-down"):
                    page.get_by_role("button", name=cam, exact=True).click()
                    page.wait_for_timeout(2000)
                    res = page.evaluate(PROBE_JS, [[n, list(c)] for n, c in PROBE_NODES])
                    assert res is not None, "the page's renderer was not reachable"
                    for name, std_rgb in PROBE_NODES:
                        r = res[name]
                        assert r is not None, f"{name} not in the scene"
                        assert r["material"] == "MeshToonMaterial", (name, r)
                        assert tuple(r["current_rgb"]) == TOON_EQUIVALENT[std_rgb], (name, r)
                        d = np.abs(np.subtract(r["current_px"], r["standard_px"]))
                        assert d.max() <= 12, (cam, name, r)
                        alpha = OPACITY.get(name, SOLE_OPACITY)
                        assert alpha * d.max() <= 4.0, (cam, name, r)
                        # not a vacuous match: the fill and the plane are coloured
                        assert np.ptp(r["standard_px"]) > 20 or name.endswith("sole"), r
            finally:
                ctx.close()
    finally:
        app.stop()


@pytest.mark.parametrize("deg", [0.0, 60.0])
def test_sole_material_by_tilt(deg):
    """A sole within 45° of flat gets the toon material, a steeper one keeps standard."""
    from ecmp_viz.geometry.contacts import SurfaceContact
    from ecmp_viz.spatial import rotation_from_rpy
    from server.contacts_view import ContactsView

    calls: list[dict] = []

    class _Scene:
        def add_box(self, name, **kw):
            calls.append(kw)
            return _Handle()

        def add_line_segments(self, name, *a, **kw):
            return _Handle()

    class _Handle:
        def remove(self):
            pass

    c = SurfaceContact(
        "foot", np.zeros(3), rotation_from_rpy(np.radians(deg), 0.0, 0.0), 0.1, 0.05, 0.5
    )
    ContactsView(_Scene(), "/c").draw((c,))  # type: ignore[arg-type]
    assert len(calls) == 1
    if deg < 45:
        assert calls[0]["material"] == FLAT_MATERIAL
        assert calls[0]["color"] == TOON_EQUIVALENT[(175, 175, 170)]
    else:
        assert calls[0]["material"] == "standard"
        assert calls[0]["color"] == (175, 175, 170)
