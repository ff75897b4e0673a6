"""Camera presets: the default view, top-down on the support area, a view per lesson, follow.

Each preset is applied to one browser tab's camera (viser cameras are per
client): the "view" buttons of the panel set the camera of the tab that
clicked. "follow robot" keeps, per tab, the camera's offset from the CoM
while a walking robot moves: after each drawn frame the look-at point and
the camera move by the CoM's horizontal displacement (the user may still
orbit and zoom; the offset they choose is kept).

:func:`top_down` frames the support area: the surface contacts' soles and
the feasible set's vertices, seen from straight above (a 1 mm tilt keeps +y
up on the screen) at the height where the vertical field of view holds them
with a margin.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import viser

from ecmp_viz.geometry.contacts import SurfaceContact
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.sets import FrameSets

#: The default view: front-right, above, looking at the feet and the CoM [m].
DEFAULT_POSITION = (2.0, -2.35, 1.75)
DEFAULT_LOOK_AT = (0.0, 0.0, 0.72)
#: Free space around the support area in the top-down view (fraction of its size).
TOP_MARGIN = 0.6
#: Smallest half-extent framed from above [m] (a single foot still shows its sets).
MIN_HALF_EXTENT_M = 0.4
#: Height of the top-down camera above the support [m] (over the robot's head).
TOP_HEIGHT_M = 3.0
#: What the top-down view keeps above the support [m]: the robot higher up is clipped
#: (its ghost would cover the sets), the soles, the contacts and the sets stay.
TOP_CLEAR_M = 0.3
PRESETS: tuple[str, ...] = ("default", "top-down", "lesson")


@dataclass(frozen=True)
class View:
    """A camera placement: position and look-at point, world [m]; vertical field of view [rad]."""

    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    fov_rad: float = 0.75
    #: Near clipping distance [m]: the top-down view clips the robot above the support.
    near_m: float = 0.01


DEFAULT_VIEW = View(DEFAULT_POSITION, DEFAULT_LOOK_AT)


def support_points(frame: Frame, sets: FrameSets | None = None) -> np.ndarray:
    """Corners of every sole and the feasible set's vertices, (N, 3) [m]."""
    pts: list[np.ndarray] = []
    for c in frame.contacts:
        if isinstance(c, SurfaceContact):
            R = np.asarray(c.R_world_contact, float)
            for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
                local = np.array([sx * c.half_length_x, sy * c.half_length_y, 0.0])
                pts.append(np.asarray(c.position, float) + R @ local)
        else:
            pts.append(np.asarray(c.position, float) * np.array([1.0, 1.0, 0.0]))
    if sets is not None:
        feas = sets.polygons.get("feasible")
        if feas is not None and len(feas) and not sets.unbounded.get("feasible", False):
            pts.extend(np.c_[feas, np.full(len(feas), sets.e_z)])
    if not pts:
        pts.append(np.r_[frame.com[:2], 0.0])
    return np.array(pts)


def top_down(frame: Frame, sets: FrameSets | None, aspect: float = 1.0) -> View:
    """Straight down on the support area, every point of :func:`support_points` in view.

    The camera stands :data:`TOP_HEIGHT_M` above the support, over the robot's head,
    with the narrow field of view that frames the support area (nearly orthographic);
    its near plane clips everything more than :data:`TOP_CLEAR_M` above the support.

    Args:
        frame: the shown frame.
        sets: its sets (the feasible set is framed too), or None.
        aspect: the canvas width / height (a wide canvas fits more across).
    """
    p = support_points(frame, sets)
    lo, hi = p[:, :2].min(axis=0), p[:, :2].max(axis=0)
    c = 0.5 * (lo + hi)
    half = np.maximum(0.5 * (hi - lo) * (1.0 + TOP_MARGIN), MIN_HALF_EXTENT_M)
    # the x extent spans the screen's width (tan * aspect), y its height (tan)
    t = max(half[1], half[0] / max(aspect, 1e-3)) / TOP_HEIGHT_M
    z0 = float(p[:, 2].max())
    return View(
        (float(c[0]), float(c[1]) - 1e-3, z0 + TOP_HEIGHT_M),
        (float(c[0]), float(c[1]), z0),
        fov_rad=2.0 * math.atan(t),
        near_m=TOP_HEIGHT_M - TOP_CLEAR_M,
    )


