"""A cheap material for the scene's large flat translucent surfaces, coloured to look as before.

viser's "standard" material (three.js MeshStandardMaterial) samples the
environment map at every pixel: with software WebGL (headless Chromium
without a GPU) the section plane alone, a 1.6 m square around the feet, cost
about as much as an empty viser scene's whole draw (benchmarks/viewer.py
--render-breakdown). The "toon3" material (MeshToonMaterial) has no
image-based lighting and costs about as much as the plane not being drawn;
with viser's default lights, every surface whose normal is within
:data:`MAX_TILT_DEG` of vertical lies in its brightest band, so it shades
flat (as the standard material does on such a surface, up to the environment
map's faint view dependence).

The toon material renders darker than the standard one for the same colour
(no environment light), so each colour is replaced by the one that renders
like the standard material did: :data:`TOON_EQUIVALENT`, measured in the page
(``python benchmarks/viewer.py --toon-colors``: the surface drawn alone and
opaque, the toon colour iterated until its pixel equals the standard
material's). Where the standard pixel is brighter than the toon material can
reach (blue above ~225 of 255), the toon pixel stays up to 11 levels short
at full opacity: at the section plane's 8 % that is under 1 level, at the
recovering fill's 35 % under 4 (tests/test_render_cost_browser.py checks the
pixels).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from server import colors

#: viser's material name for the flat surfaces below.
FLAT_MATERIAL: Literal["toon3"] = "toon3"
#: Steepest surface drawn with :data:`FLAT_MATERIAL` [deg]: with the default key light
#: (from (-0.2, 1, -0.2) in three.js' y-up frame) any normal within 45 deg of vertical
#: stays in toon3's brightest band (n·l > 1/3); steeper surfaces keep "standard".
MAX_TILT_DEG = 45.0

#: The section plane's colour (standard material) [0-255].
SECTION_RGB: colors.RGB = (120, 150, 200)

#: Standard-material colour -> the toon3 colour that renders the same on an upward
#: surface under viser 1.1.1's default lights (``benchmarks/viewer.py --toon-colors``,
#: default camera; the top-down camera differs by <= 4 levels in the input).
TOON_EQUIVALENT: dict[colors.RGB, colors.RGB] = {
    SECTION_RGB: (187, 221, 255),
    colors.SET_COLORS["recovering"]: (197, 89, 255),
    colors.CONTACT_FILL: (254, 254, 255),
}


def flat_ok(normal: np.ndarray) -> bool:
    """Whether a surface with this unit normal (world, z up) is drawn with :data:`FLAT_MATERIAL`."""
    n = np.asarray(normal, dtype=float)
    return bool(n[2] >= np.cos(np.radians(MAX_TILT_DEG)) * np.linalg.norm(n))


def toon_rgb(rgb: colors.RGB) -> colors.RGB:
    """The toon3 colour that renders like ``rgb`` did with the standard material.

    Raises:
        KeyError: a colour that was not measured (add it to :data:`TOON_EQUIVALENT`).
    """
    return TOON_EQUIVALENT[tuple(rgb)]  # type: ignore[index]


#: The start of an in-page script body: the page's three.js renderer, handed over by the
#: next render (viser keeps it private), bound as ``renderer`` (with ``m``, ``scene``,
#: ``camera``, ``gl`` and a 1-pixel buffer ``px``); the script returns null without one.
RENDERER_JS = """  const m = window.__viserMutable, scene = m.scene, camera = m.camera;
  let renderer = null;
  const prev = scene.onBeforeRender;
  scene.onBeforeRender = (r) => { renderer = r; };
  for (let i = 0; i < 100 && renderer === null; i++) {
    m.requestRender();
    await new Promise((ok) => setTimeout(ok, 20));
  }
  scene.onBeforeRender = prev;
  if (renderer === null) return null;
  const gl = renderer.getContext(), px = new Uint8Array(4);
