"""Contacts in the scene: sole rectangles (+ reduced CoP area), point contacts with normals.

Each contact's nodes are created once per (name, kind, size) and then only
moved, so a log whose feet move a little every frame sends pose updates,
not new meshes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import viser

from ecmp_viz.geometry.contacts import Contact, PointContact, SurfaceContact
from server import colors, shapes
from server.flat_material import FLAT_MATERIAL, flat_ok, toon_rgb

_NORMAL_LEN = 0.2


def _loop(corners: np.ndarray) -> np.ndarray:
    p = np.asarray(corners, dtype=np.float32)
    return np.stack([p, np.roll(p, -1, axis=0)], axis=1)


def _shape_key(c: Contact) -> tuple[object, ...]:
    if isinstance(c, SurfaceContact):
        # flat_ok: the sole's material changes when its tilt crosses the limit
        return ("surface", c.half_length_x, c.half_length_y, c.cop_bounds, flat_ok(c.normal))
    return ("point",)


@dataclass
class _Drawn:
    key: tuple[object, ...]
    nodes: dict[str, viser.SceneNodeHandle]
    pose: bytes = b""


def _pose(c: Contact) -> bytes:
    return c.position.tobytes() + c.R_world_contact.tobytes()


class ContactsView:
    """The contacts of the shown frame under ``root``.

    Args:
        scene: the viser scene API.
        root: scene-tree prefix.
    """

    def __init__(self, scene: viser.SceneApi, root: str) -> None:
        self._scene = scene
        self._root = root
        self._drawn: dict[str, _Drawn] = {}
        self.visible = True

    def set_visible(self, on: bool) -> None:
        """Show or hide every contact."""
        self.visible = on
        for d in self._drawn.values():
            for h in d.nodes.values():
                h.visible = on

    def draw(self, contacts: tuple[Contact, ...]) -> None:
        """Show exactly these contacts (create, move or remove nodes as needed)."""
        names = {c.name for c in contacts}
        for name in [n for n in self._drawn if n not in names]:
            for h in self._drawn.pop(name).nodes.values():
                h.remove()
        for c in contacts:
            d = self._drawn.get(c.name)
            key = _shape_key(c)
            if d is not None and d.key != key:
                for h in d.nodes.values():
                    h.remove()
                d = None
            if d is None:
                self._drawn[c.name] = _Drawn(key, self._create(c), _pose(c))
            elif d.pose != (pose := _pose(c)):
                self._move(c, d.nodes)
                d.pose = pose

    def _create(self, c: Contact) -> dict[str, viser.SceneNodeHandle]:
        base = f"{self._root}/{c.name}"
        vis = self.visible
        sc = self._scene
        if isinstance(c, SurfaceContact):
            n = c.normal
            flat = flat_ok(n)  # the cheap material where it shades like the standard one
            nodes: dict[str, viser.SceneNodeHandle] = {
                "sole": sc.add_box(
                    f"{base}/sole",
                    color=toon_rgb(colors.CONTACT_FILL) if flat else colors.CONTACT_FILL,
                    material=FLAT_MATERIAL if flat else "standard",
                    dimensions=(2 * c.half_length_x, 2 * c.half_length_y, 0.006),
                    wxyz=shapes.rotation_to_wxyz(c.R_world_contact),
                    position=c.position - 0.0035 * n,
                    opacity=0.9,
                    visible=vis,
                ),
                "edge": sc.add_line_segments(
                    f"{base}/edge",
                    _loop(c.corners_world + 1e-3 * n),
                    colors=colors.CONTACT_EDGE,
                    thickness=2.0,
                    thickness_units="screen",
                    visible=vis,
                ),
            }
            if c.cop_bounds is not None:
                nodes["cop_box"] = sc.add_line_segments(
                    f"{base}/cop_box",
                    _loop(c.cop_corners_world + 2e-3 * n),
                    colors=colors.BLUE,
                    thickness=1.5,
                    thickness_units="screen",
                    visible=vis,
                )
            return nodes
        assert isinstance(c, PointContact)
        return {
            "point": sc.add_icosphere(
                f"{base}/point",
                radius=0.025,
                color=colors.CONTACT_EDGE,
                position=c.position,
                cast_shadow=False,
                visible=vis,
            ),
            "normal": sc.add_arrows(
                f"{base}/normal",
                np.array([[c.position, c.position + _NORMAL_LEN * c.normal]], dtype=np.float32),
                colors=colors.CONTACT_EDGE,
                shaft_radius=0.006,
                head_radius=0.016,
                head_length=0.04,
                visible=vis,
            ),
        }

    def _move(self, c: Contact, nodes: dict[str, viser.SceneNodeHandle]) -> None:
        if isinstance(c, SurfaceContact):
            n = c.normal
            nodes["sole"].position = c.position - 0.0035 * n
            nodes["sole"].wxyz = shapes.rotation_to_wxyz(c.R_world_contact)
            nodes["edge"].points = _loop(c.corners_world + 1e-3 * n)  # type: ignore[attr-defined]
            if "cop_box" in nodes:
                nodes["cop_box"].points = _loop(c.cop_corners_world + 2e-3 * n)  # type: ignore[attr-defined]
        else:
            nodes["point"].position = c.position
            nodes["normal"].points = np.array(  # type: ignore[attr-defined]
                [[c.position, c.position + _NORMAL_LEN * c.normal]], dtype=np.float32
            )
