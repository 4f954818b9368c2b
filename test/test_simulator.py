"""The simulator interface the ROS node and mc_simulate rely on (both models).

Parameters are Table 1 (SI) unless stated.
"""

import pickle

import numpy as np
import pytest

from mc_ros.core.params import ParameterError, Params
from mc_ros.sim import (
    SAMPLE_FIELDS,
    MeanFieldSimulator,
    Samples,
    StochasticSimulator,
    make_simulator,
)

T1 = Params()
P10 = T1.replace(N_c=10.0, v_u=T1.v0)


def _same(a: Samples, b: Samples):
    for f in SAMPLE_FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)


@pytest.fixture(params=["stochastic", "meanfield"])
def model_name(request):
    return request.param


def test_grid_and_streaming(model_name):
    sim = make_simulator(model_name, P10, seed=1, sample_period=0.005)
    parts = [sim.advance(d) for d in (0.0123, 0.0077, 0.5, 0.0, 0.00049, 0.47951)]
    s = Samples.concatenate(parts)
    assert s.k.dtype == np.int64
    np.testing.assert_array_equal(s.k, np.arange(1, 201))
    np.testing.assert_array_equal(s.t, s.k * 0.005)  # exactly on the grid
    assert sim.t == pytest.approx(1.0, abs=1e-12)
    assert [len(p) for p in parts] == [2, 2, 100, 0, 0, 96]
    for f in SAMPLE_FIELDS:
        assert np.all(np.isfinite(getattr(s, f))), f
    # advance_samples continues the same grid
    more = sim.advance_samples(3)
    np.testing.assert_array_equal(more.k, [201, 202, 203])
    # a long run in many calls keeps no history
    for _ in range(50):
        sim.advance(0.02)
    assert sim.t == pytest.approx(1.015 + 1.0, abs=1e-9)


def test_streaming_memory_does_not_grow(model_name):
    import tracemalloc

    sim = make_simulator(model_name, P10, seed=1, sample_period=0.005)
    for _ in range(20):  # warm-up (numba dispatch, scipy caches)
        sim.advance(0.05)
    tracemalloc.start()
    try:
        for _ in range(100):  # caches that fill once (numba typing, ...) fill here
            sim.advance(0.01)
        base = tracemalloc.get_traced_memory()[0]
        for _ in range(200):  # 2 s more of simulated time, samples discarded
            sim.advance(0.01)
        grown = tracemalloc.get_traced_memory()[0] - base
    finally:
        tracemalloc.stop()
    # a leak of ~1 kB per call (scipy's solve_ivp LSODA) would be ~200 kB
    assert grown < 50_000, grown


def test_stochastic_splitting_at_grid_points_is_bit_identical():
    a = StochasticSimulator(P10, seed=3)
    whole = a.advance(1.0)
    b = StochasticSimulator(P10, seed=3)
    pieces = Samples.concatenate([b.advance(0.005) for _ in range(100)] + [b.advance(0.5)])
    _same(whole, pieces)


def test_reproducible_and_seed_dependent():
    a = StochasticSimulator(P10, seed=5).advance(0.5)
    b = StochasticSimulator(P10, seed=5).advance(0.5)
    c = StochasticSimulator(P10, seed=6).advance(0.5)
    _same(a, b)
    assert not np.array_equal(a.y, c.y)


def test_save_restore_reproduces_continuation(model_name):
    sim = make_simulator(model_name, P10, seed=7)
    sim.advance(0.3337)  # a state between grid points
    state = pickle.loads(pickle.dumps(sim.get_state()))
    cont = Samples.concatenate([sim.advance(0.2), sim.advance(0.0131), sim.advance(0.3)])
    other = make_simulator(model_name, T1, seed=123)
    other.advance(0.1)
    other.set_state(state)
    assert other.t == pytest.approx(0.3337)
    again = Samples.concatenate([other.advance(0.2), other.advance(0.0131), other.advance(0.3)])
    _same(cont, again)
    assert other.params == P10


def test_reset(model_name):
    sim = make_simulator(model_name, P10, seed=9)
    first = sim.advance(0.2)
    sim.advance(0.3)
    sim.reset()
    assert sim.t == 0.0
    _same(first, sim.advance(0.2))
    if model_name == "stochastic":
        sim.reset(seed=10)
        assert sim.seed == 10
        assert not np.array_equal(first.y, sim.advance(0.2).y)


