"""The simulators of the motor-clutch model, with one streaming interface (no ROS).

:mod:`mc_ros.sim.base` documents the interface (:class:`Simulator`) and :class:`Samples`;
:mod:`mc_ros.sim.stochastic`, :mod:`mc_ros.sim.meanfield` and :mod:`mc_ros.sim.population`
implement it; docs/kernel.md
gives the algorithm. :func:`make_simulator` picks one by name.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from mc_ros.core.params import ParameterError, Params
from mc_ros.sim.base import DEFAULT_SAMPLE_PERIOD, SAMPLE_FIELDS, GridSimulator, Samples, Simulator
from mc_ros.sim.meanfield import MeanFieldSimulator
from mc_ros.sim.population import PopulationSimulator
from mc_ros.sim.stochastic import DEFAULT_MAX_STEP, StochasticSimulator

__all__ = [
    "Simulator",
    "Samples",
    "StochasticSimulator",
    "MeanFieldSimulator",
    "PopulationSimulator",
    "make_simulator",
    "MODELS",
    "DEFAULT_MAX_STEP",
    "DEFAULT_SAMPLE_PERIOD",
    "SAMPLE_FIELDS",
]

#: The simulators by their ``model`` name (read-only; each class's ``model`` is its key).
MODELS: Mapping[str, type[GridSimulator]] = MappingProxyType(
    {cls.model: cls for cls in (StochasticSimulator, MeanFieldSimulator, PopulationSimulator)}
)


def make_simulator(
    model: str,
    params: Params,
    seed: int = 0,
    sample_period: float = DEFAULT_SAMPLE_PERIOD,
    **options: Any,
) -> Simulator:
    """The simulator of :data:`MODELS` registered as ``model`` ("stochastic", "meanfield",
    "population"); ``options`` are the chosen class's keyword arguments."""
    try:
        cls = MODELS[model]
    except KeyError:
        known = ", ".join(repr(m) for m in MODELS)
        raise ParameterError(f"model = {model!r}: expected one of {known}") from None
    return cls(params, seed=seed, sample_period=sample_period, **options)
