"""Per-constraint 3D eCMP sets: the analytic cones of one surface contact (paper figs. 2, 3, 6).

For a frame with a single surface contact each constraint's set is a
polyhedral cone (:mod:`ecmp_viz.geometry.analytic`: CoP eq. 30, translational
friction eq. 35, rotational friction eqs. 43-44); it is drawn from its apex
down to :data:`BELOW_CONTACT_M` below the contact (or the section plane, if
lower) as a translucent mesh in the paper's colour. With several contacts
there is no single cone: each toggled constraint is drawn as its
stacked-section volume (:func:`ecmp_viz.geometry.volume.feasible_volume` with
that kind alone), unless that set is unbounded.

Off by default; meshes are cached per (frame key, kind).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Hashable

import numpy as np
import viser

from ecmp_viz.geometry.analytic import AnalyticSetError, cone_of, cone_triangles
from ecmp_viz.geometry.constraints import KINDS
from ecmp_viz.geometry.contacts import SurfaceContact
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.sets import FrameSets
from ecmp_viz.geometry.volume import feasible_volume
from server import colors

#: Cone layers: name -> label (one per constraint kind).
CONE_LAYERS: dict[str, str] = {f"cone_{k}": f"3D: {colors.SET_LABELS[k]}" for k in KINDS}
#: How far below the contact the cones are cut [m].
BELOW_CONTACT_M = 0.25
_OPACITY = 0.2
_CACHE = 128
Mesh = tuple[np.ndarray, np.ndarray]


def cone_mesh(apex_and_base: np.ndarray) -> Mesh:
    """Triangles of a truncated cone (:func:`ecmp_viz.geometry.analytic.cone_triangles`)."""
    v, f = cone_triangles(apex_and_base)
    return v.astype(np.float32), f.astype(np.uint32)


def single_surface(frame: Frame) -> SurfaceContact | None:
    """The contact when the frame has exactly one and it is a surface contact."""
    if len(frame.contacts) == 1 and isinstance(frame.contacts[0], SurfaceContact):
        return frame.contacts[0]
    return None


class ConesView:
    """The per-constraint 3D sets under ``root`` (one translucent mesh per kind).

    Args:
        scene: the viser scene API.
        root: scene-tree prefix.
    """

    def __init__(self, scene: viser.SceneApi, root: str = "/ecmp/cones") -> None:
        self._scene = scene
        self._root = root
        self.visible: dict[str, bool] = {k: False for k in KINDS}
        self._handles: dict[str, viser.MeshHandle] = {}
        self._shown: dict[str, Hashable] = {}
        self._cache: OrderedDict[tuple[Hashable, str], Mesh | None] = OrderedDict()
        #: How each kind was last drawn: "analytic", "volume", or why not ("unbounded", ...).
        self.status: dict[str, str] = {}

    def set_visible(self, kind: str, on: bool) -> None:
        """Show or hide one kind's 3D set (computed on the next :meth:`draw`)."""
        if kind not in self.visible:
            raise KeyError(f"unknown constraint {kind!r}; valid: {', '.join(KINDS)}")
        self.visible[kind] = bool(on)
        h = self._handles.get(kind)
        if h is not None:
            h.visible = on and kind in self._shown

    def mesh(self, key: Hashable, frame: Frame, sets: FrameSets, kind: str) -> Mesh | None:
        """The kind's mesh (cached by ``key``); None when it cannot be drawn (see status)."""
        k = (key, kind)
        if k in self._cache:
            self._cache.move_to_end(k)
            return self._cache[k]
        c = single_surface(frame)
        out: Mesh | None = None
        if c is not None:
            try:
                z_bottom = min(float(c.position[2]), frame.e_z) - BELOW_CONTACT_M
                out = cone_mesh(cone_of(frame, c, kind).truncated(z_bottom))
                self.status[kind] = "analytic"
            except AnalyticSetError as exc:
                self.status[kind] = f"no analytic cone ({exc})"
        elif sets.unbounded.get(kind, False):
            self.status[kind] = "unbounded"
        else:
            m = feasible_volume(frame, (kind,), levels=6)
            if m is None:
                self.status[kind] = "degenerate"
            else:
                out = (np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.uint32))
                self.status[kind] = "volume"
        self._cache[k] = out
        while len(self._cache) > _CACHE:
            self._cache.popitem(last=False)
        return out

    def draw(self, key: Hashable, frame: Frame, sets: FrameSets) -> None:
        """Show the visible kinds' 3D sets for this frame (``key``: frame + overrides)."""
        for kind, on in self.visible.items():
            h = self._handles.get(kind)
            if not on:
                if h is not None:
                    h.visible = False
                continue
            if self._shown.get(kind) == key and h is not None:
                h.visible = True
                continue
            m = self.mesh(key, frame, sets, kind)
            if m is None:
                self._shown.pop(kind, None)
                if h is not None:
                    h.visible = False
                continue
            self._handles[kind] = self._scene.add_mesh_simple(
                f"{self._root}/{kind}",
                m[0],
                m[1],
                color=colors.SET_COLORS[kind],
                opacity=_OPACITY,
                side="double",
                flat_shading=True,
                cast_shadow=False,
                receive_shadow=False,
            )
            self._shown[kind] = key