def oblique(frame: Frame, sets: FrameSets | None) -> View:
    """From the front right and above onto the support area, near enough to read the sets."""
    p = support_points(frame, sets)
    lo, hi = p[:, :2].min(axis=0), p[:, :2].max(axis=0)
    c = 0.5 * (lo + hi)
    z0 = float(p[:, 2].max())
    half = float(max(np.max(0.5 * (hi - lo)), MIN_HALF_EXTENT_M))
    d = np.array([0.5, -0.6, 0.75])
    d = d / np.linalg.norm(d) * max(2.2, 5.0 * half)
    look = np.array([c[0], c[1], z0])
    return View(tuple(float(x) for x in look + d), tuple(float(x) for x in look))  # type: ignore[arg-type]


def apply(client: viser.ClientHandle, view: View) -> None:
    """Move one tab's camera (position first: viser's position setter carries the look-at
    point along; the look-at setter then turns the camera)."""
    with client.atomic():
        client.camera.fov = view.fov_rad
        client.camera.near = view.near_m
        client.camera.position = view.position
        client.camera.look_at = view.look_at


class CameraPresets:
    """The "View" buttons and the "follow robot" flag of one tab.

    Args:
        gui: where the controls go (the tab's GUI).
        current: the shown frame and sets (None before the first draw).
        lesson_view: the view of the lesson being shown (None: not in a lesson).
    """

    def __init__(
        self,
        gui: viser.GuiApi,
        current: Callable[[], tuple[Frame, FrameSets | None] | None],
        lesson_view: Callable[[], View | None],
    ) -> None:
        self._current = current
        self._lesson_view = lesson_view
        self._lock = threading.Lock()
        #: The client that follows the robot and the CoM (x, y) its camera was last moved to.
        self._follow: tuple[viser.ClientHandle, np.ndarray | None] | None = None
        with gui.add_folder("View", order=1):
            self.buttons = gui.add_button_group("camera", PRESETS)
            self.follow = gui.add_checkbox(
                "follow robot", False, hint="the camera keeps its offset from the CoM"
            )
        self.buttons.on_click(self._clicked)
        self.follow.on_update(self._follow_changed)

    def _clicked(self, ev: viser.GuiEvent) -> None:
        if ev.client is not None:
            self.show(ev.client, str(self.buttons.value))

    def _follow_changed(self, ev: viser.GuiEvent) -> None:
        if ev.client is not None:
            self.set_follow(ev.client, bool(self.follow.value))

    def view_of(self, preset: str, aspect: float = 16 / 9) -> View:
        """The view of a preset name for the current frame."""
        if preset not in PRESETS:
            raise KeyError(f"unknown camera preset {preset!r}; valid: {', '.join(PRESETS)}")
        if preset == "top-down":
            cur = self._current()
            if cur is not None:
                return top_down(cur[0], cur[1], aspect)
        if preset == "lesson":
            v = self._lesson_view()
            if v is not None:
                return v
        return DEFAULT_VIEW

    def show(self, client: viser.ClientHandle, preset: str) -> View:
        """Apply a preset to the tab's camera."""
        cam = client.camera
        aspect = float(getattr(cam, "aspect", 16 / 9)) or 16 / 9
        view = self.view_of(preset, aspect=aspect)
        apply(client, view)
        with self._lock:
            if self._follow is not None:
                self._follow = (self._follow[0], None)  # re-anchor on the next frame
        return view

    def set_follow(self, client: viser.ClientHandle, on: bool) -> None:
        """Follow the robot in this tab (or stop)."""
        with self._lock:
            self._follow = (client, None) if on else None

    @property
    def following(self) -> bool:
        """Whether this tab's camera follows the robot."""
        return self._follow is not None

    def on_frame(self, com: np.ndarray) -> None:
        """After a frame was drawn: move the following camera with the CoM (x, y)."""
        with self._lock:
            f = self._follow
        if f is None:
            return
        client, last = f
        xy = np.asarray(com[:2], float)
        if last is not None and np.linalg.norm(xy - last) > 1e-6:
            d = np.r_[xy - last, 0.0]
            cam = client.camera
            apply(
                client,
                View(
                    tuple(np.asarray(cam.position) + d),  # type: ignore[arg-type]
                    tuple(np.asarray(cam.look_at) + d),  # type: ignore[arg-type]
                    float(cam.fov),
                    float(cam.near),
                ),
            )
        with self._lock:
            if self._follow is not None and self._follow[0] is client:
                self._follow = (client, xy)
