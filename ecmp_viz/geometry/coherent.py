"""Exact projections of a *sequence* of frames: replay the previous frame's walk.

Consecutive frames of a 1 kHz log differ by a millisecond: the polyhedron
``P = {x : G x <= h}`` of :mod:`~ecmp_viz.geometry.shadow` (same rows, slightly
moved) usually has the same optimal bases along the whole turn, so its polygon
is the one of the previous frame's bases evaluated on the new data. This module
keeps, per *slot* (one polygon of the analysis: "ankle / cop", "modulated /
feasible", …), the bases of the last shadow-vertex walk, one per polygon vertex
``v_j`` — the basis ``B_j`` that was optimal just before the walk left ``v_j``
along the edge ``v_j → v_{j+1}`` — and on the next frame checks a certificate
instead of walking:

1. every ``x_j = G_{B_j}^{-1} h_{B_j}`` is primal feasible (``G x_j <= h`` to
   ``_TOL_FEAS``), so ``conv{v_j} ⊆ F`` with ``v_j = m0 + M x_j``;
2. the ``v_j`` turn counter-clockwise exactly once (convex, winding number 1);
3. at the outward normal ``n_j`` of every edge ``v_j → v_{j+1}`` the duals of
   ``B_j``, ``λ = G_{B_j}^{-T} Mᵀ n_j``, are ``>= 0`` (to an angle of
   ``REPLAY_ANGLE_TOL``): ``v_j`` maximises ``n_j · e`` over F, so
   ``F ⊆ {e : n_j · e <= n_j · v_j}``. The edges' half-planes of a convex
   polygon intersect to the polygon itself, so ``F ⊆ conv{v_j}``.

Both inclusions hold, so the replayed polygon is F — the same polygon the walk
would give, up to rounding of the vertices and ``REPLAY_ANGLE_TOL`` times the
set's diameter (≤ 2.9e-9 m inside the ±10 m box) on the supports. Any failed
check (contacts changed, a vertex appeared or vanished, a basis went singular)
runs the full walk (and, if that fails numerically, the fallback chain, exactly
as :func:`~ecmp_viz.geometry.shadow.project_auto`), whose bases are kept for the
next frame. The check costs a few batched k × k inversions, no pivot.
"""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ecmp_viz.geometry import polygon as poly
from ecmp_viz.geometry.projection import new_simplex_highs
from ecmp_viz.geometry.section import DEFAULT_BOX, DEFAULT_TOL, Section
from ecmp_viz.geometry.shadow import (
    _THETA0,
    _TOL_FEAS,
    _TOL_RHO,
    NUMERIC_FAILURES,
    FastProjectedPolygon,
    ShadowVertexError,
    _ccw_clean,
    _Empty,
    _reduce,
    _reduce_rows,
    _Reduced,
    _Rows,
    _walk,
    fallback_polygon,
    shadow_polygon,
)

#: Angle [rad] by which an edge normal may miss a basis' dual cone (rounding of the
#: normal computed from two vertices); bounds the support error by this × diameter.
REPLAY_ANGLE_TOL = 1e-10
#: Edges shorter than this [m] have no reliable normal: the certificate is refused.
REPLAY_MIN_EDGE_M = 1e-7
#: An edge whose two vertices lie this close [m] to one side of the clip box (and whose
#: normal is that side's, to ``REPLAY_ANGLE_TOL``) is certified by the box itself.
REPLAY_BOX_TOL_M = 1e-9
#: Outward normals of the box sides (+x, +y, -x, -y).
_BOX_AXES = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
_A0 = np.array([np.cos(_THETA0), np.sin(_THETA0)])
#: Largest entry of a basis inverse accepted (as the walk's refactorisation).
_MAX_BINV = 1e10
#: Row reductions kept (a frame's full polyhedron and its four per-kind restrictions).
_ROWS_KEPT = 6


@dataclass
class ReplayStats:
    """How the coherent projections of a sequence were answered."""

    replayed: int = 0
    walked: int = 0
    fell_back: int = 0
    #: Of ``replayed``: answered by the memo of the slot answered just before.
    borrowed: int = 0

    @property
    def total(self) -> int:
        return self.replayed + self.walked + self.fell_back


