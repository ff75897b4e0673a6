"""The 3D scene of one frame: contacts, CoM/DCM/eCMP points and the eCMP sets.

:class:`FrameView` owns a subtree of the viser scene (``/ecmp``) and redraws it
from a :class:`~ecmp_viz.geometry.frame.Frame` and its
:class:`~ecmp_viz.geometry.sets.FrameSets`. Handles are created once and
updated in place where the array shapes allow it, so a frame change sends
only what changed. Other layers (the robot, 3D cones, traces) live in their
own subtrees and are drawn by their own classes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import viser

from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.sets import FrameSets
from server import colors, shapes
from server.contacts_view import ContactsView
from server.flat_material import FLAT_MATERIAL, SECTION_RGB, toon_rgb

#: Layers that can be toggled, in GUI order, with their labels.
LAYERS: dict[str, str] = {
    **colors.SET_LABELS,
    "convergence": "DCM-convergence line",
    "points": "CoM / DCM / eCMP",
    "contacts": "contacts",
    "section": "section plane at e_z",
    "push": "push (arrow ∝ force)",
    "touchdown": "touchdown (planned dark grey, adjusted navy)",
}
#: Logged eCMP markers drawn on the section plane: name -> (colour, radius [m]).
MARKERS: dict[str, tuple[colors.RGB, float]] = {
    "ecmp_cmd": (colors.ECMP, 0.02),
    "ecmp_ankle": (colors.GREY, 0.016),
    "ecmp_nominal": (colors.ECMP, 0.016),
    "ecmp_real": (colors.ECMP_REAL, 0.013),
}
#: Touchdown markers (drawn at their own height): name -> (colour, ring radii [m]).
TOUCHDOWNS: dict[str, tuple[colors.RGB, tuple[float, ...]]] = {
    "touchdown_planned": (colors.TOUCHDOWN_PLANNED, (0.06,)),
    "touchdown_adjusted": (colors.TOUCHDOWN_ADJUSTED, (0.06, 0.04)),
}
#: Push arrow length per newton [m/N] (100 N -> 0.4 m).
PUSH_M_PER_N = 0.004
SET_NAMES: tuple[str, ...] = tuple(colors.SET_LABELS)

_LINE_PX = 3.5
_FEASIBLE_PX = 5.5
_POINT_R = 0.02
_RING_R = 0.04
#: Small lifts [m] so coincident boundaries stack predictably: the thick black
#: feasible loop lies under the thinner per-constraint loops and shows as a rim.
_LIFT = {
    "feasible": 0.0005,
    "ankle": 0.0008,
    "friction": 0.001,
    "torsion_lower": 0.0012,
    "torsion_upper": 0.0014,
    "cop": 0.0016,
    "recovering": 0.0018,
}


#: The floor grid: sections every 0.5 m within ±2 m, 0.1-m cells within ±1 m
#: (around the feet) [m]; colours (light: 1-px lines without a fade).
FLOOR_HALF_M = 2.0
FLOOR_CELL_HALF_M = 1.0
FLOOR_CELL_M = 0.1
FLOOR_SECTION_M = 0.5
FLOOR_CELL_RGB = (228, 228, 228)
FLOOR_SECTION_RGB = (180, 180, 180)


def floor_segments(half: float, step: float, skip: float | None = None) -> np.ndarray:
    """(N, 2, 3) grid lines on z = 0 every ``step`` within ±``half`` [m].

    Lines at multiples of ``skip`` are left out (drawn by the coarser grid).
    """
    k = int(round(half / step))
    ticks = np.arange(-k, k + 1) * step
    if skip is not None:
        on_skip = np.abs(ticks / skip - np.round(ticks / skip)) < 1e-6
        ticks = ticks[~on_skip]
    segs = []
    for t in ticks:
        segs.append(((t, -half, 0.0), (t, half, 0.0)))
        segs.append(((-half, t, 0.0), (half, t, 0.0)))
    return np.asarray(segs, np.float32).reshape(-1, 2, 3)


def add_floor(scene: viser.SceneApi, root: str = "/floor") -> None:
    """The floor grid as line segments (cells, then the darker sections).

    viser's ``add_grid`` shades every pixel of its plane: with software WebGL
    that plane cost ~20 ms of a ~45 ms frame (benchmarks/viewer.py
    --browser-latency); thin lines cost only the pixels they cover.
    """
    h = FLOOR_HALF_M
    scene.add_line_segments(
        f"{root}/cells",
        floor_segments(FLOOR_CELL_HALF_M, FLOOR_CELL_M, skip=FLOOR_SECTION_M),
        colors=FLOOR_CELL_RGB,
        thickness=1.0,
        thickness_units="screen",
    )
    scene.add_line_segments(
        f"{root}/sections",
        floor_segments(h, FLOOR_SECTION_M),
        colors=FLOOR_SECTION_RGB,
        thickness=1.0,
        thickness_units="screen",
    )


@dataclass
class DrawnState:
    """What the scene currently shows (for tests and the text panel).

    Attributes:
        segments: per layer, the (N, 2, 3) segments drawn [m].
        fill: the recovering set's fan vertices (K, 3) [m].
        points: named 3D points drawn [m].
        e_z: section height [m].
    """

    segments: dict[str, np.ndarray] = field(default_factory=dict)
    fill: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    points: dict[str, np.ndarray] = field(default_factory=dict)
    e_z: float = 0.0


def _pad(segs: np.ndarray, cap: int) -> np.ndarray:
    """(cap, 2, 3) float32: ``segs`` then zero-length segments at their first point."""
    out = np.zeros((cap, 2, 3), np.float32)
    out[: len(segs)] = segs
    if len(segs):
        out[len(segs) :] = segs[0, 0]
    return out


class FrameView:
    """Draws one frame's contacts, points and sets under ``root`` in a viser scene.

    Args:
        scene: the server's (or a client's) scene API.
        root: scene-tree prefix of everything this view adds.
    """

    def __init__(self, scene: viser.SceneApi, root: str = "/ecmp") -> None:
        self._scene = scene
        self._root = root
        self.visible: dict[str, bool] = {k: True for k in LAYERS}
        self.state = DrawnState()
        self._lines: dict[str, viser.LineSegmentsHandle] = {}
        self._fill: viser.MeshHandle | None = None
        self._spheres: dict[str, viser.IcosphereHandle] = {}
        self._contacts = ContactsView(scene, f"{root}/contacts")
        self._section: viser.MeshHandle | None = None
        self._layer_of: dict[str, str] = {}
        self._push: viser.ArrowsHandle | None = None

    # ----------------------------------------------------------------- public
    def set_visible(self, layer: str, on: bool) -> None:
        """Show or hide a layer (one of :data:`LAYERS`)."""
        if layer not in LAYERS:
            raise KeyError(f"unknown layer {layer!r}; valid: {', '.join(LAYERS)}")
        self.visible[layer] = bool(on)
        for key, h in self._lines.items():
            if self._layer_of[key] == layer:
                h.visible = on and len(self.state.segments.get(key, ())) > 0
        if layer == "recovering" and self._fill is not None:
            self._fill.visible = on and len(self.state.fill) > 0
        if layer == "points":
            for name, sphere in self._spheres.items():
                sphere.visible = on and name in self.state.points
        if layer == "contacts":
            self._contacts.set_visible(on)
        if layer == "push" and self._push is not None:
            self._push.visible = on and len(self.state.segments.get("push", ())) > 0
        if layer == "section" and self._section is not None:
            self._section.visible = on and abs(self.state.e_z) > 1e-3

    def draw(
        self,
        frame: Frame,
        sets: FrameSets,
        e_nom: np.ndarray | None = None,
        markers: dict[str, np.ndarray] | None = None,
        push: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """Redraw everything for a frame and its sets.

        Args:
            frame: the frame (after what-if overrides).
            sets: its sets at ``frame.e_z`` / ``frame.tau_c``.
            e_nom: nominal eCMP (2,) [m] to mark on the section plane, or None.
            markers: logged points by name (see :data:`MARKERS`), (3,) [m]; their
                horizontal position is drawn on the section plane.
            push: (application point [m], force [N]) of an external push, or None.
        """
        z = float(sets.e_z)
        center = frame.com[:2]
        self.state.e_z = z
        self._contacts.draw(frame.contacts)
        self._draw_sets(sets, z, center)
        markers = markers or {}
        if "ecmp_nominal" in markers:
            e_nom = None  # the logged one is drawn instead
        self._draw_points(frame, z, e_nom)
        for name, (rgb, r) in MARKERS.items():
            p = markers.get(name)
            self._sphere(name, None if p is None else np.array([p[0], p[1], z]), rgb, r)
        self._draw_push(push)
        self._draw_touchdowns(markers)
        self._draw_section(center, z)

    def _draw_touchdowns(self, markers: dict[str, np.ndarray]) -> None:
        for name, (rgb, radii) in TOUCHDOWNS.items():
            p = markers.get(name)
            if p is None:
                segs = np.zeros((0, 2, 3), np.float32)
            else:
                q = np.array([p[0], p[1], p[2] + 0.003])
                segs = np.concatenate([shapes.ring_segments(q, r) for r in radii])
            self._lines_set(f"touchdown/{name}", "touchdown", segs, rgb, 3.0)

    def _draw_push(self, push: tuple[np.ndarray, np.ndarray] | None) -> None:
        if push is None:
            segs = np.zeros((0, 2, 3), np.float32)
        else:
            point, force = (np.asarray(v, dtype=float) for v in push)
            segs = np.array([[point - PUSH_M_PER_N * force, point]], dtype=np.float32)
        self.state.segments["push"] = segs
        vis = self.visible["push"] and len(segs) > 0
        pts = segs if len(segs) else np.zeros((1, 2, 3), np.float32)
        if self._push is None:
            self._push = self._scene.add_arrows(
                f"{self._root}/push",
                pts,
                colors=colors.PUSH,
                shaft_radius=0.012,
                head_radius=0.03,
                head_length=0.07,
                visible=vis,
            )
        else:
            self._push.points = pts
            self._push.visible = vis

    # ------------------------------------------------------------ internals
    def _lines_set(self, key: str, layer: str, segs: np.ndarray, rgb: colors.RGB, px: float):
        """Show ``segs`` under ``key``, reusing the node while the count fits its capacity.

        Unused slots are zero-length segments at the first point (they draw
        nothing), so vertex-count changes between frames only send new points;
        the node is re-created only when it must grow (capacity doubles).
        """
        self._layer_of[key] = layer
        self.state.segments[key] = segs
        vis = self.visible[layer] and len(segs) > 0
        h = self._lines.get(key)
        cap = 0 if h is None else h.points.shape[0]
        if h is None or len(segs) > cap:
            cap = max(8, 1 << max(len(segs) - 1, 0).bit_length())
            self._lines[key] = self._scene.add_line_segments(
                f"{self._root}/{key}",
                _pad(segs, cap),
                colors=rgb,
                thickness=px,
                thickness_units="screen",
                visible=vis,
            )
        else:
            h.points = _pad(segs, cap)
            h.visible = vis

    def _draw_sets(self, sets: FrameSets, z: float, center: np.ndarray) -> None:
        for k in SET_NAMES:
            v = sets.polygons.get(k)
            if v is None or len(v) == 0:
                segs = np.zeros((0, 2, 3), np.float32)
                clipped = shapes.ClippedPolygon(np.zeros((0, 2)), np.zeros(0, bool))
            else:
                clipped = shapes.clip_to_square(v, center)
                segs = shapes.loop_segments(clipped.vertices, z + _LIFT[k], clipped.drawn)
                if k == "ankle":
                    segs = shapes.dashed(segs)
            px = _FEASIBLE_PX if k == "feasible" else _LINE_PX
            self._lines_set(f"sets/{k}", k, segs, colors.SET_COLORS[k], px)
            if k == "recovering":
                self._draw_fill(clipped.vertices, z)
        hp = sets.dcm_halfplane
        segs = (
            np.zeros((0, 2, 3), np.float32)
            if hp is None
            else shapes.line_through(hp.point, hp.normal, z, half_length=0.5)
        )
        self._lines_set("sets/convergence", "convergence", segs, colors.CONVERGENCE, _LINE_PX)

    def _draw_fill(self, vertices: np.ndarray, z: float) -> None:
        verts, faces = shapes.fan_mesh(vertices, z + 1e-3)
        self.state.fill = verts
        vis = self.visible["recovering"] and len(faces) > 0
        h = self._fill
        cap = 0 if h is None else h.vertices.shape[0]
        if h is None or len(verts) > cap:
            cap = max(16, 1 << max(len(verts) - 1, 0).bit_length())
        # Padding: extra vertices at the origin of the fan, degenerate faces (0, 0, 0).
        pv = np.zeros((cap, 3), np.float32)
        pv[: len(verts)] = verts
        if len(verts):
            pv[len(verts) :] = verts[0]
        pf = np.zeros((cap - 2, 3), np.uint32)
        pf[: len(faces)] = faces
        if h is None or h.vertices.shape[0] != cap:
            self._fill = self._scene.add_mesh_simple(
                f"{self._root}/sets/recovering_fill",
                pv,
                pf,
                color=toon_rgb(colors.SET_COLORS["recovering"]),
                material=FLAT_MATERIAL,
                opacity=0.35,
                side="double",
                cast_shadow=False,
                receive_shadow=False,
                visible=vis,
            )
        else:
            h.vertices = pv
            h.faces = pf
            h.visible = vis

    def _sphere(self, name: str, p: np.ndarray | None, rgb: colors.RGB, r: float = _POINT_R):
        if p is None:
            self.state.points.pop(name, None)
            if name in self._spheres:
                self._spheres[name].visible = False
            return
        p = np.asarray(p, dtype=float)
        self.state.points[name] = p
        vis = self.visible["points"]
        h = self._spheres.get(name)
        if h is None:
            self._spheres[name] = self._scene.add_icosphere(
                f"{self._root}/points/{name}",
                radius=r,
                color=rgb,
                subdivisions=2,
                position=p,
                cast_shadow=False,
                visible=vis,
            )
        else:
            h.position = p
            h.visible = vis

    def _draw_points(self, frame: Frame, z: float, e_nom: np.ndarray | None) -> None:
        self._sphere("com", frame.com, colors.COM, r=0.026)
        self._sphere("dcm", frame.dcm, colors.DCM)
        self._sphere("dcm_desired", frame.dcm_desired, colors.DCM)
        e_d = frame.ecmp_desired_or_default
        e_d3 = None if e_d is None else np.array([e_d[0], e_d[1], z])
        self._sphere("ecmp_desired", e_d3, colors.ECMP)
        en3 = None if e_nom is None else np.array([e_nom[0], e_nom[1], z])
        self._sphere("ecmp_nominal", en3, colors.ECMP, r=0.016)
        rings = [p for p in (frame.dcm_desired, e_d3) if p is not None]
        segs = (
            np.concatenate([shapes.ring_segments(p, _RING_R) for p in rings])
            if rings
            else np.zeros((0, 2, 3), np.float32)
        )
        self._lines_set("points/desired_rings", "points", segs, colors.DESIRED_RING, 2.5)

    def _draw_section(self, center: np.ndarray, z: float) -> None:
        w = shapes.VIEW_HALF_WIDTH
        pos = np.array([center[0], center[1], z])
        if self._section is None:
            sq = np.array([[-w, -w, 0], [w, -w, 0], [w, w, 0], [-w, w, 0]], np.float32)
            self._section = self._scene.add_mesh_simple(
                f"{self._root}/section",
                sq,
                np.array([[0, 1, 2], [0, 2, 3]], np.uint32),
                color=toon_rgb(SECTION_RGB),
                material=FLAT_MATERIAL,
                opacity=0.08,
                side="double",
                cast_shadow=False,
                receive_shadow=False,
                position=pos,
                visible=self.visible["section"],
            )
        else:
            self._section.position = pos
        # At e_z = 0 the plane coincides with the floor: only show it when it tells something.
        self._section.visible = self.visible["section"] and abs(z) > 1e-3