def test_set_params_n_c_down_and_up_reports_events():
    p = T1.replace(N_c=10.0, v_u=T1.v0)
    sim = StochasticSimulator(p, seed=1, initial="bound")
    sim.advance(0.05)
    n_att = int(sim.advance(0.005).n_c[-1])
    assert n_att == 10  # all bound at the start, k_off = 0.1 /s
    ev = sim.set_params(p.replace(N_c=4.0))
    text = " ".join(ev)
    assert "N_c 10 -> 4" in text and "removed 0 free clutches and 6 attached" in text
    s = sim.advance(0.5)
    assert np.all(s.n_c <= 4)
    ev = sim.set_params(p.replace(N_c=12.0))
    assert any("added 8 free clutches" in e for e in ev)
    s = sim.advance(5.0)
    assert s.n_c.max() > 4 and s.n_c.max() <= 12
    # free ones go first
    sim2 = StochasticSimulator(p.replace(k_on=1e-9), seed=1)
    sim2.advance(0.01)
    ev = sim2.set_params(p.replace(N_c=3.0, k_on=1e-9))
    assert any("removed 7 free clutches" in e and "attached" not in e for e in ev)
    # motors likewise; other parameters are listed
    ev = sim.set_params(sim.params.replace(N_m=50.0, v_u=2e-6))
    assert any(e.endswith(f"v_u {T1.v0:g} -> 2e-06") for e in ev), ev
    assert any("N_m 100 -> 50" in e for e in ev)
    assert np.all(sim.advance(0.5).n_m <= 50)


def test_counts_must_be_integral_for_the_kernel():
    with pytest.raises(ParameterError, match="N_c"):
        StochasticSimulator(T1.replace(N_c=4.5))
    sim = StochasticSimulator(T1)
    with pytest.raises(ParameterError, match="N_m"):
        sim.set_params(T1.replace(N_m=99.5))
    assert sim.params == T1
    # the mean-field model takes real counts
    mf = MeanFieldSimulator(T1.replace(N_c=4.5))
    assert np.all(np.isfinite(mf.advance(0.1).n_c))


def test_parameter_change_takes_effect_from_now():
    """v_u = 0 with a clamped filament: no steps at all after the change."""
    sim = StochasticSimulator(T1, seed=2, clamped=True)
    sim.advance(0.5)
    steps = sim.counters["step_forward"]
    assert steps > 0
    sim.set_params(T1.replace(v_u=0.0))
    sim.advance(0.5)
    assert sim.counters["step_forward"] == steps


def test_bad_arguments():
    sim = StochasticSimulator(T1)
    for bad in (-1.0, float("nan"), float("inf"), "1"):
        with pytest.raises(ParameterError, match="duration"):
            sim.advance(bad)
    with pytest.raises(ParameterError, match="sample_period"):
        StochasticSimulator(T1, sample_period=0.0)
    with pytest.raises(ParameterError, match="max_step"):
        StochasticSimulator(T1, max_step=-1e-4)
    with pytest.raises(ParameterError, match="seed"):
        StochasticSimulator(T1, seed=-3)
    with pytest.raises(ParameterError, match="model"):
        make_simulator("quantum", T1)
    with pytest.raises(ParameterError, match="state"):
        sim.set_state(MeanFieldSimulator(T1).get_state())


def test_sample_fields_consistent_and_signed():
    p = P10
    sim = StochasticSimulator(p, seed=4)
    sim.advance(2.0)
    s = sim.advance(5.0)
    np.testing.assert_allclose(s.traction, p.kappa_c * s.n_c * s.x_c, rtol=1e-9, atol=1e-30)
    np.testing.assert_allclose(s.substrate_displacement, s.traction / p.k_s, rtol=1e-15)
    assert np.all(s.x_c[s.n_c == 0] == 0) and np.all(s.y[s.n_m == 0] == 0)
    assert s.traction.mean() < 0 and s.x_c.mean() < 0 and s.y.mean() > 0
    assert np.all(s.n_m == np.round(s.n_m)) and np.all(s.n_c <= p.N_c)
    assert sim.regime == "ok"


def test_meanfield_matches_fixed_point_and_is_continuous():
    p = T1.replace(N_c=20.0)  # stable spiral
    a = MeanFieldSimulator(p)
    whole = a.advance(1.0)
    b = MeanFieldSimulator(p)
    split = Samples.concatenate([b.advance(0.3), b.advance(0.7)])
    np.testing.assert_allclose(split.traction, whole.traction, rtol=1e-4)
    a.advance(30.0)
    end = a.advance(0.1)
    from mc_ros.core.model import analyse

    fp = analyse(p).fixed_point
    np.testing.assert_allclose(end.x_c[-1], fp["x_c"], rtol=1e-4)
    np.testing.assert_allclose(end.n_c[-1], fp["n_c"], rtol=1e-4)
    np.testing.assert_allclose(end.y[-1], fp["y"], rtol=1e-4)


