"""Every typed error crosses a process boundary with its type, message and fields.

The live session's child process sends its errors to the server over a pipe
(tagged JSON, :mod:`server.ipc`); an error that could not be decoded killed the
server's reader thread. Process pools (``analyze --workers``) copy errors
through ``EcmpVizError.__reduce__``, which ``copy.deepcopy`` exercises too. Every subclass of :class:`EcmpVizError` defined in the package is
found (not listed by hand) and built from its own ``__init__`` signature.
"""

from __future__ import annotations

import copy
import importlib
import inspect
from pathlib import Path

import pytest

from ecmp_viz.errors import EcmpVizError
from server import ipc

MODULES = (
    "ecmp_viz.errors", "loaders.errors", "ecmp_viz.model.robot", "ecmp_viz.model.toro",
    "ecmp_viz.model.ik", "ecmp_viz.sim.cli", "ecmp_viz.sim.world", "ecmp_viz.sim.runner",
    "ecmp_viz.control.gait", "ecmp_viz.control.swing", "ecmp_viz.geometry.constraints",
    "ecmp_viz.geometry.analytic", "ecmp_viz.geometry.shadow", "ecmp_viz.wbc.qp",
    "ecmp_viz.control.dcm", "ecmp_viz.control.step", "ecmp_viz.control.recovery",
    "ecmp_viz.control.ankle_qp", "ecmp_viz.control.planner", "ecmp_viz.pipeline.analyze", "ecmp_viz.pipeline.batch",
)  # fmt: skip


def _all_errors() -> list[type[EcmpVizError]]:
    for m in MODULES:
        importlib.import_module(m)
    out, todo = [], [EcmpVizError]
    while todo:
        c = todo.pop()
        out.append(c)
        todo.extend(c.__subclasses__())
    return sorted(set(out), key=lambda c: f"{c.__module__}.{c.__qualname__}")


def _value(p: inspect.Parameter):
    ann = str(p.annotation)
    if "bytes" in ann:
        return b"\x89PNG\r\n"
    if "Iterable" in ann or "tuple" in ann or "Sequence" in ann:
        return ("a", "b")
    if ann.startswith("int"):
        return 1234567
    if ann.startswith("float"):
        return 0.25
    if "Path" in ann:
        return Path("/tmp/x.mcap")
    return f"<{p.name}>"


ERRORS = _all_errors()


def test_the_search_found_the_errors():
    names = {c.__name__ for c in ERRORS}
    assert len(ERRORS) >= 30
    assert {"InvalidContactError", "ScenarioError", "InvalidFrameError", "LoaderError"} <= names
    assert {"MappingError", "FrameRecordError", "ScenarioConfigError", "BatchError"} <= names


@pytest.mark.parametrize("cls", ERRORS, ids=lambda c: c.__name__)
def test_error_round_trips_through_the_pipe_and_reduce(cls):
    init = cls.__init__
    if init is Exception.__init__ or init is BaseException.__init__:
        err = cls("what is wrong")
    else:
        params = list(inspect.signature(init).parameters.values())[1:]
        kwargs = {
            p.name: _value(p)
            for p in params
            if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.default is p.empty
        }
        err = cls(**kwargs)
    for back in (ipc.decode(ipc.encode(err)), copy.deepcopy(err)):
        assert type(back) is cls
        assert str(back) == str(err) and back.args == err.args
        assert back.__dict__ == err.__dict__
        assert isinstance(back, EcmpVizError)


def test_decoded_error_keeps_named_fields():
    from ecmp_viz.errors import InvalidContactError
    from loaders.errors import MissingChannelsError

    e = ipc.decode(ipc.encode(InvalidContactError("left_sole", "mu", "must be >= 0, got -1")))
    assert (e.contact, e.field) == ("left_sole", "mu") and "got -1" in str(e)
    m = ipc.decode(ipc.encode(MissingChannelsError("a.mcap", ["/x"], ["/y", "/z"])))
    assert (m.path, m.missing, m.found) == ("a.mcap", ("/x",), ("/y", "/z"))
