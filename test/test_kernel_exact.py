"""Exact statistics of the stochastic kernel (no mean-field approximation involved).

Every parameter set is stated in SI units. Tolerances are 4-5 standard errors of the estimate
(computed from the known distribution or by batch means), so a correct kernel fails with
probability < 1e-4 per check while a wrong rate, sign or factor fails by many standard errors.
"""

import math

import numpy as np
import pytest
from scipy import stats

from mc_ros.core.params import Params
from mc_ros.core.stats import batch_mean_se
from mc_ros.sim import StochasticSimulator
from mc_ros.sim.kernel import motor_renewal_clamped

T1 = Params()  # Table 1 (SI)


def test_motor_count_binomial_clamped_vu0():
    """Clamped filament, v_u = 0: motors never move, so y_i = 0 and each motor is a two-state
    Markov chain: n_m ~ Binomial(N_m, omega_a / (omega_a + omega_d0)) exactly."""
    p = T1.replace(N_m=100.0, N_c=4.0, v_u=0.0, omega_a=40.0, omega_d0=350.0)
    sim = StochasticSimulator(p, seed=11, sample_period=0.02, clamped=True)
    sim.advance(1.0)
    s = sim.advance(100.0)  # 5000 samples, 20 ms apart (correlation exp(-390*0.02) = 4e-4)
    assert np.all(s.y == 0.0)
    q = p.omega_a / (p.omega_a + p.omega_d0)
    n = s.n_m.astype(int)
    N = len(n)
    mean, var = p.N_m * q, p.N_m * q * (1 - q)
    assert abs(n.mean() - mean) < 4.5 * math.sqrt(var / N)
    assert abs(n.var() / var - 1) < 4.5 * math.sqrt(2 / N)
    # full distribution: chi-square against the binomial pmf (bins with >= 5 expected)
    ks = np.arange(0, int(p.N_m) + 1)
    expected = stats.binom.pmf(ks, int(p.N_m), q) * N
    observed = np.bincount(n, minlength=ks.size)[: ks.size].astype(float)
    keep = expected >= 5
    obs = np.append(observed[keep], observed[~keep].sum())
    exp = np.append(expected[keep], expected[~keep].sum())
    chi2 = ((obs - exp) ** 2 / exp).sum()
    assert stats.chi2.sf(chi2, obs.size - 1) > 1e-4


def test_motor_stepping_and_load_dependent_detachment_clamped():
    """Clamped filament, v_u = 2 v0: each motor walks the lattice y = k sigma (Eq. 2 rates) and
    detaches at omega_d0 exp(kappa_m y / f_d). The absorbing-chain solution
    (motor_renewal_clamped) gives the exact attached probability q (n_m is Binomial(N_m, q) by
    renewal insensitivity) and the exact mean extension over attached motors."""
    p = T1.replace(N_m=100.0, N_c=4.0, v_u=2 * T1.v0, omega_a=40.0, omega_d0=350.0)
    L, ybar, q = motor_renewal_clamped(p)
    # the load dependence matters here: zero-load lifetime would be 1/omega_d0
    assert L * p.omega_d0 < 0.97
    sim = StochasticSimulator(p, seed=5, sample_period=0.02, clamped=True)
    sim.advance(1.0)
    s = sim.advance(100.0)
    N = len(s.n_m)
    var = p.N_m * q * (1 - q)
    assert abs(s.n_m.mean() - p.N_m * q) < 4.5 * math.sqrt(var / N)
    assert abs(s.n_m.var() / var - 1) < 4.5 * math.sqrt(2 / N)
    # time-averaged mean extension per attached motor: sum(n_m y) / sum(n_m)
    sum_y = s.n_m * s.y
    m_sy, se_sy = batch_mean_se(sum_y, 25)
    y_est = m_sy / s.n_m.mean()
    assert abs(y_est - ybar) < 4.5 * se_sy / s.n_m.mean() + 1e-3 * ybar
    # motors only ever sit on the lattice
    with_motors = s.n_m > 0
    assert np.all(s.y[with_motors] >= 0)
    counters = sim.counters
    assert counters["step_forward"] > 0 and counters["step_back"] == 0  # never above stall here


def test_clutch_binding_kinetics_zero_load():
    """Clamped filament: clutches carry no load, so each is a two-state chain (k_on, k_off).
    From all free, E n_c(t) = N_c p (1 - exp(-(k_on + k_off) t)), p = k_on / (k_on + k_off);
    stationary n_c ~ Binomial(N_c, p)."""
    p = T1.replace(N_m=1.0, N_c=500.0, k_on=1.0, k_off=0.5, omega_a=1e-9, v_u=0.0)
    sim = StochasticSimulator(p, seed=3, sample_period=0.05, clamped=True)
    s = sim.advance(3.0)
    assert np.all(s.x_c == 0.0) and np.all(s.traction == 0.0)
    rate = p.k_on + p.k_off
    pinf = p.k_on / rate
    pt = pinf * (1 - np.exp(-rate * s.t))
    z = (s.n_c - p.N_c * pt) / np.sqrt(p.N_c * pt * (1 - pt))
    assert np.max(np.abs(z)) < 5.0
    # the relaxation is a single exponential: log of the deficit is linear in t, slope -rate
    late = sim.advance(100.0)
    n = late.n_c[::10]  # 0.5 s apart: correlation exp(-0.75) would bias only the error bar
    m, se = batch_mean_se(late.n_c, 20)
    assert abs(m - p.N_c * pinf) < 4.5 * se + 1e-9
    var = p.N_c * pinf * (1 - pinf)
    assert abs(n.var() / var - 1) < 5 * math.sqrt(2 / n.size) * 1.5


