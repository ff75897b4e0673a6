"""The ankle QP (paper eqs. 64–65): the ankle eCMP towards the nominal eCMP.

Decision variables, all contact wrenches ``w`` stacked as in
:mod:`ecmp_viz.geometry.wrench` (``[f, τ]`` per surface contact, ``f`` per
point contact, world axes at each contact position). The QP of eq. (64)::

    min  Q1 ‖e_nom − e‖² + Q2 (e_z_cmd − x_z + k Σ f_z)²
         + Q3 ‖τ_c_cmd − Σ (f_i × (x − x_i) + τ_i)‖²
         + Q4 (d · (e^d − e))² + Q_r Σ (‖f_i‖² + ‖τ_i‖²)
    s.t. contact constraints (2)–(7) of every contact,
    with e = x_xy − k Σ f_xy (eq. 65), k = b²/m, d = a × ẑ, a = Δξ/‖Δξ‖.

Numerics (the weights Q2, Q3 ≫ Q1 ≫ Q_r make a dense Hessian in ``w``
ill-conditioned): the hot path solves it in *scaled* variables
``u = k w`` (metres: an eCMP displacement per unit), with the e_z and τ_c
tasks as explicit residual variables ``r`` and equality constraints
``Z u + r_z = x_z − e_z_cmd``, ``G_τ u + r_τ = k τ_c_cmd``. The Hessian is
then block-diagonal (``u`` block: Q1/Q4/Q_r, ``r`` block: Q2/Q3), which a
dual active-set solver handles reliably. The weights of
:class:`AnkleQpWeights` are the ones in scaled units; in the paper's
physical units the same problem has ``Q3_phys = Q3 k²`` [1/(N·m)²] and
``Q_r,phys = Q_r k²``; :func:`ecmp_viz.control.ankle_qp_reference.solve_reference` (cvxpy +
Clarabel, the readable reference) is the same problem written term by term.

Solver: DAQP (dual active-set, warm-started from the previous active set):
one :class:`AnkleQp` per contact configuration builds the constant rows
(contact inequalities, the e_xy selection) once; per tick only the CoM
dependent τ_c rows, the right-hand sides, the gradient and the 2×2 block of
the direction task are refreshed.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Literal

import daqp
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ecmp_viz.errors import EcmpVizError
from ecmp_viz.geometry.constraints import contact_inequalities
from ecmp_viz.geometry.contacts import Contact, SurfaceContact

#: ``np.add.reduce`` without the ``ndarray.sum`` wrapper (finite tests of the hot path).
_add = np.add.reduce
_max = np.maximum.reduce

FloatArray = NDArray[np.float64]
Status = Literal["solved", "inaccurate", "failed"]

_INF = 1e30
_EQ = 5  # DAQP sense flag of an equality row


class AnkleQpError(EcmpVizError, ValueError):
    """Bad input to the ankle QP (shape, non-finite value, no contact)."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(f"{field!r}: {message}")


