"""A cheaper ``__init__`` for the frozen dataclasses the control tick builds (~20 a tick).

A frozen dataclass's generated ``__init__`` sets each field with its own
``object.__setattr__`` call; :func:`fast_init` replaces it by one that fills the
instance ``__dict__`` in a single update: the same attributes in the same order,
the same defaults and default factories, the class stays a frozen dataclass
(``fields``, ``replace``, ``asdict``, equality, hashing unchanged). Only for classes
without ``__post_init__``, ``init=False`` fields, ``InitVar`` or keyword-only fields.
"""

from __future__ import annotations

import dataclasses
from typing import TypeVar

T = TypeVar("T")


def fast_init(cls: type[T]) -> type[T]:
    """Class decorator, applied after ``@dataclass(frozen=True)`` (see module docstring).

    Raises:
        TypeError: ``cls`` is not a dataclass this applies to.
    """
    if not dataclasses.is_dataclass(cls) or hasattr(cls, "__post_init__"):
        raise TypeError(f"fast_init: {cls!r} is not a dataclass without __post_init__")
    fs = dataclasses.fields(cls)
    if any(not f.init or f.kw_only for f in fs) or len(fs) != len(cls.__dataclass_fields__):
        raise TypeError(f"fast_init: {cls.__name__} has init=False, keyword-only or pseudo fields")
    ns: dict[str, object] = {"_MISSING": object()}
    params, body = [], []
    for f in fs:
        if f.default is not dataclasses.MISSING:
            ns[f"_d_{f.name}"] = f.default
            params.append(f"{f.name}=_d_{f.name}")
        elif f.default_factory is not dataclasses.MISSING:
            ns[f"_f_{f.name}"] = f.default_factory
            params.append(f"{f.name}=_MISSING")
            body.append(f"if {f.name} is _MISSING: {f.name} = _f_{f.name}()")
        else:
            params.append(f.name)
    body.append("self.__dict__.update(" + ", ".join(f"{f.name}={f.name}" for f in fs) + ")")
    src = f"def __init__(self, {', '.join(params)}):\n    " + "\n    ".join(body) + "\n"
    exec(src, ns)  # noqa: S102 - generated from the class's own field names
    init = ns["__init__"]
    init.__qualname__ = f"{cls.__qualname__}.__init__"  # type: ignore[attr-defined]
    init.__doc__ = cls.__init__.__doc__  # type: ignore[attr-defined]
    cls.__init__ = init  # type: ignore[assignment]
    return cls
