"""The simulators of the motor-clutch model, with one streaming interface (no ROS).

:mod:`mc_ros.sim.base` documents the interface (:class:`Simulator`) and :class:`Samples`;
:mod:`mc_ros.sim.stochastic`, :mod:`mc_ros.sim.meanfield` and :mod:`mc_ros.sim.population`
implement it; docs/kernel.md
gives the algorithm. :func:`make_simulator` picks one by name.
"""

from __future__ import annotations

from mc_ros.core.params import ParameterError, Params
from mc_ros.sim.base import DEFAULT_SAMPLE_PERIOD, SAMPLE_FIELDS, Samples, Simulator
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

#: The simulators by their ``model`` name.
MODELS: dict[str, type[Simulator]] = {
    "stochastic": StochasticSimulator,
    "meanfield": MeanFieldSimulator,
    "population": PopulationSimulator,
}


def make_simulator(
    model: str,
    params: Params,
    seed: int = 0,
    sample_period: float = DEFAULT_SAMPLE_PERIOD,
    **options,
) -> Simulator:
    """``StochasticSimulator``, ``MeanFieldSimulator`` or ``PopulationSimulator`` by name
    ("stochastic"/"meanfield"/"population"); ``options`` are the chosen class's keyword
    arguments."""
    if model not in MODELS:
        raise ParameterError(
            f"model = {model!r}: expected 'stochastic', 'meanfield' or 'population'"
        )
    return MODELS[model](params, seed=seed, sample_period=sample_period, **options)
