"""fast_init: the same instances as a frozen dataclass's generated __init__ (independent
reference: an identical class without the decorator)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import pytest

from ecmp_viz.control.fastinit import fast_init
from ecmp_viz.control.state import BalanceOutput, GaitTick


@dataclass(frozen=True)
class _Plain:
    a: int
    b: np.ndarray
    c: str = "x"
    d: list = field(default_factory=lambda: [1, 2])
    e: float | None = None


@fast_init
@dataclass(frozen=True)
class _Fast:
    a: int
    b: np.ndarray
    c: str = "x"
    d: list = field(default_factory=lambda: [1, 2])
    e: float | None = None


@pytest.mark.parametrize(
    ("args", "kw"),
    [((1, np.zeros(2)), {}), ((1, np.ones(3), "y"), {"e": 2.5}), ((), {"b": None, "a": 3})],
)
def test_same_attributes_in_the_same_order(args: tuple, kw: dict) -> None:
    p, f = _Plain(*args, **kw), _Fast(*args, **kw)
    assert list(vars(p)) == list(vars(f)) == [x.name for x in dataclasses.fields(_Fast)]
    for k in vars(p):
        assert vars(p)[k] is vars(f)[k] or vars(p)[k] == vars(f)[k]


def test_factories_called_per_instance_and_class_stays_a_frozen_dataclass() -> None:
    a, b = _Fast(1, None), _Fast(1, None)
    assert a.d == [1, 2] and a.d is not b.d
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.c = "z"  # type: ignore[misc]
    r = dataclasses.replace(a, c="q")
    assert isinstance(r, _Fast) and r.c == "q" and r.a == 1
    assert _Fast(1, 2, "u") == _Fast(1, 2, "u") and hash(_Fast(1, 2)) == hash(_Fast(1, 2))
    assert repr(_Fast(1, 2)) == repr(_Plain(1, 2)).replace("_Plain", "_Fast")


def test_argument_errors_as_before() -> None:
    with pytest.raises(TypeError):
        _Fast(1)  # type: ignore[call-arg]
    with pytest.raises(TypeError):
        _Fast(1, 2, "x", [], None, 7)  # type: ignore[call-arg]
    with pytest.raises(TypeError):
        _Fast(1, 2, z=3)  # type: ignore[call-arg]


def test_refuses_post_init_and_non_dataclasses() -> None:
    @dataclass(frozen=True)
    class WithPost:
        a: int

        def __post_init__(self) -> None:
            pass

    with pytest.raises(TypeError):
        fast_init(WithPost)
    with pytest.raises(TypeError):
        fast_init(int)


def test_tick_types_keep_their_defaults() -> None:
    g = GaitTick()
    assert g.in_contact == (1, 1) and g.step_phase == "none"
    assert np.array_equal(g.swing_ref, np.zeros(3)) and g.swing_ref is not GaitTick().swing_ref
    z = np.zeros(3)
    b = BalanceOutput(z, z, z, z, z[:2])
    assert b.phase == "nominal" and b.e_ankle_boundary_xy is None and np.isnan(b.e_z_law)