"""

#: Page script (Playwright ``page.evaluate(PROBE_JS, [[node, [r, g, b]], ...])``) behind
#: :data:`TOON_EQUIVALENT` and its test: for each scene node (a mesh drawn with
#: :data:`FLAT_MATERIAL`) and the colour it had with the standard material, the mesh
#: is drawn alone and opaque, the pixel at its top face's centroid read back: with a
#: standard material of that colour (``standard_px``), with the mesh's own toon
#: material (``current_px``, ``current_rgb``), and with the toon colour iterated
#: (25 steps, the pixel error fed back) until its pixel equals the standard one
#: (``toon_rgb``, ``toon_px``). Nothing is sent to the server; the scene is restored.
PROBE_JS = (
    """
async (items) => {
"""
    + RENDERER_JS
    + """  let Std = null;
  scene.traverse((o) => {
    if (o.isMesh && o.material.type === "MeshStandardMaterial") Std = o.material.constructor;
  });
  if (Std === null) return null;
  const hex = (c) => (c[0] << 16) | (c[1] << 8) | c[2];
  const rgb = (h) => [(h >> 16) & 255, (h >> 8) & 255, h & 255];
  const out = {};
  for (const [name, stdRgb] of items) {
    let mesh = null;
    const node = m.nodeRefFromName[name];
    if (!node) { out[name] = null; continue; }
    node.traverse((o) => { if (o.isMesh && !mesh) mesh = o; });
    const own = mesh.material, pos = mesh.geometry.attributes.position;
    let top = -1e9, n = 0;
    for (let i = 0; i < pos.count; i++) top = Math.max(top, pos.getZ(i));
    const c = mesh.position.clone().set(0, 0, 0), v = c.clone();
    for (let i = 0; i < pos.count; i++) {
      if (pos.getZ(i) < top - 1e-6) continue;
      v.fromBufferAttribute(pos, i); c.add(v); n++;
    }
    c.multiplyScalar(1 / n); mesh.localToWorld(c); c.project(camera);
    const x = Math.round((c.x + 1) / 2 * gl.drawingBufferWidth);
    const y = Math.round((c.y + 1) / 2 * gl.drawingBufferHeight);
    const hidden = [], shown = [];
    scene.traverse((o) => {
      if ((o.isMesh || o.isLine) && o !== mesh && o.visible) { o.visible = false; hidden.push(o); }
    });
    for (let q = mesh; q; q = q.parent) if (!q.visible) { q.visible = true; shown.push(q); }
    const read = (mat) => {
      mesh.material = mat;
      renderer.render(scene, camera);
      gl.readPixels(x, y, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
      return [px[0], px[1], px[2]];
    };
    const std = new Std({ color: hex(stdRgb), side: own.side });
    const toon = own.clone(); toon.transparent = false; toon.opacity = 1;
    const standard = read(std), current = read(toon);
    let best = [...standard];
    for (let it = 0; it < 25; it++) {
      toon.color.setHex(hex(best));
      const g = read(toon);
      best = best.map((b, ch) => Math.max(0, Math.min(255, Math.round(b + standard[ch] - g[ch]))));
    }
    toon.color.setHex(hex(best));
    const fitted = read(toon);
    mesh.material = own;
    std.dispose(); toon.dispose();
    for (const o of hidden) o.visible = true;
    for (const q of shown) q.visible = false;
    out[name] = {
      material: own.type, px: [x, y], standard_rgb: stdRgb, standard_px: standard,
      current_rgb: rgb(own.color.getHex()), current_px: current, toon_rgb: best, toon_px: fitted,
    };
  }
  m.requestRender();
  return out;
}
"""
)
#: The scene nodes of the default explorer scene (double_support) drawn with
#: :data:`FLAT_MATERIAL`, and the colour each had with the standard material.
PROBE_NODES: tuple[tuple[str, colors.RGB], ...] = (
    ("/ecmp/section", SECTION_RGB),
    ("/ecmp/sets/recovering_fill", colors.SET_COLORS["recovering"]),
    ("/ecmp/contacts/left_foot/sole", colors.CONTACT_FILL),
)
