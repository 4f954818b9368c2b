"""Stochastic kernel against the mean-field model, where the two must agree.

The mean-field ODE lets the mean motor extension follow dy/dt = v_m + dx_c/dt, ignoring that
every motor binds at zero extension and steps in units of sigma. With Table 1 rates a motor
lives ~3 ms and makes less than one step, so the two models differ (docs/kernel.md measures
by how much). They must agree when motors reach stall long before they unbind (omega_a,
omega_d0 divided by 100, v_u = 5 um/s: stall after ~6 ms, stalled lifetime ~36 ms) in the
large-system limit (N_m, N_c and Gamma scaled up together by s, which leaves the mean-field
trajectory unchanged in SI units and shrinks the fluctuations as 1/sqrt(s)).

Tolerances (documented in docs/kernel.md, "Agreement"):

* y: the stepping bias. y0 = f_s / kappa_m = 3.006 sigma, so a stalled motor sits at 3 sigma
  and back-steps to 2 sigma whenever the filament pushes it past stall: |y - y0| <= sigma / 2.
* n_m: 4 SE plus the exact stepping bias of n_m for a static filament (lattice walk from zero
  extension, :func:`mc_ros.sim.kernel.motor_renewal_clamped`), the large-s limit of that bias.
* n_c: 4 SE plus 1 % (clutch loads ~0.7 pN << F_b: exp(|f|/F_b) nearly linear, no Jensen gap).
* traction: force balance makes traction = -<n_m kappa_m y> (viscous force ~0.1 %), so its
  tolerance is 4 SE plus the measured relative deviations of n_m and y, each bounded above.
"""

import math

import numpy as np

from mc_ros.core import model
from mc_ros.core.params import Params
from mc_ros.core.stats import batch_mean_se, spectral_peak
from mc_ros.sim import MeanFieldSimulator, StochasticSimulator
from mc_ros.sim.kernel import motor_renewal_clamped

T1 = Params()


def _scaled(s, **changes):
    """Table 1 with N_m, N_c and Gamma scaled by s (changes given at s = 1, SI)."""
    p = T1.replace(**changes)
    return p.replace(N_m=p.N_m * s, N_c=p.N_c * s, Gamma=p.Gamma * s)


def test_large_system_slow_motor_limit_agrees_with_fixed_point():
    s_fac = 30
    p = _scaled(s_fac, omega_a=0.4, omega_d0=3.5, v_u=5e-6, N_c=10.0)
    a = model.analyse(p)
    assert a.fixed_point_exists and a.phase in ("S", "SS")
    fp = a.fixed_point
    tr0 = p.kappa_c * fp["n_c"] * fp["x_c"]
    sim = StochasticSimulator(p, seed=99)
    sim.advance(10.0)
    s = sim.advance(60.0)
    m_nm, se_nm = batch_mean_se(s.n_m, 12)
    m_nc, se_nc = batch_mean_se(s.n_c, 12)
    m_y, se_y = batch_mean_se(s.y, 12)
    m_tr, se_tr = batch_mean_se(s.traction, 12)

    # stepping bias of y
    assert abs(m_y - fp["y"]) <= p.sigma / 2 + 4 * se_y
    # n_m: between the continuous (mean-field) and the static-filament lattice limit
    _, _, q = motor_renewal_clamped(p)
    bias_nm = abs(q * p.N_m - fp["n_m"])
    assert bias_nm / fp["n_m"] < 0.12
    assert abs(m_nm - fp["n_m"]) <= 4 * se_nm + bias_nm
    # n_c: no stepping effect
    assert abs(m_nc - fp["n_c"]) <= 4 * se_nc + 0.01 * fp["n_c"]
    # traction (negative: retrograde pull), via force balance
    assert m_tr < 0
    rel = abs(m_y - fp["y"]) / fp["y"] + abs(m_nm - fp["n_m"]) / fp["n_m"]
    assert abs(m_tr - tr0) <= 4 * se_tr + rel * abs(tr0)
    assert abs(m_tr - tr0) / abs(tr0) < 0.12
    # the mean-field twin settles on the same fixed point (stable there)
    mf = MeanFieldSimulator(p)
    mf.advance(20.0)
    last = mf.advance(1.0)
    np.testing.assert_allclose(last.traction[-1], tr0, rtol=1e-3)
    np.testing.assert_allclose(last.n_c[-1], fp["n_c"], rtol=1e-3)


