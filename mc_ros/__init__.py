"""mc_ros: the motor-clutch model of focal adhesions as a live ROS 2 instrument.

The front door: the names a notebook or script needs, importable from ``mc_ros`` itself.

>>> import mc_ros
>>> p = mc_ros.Params(N_c=10.0)                                  # parameters, SI units
>>> sim = mc_ros.make_simulator("stochastic", p, seed=1)         # or "meanfield", "population"
>>> samples = sim.advance(1.0)                                   # 1 s of simulated time
>>> bag = mc_ros.read_bag("test/data/sim_node_session")          # doctest: +SKIP
>>> result = mc_ros.analyze("test/data/sim_node_session")        # doctest: +SKIP
>>> mc_ros.get_theory("population").analyse(p).phase             # or mc_ros.THEORIES

``import mc_ros`` is cheap: each name is imported from its module on first use (numba, scipy,
mcap, matplotlib load only then). The layers behind it, each importing only those before it
(docs/architecture.md):

* :mod:`mc_ros.util` -- helpers with no science in them (the error root);
* :mod:`mc_ros.core` -- parameters, the paper's mean-field model and its stability analysis,
  the population model (numpy/scipy);
* :mod:`mc_ros.sim` -- the simulators: the per-molecule stochastic kernel (numba), the
  mean-field and population twins, with one streaming interface;
* :mod:`mc_ros.bag` -- rosbag2-compatible MCAP recording and reading (no rclpy);
* :mod:`mc_ros.offline` -- offline analysis and the command-line tools (no rclpy);
* :mod:`mc_ros.ros` -- the rclpy glue: ``sim_node`` and the player ``mc_replay``.

Nothing imports :mod:`mc_ros.ros`, and this module imports no layer until a name is used.
"""

__version__ = "0.3.0"

#: name -> the module that defines it (imported on first use of the name).
_EXPORTS: dict[str, str] = {
    "McRosError": "mc_ros.util.errors",
    "Params": "mc_ros.core.params",
    "ParameterError": "mc_ros.core.params",
    "load_params": "mc_ros.core.params",
    "make_simulator": "mc_ros.sim",
    "read_bag": "mc_ros.bag",
    "analyze": "mc_ros.offline.analysis",
    "load_recording": "mc_ros.offline.analysis",
    "recording_from_arrays": "mc_ros.offline.analysis",
    "THEORIES": "mc_ros.core.theory",
    "get_theory": "mc_ros.core.theory",
}

__all__ = [
    "__version__",
    "McRosError",
    "Params",
    "ParameterError",
    "load_params",
    "make_simulator",
    "read_bag",
    "analyze",
    "load_recording",
    "recording_from_arrays",
    "THEORIES",
    "get_theory",
]  # the names of _EXPORTS (test/test_front_door.py checks), written out for static tools

TYPE_CHECKING = False  # typing.TYPE_CHECKING without importing typing (mypy knows the name)
if TYPE_CHECKING:  # for type checkers only: at run time the names come from __getattr__
    from mc_ros.bag import read_bag
    from mc_ros.core.params import ParameterError, Params, load_params
    from mc_ros.core.theory import THEORIES, get_theory
    from mc_ros.offline.analysis import analyze, load_recording, recording_from_arrays
    from mc_ros.sim import make_simulator
    from mc_ros.util.errors import McRosError
else:  # at run time only, so that a type checker still flags a name the front door lacks

    def __getattr__(name: str) -> object:
        """Import an exported name from its module on first use (PEP 562), then keep it."""
        try:
            module = _EXPORTS[name]
        except KeyError:
            raise AttributeError(f"module 'mc_ros' has no attribute {name!r}") from None
        import importlib

        value = getattr(importlib.import_module(module), name)  # a lazy package's too
        globals()[name] = value
        return value


def __dir__() -> list[str]:
    return sorted((set(globals()) - {"TYPE_CHECKING"}) | set(__all__))
