"""N_m = 0, a clutch-only system: accepted and run everywhere."""

import numpy as np
import pytest

from mc_ros.core.model import analyse
from mc_ros.core.params import ParameterError, Params
from mc_ros.sim import MeanFieldSimulator, StochasticSimulator


def test_n_m_zero_is_accepted_and_negative_refused():
    assert Params(N_m=0).N_m == 0.0
    with pytest.raises(ParameterError, match="N_m"):
        Params(N_m=-1)


def test_linear_analysis_of_the_clutch_only_system_is_a_stable_node():
    p = Params(N_m=0, N_c=4)
    r = analyse(p)
    k = p.k_on + p.k_off
    n_c = p.N_c * p.k_on / k
    assert r.phase == "S" and r.fixed_point_exists
    assert r.fixed_point == {"x_c": 0.0, "y": 0.0, "n_m": 0.0, "n_c": pytest.approx(n_c)}
    rates = sorted(-e[0] for e in r.eigenvalues_per_s)
    assert rates == pytest.approx(sorted([k, n_c * p.kappa_c / p.Gamma]))


def test_kernel_with_no_motors_binds_clutches_and_carries_only_thermal_load():
    p = Params(N_m=0, N_c=20)
    s = StochasticSimulator(p, seed=3).advance(20.0)
    assert np.all(s.n_m == 0) and np.all(s.y == 0)
    n_c = s.n_c[len(s.n_c) // 2 :]
    expected = p.N_c * p.k_on / (p.k_on + p.k_off)
    assert abs(n_c.mean() - expected) < 0.1 * expected
    # no motor pulls: the clutches hold the filament against thermal noise only
    assert abs(s.traction.mean()) < 3 * np.sqrt(p.kBT * p.N_c * p.kappa_c)


def test_meanfield_with_no_motors_relaxes_to_unloaded_clutches():
    p = Params(N_m=0, N_c=4)
    s = MeanFieldSimulator(p, initial=(-1e-8, 0.0, 0.0, 1.0)).advance(10.0)
    assert s.n_m[-1] == 0 and abs(s.x_c[-1]) < 1e-12
    assert s.n_c[-1] == pytest.approx(p.N_c * p.k_on / (p.k_on + p.k_off), rel=1e-3)