@dataclass(frozen=True)
class AnkleQpWeights:
    """Task weights of eq. (64), in the scaled units of this module.

    Attributes:
        ecmp: Q1 on ‖e_nom − e‖² [1/m²].
        vertical: Q2 on the e_z residual [1/m²].
        torque: Q3 on the scaled τ_c residual ‖k (τ_c_cmd − τ_c)‖² [1/m²·…].
        orthogonal: Q4 on (d · (e^d − e))² [1/m²].
        regularization: Q_r on ‖k w‖².
    """

    ecmp: float = 1.0
    vertical: float = 1e4
    torque: float = 1e4
    orthogonal: float = 1e2
    regularization: float = 1e-6

    def __post_init__(self) -> None:
        for name in ("ecmp", "vertical", "torque", "orthogonal", "regularization"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v <= 0.0:
                raise AnkleQpError(name, f"weight must be finite and > 0, got {v!r}")
            object.__setattr__(self, name, v)


@dataclass(frozen=True, slots=True)
class AnkleQpResult:
    """Outcome of one ankle QP solve.

    Attributes:
        e_ankle_xy: the ankle eCMP (eq. 65) [m], shape (2,).
        wrench: the stacked contact wrenches w [N, N·m].
        status: "solved", "inaccurate" (solved, but a constraint is violated
            by more than the tolerance) or "failed" (no solution; ``e_ankle_xy``
            and ``wrench`` are NaN).
        e_z_residual_m: realised minus commanded vertical eCMP [m].
        tau_c_residual_nm: realised minus commanded torque about the CoM [N·m], (3,).
        max_violation: largest violation of the contact inequalities (N or N·m).
        iterations: solver iterations.
        solve_time_s: solver wall time [s].
        solver: "daqp" or "clarabel".
        mode: "hard" (e_z, τ_c met exactly) or "residual" (weighted tasks).
        nominal_feasible: e_nom itself was verified feasible and returned
            (see ``AnkleQp(snap_m=...)``).
    """

    e_ankle_xy: FloatArray
    wrench: FloatArray
    status: Status
    e_z_residual_m: float
    tau_c_residual_nm: FloatArray
    max_violation: float
    iterations: int = 0
    solve_time_s: float = 0.0
    solver: str = "daqp"
    mode: str = "hard"
    nominal_feasible: bool = False

    @property
    def ok(self) -> bool:
        """True unless the solve failed."""
        return self.status != "failed"


def orthogonal_direction(delta_dcm_xy: ArrayLike, eps_m: float = 1e-9) -> FloatArray | None:
    """d_xy = (a × ẑ)_xy with a = Δξ/‖Δξ‖ (below eq. 63); None when ‖Δξ‖ ≤ eps."""
    dxi = np.asarray(delta_dcm_xy, float)[:2]
    n = float(np.hypot(dxi[0], dxi[1]))
    if n <= eps_m:
        return None
    return np.array([dxi[1], -dxi[0]]) / n


def _check_vec(name: str, v: ArrayLike, size: int) -> FloatArray:
    a = v if type(v) is np.ndarray and v.dtype == np.float64 else np.asarray(v, float)
    if a.ndim != 1:
        a = a.reshape(-1)
    # a finite sum means finite entries (NaN/inf propagate); only an overflowing sum needs
    # the element-wise test
    if a.shape[0] != size or not (math.isfinite(sum(a.tolist())) or bool(np.all(np.isfinite(a)))):
        raise AnkleQpError(name, f"must be {size} finite numbers, got {np.asarray(v)!r}")
    return a


class _Inputs:
    """The validated per-tick inputs (private; plain slots: built every tick)."""

    __slots__ = ("com", "k", "e_nom", "e_des", "d", "e_z_cmd", "tau_c_cmd")

    def __init__(
        self,
        com: FloatArray,
        k: float,
        e_nom: FloatArray,
        e_des: FloatArray,
        d: FloatArray | None,
        e_z_cmd: float,
        tau_c_cmd: FloatArray,
    ) -> None:
        self.com, self.k, self.e_nom, self.e_des = com, k, e_nom, e_des
        self.d, self.e_z_cmd, self.tau_c_cmd = d, e_z_cmd, tau_c_cmd


def _inputs(
    com_m: ArrayLike,
    b_s: float,
    mass_kg: float,
    e_nom_xy: ArrayLike,
    e_desired_xy: ArrayLike,
    direction_xy: ArrayLike | None,
    e_z_cmd_m: float,
    tau_c_cmd_nm: ArrayLike,
) -> _Inputs:
    com = _check_vec("com_m", com_m, 3)
    b_s, mass_kg = float(b_s), float(mass_kg)
    if not (math.isfinite(b_s) and b_s > 0 and math.isfinite(mass_kg) and mass_kg > 0):
        raise AnkleQpError("b_s", f"b and mass must be > 0, got b={b_s}, m={mass_kg}")
    d = None if direction_xy is None else _check_vec("direction_xy", direction_xy, 2)
    e_z = float(e_z_cmd_m)
    if not math.isfinite(e_z):
        raise AnkleQpError("e_z_cmd_m", "must be finite")
    return _Inputs(
        com,
        b_s * b_s / mass_kg,
        _check_vec("e_nom_xy", e_nom_xy, 2),
        _check_vec("e_desired_xy", e_desired_xy, 2),
        d,
        e_z,
        _check_vec("tau_c_cmd_nm", tau_c_cmd_nm, 3),
    )


def contact_key(contacts: tuple[Contact, ...], kinds: tuple[str, ...] | None = None) -> bytes:
    """A hashable key of a contact configuration (for caching :class:`AnkleQp`)."""
    parts: list[bytes] = [repr(kinds).encode()]
    vals: tuple[object, ...]
    for c in contacts:
        parts.append(repr((type(c).__name__, c.name)).encode())
        parts.append(np.asarray(c.position, float).tobytes())
        parts.append(np.asarray(c.R_world_contact, float).tobytes())
        if isinstance(c, SurfaceContact):
            vals = (c.half_length_x, c.half_length_y, c.mu, c.f_min, c.cop_bounds)
        else:
            vals = (c.f_n_min, c.f_n_max, c.mu, c.f_t_max)
        parts.append(repr(vals).encode())
    return b"|".join(parts)


class AnkleQp:
    """Hot-path ankle QP for one contact configuration. Implements eqs. (64), (65).

    Build once per contact set; call :meth:`solve` every tick. Not
    thread-safe (it keeps the solver workspaces and their warm starts).

    Two layouts share the per-tick data: ``"hard"`` (the e_z and τ_c tasks
    as equality constraints, i.e. Q2, Q3 → ∞; used first) and
    ``"residual"`` (explicit residual variables weighted by Q2, Q3; used
    when the hard problem is infeasible, e.g. a commanded τ_c the contacts
    cannot produce). The result's ``mode`` says which one answered.

    Args:
        contacts: the active contacts.
        kinds: contact constraint kinds (None = all), see
            :func:`ecmp_viz.geometry.constraints.contact_inequalities`.
        weights: task weights.
        violation_tol: tolerance on the contact inequalities (in the
            constraint's own units, N or N·m) above which the result is
            "inaccurate".
        equalities: "hard" (hard first, residual on infeasibility) or
            "residual" (always the residual layout, the paper's weighting).
        snap_m: when e_ankle lands within this distance of e_nom (and the
            e_z/τ_c tasks are met exactly), test whether e_nom itself is
            feasible (an equality-constrained QP) and return it if so: the
            regularisation Q_r otherwise biases e_ankle off a feasible e_nom
            by up to ~1e-4 m, which would blur the nominal phase of eq. (74).
            0 disables the test (pure eq. 64).
    """

    def __init__(
        self,
        contacts: tuple[Contact, ...],
        kinds: tuple[str, ...] | None = None,
        weights: AnkleQpWeights | None = None,
        violation_tol: float = 1e-3,
        equalities: Literal["hard", "residual"] = "hard",
        snap_m: float = 1e-3,
    ) -> None:
        contacts = tuple(contacts)
        if not contacts:
            raise AnkleQpError("contacts", "the ankle QP needs at least one contact")
        if equalities not in ("hard", "residual"):
            raise AnkleQpError("equalities", f"must be hard|residual, got {equalities!r}")
        self.contacts = contacts
        self.kinds = kinds
        self.weights = weights or AnkleQpWeights()
        self.violation_tol = float(violation_tol)
        self.equalities = equalities
        self.snap_m = float(snap_m)
        blocks, rhs, slices = [], [], []
        start = 0
        for c in contacts:
            A_i, b_i = contact_inequalities(c, kinds)
            blocks.append(A_i)
            rhs.append(b_i)
            slices.append(slice(start, start + c.wrench_dim))
            start += c.wrench_dim
        self.slices = tuple(slices)
        n = start
        self.n = n
        m = sum(a.shape[0] for a in blocks)
        self.m = m
        self.A_ineq = np.zeros((m, n))
        row = 0
        for A_i, s in zip(blocks, slices, strict=True):
            self.A_ineq[row : row + A_i.shape[0], s] = A_i
            row += A_i.shape[0]
        self.b_ineq = np.concatenate(rhs)
        # S: e_xy = x_xy − S u ; Z: e_z = x_z − Z u ; force columns / torque columns.
        self.S = np.zeros((2, n))
        self.Z = np.zeros(n)
        fcols: list[int] = []
        for s in slices:
            self.S[0, s.start] = 1.0
            self.S[1, s.start + 1] = 1.0
            self.Z[s.start + 2] = 1.0
            fcols.extend(range(s.start, s.start + 3))
        self._fcols = np.array(fcols)
        self._positions = np.array([c.position for c in contacts])
        # equality block [Z; G_τ(x)] on u (G_τ's force columns change with x).
        self._Ceq = np.zeros((4, n))
        self._Ceq[0] = self.Z
        for c, s in zip(contacts, slices, strict=True):
            if c.wrench_dim == 6:
                self._Ceq[1:4, s.start + 3 : s.start + 6] = np.eye(3)
        w = self.weights
        self._fx = np.array([sl.start for sl in slices])
        self._fy, self._fz = self._fx + 1, self._fx + 2
        fxy = np.concatenate([self._fx, self._fy])
        axis = np.r_[np.zeros(len(slices), int), np.ones(len(slices), int)]
        self._ix, self._iy = np.meshgrid(fxy, fxy, indexing="ij")
        self._ax, self._ay = np.meshgrid(axis, axis, indexing="ij")
        self._M = np.zeros((2, 2))
        pc = len(slices)
        src = np.arange(pc) * 3
        self._tau_rows = np.repeat([1, 1, 2, 2, 3, 3], pc)
        self._tau_cols = np.concatenate(
            [self._fy, self._fz, self._fx, self._fz, self._fx, self._fy]
        )
        self._tau_src = np.concatenate([src + 2, src + 1, src + 2, src, src + 1, src])
        self._tau_sign = np.repeat([1.0, -1.0, -1.0, 1.0, 1.0, -1.0], pc)
        self._reg_xy = 2.0 * w.regularization * np.eye(len(fxy))
        self._Hu = 2.0 * w.regularization * np.eye(n)
        # hard layout: y = u
        self._hard = _Layout(
            H=np.zeros((n, n)),
            f=np.zeros(n),
            A=np.vstack([self.A_ineq, self._Ceq]),
            bu=np.zeros(m + 4),
            bl=np.full(m + 4, -_INF),
            sense=np.r_[np.zeros(m, np.int32), np.full(4, _EQ, np.int32)],
        )
        # residual layout: y = [u, r_z, r_τ]
        A_soft = np.zeros((m + 4, n + 4))
        A_soft[:m, :n] = self.A_ineq
        A_soft[m:, :n] = self._Ceq
        A_soft[m:, n:] = np.eye(4)
        H_soft = np.zeros((n + 4, n + 4))
        H_soft[n, n] = 2.0 * w.vertical
        H_soft[n + 1 :, n + 1 :] = 2.0 * w.torque * np.eye(3)
        self._soft = _Layout(
            H=H_soft,
            f=np.zeros(n + 4),
            A=A_soft,
            bu=np.zeros(m + 4),
            bl=np.full(m + 4, -_INF),
            sense=np.r_[np.zeros(m, np.int32), np.full(4, _EQ, np.int32)],
        )
        # nominal check: min Q_r ‖u‖² s.t. contacts, e_z, τ_c and e_xy = e_nom (all hard)
        self._check = _Layout(
            H=2.0 * w.regularization * np.eye(n),
            f=np.zeros(n),
            A=np.vstack([self.A_ineq, self._Ceq, self.S]),
            bu=np.zeros(m + 6),
            bl=np.full(m + 6, -_INF),
            sense=np.r_[np.zeros(m, np.int32), np.full(6, _EQ, np.int32)],
        )
        # the hard layout holds the shared per-tick data (:meth:`_fill_common`)
        hard = self._hard
        hard.H[:] = self._Hu
        self._Hu = hard.H
        self._Hu_flat = hard.H.reshape(-1)
        self._fu = hard.f
        hard.A[m:] = self._Ceq
        self._Ceq = hard.A[m:]
        self._reg2 = 2.0 * w.regularization
        self._pc = pc
        self._fxy = fxy
        # (f_x, f_y) block of Hu: flat indices and which of (h00 + r, h00, h01, h10,
        # h11 + r, h11) goes where
        k_xy = len(fxy)
        sel = np.empty((k_xy, k_xy), dtype=np.intp)
        for i in range(k_xy):
            for j in range(k_xy):
                a, b = int(axis[i]), int(axis[j])
                if a == b:
                    sel[i, j] = (0 if i == j else 1) if a == 0 else (4 if i == j else 5)
                else:
                    sel[i, j] = 2 if a == 0 else 3
        self._blk_flat = (self._ix * n + self._iy).reshape(-1)
        self._blk_sel = sel.reshape(-1)
        self._positions_list = [tuple(float(x) for x in c.position) for c in contacts]
        rows_c: list[int] = []
        cols_c: list[int] = []
        for fx, fy, fz in zip(self._fx.tolist(), self._fy.tolist(), self._fz.tolist(), strict=True):
            rows_c += (1, 1, 2, 2, 3, 3)
            cols_c += (fy, fz, fx, fz, fx, fy)
        self._tau_rows_c = np.array(rows_c, dtype=np.intp)
        self._tau_cols_c = np.array(cols_c, dtype=np.intp)
        self._rhs = self._hard.bu[m:]
        # what the last fill wrote (blocks that did not change are not rewritten)
        self._filled = False
        self._last_m: tuple[float, float, float, float] | None = None
        self._last_rows: tuple[float, ...] | None = None
        self._h_version = 0  # bumped when the Hessian block changes
        self.solves = 0
        self.failures = 0
        self.residual_solves = 0
        self.nominal_checks = 0

    # -- build: this tick's data, in place ----------------------------------
    def _fill_common(self, p: _Inputs) -> tuple[FloatArray, FloatArray]:
        """Write the tick's cost and τ_c rows into the hard layout (which holds the shared
        data: ``H = Hu``, ``f = fu``, ``A[m:] = [Z; G_τ]``, bounds ``[m:] = rhs``).

        Scalar arithmetic for the 2-vectors (the same IEEE operations as the numpy
        expressions in the comments); blocks equal to the last fill's are not rewritten
        (the boundary solve of a tick repeats the CoM, e_z and τ_c of the ankle solve).
        """
        w = self.weights
        com = p.com
        c0, c1, c2 = com.tolist()
        # cost(u) = Q1 ‖e_nom − x + S u‖² + Q4 (d·(e_d − x + S u))² + Q_r ‖u‖²
        e = w.ecmp
        n0, n1 = p.e_nom.tolist()
        g0, g1 = e * (n0 - c0), e * (n1 - c1)  # g = Q1 (e_nom − x_xy)
        d = p.d
        if d is not None:
            o = w.orthogonal
            d0, d1 = d.tolist()
            # M = Q1 I + Q4 d dᵀ, entry by entry as ``M += Q4 np.outer(d, d)``
            m00, m01 = e + o * (d0 * d0), 0.0 + o * (d0 * d1)
            m10, m11 = 0.0 + o * (d1 * d0), e + o * (d1 * d1)
            s_ = o * float(d @ (p.e_des - com[:2]))  # g += (Q4 d·(e^d − x_xy)) d
            g0, g1 = g0 + s_ * d0, g1 + s_ * d1
            key = (m00, m01, m10, m11)
        else:
            m00, m01, m10, m11 = e, 0.0, 0.0, e
            key = None
        # S is a column selection: Sᵀ M S only touches the (f_x, f_y) entries (2 M, + 2 Q_r
        # on the diagonal)
        if key != self._last_m or not self._filled:
            r2 = self._reg2
            h00, h01, h10, h11 = 2.0 * m00, 2.0 * m01, 2.0 * m10, 2.0 * m11
            self._Hu_flat[self._blk_flat] = np.array((h00 + r2, h00, h01, h10, h11 + r2, h11))[
                self._blk_sel
            ]
            self._last_m = key
            self._h_version += 1
        pc = self._pc
        self._fu[self._fxy] = [2.0 * g0] * pc + [2.0 * g1] * pc
        # τ_c rows: Σ −[x − x_i]× u_f + u_τ = k τ_c_cmd; entries ±(x − x_i)
        k = p.k
        t0, t1, t2 = p.tau_c_cmd.tolist()
        rows_key = (c0, c1, c2, p.e_z_cmd, k, t0, t1, t2)
        if rows_key != self._last_rows or not self._filled:
            vals: list[float] = []
            for x0, x1, x2 in self._positions_list:
                r0, r1, r2_ = c0 - x0, c1 - x1, c2 - x2
                vals += (r2_, -r1, -r2_, r0, r1, -r0)
            self._Ceq[self._tau_rows_c, self._tau_cols_c] = vals
            rhs = [c2 - p.e_z_cmd, k * t0, k * t1, k * t2]
            m = self.m
            self._hard.bu[m:] = rhs
            self._hard.bl[m:] = rhs
            self._last_rows = rows_key
            self._filled = True
        return self._fu, self._rhs

    def _contact_bounds(self, lay: _Layout, k: float) -> None:
        """The contact rows' upper bounds ``k b`` of a layout (k = b²/m: constant in a run,
        so rewritten only when it changes)."""
        if lay.k != k:
            lay.bu[: self.m] = k * self.b_ineq
            lay.k = k

    def _solve_layout(
        self, lay: _Layout, soft: bool, fu: FloatArray, rhs: FloatArray, p: _Inputs
    ) -> tuple[FloatArray | None, int, int]:
        """The one solve path of every layout: daqp (warm-started), finite check; on a
        failure the layout's workspace is dropped (rebuilt and cold next time)."""
        n, m = self.n, self.m
        self._contact_bounds(lay, p.k)
        if lay is self._check:
            lay.A[m : m + 4] = self._Ceq
            lay.bu[m : m + 4] = rhs
            lay.bl[m : m + 4] = rhs
            lay.bu[m + 4 :] = p.com[:2] - p.e_nom
            lay.bl[m + 4 :] = lay.bu[m + 4 :]
        elif soft:
            if lay.h_version != self._h_version:
                lay.H[:n, :n] = self._Hu
            lay.f[:n] = fu
            lay.A[m:, :n] = self._Ceq
            lay.bu[m:] = rhs
            lay.bl[m:] = rhs
        # the hard layout's arrays are the shared data (:meth:`_fill_common`)
        try:
            if lay.model is None:
                lay.model = daqp.Model()
                flag = lay.model.setup(lay.H, lay.f, lay.A, lay.bu, lay.bl, lay.sense)
                flag = flag[0] if isinstance(flag, tuple) else flag
                if flag < 0:
                    lay.model = None
                    return None, flag, 0
            elif lay is self._check:  # its H and f are constant: only A and the bounds move
                lay.model.update(A=lay.A, bupper=lay.bu, blower=lay.bl)
            elif lay.h_version == self._h_version:  # H as at this layout's last update
                lay.model.update(f=lay.f, A=lay.A, bupper=lay.bu, blower=lay.bl)
            else:
                lay.model.update(H=lay.H, f=lay.f, A=lay.A, bupper=lay.bu, blower=lay.bl)
            lay.h_version = self._h_version
            y, _fval, exitflag, info = lay.model.solve()
        except Exception:  # noqa: BLE001 - a numerical failure must not crash the loop
            lay.model = None
            return None, -100, 0
        iters = int(info["iterations"])
        # a finite sum means finite entries; only an overflowing sum needs the full test
        if exitflag < 0 or not (math.isfinite(_add(y)) or np.all(np.isfinite(y))):
            lay.model = None  # rebuild (and forget the warm start) next time
            return None, exitflag, iters
        return y[:n] if soft else y, exitflag, iters

    def build(
        self,
        com_m: ArrayLike,
        b_s: float,
        mass_kg: float,
        e_nom_xy: ArrayLike,
        e_desired_xy: ArrayLike,
        direction_xy: ArrayLike | None,
        e_z_cmd_m: float,
        tau_c_cmd_nm: ArrayLike,
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, NDArray[np.int32]]:
        """The hard layout's QP of this tick, ``(H, f, A, bu, bl, sense)`` on u = k w.

        Filled in place (valid until the next build or solve); arguments as
        :meth:`solve`. :func:`ecmp_viz.control.ankle_qp_reference.build_reference`
        assembles the same matrices plainly.
        """
        p = _inputs(
            com_m, b_s, mass_kg, e_nom_xy, e_desired_xy, direction_xy, e_z_cmd_m, tau_c_cmd_nm
        )
        self._fill_common(p)
        lay = self._hard
        self._contact_bounds(lay, p.k)
        return lay.H, lay.f, lay.A, lay.bu, lay.bl, lay.sense

    def solve(
        self,
        com_m: ArrayLike,
        b_s: float,
        mass_kg: float,
        e_nom_xy: ArrayLike,
        e_desired_xy: ArrayLike,
        direction_xy: ArrayLike | None,
        e_z_cmd_m: float,
        tau_c_cmd_nm: ArrayLike,
    ) -> AnkleQpResult:
        """Solve eq. (64) for this tick.

        Args:
            com_m: CoM x (3,) [m].
            b_s: DCM time constant [s].
            mass_kg: total mass [kg].
            e_nom_xy: nominal eCMP (eq. 63) [m].
            e_desired_xy: desired eCMP e^d [m].
            direction_xy: d of the orthogonal task (see
                :func:`orthogonal_direction`), or None to drop the task.
            e_z_cmd_m: commanded vertical eCMP [m].
            tau_c_cmd_nm: commanded torque about the CoM (3,) [N·m].

        Returns:
            An :class:`AnkleQpResult`; a failed solve has status "failed"
            (never raises for numerical failure).

        Raises:
            AnkleQpError: malformed input.
        """
        p = _inputs(
            com_m, b_s, mass_kg, e_nom_xy, e_desired_xy, direction_xy, e_z_cmd_m, tau_c_cmd_nm
        )
        t0 = time.perf_counter()
        fu, rhs = self._fill_common(p)
        u, iters, mode = None, 0, "hard"
        if self.equalities == "hard":
            u, _flag, iters = self._solve_layout(self._hard, False, fu, rhs, p)
        if u is None:
            mode = "residual"
            self.residual_solves += 1
            u, _flag, it2 = self._solve_layout(self._soft, True, fu, rhs, p)
            iters += it2
        snapped = False
        e_xy = None
        if u is not None and mode == "hard" and self.snap_m > 0.0:
            e_xy = p.com[:2] - self.S.dot(u)  # e_ankle (eq. 65), also the result's
            gap = p.e_nom - e_xy
            if 0.0 < float(np.hypot(gap[0], gap[1])) <= self.snap_m:
                self.nominal_checks += 1
                u_nom, _flag, it3 = self._solve_layout(self._check, False, fu, rhs, p)
                iters += it3
                if u_nom is not None:
                    u, snapped = u_nom, True
        dt = time.perf_counter() - t0
        self.solves += 1
        if u is None:
            self.failures += 1
            return _failed(self.n, dt, iters)
        return self._result(u, p, dt, iters, "daqp", mode, snapped, e_xy)

    def _result(
        self,
        u: FloatArray,
        p: _Inputs,
        dt: float,
        iters: int,
        solver: str,
        mode: str,
        nominal: bool = False,
        e_xy: FloatArray | None = None,
    ) -> AnkleQpResult:
        """Residuals of a scaled solution u = k w (uses the current τ_c rows); ``nominal``:
        u is the nominal check's, e_ankle is e_nom itself (``nominal_feasible``);
        ``e_xy``: x_xy − S u when the caller has it already."""
        wrench = u / p.k
        if nominal:
            e = p.e_nom.copy()
        else:
            e = p.com[:2] - self.S.dot(u) if e_xy is None else e_xy  # .dot: gemv of @
        ceq = self._Ceq.dot(u)
        e_z = p.com[2] - ceq[0]
        tau = ceq[1:] / p.k
        # ndarray.max without its Python wrapper (the same reduction)
        viol = max(0.0, float(_max(self.A_ineq.dot(wrench) - self.b_ineq)))
        status: Status = "solved" if viol <= self.violation_tol else "inaccurate"
        return AnkleQpResult(
            e_ankle_xy=e,
            wrench=wrench,
            status=status,
            e_z_residual_m=float(e_z - p.e_z_cmd),
            tau_c_residual_nm=tau - p.tau_c_cmd,
            max_violation=viol,
            iterations=iters,
            solve_time_s=dt,
            solver=solver,
            mode=mode,
            nominal_feasible=nominal,
        )


@dataclass
class _Layout:
    """Mutable DAQP data of one layout (private, owned by one AnkleQp)."""

    H: FloatArray
    f: FloatArray
    A: FloatArray
    bu: FloatArray
    bl: FloatArray
    sense: NDArray[np.int32]
    model: daqp.Model | None = None
    k: float = math.nan  # the k of the contact rows' bounds in ``bu``
    h_version: int = -1  # the AnkleQp Hessian version the model was last given


def _failed(n: int, dt: float, iters: int) -> AnkleQpResult:
    nan2 = np.full(2, np.nan)
    return AnkleQpResult(
        nan2, np.full(n, np.nan), "failed", math.nan, np.full(3, np.nan), math.inf, iters, dt
    )
