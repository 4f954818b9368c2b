"""Compute budgets: ``advance_samples(n, budget_s)`` bounds the wall time of one call.

Extreme but valid parameters (rates of 1e10 1/s, a stiff ODE) must slow the simulation down,
never freeze its caller (sim_node's tick). The stochastic kernel stops mid-sample and continues
the same trajectory bit for bit; the mean-field model discards an unfinished integration.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from mc_ros.core.params import ParameterError, load_params
from mc_ros.sim import SAMPLE_FIELDS, MeanFieldSimulator, Samples, StochasticSimulator

P = load_params("stochastic_cycles")[0]


def _same(a: Samples, b: Samples) -> None:
    for f in SAMPLE_FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)


def _warm() -> None:
    """Load the compiled kernel before anything is timed."""
    StochasticSimulator(P).advance_samples(1)


def test_stochastic_budgeted_run_is_the_same_trajectory():
    ref_sim = StochasticSimulator(P.replace(N_m=200, N_c=40), seed=7)
    ref = ref_sim.advance_samples(300)
    sim = StochasticSimulator(P.replace(N_m=200, N_c=40), seed=7)
    parts, calls, mid_sample = [], 0, 0
    while sum(map(len, parts)) < 300:
        assert calls < 100_000, "no progress"
        parts.append(sim.advance_samples(300 - sum(map(len, parts)), budget_s=2e-5))
        calls += 1
        off_grid = sim.t / sim.sample_period
        mid_sample += abs(off_grid - round(off_grid)) > 1e-9
    assert calls > 10 and mid_sample > 0 and sim.budget_exceeded == calls - 1
    _same(Samples.concatenate(parts), ref)
    assert sim.counters == ref_sim.counters
    got, want = sim.get_state(), ref_sim.get_state()
    for key in ("bm", "ac", "ist", "rng", "k"):
        assert (
            np.array_equal(got[key], want[key])
            if isinstance(want[key], np.ndarray)
            else got[key] == want[key]
        ), key
    # filament position and offset exact; the force/time integrals are summed per call
    np.testing.assert_array_equal(got["fst"][:2], want["fst"][:2])
    np.testing.assert_allclose(got["fst"], want["fst"], rtol=1e-12)


def test_stochastic_budget_bounds_a_call_with_extreme_rates():
    _warm()
    fast = P.replace(k_on=1e10, k_off=1e10)  # ~4e10 events per simulated second
    sim = StochasticSimulator(fast, seed=1)
    t0 = time.perf_counter()
    got = sim.advance_samples(8, budget_s=0.05)
    wall = time.perf_counter() - t0
    assert wall < 1.0, f"a 0.05 s budget took {wall:.2f} s"  # unbounded: ~100 s for 8 samples
    assert len(got) == 0 and 0 < sim.t < sim.sample_period and sim.budget_exceeded == 1
    # back to sane rates: the next call completes its samples, on the same grid
    sim.set_params(P)
    got = sim.advance_samples(8, budget_s=5.0)
    np.testing.assert_array_equal(got.k, np.arange(1, 9))
    assert sim.t == pytest.approx(8 * sim.sample_period)


def test_meanfield_budget_discards_an_unfinished_integration():
    stiff = P.replace(Gamma=1e-30)  # the ODE crawls: ~8 min for one sample unbounded
    sim = MeanFieldSimulator(stiff)
    s0 = sim.state_si
    t0 = time.perf_counter()
    got = sim.advance_samples(8, budget_s=0.05)
    wall = time.perf_counter() - t0
    assert wall < 1.0, f"a 0.05 s budget took {wall:.2f} s"
    assert len(got) == 0 and sim.t == 0.0 and sim.budget_exceeded == 1
    np.testing.assert_array_equal(sim.state_si, s0)
    sim.set_params(P)
    got = sim.advance_samples(8, budget_s=5.0)
    twin = MeanFieldSimulator(stiff)
    twin.set_params(P)
    ref = twin.advance_samples(8)
    np.testing.assert_array_equal(got.k, np.arange(1, 9))
    for f in ("n_m", "n_c", "x_c", "y", "traction"):
        np.testing.assert_allclose(
            getattr(got, f), getattr(ref, f), rtol=1e-4, atol=1e-15, err_msg=f
        )


def test_a_budget_below_the_call_overhead_still_progresses():
    sim = StochasticSimulator(P, seed=2)
    t = [sim.t]
    for _ in range(50):
        sim.advance_samples(4, budget_s=1e-9)
        t.append(sim.t)
    assert all(b > a for a, b in zip(t, t[1:]))


@pytest.mark.parametrize("cls", [StochasticSimulator, MeanFieldSimulator])
def test_generous_budget_changes_nothing(cls):
    a, b = cls(P, seed=3), cls(P, seed=3)
    for n in (1, 7, 30):
        _same(a.advance_samples(n), b.advance_samples(n, budget_s=30.0))
    assert b.budget_exceeded == 0


@pytest.mark.parametrize("bad", [0, -1.0, math.nan, math.inf, "0.1", True])
def test_bad_budget_is_refused(bad):
    sim = StochasticSimulator(P)
    with pytest.raises(ParameterError, match="budget_s"):
        sim.advance_samples(3, budget_s=bad)
    assert sim.t == 0.0


def test_state_snapshot_mid_sample_continues_bit_for_bit():
    import pickle

    sim = StochasticSimulator(P.replace(N_m=200, N_c=40), seed=9)
    while True:  # stop somewhere inside a sample
        sim.advance_samples(5, budget_s=2e-5)
        off_grid = sim.t / sim.sample_period
        if abs(off_grid - round(off_grid)) > 1e-9:
            break
    twin = StochasticSimulator(P, seed=0)
    twin.set_state(pickle.loads(pickle.dumps(sim.get_state())))
    assert twin.t == sim.t
    _same(twin.advance_samples(50), sim.advance_samples(50))
