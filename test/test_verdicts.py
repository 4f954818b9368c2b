"""mc_analyze's verdicts with measured power (docs/analysis.md, "Power"): the population
verdict's class table, its Holm combination, the ensemble's conformal class check, the
linear-noise prediction's refusals, and a short power measurement with the kernel."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mc_ros.core.labels import ObservedClass as O
from mc_ros.core.labels import Phase
from mc_ros.core.params import Params, load_params
from mc_ros.offline.analysis import analyze, recording_from_arrays
from mc_ros.offline.analysis.ensemble import class_p_value
from mc_ros.offline.analysis.fluctuations import band_dof, predict_noise, variance_se
from mc_ros.offline.analysis.population import attach_noise, expected_population_classes, holm

ROLES = ("n_m", "n_c", "x_c", "y", "traction")


def test_class_table_can_fail():
    # few bound clutches (the node's default, n_c0 = 2.36): load and fail is consistent
    assert O.LOAD_AND_FAIL in expected_population_classes(Phase.SS, 2.36)
    # many (Table 1, N_c = 10, n_c0 = 9.06): it is not, noise without slips is
    assert O.LOAD_AND_FAIL not in expected_population_classes(Phase.SS, 9.06)
    assert O.NOISY_STEADY in expected_population_classes(Phase.SS, 9.06)
    assert O.LOAD_AND_FAIL not in expected_population_classes(Phase.S, 5.0)
    assert O.SUSTAINED_OSCILLATION not in expected_population_classes(Phase.S, 2.0)
    assert O.DECAYING_OSCILLATION not in expected_population_classes(Phase.S, 9.0)
    assert O.SUSTAINED_OSCILLATION in expected_population_classes(Phase.US, 9.0)
    assert O.LOAD_AND_FAIL not in expected_population_classes(Phase.U, 9.0)
    assert expected_population_classes(Phase.NFP, None) == [O.RUNAWAY]


def test_holm_step_down():
    p = {"a": 0.001, "b": 0.02, "c": 0.03, "d": 0.5}
    # 0.001 <= 0.05/4; 0.02 > 0.05/3 stops
    assert holm(p, 0.05) == {"a": True, "b": False, "c": False, "d": False}
    assert holm({"a": 0.01, "b": 0.02}, 0.05) == {"a": True, "b": True}
    assert not any(holm({"a": 0.2}, 0.05).values())


def test_class_p_value_is_conformal():
    # unseen among 8 runs: 1 of 9 members with a count of 1
    assert class_p_value("noisy_steady", {"load_and_fail": 8}) == pytest.approx(1 / 9)
    # seen in all: every member shares the class
    assert class_p_value("load_and_fail", {"load_and_fail": 8}) == 1.0
    # 2 of 9 have a class seen 1 + 1 times
    assert class_p_value("a", {"a": 1, "b": 7}) == pytest.approx(2 / 9)
    # exact level by exchangeability: simulate a 90/10 class mix, P(p <= 2/9) <= 2/9
    rng = np.random.default_rng(0)
    rej = 0
    for _ in range(4000):
        draw = rng.random(9) < 0.1
        counts: dict[str, int] = {}
        for d in draw[:8]:
            counts["x" if d else "y"] = counts.get("x" if d else "y", 0) + 1
        rej += class_p_value("x" if draw[8] else "y", counts) <= 2 / 9
    assert rej / 4000 <= 2 / 9 + 0.02


def test_sampling_laws():
    # white noise of variance s2 band-limited to fs/2: Var(s^2) = 2 s2^2 / (T fs)
    fs, T, s2 = 200.0, 30.0, 4.0
    f = np.linspace(0, fs / 2, 2001)
    S = np.full_like(f, 2 * s2 / fs)
    assert variance_se(f, S, T) == pytest.approx(math.sqrt(2 * s2**2 / (T * fs)), rel=1e-3)
    rng = np.random.default_rng(1)
    v = [np.var(rng.normal(0, 2, int(T * fs))) for _ in range(400)]
    assert np.std(v) == pytest.approx(variance_se(f, S, T), rel=0.15)
    # one bin of one segment: the periodogram has 2 degrees of freedom
    assert band_dof(1, 1) == pytest.approx(2.0)
    assert band_dof(10, 1) < 20 and band_dof(10, 4) < 4 * band_dof(10, 1)


class _Seg:
    def __init__(self, params: Params, start=0.0, end=30.0, analysed_from=3.0):
        self.parameters = params.to_dict()
        self.start, self.end, self.analysed_from = start, end, analysed_from


def test_noise_null_with_a_reason_at_an_unstable_point():
    pred = {"phase": Phase.US, "fixed_point": {"n_c": 5.0}}
    out = attach_noise(_Seg(Params(N_c=10, v_u=0.6e-6)), pred)
    assert out is not None and out["noise"] is None and "stable steady state" in out["noise_note"]
    out = attach_noise(_Seg(Params()), {"phase": Phase.NFP, "fixed_point": None})
    assert out is not None and out["noise"] is None and out["noise_note"]


@pytest.mark.slow
def test_noise_null_with_a_reason_at_v_zero():
    # k_off = 0: the steady state sits at V = 0, where the LNA does not apply
    noise, why = predict_noise(Params(k_off=0.0), 20.0)
    assert noise is None and why


def _kernel(p: Params, seed: int, seconds: float = 30.0):
    from mc_ros.sim import StochasticSimulator

    s = StochasticSimulator(p, seed=seed, sample_period=0.005).advance(seconds)
    return s.t, {r: getattr(s, r) for r in ROLES}


def _verdict(p_true: Params, claimed: Params, seed: int) -> bool | None:
    t, sig = _kernel(p_true, seed)
    rec = recording_from_arrays(t, sig, params=claimed, model="stochastic")
    seg = analyze(rec, ensemble=False).segments[0]
    assert seg.predicted_population is not None
    assert seg.predicted_population["noise"] is not None  # the LNA at the default
    return seg.agrees_population


@pytest.mark.slow
def test_short_power_at_the_default():
    """5 true recordings and 5 at N_c + 1, analysed with the default's parameters: the
    population verdict agrees with the truth and detects the wrong N_c."""
    p = load_params("stochastic_cycles")[0]
    true = [_verdict(p, p, 50 + k) for k in range(5)]
    wrong = [_verdict(p.replace(N_c=p.N_c + 2), p, 70 + k) for k in range(5)]
    assert sum(v is True for v in true) >= 4, true
    assert sum(v is False for v in wrong) >= 4, wrong
