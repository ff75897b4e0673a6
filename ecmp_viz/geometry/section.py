"""The argument of every exact projection: one horizontal section (paper sec. 4.3, eq. 58).

The feasible horizontal eCMP set at a section height is the image of the contact
wrench polyhedron ``{w : A w <= b, C w = d}`` (eqs. 58-59: the e_z and τ_c rows are
in ``C w = d``) under ``e = e0 + E w``, clipped to the square
``|e - center|_inf <= box``. :class:`Section` holds exactly that; the reference
expansion (:mod:`~ecmp_viz.geometry.projection`), the shadow-vertex walk
(:mod:`~ecmp_viz.geometry.shadow`, :mod:`~ecmp_viz.geometry.coherent`) and the
fallback chain (:mod:`~ecmp_viz.geometry.fallback`) all take one.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

#: Half-width of the clipping square for unbounded sets [m] (DESIGN.md contract 1).
DEFAULT_BOX = 10.0
#: Distance within which the inner and outer approximations must meet [m].
DEFAULT_TOL = 1e-9
_ARRAYS = ("A", "b", "C", "d", "E", "e0", "center")
#: A polygon with a vertex this close [m] to a side of the clip box is flagged unbounded.
_UNBOUNDED_TOL = 1e-6


@dataclass(frozen=True)
class PolyhedronImage:
    """The polyhedron ``{w : A w <= b, C w = d}`` and the eCMP map ``e = e0 + E w`` (eq. 58).

    Attributes:
        A, b: inequality rows (m × n, m).
        C, d: equality rows (the e_z and τ_c rows of eqs. 58-59), (q × n, q).
        E, e0: the horizontal eCMP map, (2 × n), (2,).
    """

    A: np.ndarray
    b: np.ndarray
    C: np.ndarray
    d: np.ndarray
    E: np.ndarray
    e0: np.ndarray


@dataclass(frozen=True)
class Section(PolyhedronImage):
    """``e0 + E·{w : A w <= b, C w = d}`` clipped to ``|e - center|_inf <= box`` (eq. 58).

    Attributes (besides those of :class:`PolyhedronImage`):
        center, box: centre (2,) and half-width [m] of the clipping square.

    The arrays are float arrays (converted on construction; a float array is kept as
    the same object, which :class:`~ecmp_viz.geometry.coherent.CoherentProjector`
    relies on to reuse its elimination of ``C w = d``). Never written to.
    """

    center: np.ndarray
    box: float = DEFAULT_BOX

    def __post_init__(self) -> None:
        for name in _ARRAYS:
            v = getattr(self, name)
            a = np.asarray(v, dtype=float)
            if a is not v:  # (built per projection: a float array costs no attribute write)
                object.__setattr__(self, name, a)
        if type(self.box) is not float:
            object.__setattr__(self, "box", float(self.box))

    @property
    def scale(self) -> float:
        """``1 / max |E|`` (1 without a nonzero entry): with ``w = scale · u``, u is in
        metres of eCMP, comparable to the box rows, for the solvers' tolerances."""
        nE = float(np.abs(self.E).max()) if self.E.size else 0.0
        return 1.0 / nE if nE > 0.0 else 1.0

    def scaled_inequalities(self) -> tuple[float, np.ndarray, np.ndarray]:
        """``(scale, G, h)``: the rows ``A w <= b`` and the four clip-box rows on
        ``u = w / scale`` as ``G u <= h`` (rows not normalised)."""
        s = self.scale
        Es = self.E * s
        G = np.vstack([self.A * s, Es, -Es])
        h = np.concatenate(
            [self.b, self.center + self.box - self.e0, -(self.center - self.box - self.e0)]
        )
        return s, G, h

    def image(self, w: np.ndarray) -> np.ndarray:
        """The eCMP ``e0 + E w`` of a wrench w (eq. 58)."""
        return self.e0 + self.E @ w

    def unbounded(self, vertices: np.ndarray) -> bool:
        """Whether a polygon of this section reaches the clip box (to 1e-6 m)."""
        return bool(
            len(vertices) and np.abs(vertices - self.center).max() >= self.box - _UNBOUNDED_TOL
        )

    def columns_scaled(self, D: np.ndarray) -> Section:
        """The same set with ``w = D v`` (D (n,) > 0): A, C and E times D column-wise."""
        return replace(self, A=self.A * D, C=self.C * D, E=self.E * D)
