"""The event-driven kernel's own guarantees (docs/kernel.md, "Algorithm").

* the thinning bound holds: no candidate ever finds its molecule's rate above the bound
  (``counters["bound_exceeded"]``), at Table 1, in the load-and-fail regime and with the
  compliant substrate;
* the horizon (``max_step``) changes the random stream, not the model: event rates per
  simulated second agree between horizons 10x apart within their Poisson errors;
* a snapshot taken by a version without the kernel's newer state slots continues (the
  rate bound is rebuilt), and changing parameters drops the current bound.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mc_ros.core.params import Params, load_params
from mc_ros.sim import StochasticSimulator
from mc_ros.sim.layout import FST_WIN_LEFT, IST_BOUND_EXCEEDED

T1 = Params()
CYCLES = load_params("stochastic_cycles")[0]
EVENTS = ("motor_attach", "motor_detach", "step_forward", "clutch_attach", "clutch_detach")


@pytest.mark.parametrize(
    "p",
    [T1.replace(N_c=10.0, v_u=T1.v0), CYCLES, CYCLES.replace(compliant_substrate=True, k_s=5e-4)],
    ids=["table1", "load_and_fail", "compliant"],
)
def test_the_rate_bound_holds(p):
    sim = StochasticSimulator(p, seed=3)
    sim.advance(20.0)
    c = sim.counters
    assert c["motor_detach"] > 1000 and c["clutch_detach"] > 0
    assert c["bound_exceeded"] == 0
    # every step of the kernel is an event candidate, a horizon end or a sample time: the
    # thinning costs at most a few candidates per event
    events = sum(c[k] for k in EVENTS) + c["step_back"]
    assert events < c["stops"] < 4 * events + 2 * 20.0 / sim.sample_period


def test_the_horizon_changes_the_stream_not_the_rates():
    p = T1.replace(N_c=10.0, v_u=T1.v0)
    counts = {}
    for horizon in (2e-4, 2e-5):
        sim = StochasticSimulator(p, seed=5, max_step=horizon)
        sim.advance(20.0)
        counts[horizon] = sim.counters
    a, b = counts[2e-4], counts[2e-5]
    assert a != b  # another random stream
    for key in ("motor_attach", "step_forward"):
        se = math.sqrt(a[key] + b[key])  # at least Poisson; the processes are positively correlated
        assert abs(a[key] - b[key]) < 5 * se, (key, a[key], b[key])


def test_an_older_snapshot_continues_and_a_parameter_change_drops_the_bound():
    sim = StochasticSimulator(CYCLES, seed=2)
    sim.advance(0.5)
    state = sim.get_state()
    old = dict(state)
    old["fst"] = state["fst"][:FST_WIN_LEFT]  # as saved before the rate-bound slots
    old["ist"] = state["ist"][:IST_BOUND_EXCEEDED]
    restored = StochasticSimulator(CYCLES, seed=0)
    restored.set_state(old)
    s = restored.advance(0.5)
    assert len(s.t) == 100 and np.all(np.isfinite(s.traction))
    assert restored.counters["bound_exceeded"] == 0
    # the full snapshot continues bit for bit
    again = StochasticSimulator(CYCLES, seed=0)
    again.set_state(state)
    np.testing.assert_array_equal(again.advance(0.5).traction, sim.advance(0.5).traction)
    sim.set_params(CYCLES.replace(k_off=0.2))
    assert sim.get_state()["fst"][FST_WIN_LEFT] == 0.0


def test_the_cached_kernel_is_not_stale_by_construction():
    """Every constant the kernel reads is in both halves of the stale-cache check; otherwise
    every process start would recompile the kernel (seconds)."""
    from mc_ros.sim import kernel

    assert tuple(kernel._compiled_constants()) == kernel._constants()
