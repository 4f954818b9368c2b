"""One error root: every exception class an mc_ros module defines or exports derives from
:class:`mc_ros.util.errors.McRosError`, so that ``except McRosError`` catches whatever mc_ros
raises on bad input or failed I/O (and the console scripts print it as one line)."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

import mc_ros
from mc_ros.util.errors import McRosError


def _modules() -> list[str]:
    """Every module of the package (mc_ros.ros too: rclpy is installed); ``__main__`` modules
    are programs, not libraries, and run their command line when imported."""
    names = ["mc_ros"]
    for info in pkgutil.walk_packages(mc_ros.__path__, "mc_ros."):
        if info.name.rsplit(".", 1)[-1] != "__main__":
            names.append(info.name)
    return sorted(names)


MODULES = _modules()


def _exceptions(module) -> dict[str, type[BaseException]]:
    """The exception classes of mc_ros that ``module`` defines or exports (``__all__`` or a
    public name); those of other packages it merely imports are not ours."""
    public = getattr(module, "__all__", None) or [n for n in vars(module) if not n.startswith("_")]
    out: dict[str, type[BaseException]] = {}
    for name, obj in vars(module).items():
        if not (inspect.isclass(obj) and issubclass(obj, BaseException)):
            continue
        if not obj.__module__.startswith("mc_ros"):
            continue
        if name in public or obj.__module__ == module.__name__:
            out[name] = obj
    return out


def test_the_walk_sees_the_whole_package():
    assert "mc_ros.ros.node" in MODULES and "mc_ros.offline.sweep.store" in MODULES
    assert len(MODULES) > 50


@pytest.mark.parametrize("name", MODULES)
def test_every_exception_derives_from_mc_ros_error(name):
    module = importlib.import_module(name)
    wrong = {
        n: [b.__name__ for b in e.__mro__]
        for n, e in _exceptions(module).items()
        if not issubclass(e, McRosError)
    }
    assert not wrong, f"{name}: not McRosError: {wrong}"


def test_built_in_bases_kept():
    """Callers catching the built-in type keep working (ValueError, LookupError, ...)."""
    from mc_ros.bag import BagError
    from mc_ros.bag.msgdefs import MessageDefinitionNotFound
    from mc_ros.core.params import ParameterError
    from mc_ros.core.population.grid import PopulationError
    from mc_ros.offline.analysis.inputs import RecordingInputError

    assert issubclass(ParameterError, ValueError) and issubclass(BagError, ValueError)
    assert issubclass(PopulationError, ValueError) and issubclass(RecordingInputError, ValueError)
    assert issubclass(MessageDefinitionNotFound, LookupError)


def test_a_new_error_is_found():
    """The walk would see an exception class that forgets the root (the test can fail)."""
    import types

    mod = types.ModuleType("mc_ros.fake")
    Stray = type("Stray", (ValueError,), {"__module__": "mc_ros.fake"})
    mod.Stray = Stray  # type: ignore[attr-defined]
    assert _exceptions(mod) == {"Stray": Stray} and not issubclass(Stray, McRosError)
