"""Every value the parameter ranges accept runs in the kernel.

A subnormal f_s or sigma (both "any positive value") divided by an underflowed zero
(ZeroDivisionError) and took the node down. Now every accepted value of every parameter runs
a budgeted kernel call without raising: slowly if need be (a subnormal sigma makes the motors
step ~1e300 times a second, so no simulated time passes within the budget), never a crash.
"""

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mc_ros.core.params import PARAM_SPECS, load_params
from mc_ros.sim import StochasticSimulator

BASE, _ = load_params("stochastic_cycles")
NUMBERS = [n for n, s in PARAM_SPECS.items() if not s.count and s.unit != "bool"]


def _accepted(name: str):
    spec = PARAM_SPECS[name]
    hi = spec.maximum if math.isfinite(spec.maximum) else 1.7976931348623157e308
    edges = [hi, spec.minimum if spec.min_inclusive else 5e-324, 1e-300, 1e300]
    edges = [
        v
        for v in edges
        if (v >= spec.minimum if spec.min_inclusive else v > spec.minimum) and v <= hi
    ]
    return st.one_of(
        st.sampled_from(edges),
        st.floats(
            min_value=spec.minimum,
            max_value=hi,
            exclude_min=not spec.min_inclusive,
            allow_subnormal=True,
        ),
    )


def _run(params) -> None:
    sim = StochasticSimulator(params, seed=1)
    s = sim.advance_samples(4, budget_s=0.05)
    assert len(s.t) <= 4 and sim.t >= 0.0


@pytest.mark.parametrize("name", NUMBERS)
@settings(
    max_examples=12, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow]
)
@given(data=st.data())
def test_any_accepted_value_runs(name, data):
    value = data.draw(_accepted(name), label=name)
    _run(BASE.replace(**{name: value}))


@pytest.mark.parametrize("name", ["f_s", "sigma"])
def test_subnormal_stall_force_and_step_size_run(name):
    """The smallest positive stall force and step size (5e-324) run: they once raised
    ZeroDivisionError in run_segments."""
    _run(BASE.replace(**{name: 5e-324}))


COUNT_MAX = int(PARAM_SPECS["N_m"].maximum)


@settings(max_examples=10, deadline=None, database=None)
@given(
    N_m=st.one_of(st.sampled_from([0, COUNT_MAX]), st.integers(0, COUNT_MAX)),
    N_c=st.one_of(st.sampled_from([1, COUNT_MAX]), st.integers(1, COUNT_MAX)),
)
def test_any_accepted_count_runs(N_m, N_c):
    _run(BASE.replace(N_m=N_m, N_c=N_c))