@dataclass
class _Memo:
    shape: tuple[int, int]
    bases: np.ndarray  # (K, k) row indices into G, one per vertex, CCW


def _memo_from_walk(
    raw: np.ndarray, bases: list[np.ndarray], shape: tuple[int, int]
) -> _Memo | None:
    """One basis per distinct vertex of a walk: the last one recorded at it.

    The walk records a vertex once per basis optimal on a sub-arc of its normal cone
    (degenerate pivots); the last of such a run is optimal up to the angle where the
    walk leaves along the next edge. The run at the start vertex wraps around: the
    records at its end (before θ0 + 2π) are dropped.
    """
    if len(raw) < 3:
        return None
    scale = 1e-12 * (1.0 + float(np.abs(raw).max()))
    same_next = np.abs(np.diff(raw, axis=0)).max(axis=1) <= scale  # record i == i + 1
    n = len(raw)
    end = n
    while end > 1 and np.abs(raw[end - 1] - raw[0]).max() <= scale:
        end -= 1  # closing records: the first vertex again
    keep = [i for i in range(end) if i == end - 1 or not same_next[i]]
    if len(keep) < 3:
        return None
    return _Memo(shape=shape, bases=np.array([bases[i] for i in keep], dtype=np.intp))


def _on_box_side(
    pts: np.ndarray,
    normal: np.ndarray,
    nxt: np.ndarray,
    R: _Reduced,
    center: np.ndarray,
    box: float,
) -> np.ndarray:
    """Per edge ``v_j → v_{j+1}``: both vertices on one side of the clip box (to
    ``REPLAY_BOX_TOL_M``) with that side's outward normal (to ``REPLAY_ANGLE_TOL``)."""
    e = pts + R.m0 - center  # vertices relative to the box centre
    side = np.concatenate([e, -e], axis=1) >= box - REPLAY_BOX_TOL_M  # (K, 4): on side s
    both = side & side[nxt]
    aligned = np.abs(normal @ _BOX_AXES.T - 1.0) <= 0.5 * REPLAY_ANGLE_TOL**2  # cos ≈ 1 - a²/2
    return np.any(both & aligned, axis=1)


def _replay(
    R: _Reduced, memo: _Memo, center: np.ndarray | None = None, box: float = DEFAULT_BOX
) -> np.ndarray | None:
    """The certified vertex images ``M x_j`` (without m0) of the memo's bases, or None.

    With ``center``, an edge on a side of the clip box (``center`` ± ``box``) needs no
    dual certificate: the box's half-plane is the edge's, and the set lies in the box.
    """
    G, h, M = R.G, R.h, R.M
    Bs = memo.bases
    GB = G[Bs]  # (K, k, k)
    try:
        Binv = np.linalg.inv(GB)
    except np.linalg.LinAlgError:
        return None
    if not np.isfinite(Binv).all() or np.abs(Binv).max() > _MAX_BINV:
        return None
    x = (Binv @ h[Bs][:, :, None])[:, :, 0]  # (K, k)
    slack = h[None, :] - x @ G.T
    if slack.min() < -_TOL_FEAS:
        return None
    pts = x @ M.T  # (K, 2)
    nxt = np.arange(1, len(pts) + 1) % len(pts)
    edge = pts[nxt] - pts
    length = np.hypot(edge[:, 0], edge[:, 1])
    if length.min() <= REPLAY_MIN_EDGE_M:
        return None
    normal = np.empty_like(edge)  # outward (CCW): (e_y, -e_x) / |e|
    np.divide(edge[:, 1], length, out=normal[:, 0])
    np.divide(-edge[:, 0], length, out=normal[:, 1])
    ang = np.arctan2(normal[:, 1], normal[:, 0])
    turn = np.remainder(ang[nxt] - ang, 2.0 * np.pi)
    if turn.max() >= np.pi or abs(turn.sum() - 2.0 * np.pi) > 1e-6:
        return None  # not convex, or winds more than once
    Lam = Binv.transpose(0, 2, 1) @ M.T  # G_B^{-T} Mᵀ: (K, k, 2)
    lam = (Lam @ normal[:, :, None])[:, :, 0]
    rho = np.hypot(Lam[..., 0], Lam[..., 1])
    live = rho > _TOL_RHO
    bad = (live & (lam < -REPLAY_ANGLE_TOL * rho)).any(axis=1)
    if bad.any() and (
        center is None or np.any(bad & ~_on_box_side(pts, normal, nxt, R, center, box))
    ):
        return None
    # Start where the walk starts: the vertex optimal at θ0 (same output order).
    i0 = int(np.argmax(pts @ _A0))
    return np.concatenate((pts[i0:], pts[:i0])) if i0 else pts


