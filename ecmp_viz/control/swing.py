"""Swing-foot trajectories that can be retargeted mid-swing (paper sec. 5.2.1).

The paper recomputes the swing-leg reference at every tick from the touchdown
target p_T that the step strategy (eq. 78) moves. Here:

- horizontally, a quintic from the *current reference state* (p, ṗ, p̈) to
  (p_T, 0, 0) at t_1 − m (m = ``xy_margin_s``, the foot is horizontally at rest
  for the last m of the descent, so it does not land sliding), so a retarget
  keeps the reference C² continuous;
- vertically, z(s) = z_0 + (z_T − δ − z_0) β(s) + h · 64 s³ (1 − s)³ with
  s = (t − t_0)/(t_1 − t_0), β(s) = 10 s³ − 15 s⁴ + 6 s⁵: zero velocity and
  acceleration at lift-off and touchdown, apex clearance h at mid-swing (the
  bump is 1 at s = ½), ending δ below the ground so that the foot meets it
  (the controller switches to contact on the measured force).

The sole stays level (R = I) during the swing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ecmp_viz.errors import EcmpVizError

FloatArray = NDArray[np.float64]
_max, _min = np.maximum.reduce, np.minimum.reduce


class SwingError(EcmpVizError, ValueError):
    """Bad swing timing or geometry."""


def quintic_coefficients(
    p0: ArrayLike,
    v0: ArrayLike,
    a0: ArrayLike,
    p1: ArrayLike,
    v1: ArrayLike,
    a1: ArrayLike,
    T: float,
) -> FloatArray:
    """Coefficients c (6, d) of p(τ) = Σ c_i τ^i meeting (p, v, a) at τ = 0 and τ = T.

    Closed form of the 3×3 end-condition system (standard minimum-jerk boundary
    solution); ``tests/test_sim_walk_swing.py`` checks it against a linear solve.
    Evaluated per coordinate in Python floats (:func:`_quintic_1d`: the same IEEE
    operations, in the same order, as the vectorised expression; ~10x cheaper for d ≤ 3).
    """
    if not (math.isfinite(T) and T > 0.0):
        raise SwingError(f"quintic: duration must be > 0, got {T!r}")
    cols = [_floats(x) for x in (p0, v0, a0, p1, v1, a1)]
    n = max(len(c) for c in cols)
    cols = [c * n if len(c) == 1 else c for c in cols]  # broadcast a scalar
    T = float(T)
    c0, c1, c2, c3, c4, c5 = cols
    per = [
        _quintic_1d(p0_, v0_, a0_, p1_, v1_, a1_, T)
        for p0_, v0_, a0_, p1_, v1_, a1_ in zip(c0, c1, c2, c3, c4, c5, strict=True)
    ]
    return np.array(per, dtype=float).T.copy()


def _floats(x: ArrayLike) -> list[float]:
    """``x`` as a flat list of floats (a scalar: one)."""
    if type(x) is float:
        return [x]
    if type(x) is np.ndarray and x.ndim == 1 and x.dtype == np.float64:
        return x.tolist()  # type: ignore[no-any-return]
    return np.atleast_1d(np.asarray(x, float)).tolist()  # type: ignore[no-any-return]


def _quintic_1d(
    p0: float, v0: float, a0: float, p1: float, v1: float, a1: float, T: float
) -> tuple[float, float, float, float, float, float]:
    """One coordinate of :func:`quintic_coefficients`."""
    c0, c1, c2 = p0, v0, 0.5 * a0
    h = p1 - (c0 + c1 * T + c2 * T * T)
    dv = v1 - (c1 + 2.0 * c2 * T)
    da = a1 - 2.0 * c2
    c3 = (10.0 * h - 4.0 * dv * T + 0.5 * da * T * T) / T**3
    c4 = (-15.0 * h + 7.0 * dv * T - da * T * T) / T**4
    c5 = (6.0 * h - 3.0 * dv * T + 0.5 * da * T * T) / T**5
    return c0, c1, c2, c3, c4, c5


def _poly(c: FloatArray, tau: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    pw = np.array([1.0, tau, tau**2, tau**3, tau**4, tau**5])
    dpw = np.array([0.0, 1.0, 2 * tau, 3 * tau**2, 4 * tau**3, 5 * tau**4])
    ddpw = np.array([0.0, 0.0, 2.0, 6 * tau, 12 * tau**2, 20 * tau**3])
    return pw @ c, dpw @ c, ddpw @ c


@dataclass(frozen=True)
class SwingTrajectory:
    """One swing from lift-off (t_0, p_0) to touchdown (t_1, target).

    Attributes:
        t0_s, t1_s: lift-off and touchdown times [s].
        start_m: sole position at lift-off (3,) [m].
        target_m: touchdown target (3,) [m] (z = ground height there).
        height_m: apex clearance h [m].
        land_depth_m: δ, how far below the target the reference ends [m].
        ta_s: start time of the horizontal quintic (t_0, or the last retarget).
        coef_xy: (6, 2) horizontal quintic coefficients in τ = t − ta.
        xy_margin_s: the horizontal motion ends this long before touchdown [s].
    """

    t0_s: float
    t1_s: float
    start_m: FloatArray
    target_m: FloatArray
    height_m: float
    land_depth_m: float
    ta_s: float
    coef_xy: FloatArray
    xy_margin_s: float = 0.0

    @property
    def t_xy_end_s(self) -> float:
        """When the horizontal motion ends (t_1 − margin) [s]."""
        return self.t1_s - self.xy_margin_s

    @classmethod
    def plan(
        cls,
        t0_s: float,
        t1_s: float,
        start_m: ArrayLike,
        target_m: ArrayLike,
        height_m: float = 0.06,
        land_depth_m: float = 0.004,
        xy_margin_s: float = 0.1,
    ) -> SwingTrajectory:
        """A swing at rest at both ends (margin capped at a fifth of the swing)."""
        if not t1_s > t0_s:
            raise SwingError(f"swing: touchdown {t1_s} must follow lift-off {t0_s}")
        p0 = np.array(start_m, float).reshape(3)
        pt = np.array(target_m, float).reshape(3)
        z = np.zeros(2)
        margin = min(float(xy_margin_s), 0.2 * (t1_s - t0_s))
        c = quintic_coefficients(p0[:2], z, z, pt[:2], z, z, t1_s - margin - t0_s)
        return cls(
            float(t0_s),
            float(t1_s),
            p0,
            pt,
            float(height_m),
            float(land_depth_m),
            t0_s,
            c,
            margin,
        )

    def sample(self, t_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(p, ṗ, p̈) of the sole reference at ``t_s`` (held at the ends) [m, m/s, m/s²].

        The arrays are read-only; the last float time's sample is kept (a tick asks
        for it up to three times: step adjustment, gait output, swing task).
        """
        last = self.__dict__.get("_last_sample")
        if last is not None and last[0] == t_s and type(t_s) is float:
            return last[1]  # type: ignore[no-any-return]
        out = self._sample(t_s)
        for a in out:
            a.setflags(write=False)
        if type(t_s) is float:
            object.__setattr__(self, "_last_sample", (t_s, out))
        return out

    def _sample(self, t_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        t = min(max(float(t_s), self.t0_s), self.t1_s)
        pxy, vxy, axy = _poly(self.coef_xy, min(t, self.t_xy_end_s) - self.ta_s)
        if t >= self.t_xy_end_s:
            vxy, axy = np.zeros(2), np.zeros(2)
        T = self.t1_s - self.t0_s
        s = (t - self.t0_s) / T
        z0, dz = self.start_m[2], self.target_m[2] - self.land_depth_m - self.start_m[2]
        beta = (10 * s**3 - 15 * s**4 + 6 * s**5, (30 * s**2 - 60 * s**3 + 30 * s**4) / T)
        dbeta2 = (60 * s - 180 * s**2 + 120 * s**3) / T**2
        bump = 64.0 * self.height_m
        u = s * (1 - s)
        zb = bump * u**3
        zb_d = bump * 3 * u**2 * (1 - 2 * s) / T
        zb_dd = bump * (6 * u * (1 - 2 * s) ** 2 - 6 * u**2) / T**2
        p = np.array([pxy[0], pxy[1], z0 + dz * beta[0] + zb])
        v = np.array([vxy[0], vxy[1], dz * beta[1] + zb_d])
        a = np.array([axy[0], axy[1], dz * dbeta2 + zb_dd])
        if t_s >= self.t1_s or t_s <= self.t0_s:
            v[:], a[:] = 0.0, 0.0
        return p, v, a

    def reachable_xy(
        self,
        t_s: float,
        max_speed_mps: float,
        max_acc_mps2: float,
        min_time_s: float = 0.03,
        samples: int = 24,
    ) -> FloatArray:
        """[[lo_x, hi_x], [lo_y, hi_y]]: the horizontal targets a :meth:`retarget` at
        ``t_s`` reaches with the new quintic's |ṗ| ≤ ``max_speed_mps`` and
        |p̈| ≤ ``max_acc_mps2`` per axis for the rest of the horizontal motion [m].

        The quintic is affine in its target, so each sampled time bounds the target
        to an interval; the box is their intersection. Where it is empty (the foot is
        already moving too fast to stop within the limits) the target of least
        squared acceleration is the only one. When no retarget is possible any more
        (less than ``min_time_s`` left) it is the current target.
        """
        t = max(float(t_s), self.t0_s)
        T = self.t_xy_end_s - t
        if T < min_time_s:
            return np.repeat(self.target_m[:2, None], 2, axis=1)
        p, v, a = _poly(self.coef_xy, t - self.ta_s)
        z = np.zeros(2)
        c_free = quintic_coefficients(p, v, a, z, z, z, T)  # target 0
        c_unit = np.array(_quintic_1d(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, float(T)))  # per metre
        tau = np.linspace(T / samples, T, samples)
        t2, t3 = tau**2, tau**3
        # d/dτ and d²/dτ² of the powers τ^0..τ^5 at the samples, row by row
        pw1 = np.empty((6, samples))
        pw1[0], pw1[1], pw1[2], pw1[3] = 0.0, 1.0, 2 * tau, 3 * t2
        pw1[4], pw1[5] = 4 * t3, 5 * tau**4
        pw2 = np.empty((6, samples))
        pw2[0], pw2[1], pw2[2] = 0.0, 0.0, 2.0
        pw2[3], pw2[4], pw2[5] = 6 * tau, 12 * t2, 20 * t3
        # d(rate)/d(target) at each sample (the same for both axes) and the rate with
        # target 0 per axis; the bounds element-wise for both axes at once (the same
        # IEEE operations per element; max/min are exact)
        cx, cy = c_free[:, 0], c_free[:, 1]
        lo = np.full(2, -np.inf)
        hi = np.full(2, np.inf)
        for pw, lim in ((pw1, max_speed_mps), (pw2, max_acc_mps2)):
            g = c_unit @ pw
            ok = np.abs(g) > 1e-12
            if not ok.any():
                continue
            f = np.array([cx @ pw, cy @ pw])  # = np.stack, without its overhead
            if ok.all():  # the usual case: no column to drop (the same arrays)
                g_ok = g
            else:
                f, g_ok = f[:, ok], g[ok]
            b1 = (-lim - f) / g_ok
            b2 = (lim - f) / g_ok
            # fmax/fmin: a NaN bound is ignored, as the builtin max/min(lo, nan) did
            lo = np.fmax(lo, _max(np.minimum(b1, b2), axis=1))
            hi = np.fmin(hi, _min(np.maximum(b1, b2), axis=1))
        box = np.empty((2, 2))
        for ax, c_ax in ((0, cx), (1, cy)):
            lo_a, hi_a = float(lo[ax]), float(hi[ax])
            if lo_a > hi_a:
                g = c_unit @ pw2
                f_a = c_ax @ pw2
                lo_a = hi_a = float(-(g @ f_a) / (g @ g))
            box[ax] = (lo_a, hi_a)
        return box

    def retarget(self, t_s: float, target_xy: ArrayLike, min_time_s: float = 0.03):
        """The swing with a new horizontal target, continuous at ``t_s`` (C² in x, y).

        Returns ``self`` when less than ``min_time_s`` of the horizontal motion
        remains (the foot can no longer follow).
        """
        t = float(t_s)
        if self.t_xy_end_s - t < min_time_s:
            return self
        p, v, a = _poly(self.coef_xy, max(t, self.t0_s) - self.ta_s)
        z = np.zeros(2)
        pt = self.target_m.copy()
        pt[:2] = np.asarray(target_xy, float)[:2]
        ta = max(t, self.t0_s)
        c = quintic_coefficients(p, v, a, pt[:2], z, z, self.t_xy_end_s - ta)
        return SwingTrajectory(
            self.t0_s,
            self.t1_s,
            self.start_m,
            pt,
            self.height_m,
            self.land_depth_m,
            ta,
            c,
            self.xy_margin_s,
        )
