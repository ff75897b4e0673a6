"""The 3D feasible eCMP set as a translucent mesh (stacked exact sections, lofted).

Off by default: it costs one exact projection per section. Meshes are cached
per key (scenario or playback frame, plus the what-if overrides), so turning
the layer on during playback computes each frame's volume once.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Hashable, Iterable

import numpy as np
import viser

from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.volume import feasible_volume

_CACHE = 64
_LEVELS = 8


class VolumeView:
    """One translucent mesh of the feasible set over e_z (``/ecmp/volume``).

    Args:
        scene: the viser scene API.
        name: scene-tree name of the mesh.
    """

    def __init__(self, scene: viser.SceneApi, name: str = "/ecmp/volume") -> None:
        self._scene = scene
        self._name = name
        self._handle: viser.MeshHandle | None = None
        self._cache: OrderedDict[Hashable, tuple[np.ndarray, np.ndarray] | None] = OrderedDict()
        self.visible = False
        self.shown_key: Hashable | None = None

    def set_visible(self, on: bool) -> None:
        """Show or hide the mesh (it is computed on the next :meth:`draw`)."""
        self.visible = on
        if self._handle is not None:
            self._handle.visible = on and self.shown_key is not None

    def mesh(
        self, key: Hashable, frame: Frame, kinds: Iterable[str]
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """(vertices, faces) of the feasible volume, cached by ``key``; None if degenerate."""
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        m = feasible_volume(frame, tuple(kinds), levels=_LEVELS)
        out = (
            None
            if m is None
            else (np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.uint32))
        )
        self._cache[key] = out
        while len(self._cache) > _CACHE:
            self._cache.popitem(last=False)
        return out

    def draw(self, key: Hashable, frame: Frame, kinds: Iterable[str], bounded: bool) -> None:
        """Show the volume of ``frame`` (nothing when hidden, or the set is unbounded)."""
        if not self.visible:
            return
        m = self.mesh(key, frame, kinds) if bounded else None
        if m is None:
            self.shown_key = None
            if self._handle is not None:
                self._handle.visible = False
            return
        if key == self.shown_key and self._handle is not None:
            self._handle.visible = True
            return
        self._handle = self._scene.add_mesh_simple(
            self._name,
            m[0],
            m[1],
            color=(40, 40, 40),
            opacity=0.18,
            side="double",
            flat_shading=True,
            cast_shadow=False,
            receive_shadow=False,
        )
        self.shown_key = key