def test_meanfield_limit_cycle_fig3a_inset():
    """N_c = 4, v_u = 2 v0 (the Params defaults): the paper's ~7 Hz limit cycle."""
    from mc_ros.core.stats import spectral_peak

    mf = MeanFieldSimulator(T1)
    mf.advance(5.0)
    s = mf.advance(10.0)
    f, q = spectral_peak(s.traction, mf.sample_period, segment=5.0)
    assert 5.0 < f < 9.0 and q > 5
    assert mf.regime == "ok"


def test_meanfield_runaway_is_finite_and_reported():
    """N_m = 300, N_c = 1: below the saddle node (N_c* = 2.94): no fixed point; x_c runs
    away, the clutches rupture (n_c -> 0) and the motors pull the filament freely."""
    p = T1.replace(N_m=300.0, N_c=1.0)
    mf = MeanFieldSimulator(p)
    s = Samples.concatenate([mf.advance(5.0) for _ in range(8)])
    for f in SAMPLE_FIELDS:
        assert np.all(np.isfinite(getattr(s, f))), f
    assert mf.regime == "runaway"
    assert any("runaway" in e for e in s.events)
    assert s.n_c[-1] < 1e-3 and s.x_c[-1] < -1e-6
    ev = mf.set_params(p.replace(N_m=0.5))
    assert any("N_m" in e for e in ev)
    assert np.all(np.isfinite(mf.advance(1.0).n_m))


def test_extreme_parameters_stay_finite():
    """Rates, forces, stiffnesses and friction each drawn over 6 decades around Table 1 (and
    k_off = 0 sometimes): neither model ever returns NaN/inf nor raises (no overflow)."""
    rng = np.random.default_rng(12345)
    names = [
        "v_u",
        "v_b",
        "omega_a",
        "omega_d0",
        "k_on",
        "k_off",
        "f_s",
        "f_d",
        "F_b",
        "kappa_m",
        "kappa_c",
        "Gamma",
    ]
    for trial in range(12):
        ch = {
            n: min(float(getattr(T1, n) * 10 ** rng.uniform(-3, 3)), 1.0)
            if n in ("v_u", "v_b")
            else float(getattr(T1, n) * 10 ** rng.uniform(-3, 3))
            for n in names
        }
        ch["N_m"], ch["N_c"] = float(rng.integers(1, 100)), float(rng.integers(1, 20))
        if trial % 3 == 0:
            ch["k_off"] = 0.0
        p = T1.replace(**ch)
        for sim in (StochasticSimulator(p, seed=trial), MeanFieldSimulator(p)):
            s = Samples.concatenate([sim.advance(0.05), sim.advance(0.05)])
            for f in SAMPLE_FIELDS:
                assert np.all(np.isfinite(getattr(s, f))), (trial, sim.model, f, ch)


def test_the_registry_and_the_shared_state_of_every_simulator():
    """MODELS names each simulator by its ``model``; the base owns the seed check, the clock
    and reset for all of them (make_simulator's error lists the names)."""
    from mc_ros.sim import MODELS, PopulationSimulator

    assert dict(MODELS) == {
        "stochastic": StochasticSimulator,
        "meanfield": MeanFieldSimulator,
        "population": PopulationSimulator,
    }
    with pytest.raises(ParameterError, match="'stochastic', 'meanfield', 'population'"):
        make_simulator("langevin", T1)
    for name in MODELS:
        with pytest.raises(ParameterError, match="seed"):
            make_simulator(name, P10, seed=-1)
        with pytest.raises(ParameterError, match="sample_period"):
            make_simulator(name, P10, sample_period=0.0)
        sim = make_simulator(name, P10, seed=3, sample_period=0.01)
        assert (sim.model, sim.seed, sim.sample_period, sim.t) == (name, 3, 0.01, 0.0)
        with pytest.raises(ParameterError, match="seed"):
            sim.reset(seed=-2)
        if name == "population":  # ~10 s a step of the grids: the streaming tests cover it
            continue
        first = sim.advance(0.05)
        assert sim.t == pytest.approx(0.05) and len(first) == 5
        sim.reset(seed=4)
        assert (sim.seed, sim.t, sim.budget_exceeded) == (4, 0.0, 0)
        again = make_simulator(name, P10, seed=4, sample_period=0.01).advance(0.05)
        _same(sim.advance(0.05), again)
    assert MODELS["stochastic"].integral_counts and not MODELS["meanfield"].integral_counts
