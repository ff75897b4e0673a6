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
