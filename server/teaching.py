"""Teaching mode: short guided lessons, each one scene (scenario + slider values) and one caption.

A :class:`Lesson` names a bundled explorer scenario, optional changes of its
frame (the DCM error, a stepped foot, the hand contact left out) and the
what-if values to show; :func:`lesson_scenarios` builds the lesson scenes as
ordinary scenarios (the app adds them to the explorer), so a lesson is just
"select this scenario, move the sliders here". Every caption's claim about
the recovering set is stated in ``recovering`` and checked by the tests.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import viser

from ecmp_viz.scenario import Scenario
from server.whatif import Overrides

#: Prefix of the lesson scenes in the explorer's scenario list.
PREFIX = "lesson"


@dataclass(frozen=True)
class Lesson:
    """One lesson.

    Attributes:
        title: short title.
        base: bundled scenario it starts from.
        caption: what to look at (markdown).
        dcm_x: DCM x [m] (the DCM error ahead of ξ^d = CoM), None: the scenario's.
        step_right_x: move the right foot forward to this x [m] (a step), or None.
        feet_only: drop every contact but the feet.
        overrides: the what-if slider values.
        layers: layers to switch (name -> visible) when the lesson is shown.
        recovering: whether the caption says the recovering set is non-empty.
        limiting: the limiting constraint family the caption names (None: it names
            none); checked against :mod:`ecmp_viz.analysis.limiting` by the tests, as
            the Numbers panel shows it.
        camera: the lesson's view: (position, look_at) [m] (None: from the front right
            and above onto the support area, :func:`server.camera.oblique`).
    """

    title: str
    base: str
    caption: str
    dcm_x: float | None = None
    step_right_x: float | None = None
    feet_only: bool = False
    overrides: Overrides = field(default_factory=Overrides)
    layers: Mapping[str, bool] = field(default_factory=dict)
    recovering: bool | None = None
    limiting: str | None = None
    camera: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None

    def scene_name(self, index: int) -> str:
        """The lesson scene's name in the explorer."""
        return f"{PREFIX} {index + 1}: {self.title}"


_CONES = {f"cone_{k}": True for k in ("cop", "friction")}
_NO_CONES = {f"cone_{k}": False for k in ("cop", "friction", "torsion_upper", "torsion_lower")}

LESSONS: tuple[Lesson, ...] = (
    Lesson(
        "the sets are cones",
        "single_support",
        "One foot on the ground. Every contact constraint confines the eCMP to a **cone**: "
        "the CoP constraint (blue) to the rays from the CoM through the sole's corners, "
        "translational friction (red) to a cone around the CoM (paper figs. 2, 3). The "
        "polygons on the floor are their sections at the eCMP height e_z = 0.",
        layers={**_NO_CONES, **_CONES},
        camera=((1.7, -1.9, 1.15), (0.0, 0.08, 0.4)),
    ),
    Lesson(
        "ankle strategy",
        "double_support",
        "Double support, the DCM (red) 5 cm ahead of its desired point (ringed). The ankle "
        "strategy moves the CoP, i.e. the eCMP at e_z = 0, inside the black **feasible set**. "
        "The purple **recovering set** — feasible eCMPs that pull the DCM back — is not empty: "
        "the ankles alone recover.",
        dcm_x=0.05,
        layers=_NO_CONES,
        recovering=True,
    ),
    Lesson(
        "the ankle strategy saturates",
        "double_support",
        "The same stance with the DCM 12 cm ahead. The green DCM-convergence line lies beyond "
        "the front of the feasible set: the recovering set is **empty**, no CoP under the "
        "feet can bring the DCM back. The ankle strategy is saturated.",
        dcm_x=0.12,
        layers=_NO_CONES,
        recovering=False,
    ),
    Lesson(
        "hip strategy",
        "double_support",
        "Same DCM error, now with a torque about the CoM τ_c,y = 40 N·m (the hip strategy: "
        "angular momentum). The CoP cone's apex moves (eq. 30) and the whole feasible set "
        "shifts forward: the recovering set is non-empty again.",
        dcm_x=0.12,
        overrides=Overrides(tau_c=(0.0, 40.0, 0.0)),
        layers=_NO_CONES,
        recovering=True,
    ),
    Lesson(
        "height variation",
        "double_support",
        "Same DCM error, no torque, but the vertical eCMP lowered to e_z = −0.46 m (height "
        "variation: the robot pushes harder or softer vertically). The section of every cone "
        "lower down is larger (fig. 10), the feasible set grows past the convergence line.",
        dcm_x=0.12,
        overrides=Overrides(e_z=-0.46),
        layers=_NO_CONES,
        recovering=True,
    ),
    Lesson(
        "step",
        "double_support",
        "Same DCM error, ankle only, but the right foot has stepped 25 cm forward (the step "
        "strategy, eqs. 75–78, moves the touchdown). The support area, and with it the "
        "feasible set, now reaches beyond the DCM: recovery by stepping.",
        dcm_x=0.12,
        step_right_x=0.25,
        layers=_NO_CONES,
        recovering=True,
    ),
    Lesson(
        "roller board at e_z = 0",
        "roller_board",
        "On the roller board (exp. #2) the feet may only use μ = 0.09 and the CoP is limited "
        "to ±5 cm. With the DCM 6 cm ahead the recovering set is empty at e_z = 0. What "
        "binds is the **CoP** limit (blue, the soles' ±5 cm), and the red translational "
        "friction square is barely wider: ±μ̃ (x_z − e_z) ≈ ±5.7 cm (eq. 53). A hip torque "
        "moves the CoP set (eq. 30) but not the friction square, which then binds.",
        dcm_x=0.06,
        layers=_NO_CONES,
        recovering=False,
        limiting="cop",
    ),
    Lesson(
        "roller board needs height variation",
        "roller_board",
        "Lowering the vertical eCMP to e_z = −0.46 m (as in the paper's experiment) widens "
        "the friction section in proportion to the CoM height above e_z (eq. 53): the "
        "recovering set opens up. Only height variation enlarges the friction-limited set.",
        dcm_x=0.06,
        overrides=Overrides(e_z=-0.46),
        layers=_NO_CONES,
        recovering=True,
    ),
    Lesson(
        "the hand contact grows the set",
        "multi_contact",
        "Both feet plus the right hand on the bar (exp. #4, a point contact that may push "
        "≤ 35 N and pull ≤ 5 N). With the DCM 12 cm ahead — empty with the feet alone "
        "(lesson 3) — the hand's extra force directions roughly double the feasible set and "
        "the recovering set is non-empty.",
        dcm_x=0.12,
        layers=_NO_CONES,
        recovering=True,
        camera=((1.5, -2.1, 1.75), (0.12, -0.25, 0.45)),
    ),
)


