"""One analysis frame: the inputs of every eCMP set (paper sec. 4.1, 4.3)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ecmp_viz.errors import InvalidFrameError
from ecmp_viz.geometry.contacts import Contact, PointContact, SurfaceContact
from ecmp_viz.spatial import GRAVITY_MPS2


def _vec(field: str, value: object, optional: bool = False) -> np.ndarray | None:
    if value is None:
        if optional:
            return None
        raise InvalidFrameError(field, "is required")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidFrameError(field, f"not a numeric vector: {value!r}") from None
    if arr.shape != (3,):
        raise InvalidFrameError(field, f"expected 3 numbers, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidFrameError(field, "contains NaN or infinity")
    arr.setflags(write=False)
    return arr


_FIELDS = ("mass", "com", "b", "e_z", "tau_c", "contacts", "dcm", "dcm_desired", "ecmp_desired")


@dataclass(frozen=True)
class Frame:
    """The state that defines the feasible eCMP sets of one instant.

    Attributes:
        mass: total mass m [kg].
        com: CoM position x [m], world, shape (3,).
        b: DCM time constant b = sqrt(Δz/g) [s].
        e_z: height of the horizontal section, the vertical eCMP [m] (world z).
        tau_c: torque about the CoM τ_c [N·m], world axes, shape (3,).
        contacts: the active contacts.
        dcm: measured DCM ξ [m] (optional; imported logs have it without a desired one).
        dcm_desired: desired DCM ξ^d [m] (optional; needs ``dcm``: the DCM error and
            the recovering set of eqs. 66–74 exist only with both).
        ecmp_desired: desired eCMP e^d [m] (optional; defaults to ξ^d − (0, 0, Δz),
            the steady state of eq. 13, when the DCM state is given).
    """

    mass: float
    com: np.ndarray
    b: float
    e_z: float
    tau_c: np.ndarray
    contacts: tuple[Contact, ...]
    dcm: np.ndarray | None = None
    dcm_desired: np.ndarray | None = None
    ecmp_desired: np.ndarray | None = None

    def __post_init__(self) -> None:
        self._check(_FIELDS)

    def _check(self, names: tuple[str, ...] | set[str]) -> None:
        """Validate (and convert) the named fields, then the DCM pairing rule."""
        for name in ("mass", "b", "e_z"):
            if name not in names:
                continue
            try:
                v = float(getattr(self, name))
            except (TypeError, ValueError):
                raise InvalidFrameError(name, f"not a number: {getattr(self, name)!r}") from None
            if not math.isfinite(v):
                raise InvalidFrameError(name, "is NaN or infinite")
            if name != "e_z" and v <= 0.0:
                raise InvalidFrameError(name, f"must be > 0, got {v}")
            object.__setattr__(self, name, v)
        for name in ("com", "tau_c"):
            if name in names:
                object.__setattr__(self, name, _vec(name, getattr(self, name)))
        for name in ("dcm", "dcm_desired", "ecmp_desired"):
            if name in names:
                object.__setattr__(self, name, _vec(name, getattr(self, name), optional=True))
        if "contacts" in names:
            contacts = tuple(self.contacts)
            for i, c in enumerate(contacts):
                if not isinstance(c, (SurfaceContact, PointContact)):
                    raise InvalidFrameError(f"contacts[{i}]", f"not a contact: {type(c).__name__}")
            names_ = [c.name for c in contacts]
            if len(set(names_)) != len(names_):
                raise InvalidFrameError("contacts", f"duplicate contact names in {names_}")
            object.__setattr__(self, "contacts", contacts)
        if self.dcm is None and self.dcm_desired is not None:
            raise InvalidFrameError("dcm", "a desired DCM needs the measured dcm")

    @classmethod
    def from_delta_z(cls, mass: float, com: object, delta_z: float, **kw: object) -> Frame:
        """Build a frame from Δz [m] instead of b (b = sqrt(Δz/g), sec. 2.3.1)."""
        if not (isinstance(delta_z, (int, float)) and math.isfinite(delta_z) and delta_z > 0):
            raise InvalidFrameError("delta_z", f"must be a number > 0, got {delta_z!r}")
        return cls(mass=mass, com=com, b=math.sqrt(delta_z / GRAVITY_MPS2), **kw)  # type: ignore[arg-type]

    @property
    def delta_z(self) -> float:
        """Δz = g b² [m]."""
        return GRAVITY_MPS2 * self.b * self.b

    @property
    def has_dcm(self) -> bool:
        """Whether the DCM *state* of eqs. (49)–(57) is known: measured and desired DCM.

        A log without a controller has ``dcm`` alone: no DCM error, no recovering set.
        """
        return self.dcm is not None and self.dcm_desired is not None

    @property
    def ecmp_desired_or_default(self) -> np.ndarray | None:
        """e^d, or ξ^d − (0, 0, Δz) when only the desired DCM is given."""
        if self.ecmp_desired is not None:
            return self.ecmp_desired
        if self.dcm_desired is None:
            return None
        return self.dcm_desired - np.array([0.0, 0.0, self.delta_z])

    def replace(self, **changes: object) -> Frame:
        """A copy with some fields changed (those validated again, as on construction;
        the others are this frame's, already validated and read-only)."""
        unknown = set(changes) - set(_FIELDS)
        if unknown:
            raise TypeError(f"Frame has no field(s) {sorted(unknown)}")
        new = object.__new__(Frame)
        new.__dict__.update(self.__dict__)
        new.__dict__.update(changes)
        new._check(set(changes))
        return new