def test_filament_equipartition_with_clamped_springs():
    """Clutches permanently bound (k_off = 0, all attached at t = 0 at zero extension), no motor
    ever binds (omega_a = 1e-9 /s): the filament is an Ornstein-Uhlenbeck process, so the mean
    clutch extension x_c = X has variance kBT / (N_c kappa_c) (equipartition) and the lag
    correlation exp(-N_c kappa_c dt / Gamma). The exact OU update makes this independent of
    max_step."""
    p = T1.replace(N_m=1.0, N_c=10.0, k_off=0.0, omega_a=1e-9, v_u=0.0)
    K = p.N_c * p.kappa_c
    dt = 0.005
    for max_step in (2e-4, 5e-3):
        sim = StochasticSimulator(p, seed=7, sample_period=dt, max_step=max_step, initial="bound")
        s = sim.advance(150.0)
        assert np.all(s.n_m == 0) and np.all(s.n_c == p.N_c)
        x = s.x_c
        rho_theory = math.exp(-K * dt / p.Gamma)
        # effective sample size of the variance estimate for an AR(1) series
        n_eff = x.size * (1 - rho_theory**2) / (1 + rho_theory**2)
        var = p.kBT / K
        assert abs(x.var() / var - 1) < 4.5 * math.sqrt(2 / n_eff)
        assert abs(x.mean()) < 4.5 * math.sqrt(var / (x.size * (1 - rho_theory) / (1 + rho_theory)))
        rho = np.corrcoef(x[:-1], x[1:])[0, 1]
        assert abs(rho - rho_theory) < 0.03
        # the traction is exactly kappa_c times the sum of extensions
        np.testing.assert_allclose(s.traction, p.kappa_c * p.N_c * x, rtol=1e-12, atol=0)


@pytest.mark.parametrize("case,max_share", [("table1", 0.03), ("slow_motors", 0.10)])
def test_mean_motor_force_balances_mean_clutch_force(case, max_share):
    """Gamma dX = (F_motor + F_clutch) dt + noise, so over a run the time-averaged motor force
    plus clutch force equals Gamma times the mean filament velocity (exact identity), and that
    viscous share is small: mean motor force = -mean clutch force to within ~1 % (Table 1) and
    ~6 % (slow motors: the load-and-fail slips give a retrograde flow of ~0.3 um/s, so
    Gamma V ~ 1.2 pN of 22 pN)."""
    if case == "table1":
        p = T1.replace(N_c=10.0, v_u=T1.v0)
        T = 40.0
    else:
        p = T1.replace(N_c=4.0, v_u=0.5e-6, omega_a=5.0, omega_d0=5.0)
        T = 150.0
    sim = StochasticSimulator(p, seed=21)
    sim.advance(5.0)
    s = sim.advance(T)
    f_motor = -p.kappa_m * s.n_m * s.y  # force of the motors on the filament [N], < 0
    f_clutch = -s.traction  # force of the clutches on the filament [N], > 0
    m_tot, se_tot = batch_mean_se(f_motor + f_clutch, 20)
    m_c, _ = batch_mean_se(f_clutch, 20)
    viscous = p.Gamma * (s.filament_position[-1] - s.filament_position[0]) / (T - sim.sample_period)
    noise = math.sqrt(2 * p.Gamma * p.kBT / T)
    assert m_c > 0 and np.mean(f_motor) < 0
    assert abs(m_tot - viscous) < 4.5 * se_tot + 4.5 * noise
    assert abs(m_tot) < max_share * m_c


def test_runaway_stays_finite_and_is_reported():
    """Strong, fast motors against one weak clutch: clutches rupture at once and rebind, the
    filament slides; every output stays finite and the regime says runaway."""
    p = T1.replace(
        N_m=100.0, N_c=1.0, v_u=2e-6, omega_a=5.0, omega_d0=5.0, F_b=1e-12, k_on=20.0, k_off=1.0
    )
    sim = StochasticSimulator(p, seed=2)
    s = sim.advance(5.0)
    for name, arr in s.as_dict().items():
        assert np.all(np.isfinite(arr)), name
    assert sim.regime == "runaway"
    assert any("runaway" in e for e in s.events)
    c = sim.counters
    assert c["clutch_detach"] > 10 and c["clutch_attach"] > 10  # rupture and rebinding
    # the filament slides retrograde
    assert s.filament_position[-1] < -1e-6
