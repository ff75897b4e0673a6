"""Typed exceptions of ecmp-viz: one root class, each error says what is wrong.

Every error survives pickling with its fields (the live simulation's child
process hands its errors to the server over a pipe): the default
``Exception.__reduce__`` would call ``cls(*args)``, i.e. ``__init__`` with the
formatted message only, which fails for errors whose ``__init__`` takes the
fields. :meth:`EcmpVizError.__reduce__` rebuilds them without ``__init__``.
"""

from __future__ import annotations

from typing import Any


def _rebuild(cls: type[BaseException], args: tuple[Any, ...], state: dict[str, Any]) -> Any:
    """Unpickle an error: ``args`` and fields restored, ``__init__`` not called."""
    err = cls.__new__(cls, *args)
    err.args = args
    err.__dict__.update(state)
    return err


class EcmpVizError(Exception):
    """Root of every error raised on purpose by ecmp-viz."""

    def __reduce__(self) -> tuple[Any, ...]:
        return (_rebuild, (type(self), self.args, dict(self.__dict__)))


class InvalidContactError(EcmpVizError, ValueError):
    """A contact has a bad field value.

    Attributes:
        contact: name of the contact.
        field: name of the offending field.
    """

    def __init__(self, contact: str, field: str, message: str) -> None:
        self.contact = contact
        self.field = field
        super().__init__(f"contact {contact!r}: field {field!r}: {message}")


class InvalidFrameError(EcmpVizError, ValueError):
    """A frame (mass, CoM, e_z, tau_c, ...) has a bad field value."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(f"field {field!r}: {message}")


class ScenarioError(EcmpVizError, ValueError):
    """A scenario file cannot be read or a field in it is wrong.

    Attributes:
        source: file name (or "<string>").
        field: JSON path of the offending field, e.g. ``contacts[1].mu``.
    """

    def __init__(self, source: str, field: str | None, message: str) -> None:
        self.source = source
        self.field = field
        where = f"{source}: {field}" if field else source
        super().__init__(f"{where}: {message}")


class SolverError(EcmpVizError, RuntimeError):
    """A numerical solver failed in a way the caller must know about."""