@dataclass
class CoherentProjector:
    """Exact projections that reuse each slot's previous walk (module docstring).

    One instance per sequence of frames analysed in order (e.g. one worker's segment);
    ``project(slot, ...)`` has the contract of
    :func:`~ecmp_viz.geometry.shadow.project_auto`. Not thread-safe.
    """

    stats: ReplayStats = field(default_factory=ReplayStats)
    _memo: dict[Hashable, _Memo] = field(default_factory=dict)
    _rows: list[tuple[np.ndarray, np.ndarray, np.ndarray, float, _Rows]] = field(
        default_factory=list
    )
    _highs: Any = None
    _last: _Memo | None = None

    def limiting_highs(self) -> Any:
        """The sequence's HiGHS instance for the limiting-constraint LP (dual simplex):
        each frame's LP starts from the basis of the one before. The limiting constraint
        is defined by LP optimal values, so it does not depend on the start
        (tests/test_limiting_gains.py)."""
        if self._highs is None:
            self._highs = new_simplex_highs()
        return self._highs

    def _reduce_rows(self, A: np.ndarray, C: np.ndarray, E: np.ndarray, scale: float) -> _Rows:
        """:func:`~ecmp_viz.geometry.shadow._reduce_rows`, reused while A, C and E are the
        same arrays: the sets of one frame at several sections (only d differs,
        ``at_section``) share them, and so reduce once."""
        for A0, C0, E0, s0, rows in self._rows:
            if A0 is A and C0 is C and E0 is E and s0 == scale:
                return rows
        rows = _reduce_rows(A, C, E, scale)
        self._rows.append((A, C, E, scale, rows))
        del self._rows[:-_ROWS_KEPT]
        return rows

    def project(
        self, slot: Hashable, sec: Section, tol: float = DEFAULT_TOL
    ) -> FastProjectedPolygon:
        try:
            verts, pivots, replayed = self._shadow(slot, sec, float(tol))
            result = shadow_polygon(verts, pivots, sec)
        except NUMERIC_FAILURES as exc:
            self._memo.pop(slot, None)
            self.stats.fell_back += 1
            reason = f"{type(exc).__name__}: {exc}"
            return fallback_polygon(sec, tol, reason)
        if replayed:
            self.stats.replayed += 1
        else:
            self.stats.walked += 1
        return result

    def _shadow(self, slot: Hashable, sec: Section, tol: float) -> tuple[np.ndarray, int, bool]:
        try:
            R = _reduce(sec, self._reduce_rows)
        except _Empty:
            self._memo.pop(slot, None)
            return poly.empty(), 0, False
        own = self._memo.get(slot)
        # The slot's own memo, else the one answered last (another section of the same
        # rows this frame: the realised (e_z, τ_c) are near the commanded ones, and the
        # certificate holds whatever the bases' origin).
        for memo in (own, self._last if self._last is not own else None):
            if memo is None or memo.shape != R.G.shape or R.G.shape[1] == 0:
                continue
            pts = _replay(R, memo, sec.center, sec.box)
            if pts is not None:
                try:
                    verts = _ccw_clean(R.m0 + pts, tol)
                except ShadowVertexError:
                    continue  # the walk decides
                if memo is not own:
                    self.stats.borrowed += 1
                self._memo[slot] = self._last = memo
                return verts, 0, True
        bases: list[np.ndarray] = []
        verts, pivots, raw = _walk(R, tol, bases)
        new = None if raw is None else _memo_from_walk(raw, bases, R.G.shape)
        if new is None:
            self._memo.pop(slot, None)
        else:
            self._memo[slot] = new
        self._last = new
        return verts, pivots, False