def _cubic_hopf(p):
    d = p.dimensionless()
    A, B, C = model.coefficients_koff0(d)
    return float(model.hopf_function_koff0(A, B, C))


def test_koff0_unstable_side_of_cubic_hopf_limit_cycle_matches():
    """k_off = 0 (Appendix D): clutches permanently bound (all attached at t = 0), so the
    clutch part is exact. omega_a = omega_d0 = 3.5 /s, f_d = 2.4 pN, N_c = 2 per 100 motors,
    s = 10: the cubic's Hopf line A'B' - C' = 0 is at v_H = 7.89 um/s. At 0.6 v_H (cubic:
    unstable spiral, motors stall after ~10 ms, stalled lifetime ~25 ms) both models show a
    limit cycle of the same frequency and comparable amplitude. (Beyond v_H the stochastic
    cycle persists while the ODE is stable: docs/kernel.md reports it.)"""
    from scipy.optimize import brentq

    def base(v_u):
        return _scaled(10, omega_a=3.5, omega_d0=3.5, v_u=v_u, N_c=2.0, k_off=0.0)

    v_h = brentq(lambda v: _cubic_hopf(base(v)), 1e-6, 2e-5)
    assert 7.0e-6 < v_h < 9.0e-6
    p = base(0.6 * v_h)
    assert _cubic_hopf(p) < 0
    mf = MeanFieldSimulator(p)
    mf.advance(30.0)
    m = mf.advance(20.0)
    f_mf, q_mf = spectral_peak(m.traction, mf.sample_period)
    cv_mf = m.traction.std() / abs(m.traction.mean())
    assert cv_mf > 0.2 and q_mf > 5
    sim = StochasticSimulator(p, seed=8, initial="bound")
    sim.advance(5.0)
    s = sim.advance(30.0)
    assert np.all(s.n_c == p.N_c)
    f_st, q_st = spectral_peak(s.traction, sim.sample_period)
    cv_st = s.traction.std() / abs(s.traction.mean())
    assert q_st > 5, "no sharp spectral peak: not a limit cycle"
    assert cv_st > 0.5 * cv_mf
    # frequency resolution of a 20 s Welch segment is 0.05 Hz
    assert abs(f_st - f_mf) <= 0.1 * f_mf + 0.05


def test_koff0_stable_side_of_cubic_hopf_only_noise():
    """Stable side in the agreeing regime (omega_a = 0.4 /s, omega_d0 = 3.5 /s, v_u = 5 um/s,
    N_c = 1 per 100 motors, k_off = 0; cubic: stable): the ODE relaxes to the fixed point and
    the stochastic traction only fluctuates, with a coefficient of variation that falls with
    system size (as 1/sqrt(s) for noise-driven quasi-cycles; a limit cycle would not)."""
    cv = {}
    for s_fac in (8, 32):
        p = _scaled(s_fac, omega_a=0.4, omega_d0=3.5, v_u=5e-6, N_c=1.0, k_off=0.0)
        assert _cubic_hopf(p) > 0
        sim = StochasticSimulator(p, seed=4, initial="bound")
        sim.advance(5.0)
        s = sim.advance(30.0)
        cv[s_fac] = s.traction.std() / abs(s.traction.mean())
    assert cv[32] < 0.7 * cv[8]
    mf = MeanFieldSimulator(p)
    mf.advance(20.0)
    m = mf.advance(2.0)
    assert m.traction.std() / abs(m.traction.mean()) < 1e-4
    assert math.isfinite(cv[32])