def lesson_scenario(lesson: Lesson, base: Scenario, index: int) -> Scenario:
    """The scene of a lesson: ``base`` with the lesson's frame changes."""
    f = base.frame
    changes: dict[str, object] = {}
    if lesson.dcm_x is not None:
        dcm = f.dcm if f.dcm is not None else f.com
        changes["dcm"] = np.array([lesson.dcm_x, dcm[1], dcm[2]])
        if f.dcm_desired is None:
            changes["dcm_desired"] = f.com.copy()
    contacts = list(f.contacts)
    if lesson.feet_only:
        contacts = [c for c in contacts if c.kind == "surface"]
    if lesson.step_right_x is not None:
        contacts = [
            replace(c, position=np.array([lesson.step_right_x, c.position[1], c.position[2]]))
            if c.name.startswith("right") and c.kind == "surface"
            else c
            for c in contacts
        ]
    if len(contacts) != len(f.contacts) or any(a is not b for a, b in zip(contacts, f.contacts)):
        changes["contacts"] = tuple(contacts)
    return replace(base, frame=f.replace(**changes), name=lesson.scene_name(index))


def lesson_scenarios(
    bundled: Mapping[str, Scenario], lessons: Sequence[Lesson] = LESSONS
) -> dict[str, Scenario]:
    """Every lesson scene by name (lessons whose base scenario is missing are left out)."""
    return {
        ls.scene_name(i): lesson_scenario(ls, bundled[ls.base], i)
        for i, ls in enumerate(lessons)
        if ls.base in bundled
    }


class TeachingPanel:
    """Lesson caption with previous / next buttons.

    Args:
        gui: the server's GUI API.
        lessons: the lessons (scenes present in the app).
        on_show: called with the lesson index to show its scene.
    """

    def __init__(
        self, gui: viser.GuiApi, lessons: Sequence[Lesson], on_show: Callable[[int], object]
    ) -> None:
        self.lessons = tuple(lessons)
        self.index: int | None = None
        self._on_show = on_show
        with gui.add_folder("Teaching (guided lessons)", expand_by_default=False, order=3):
            self.caption = gui.add_markdown(
                f"{len(self.lessons)} short lessons: the ankle, hip, height and step "
                "strategies, the roller board and the hand contact. Press *next*."
            )
            self.nav = gui.add_button_group("lesson", ("◀ previous", "next ▶"))
        self.nav.on_click(lambda _: self.go(-1 if self.nav.value.startswith("◀") else 1))  # type: ignore[type-var]

    def go(self, delta: int) -> int:
        """Move ``delta`` lessons (clamped) and show that one; returns its index."""
        i = 0 if self.index is None else self.index + delta
        return self.show(i)

    def show(self, i: int) -> int:
        """Show lesson ``i`` (clamped to the list)."""
        i = int(min(max(i, 0), len(self.lessons) - 1))
        self.index = i
        ls = self.lessons[i]
        self.caption.content = f"**{i + 1}/{len(self.lessons)} · {ls.title}**\n\n{ls.caption}"
        self._on_show(i)
        return i
