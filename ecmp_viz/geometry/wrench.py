"""The stacked contact-wrench polyhedron of a frame (paper sec. 4.3, eqs. 58-59).

Decision variable: all contact wrenches stacked, ``w = [w_1, ..., w_p]``
(6 entries per surface contact, 3 per point contact; world-aligned axes at each
contact position). The horizontal eCMP is affine in ``w`` (eq. 58):

    e_xy = x_xy − (b²/m) Σ f_i,xy = e0 + E w,

and the section height e_z and the torque about the CoM τ_c are equalities:

    Σ f_i,z = (m/b²)(x_z − e_z)                    (eq. 58, z row)
    Σ (f_i × (x − x_i) + τ_i) = τ_c                 (eq. 59)
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ecmp_viz.geometry.constraints import labelled_inequalities, normalize_kinds
from ecmp_viz.geometry.frame import Frame
from ecmp_viz.geometry.section import DEFAULT_BOX, PolyhedronImage, Section
from ecmp_viz.spatial import skew


@dataclass(frozen=True)
class WrenchPolyhedron(PolyhedronImage):
    """{w : A w <= b, C w = d} and the affine map e_xy = e0 + E w.

    Attributes:
        A, b: stacked inequalities of all contacts (m × n, m).
        C, d: the four equalities (e_z row first, then τ_c), (4 × n, 4).
        E, e0: horizontal eCMP map, (2 × n), (2,).
        slices: per contact, its slice into w.
        labels: per row of A, its constraint kind (or "always").
    """

    slices: tuple[slice, ...]
    labels: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        return self.E.shape[1]

    def section(self, center: np.ndarray, box: float = DEFAULT_BOX) -> Section:
        """The set to project: this polyhedron's eCMP image clipped to ``center`` ± ``box``."""
        return Section(self.A, self.b, self.C, self.d, self.E, self.e0, center, box)

    def restricted(self, kinds: Iterable[str] | None) -> WrenchPolyhedron:
        """The same polyhedron with only the rows of ``kinds`` (and the "always" rows);
        ``self`` when that is every row (its arrays are never written to)."""
        keep_kinds = set(normalize_kinds(kinds)) | {"always"}
        if keep_kinds.issuperset(self.labels):
            return self
        keep = np.array([lab in keep_kinds for lab in self.labels], dtype=bool)
        return WrenchPolyhedron(
            A=self.A[keep],
            b=self.b[keep],
            C=self.C,
            d=self.d,
            E=self.E,
            e0=self.e0,
            slices=self.slices,
            labels=tuple(lab for lab, k in zip(self.labels, keep) if k),
        )


def com_wrench_matrix(frame: Frame) -> np.ndarray:
    """G (6 × n) with [Σ f_i; Σ (f_i × (x − x_i) + τ_i)] = G w. Implements eq. (1)."""
    cols = []
    for c in frame.contacts:
        r = frame.com - c.position
        g = np.zeros((6, c.wrench_dim))
        g[:3, :3] = np.eye(3)
        g[3:, :3] = -skew(r)  # f × r = −[r]× f
        if c.wrench_dim == 6:
            g[3:, 3:] = np.eye(3)
        cols.append(g)
    return np.hstack(cols) if cols else np.zeros((6, 0))


def build_wrench_polyhedron(frame: Frame, kinds: Iterable[str] | None = None) -> WrenchPolyhedron:
    """Stack the contact constraints and the e_z/τ_c equalities. Implements eqs. (58), (59).

    Args:
        frame: the frame.
        kinds: constraint kinds (see :func:`~ecmp_viz.geometry.constraints.normalize_kinds`);
            None = all. :meth:`WrenchPolyhedron.restricted` selects kinds later without
            rebuilding.
    """
    blocks: list[np.ndarray] = []
    rhs: list[np.ndarray] = []
    slices: list[slice] = []
    labels: list[str] = []
    start = 0
    for c in frame.contacts:
        A_i, b_i, lab_i = labelled_inequalities(c)
        blocks.append(A_i)
        rhs.append(b_i)
        labels.extend(lab_i)
        slices.append(slice(start, start + c.wrench_dim))
        start += c.wrench_dim
    n = start
    A = np.zeros((sum(a.shape[0] for a in blocks), n))
    row = 0
    for A_i, s in zip(blocks, slices):
        A[row : row + A_i.shape[0], s] = A_i
        row += A_i.shape[0]
    b = np.concatenate(rhs) if rhs else np.zeros(0)
    G = com_wrench_matrix(frame)
    k = frame.b**2 / frame.mass
    C = np.vstack([G[2:3], G[3:6]])
    d = np.concatenate([[(frame.com[2] - frame.e_z) / k], frame.tau_c])
    E = -k * G[0:2]
    e0 = frame.com[:2].copy()
    full = WrenchPolyhedron(
        A=A, b=b, C=C, d=d, E=E, e0=e0, slices=tuple(slices), labels=tuple(labels)
    )
    return full if kinds is None else full.restricted(kinds)
