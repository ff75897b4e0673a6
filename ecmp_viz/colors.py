"""The paper's colours (SUPPLEMENT.md, "Colours used by the paper's figures").

RGB 0-255 tuples (as viser takes them; the Foxglove channels of
:mod:`loaders.foxglove` scale them to 0-1). Keys of :data:`SET_COLORS` are the
polygon names of :class:`ecmp_viz.geometry.sets.FrameSets`.
"""

from __future__ import annotations

RGB = tuple[int, int, int]

BLUE: RGB = (20, 90, 230)
RED: RGB = (220, 30, 30)
ORANGE: RGB = (255, 140, 0)
MAGENTA: RGB = (225, 0, 200)
BLACK: RGB = (0, 0, 0)
GREY: RGB = (130, 130, 130)
GREEN: RGB = (0, 165, 60)
PURPLE: RGB = (130, 40, 190)

#: Colour of each horizontal eCMP set (CoP blue, translational friction red,
#: rotational friction upper orange / lower magenta, feasible black, ankle grey,
#: recovering purple).
SET_COLORS: dict[str, RGB] = {
    "cop": BLUE,
    "friction": RED,
    "torsion_upper": ORANGE,
    "torsion_lower": MAGENTA,
    "feasible": BLACK,
    "ankle": GREY,
    "recovering": PURPLE,
}

#: Human-readable names of the sets, in drawing/legend order.
SET_LABELS: dict[str, str] = {
    "cop": "CoP",
    "friction": "translational friction",
    "torsion_upper": "rotational friction (upper)",
    "torsion_lower": "rotational friction (lower)",
    "feasible": "feasible (all constraints)",
    "ankle": "ankle set (the law's e_z, τ_c; dashed)",
    "recovering": "recovering (filled)",
}

#: Point colours. The paper draws the CoM blue, the DCM red and the eCMP purple, the
#: colours of its CoP, friction and recovering sets; drawn together that reads as
#: "this point belongs to that set". Here no point shares a set's colour (checked in
#: tests/test_colors.py): CoM cyan, DCM pink, eCMP brown. The sets keep the paper's.
COM: RGB = (0, 185, 215)
DCM: RGB = (255, 80, 160)
ECMP: RGB = (140, 90, 40)
CONVERGENCE: RGB = GREEN
#: Ring drawn around desired values ("desired values circled in black").
DESIRED_RING: RGB = BLACK

#: Realised eCMP (from the measured wrenches): a darker brown than the commanded one.
ECMP_REAL: RGB = (85, 45, 10)
#: Touchdown markers: planned (nominal) and adjusted by the step strategy.
TOUCHDOWN_PLANNED: RGB = (40, 40, 40)
TOUCHDOWN_ADJUSTED: RGB = (30, 40, 110)

#: External push arrow (not a set's orange).
PUSH: RGB = (165, 165, 0)

#: Every marker colour of the viewer by name (tests check none is a set's colour).
POINT_COLORS: dict[str, RGB] = {
    "com": COM,
    "dcm": DCM,
    "ecmp": ECMP,
    "ecmp_real": ECMP_REAL,
    "touchdown_adjusted": TOUCHDOWN_ADJUSTED,
    "push": PUSH,
}

CONTACT_FILL: RGB = (175, 175, 170)
CONTACT_EDGE: RGB = (70, 70, 70)


def hex_color(rgb: RGB) -> str:
    """``#rrggbb`` of an RGB tuple (for the HTML legend)."""
    return "#{:02x}{:02x}{:02x}".format(*rgb)


#: Colours of the strategy phases (the viewer's phase timeline and the report; unknown
#: phases are grey).
PHASE_COLORS: dict[str, RGB] = {
    "nominal": (90, 170, 90),
    "ankle_saturated": (240, 170, 40),
    "hip_height": (130, 40, 190),
    "step_adjusting": (30, 120, 220),
    "step_saturated": (20, 60, 150),
    "flight": (200, 40, 40),
    "sweep": (150, 170, 200),
}
