"""Contact types: rectangular surface contacts and point contacts (paper sec. 2.2).

Both are frozen dataclasses that copy, freeze and validate their inputs on
construction; a bad value raises :class:`~ecmp_viz.errors.InvalidContactError`
naming the contact and the field.

Conventions: world frame z up, SI units. ``R_world_contact`` has the columns
(t_x, t_y, n): the two edge directions of the rectangle and the contact normal,
which points away from the environment (towards the robot).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Union

import numpy as np

from ecmp_viz.errors import InvalidContactError

#: ``np.add.reduce`` without the ``ndarray.sum`` wrapper (finite tests of the hot path).
_add = np.add.reduce

_ROT_TOL = 1e-6


def _frozen(name: str, fld: str, value: object, shape: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidContactError(name, fld, f"not a numeric array ({exc})") from None
    if arr.shape != shape:
        raise InvalidContactError(name, fld, f"expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidContactError(name, fld, "contains NaN or infinity")
    arr.setflags(write=False)
    return arr


def _finite(name: str, fld: str, value: object) -> float:
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InvalidContactError(name, fld, f"not a number: {value!r}") from None
    if not math.isfinite(x):
        raise InvalidContactError(name, fld, "is NaN or infinite")
    return x


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _rigid_motion(name: str, R: object, t: object) -> tuple[np.ndarray, np.ndarray]:
    """Check a rigid motion (R a rotation, t a finite 3-vector) for ``transformed``."""
    R = np.asarray(R, dtype=float)
    t = np.asarray(t, dtype=float)
    # scalar arithmetic on the 12 numbers: this runs once per contact per control tick
    if R.shape != (3, 3) or t.shape != (3,) or not math.isfinite(_add(R, None) + _add(t)):
        raise InvalidContactError(name, "rotation", "transform needs a finite 3x3 R and 3-vector t")
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    gram = (  # the entries of Rᵀ R − I (upper triangle)
        a * a + d * d + g * g - 1.0,
        b * b + e * e + h * h - 1.0,
        c * c + f * f + i * i - 1.0,
        a * b + d * e + g * h,
        a * c + d * f + g * i,
        b * c + e * f + h * i,
    )
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if max(map(abs, gram)) > _ROT_TOL or det < 0:
        raise InvalidContactError(name, "rotation", "transform R is not a rotation matrix")
    return R, t


def tangent_frame(normal: np.ndarray) -> np.ndarray:
    """Frame [t1, t2, n] of a point contact: t1 = normalize(z × n), x if n is vertical."""
    n = normal / np.linalg.norm(normal)
    t1 = np.cross(np.array([0.0, 0.0, 1.0]), n)
    if np.linalg.norm(t1) < 1e-9:
        t1 = np.array([1.0, 0.0, 0.0])
    t1 = t1 / np.linalg.norm(t1)
    t2 = np.cross(n, t1)
    return np.column_stack([t1, t2, n])


@dataclass(frozen=True)
class SurfaceContact:
    """A flat rectangular contact (a foot sole), paper eqs. (2)-(9).

    Attributes:
        name: contact name (used in error messages and outputs).
        position: x_i, centre of the rectangle in the world [m], shape (3,).
        R_world_contact: rotation contact -> world, columns (t_x, t_y, n), shape (3, 3).
        half_length_x: p_x^max, half the rectangle's length along t_x [m].
        half_length_y: p_y^max, half the rectangle's width along t_y [m].
        mu: Coulomb friction coefficient μ (the pyramid uses μ~ = μ/√2).
        f_min: minimum normal force f_⊥^min [N] (eq. 2).
        cop_bounds: optional reduced CoP area (x_min, x_max, y_min, y_max) [m] in the
            contact frame, inside the rectangle (experiment #2 limits p_x to ±0.05 m).
            The rotational-friction rows (eqs. 6-9) always use the full rectangle.
    """

    name: str
    position: np.ndarray
    R_world_contact: np.ndarray
    half_length_x: float
    half_length_y: float
    mu: float
    f_min: float = 0.0
    cop_bounds: tuple[float, float, float, float] | None = None
    kind: str = field(default="surface", init=False)

    def __post_init__(self) -> None:
        name = str(self.name)
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "position", _frozen(name, "position", self.position, (3,)))
        R = _frozen(name, "rotation", self.R_world_contact, (3, 3))
        if np.abs(R.T @ R - np.eye(3)).max() > _ROT_TOL or np.linalg.det(R) < 0:
            raise InvalidContactError(
                name, "rotation", "is not a rotation matrix (R^T R != I or det < 0)"
            )
        object.__setattr__(self, "R_world_contact", R)
        for fld in ("half_length_x", "half_length_y"):
            v = _finite(name, fld, getattr(self, fld))
            if v <= 0.0:
                raise InvalidContactError(name, fld, f"must be > 0 (zero-area rectangle), got {v}")
            object.__setattr__(self, fld, v)
        mu = _finite(name, "mu", self.mu)
        if mu < 0.0:
            raise InvalidContactError(name, "mu", f"must be >= 0, got {mu}")
        object.__setattr__(self, "mu", mu)
        f_min = _finite(name, "f_min", self.f_min)
        if f_min < 0.0:
            raise InvalidContactError(name, "f_min", f"must be >= 0, got {f_min}")
        object.__setattr__(self, "f_min", f_min)
        if self.cop_bounds is not None:
            cb = tuple(_finite(name, "cop_bounds", v) for v in self.cop_bounds)
            if len(cb) != 4:
                raise InvalidContactError(name, "cop_bounds", "needs (x_min, x_max, y_min, y_max)")
            x0, x1, y0, y1 = cb
            hx, hy = self.half_length_x, self.half_length_y
            eps = 1e-12
            if not (-hx - eps <= x0 < x1 <= hx + eps and -hy - eps <= y0 < y1 <= hy + eps):
                raise InvalidContactError(
                    name,
                    "cop_bounds",
                    f"must satisfy -hx <= x_min < x_max <= hx and "
                    f"-hy <= y_min < y_max <= hy, got {cb}",
                )
            object.__setattr__(self, "cop_bounds", cb)

    @property
    def normal(self) -> np.ndarray:
        """Contact normal n (world), pointing away from the environment."""
        return self.R_world_contact[:, 2]

    @property
    def mu_tilde(self) -> float:
        """Pyramid friction parameter μ~ = μ/√2 (sec. 2.2)."""
        return self.mu / math.sqrt(2.0)

    @property
    def wrench_dim(self) -> int:
        return 6

    @property
    def cop_box(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the allowed CoP in the contact frame [m]."""
        if self.cop_bounds is not None:
            return self.cop_bounds
        return (-self.half_length_x, self.half_length_x, -self.half_length_y, self.half_length_y)

    @property
    def corners_world(self) -> np.ndarray:
        """The rectangle's four corners in the world [m], CCW about n, shape (4, 3)."""
        hx, hy = self.half_length_x, self.half_length_y
        local = np.array([[hx, hy, 0.0], [-hx, hy, 0.0], [-hx, -hy, 0.0], [hx, -hy, 0.0]])
        return self.position + local @ self.R_world_contact.T

    @property
    def cop_corners_world(self) -> np.ndarray:
        """Corners of the allowed CoP area (``cop_box``) in the world [m], shape (4, 3)."""
        x0, x1, y0, y1 = self.cop_box
        local = np.array([[x1, y1, 0.0], [x0, y1, 0.0], [x0, y0, 0.0], [x1, y0, 0.0]])
        return self.position + local @ self.R_world_contact.T

    def with_mu(self, mu: float) -> SurfaceContact:
        """A copy with another friction coefficient."""
        return SurfaceContact(
            self.name,
            self.position,
            self.R_world_contact,
            self.half_length_x,
            self.half_length_y,
            mu,
            self.f_min,
            self.cop_bounds,
        )

    def transformed(self, R: np.ndarray, t: np.ndarray) -> SurfaceContact:
        """The contact moved by the rigid motion p -> R p + t.

        Hot path (once per contact per control tick): only the motion is checked; the
        other fields were validated when this contact was made.
        """
        R, t = _rigid_motion(self.name, R, t)
        new = object.__new__(SurfaceContact)
        new.__dict__.update(self.__dict__)  # name, sizes, mu, f_min, cop_bounds, kind
        object.__setattr__(new, "position", _readonly(R @ self.position + t))
        object.__setattr__(new, "R_world_contact", _readonly(R @ self.R_world_contact))
        return new


@dataclass(frozen=True)
class PointContact:
    """A point contact (a hand on a bar): force only, no torque (DESIGN.md contract 2).

    Its frame is [t1, t2, n] with t1 = normalize(z × n). The normal force is
    bounded, f_n_min <= n·f <= f_n_max (f_n_min < 0 allows pulling, a grasp).
    With ``mu=None`` (force closure) |t1·f|, |t2·f| <= f_t_max; with a number the
    friction pyramid |t·f| <= μ~ n·f and n·f >= 0 hold as well.

    Attributes:
        name: contact name.
        position: contact point in the world [m], shape (3,).
        normal: contact normal (normalised on construction), shape (3,).
        f_n_min: lower bound of the normal force [N].
        f_n_max: upper bound of the normal force [N].
        mu: friction coefficient, or None for a force-closure grasp.
        f_t_max: bound of each tangential force component [N].
    """

    name: str
    position: np.ndarray
    normal: np.ndarray
    f_n_min: float
    f_n_max: float
    mu: float | None = None
    f_t_max: float = 35.0
    kind: str = field(default="point", init=False)

    def __post_init__(self) -> None:
        name = str(self.name)
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "position", _frozen(name, "position", self.position, (3,)))
        n = _frozen(name, "normal", self.normal, (3,))
        nn = float(np.linalg.norm(n))
        if nn < 1e-9:
            raise InvalidContactError(name, "normal", "must be a non-zero vector")
        n = n / nn
        n.setflags(write=False)
        object.__setattr__(self, "normal", n)
        lo = _finite(name, "f_n_min", self.f_n_min)
        hi = _finite(name, "f_n_max", self.f_n_max)
        if lo > hi:
            raise InvalidContactError(name, "f_n_min", f"f_n_min ({lo}) > f_n_max ({hi})")
        object.__setattr__(self, "f_n_min", lo)
        object.__setattr__(self, "f_n_max", hi)
        if self.mu is not None:
            mu = _finite(name, "mu", self.mu)
            if mu < 0.0:
                raise InvalidContactError(name, "mu", f"must be >= 0 or null, got {mu}")
            if hi < 0.0:
                raise InvalidContactError(name, "f_n_max", "must be >= 0 for a frictional contact")
            object.__setattr__(self, "mu", mu)
        ft = _finite(name, "f_t_max", self.f_t_max)
        if ft < 0.0:
            raise InvalidContactError(name, "f_t_max", f"must be >= 0, got {ft}")
        object.__setattr__(self, "f_t_max", ft)

    @property
    def R_world_contact(self) -> np.ndarray:
        """Columns (t1, t2, n)."""
        return tangent_frame(self.normal)

    @property
    def wrench_dim(self) -> int:
        return 3

    def with_mu(self, mu: float | None) -> PointContact:
        """A copy with another friction coefficient."""
        return PointContact(
            self.name, self.position, self.normal, self.f_n_min, self.f_n_max, mu, self.f_t_max
        )

    def transformed(self, R: np.ndarray, t: np.ndarray) -> PointContact:
        """The contact moved by the rigid motion p -> R p + t.

        Note: for a rotation about z the tangent frame rotates with the normal
        (t1 = z × n), so the force-closure box is invariant.
        """
        R, t = _rigid_motion(self.name, R, t)
        new = object.__new__(PointContact)
        new.__dict__.update(self.__dict__)  # name, force limits, mu, kind
        object.__setattr__(new, "position", _readonly(R @ self.position + t))
        object.__setattr__(new, "normal", _readonly(R @ self.normal))
        return new


Contact = Union[SurfaceContact, PointContact]
