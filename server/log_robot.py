"""The robot of a log in the scene: its own URDF or MJCF, or a note why there is none.

:func:`build_log_robot` turns a :class:`~server.robot_models.ModelChoice` into a
drawn robot (URDF: :class:`server.robot.RobotView` with the model's meshes;
MJCF: :class:`server.mjcf_robot.MjcfRobotView`) and the lines the playback
panel shows about it: where the model came from and, when the robot cannot
be drawn or is incomplete, a note saying why. The sets and traces are drawn
either way.
"""

from __future__ import annotations

from dataclasses import dataclass

import viser

from ecmp_viz.errors import EcmpVizError
from server.md import md_text
from server.mjcf_robot import MjcfRobotView
from server.robot import RobotView, load_urdf
from server.robot_models import ModelChoice

#: Scene-tree root of a log's own robot (the explorer's TORO model is ``/robot``).
LOG_ROBOT_ROOT = "/log_robot"
#: How many unresolved mesh URIs the note lists.
_LIST = 5


@dataclass
class LogRobot:
    """A log's robot and what the GUI says about it.

    Attributes:
        view: the drawn robot (None: not drawn).
        choice: the model choice it was built from.
        summary: one Markdown line: the model and where it comes from (escaped).
        note: Markdown warning, '' when the robot is complete (escaped).
    """

    view: RobotView | MjcfRobotView | None
    choice: ModelChoice
    summary: str
    note: str = ""


def build_log_robot(
    server: viser.ViserServer | viser.ClientHandle, choice: ModelChoice, root: str = LOG_ROBOT_ROOT
) -> LogRobot:
    """Draw the robot of ``choice`` (kinds ``urdf``/``mjcf``) under ``root``.

    Never raises for a bad model: a model that cannot be loaded gives ``view=None``
    and a note with the loader's message.
    """
    if choice.kind == "none":
        return LogRobot(None, choice, "robot: none", f"⚠ **{md_text(choice.note)}**")
    summary = f"robot: {md_text(choice.origin)}"
    try:
        if choice.kind == "urdf":
            urdf, missing = load_urdf(choice)
            view: RobotView | MjcfRobotView = RobotView(server, root=root, urdf=urdf)
            note = ""
            if missing:
                shown = ", ".join(f"`{md_text(m)}`" for m in missing[:_LIST])
                more = f" and {len(missing) - _LIST} more" if len(missing) > _LIST else ""
                note = (
                    f"⚠ **{len(missing)} mesh file(s) of the model not found** "
                    f"(drawn without them): {shown}{more}"
                )
            return LogRobot(view, choice, summary + f" · {len(view.link_names)} links", note)
        if choice.kind == "mjcf":
            view = MjcfRobotView(server, path=choice.path, xml=choice.xml, root=root)
            return LogRobot(view, choice, summary + f" · {len(view.link_names)} bodies")
    except (EcmpVizError, ValueError, OSError, SyntaxError, KeyError) as exc:  # lxml: SyntaxError
        msg = " ".join(str(exc).split())
        return LogRobot(
            None,
            choice,
            summary,
            f"⚠ **robot model cannot be loaded**: {md_text(msg)}; sets and traces shown without it",
        )
    return LogRobot(None, choice, summary, f"⚠ **unknown model kind** {md_text(choice.kind)}")
