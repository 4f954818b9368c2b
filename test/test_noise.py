"""The linear-noise approximation of the population model (mc_ros.core.population.noise,
docs/noise.md): exact cases (binomial counts with the filament clamped, equipartition of the
filament), the Lyapunov residual, the PSD's integral, refinement of S(f), system-size
scaling, bad input, the registry capability and mc_stability --noise; the kernel comparison
is ``slow``."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from mc_ros.core.params import Params, load_params
from mc_ros.core.population import noise as N
from mc_ros.core.population.steady import steady_states
from mc_ros.core.theory import Capability, CapabilityError, get_theory


def node_default() -> Params:
    return load_params("stochastic_cycles")[0]


def slow_Nc20_2v0() -> Params:
    p = Params()
    return p.replace(omega_a=5.0, omega_d0=5.0, N_c=20.0, v_u=2 * p.v0)


@pytest.fixture(scope="module")
def node_half() -> N.NoiseResult:
    return N.noise_analysis(node_default(), resolution=0.5, duration_s=30.0)


def test_clamped_filament_counts_are_binomial(node_half):
    """Without the filament (no V coupling, no thermal force) the molecules are independent
    and the pools finite: n_m ~ Binomial(N_m, n_m / N_m), n_c ~ Binomial(N_c, n_c / N_c)."""
    p, s = node_default(), node_half.system
    assert s is not None
    s2 = N.NoiseSystem(**{**s.__dict__, "U": s.U.copy(), "theta": 0.0})
    s2.U[:, 2] = 0.0
    C = s2.covariance()
    for i, total in ((0, p.N_m), (1, p.N_c)):
        c, mean = s2.Cr[i], s2.means[i]
        assert abs(c @ C @ c / (mean * (1 - mean / total)) - 1) < 2e-4


def test_slow_clutches_load_independent_binomial():
    """A huge friction: V -> 0, the clutches carry no load, n_c ~ Binomial(N_c, k_on /
    (k_on + k_off)) with the filament in the model."""
    p = node_default().replace(Gamma=node_default().Gamma * 1e4)
    r = N.noise_analysis(p, resolution=0.5)
    assert r.valid, r.reason
    pc = p.k_on / (p.k_on + p.k_off)
    nc = r.readouts["n_c"]
    assert abs(nc.mean / (p.N_c * pc) - 1) < 1e-2  # the residual load: 0.6 %
    assert abs(nc.std**2 / (nc.mean * (1 - nc.mean / p.N_c)) - 1) < 5e-3


@pytest.mark.parametrize("res", [0.5, 1.0, 2.0])
def test_equipartition_of_the_filament(res):
    """Thermal force alone, filament fast against the kinetics (Gamma / 1000): the total
    spring force F = Gamma g.z has var F = K kBT, K = n_m kappa_m + n_c kappa_c. The grid's
    shift of the motor profile carries an O(h) error (0.28 % at resolution 1, halving)."""
    p = node_default()
    p = p.replace(Gamma=p.Gamma * 1e-3)
    ss = steady_states(p, res)[0]
    s = N.system_at(p, ss, res)
    s2 = N.NoiseSystem(**{**s.__dict__, "Bs": s.Bs * 0.0})
    C = s2.covariance()
    g = s2.W[:, 2] * p.Gamma
    K = p.kappa_m * s2.means[0] + p.kappa_c * s2.means[1]
    assert abs((g @ C @ g) / (K * p.kBT) - 1) < 0.006 / res + 1e-3


def test_lyapunov_residual_and_psd_integral(node_half):
    """A C + C A^T + B = 0 to round-off; int_0^inf G(f) df = variance (one-sided PSD)."""
    r = node_half
    assert r.lyapunov_residual is not None and r.lyapunov_residual < 1e-10
    f = np.geomspace(1e-4, 3e3, 500)
    G = r.psd(f)
    s = r.system
    assert s is not None
    for k in ("n_m", "n_c", "traction"):
        integral = np.trapezoid(G[k] * f, np.log(f)) + G[k][0] * f[0]
        c = s.Cr[s.names.index(k)]
        tail = 2 * (c @ (s.Bs @ c) + s.theta * (s.u @ c) ** 2) / (4 * math.pi**2 * f[-1])
        assert abs((integral + tail) / r.readouts[k].std ** 2 - 1) < 5e-3, k


def test_psd_converged_under_refinement():
    """The slow-motor point whose kernel spectrum has a line near 3 Hz: S(f) of the
    traction at resolution 1 and 2 agree within 0.5 % from 0.05 to 10 Hz."""
    p = slow_Nc20_2v0()
    ss = steady_states(p)[0]
    f = np.array([0.05, 0.5, 1.0, 2.0, 2.5, 3.0, 4.0, 6.0, 10.0])
    G1, G2 = (N.system_at(p, ss, res).psd(f)[:, 4] for res in (1.0, 2.0))
    assert np.max(np.abs(G2 / G1 - 1)) < 5e-3


def test_system_size_scaling(node_half):
    """N_m, N_c, Gamma x s: counts and forces scale by s, their variances by s, the CV by
    1/sqrt(s); the correlation time and spectral peak do not change."""
    s = 10
    p = node_default()
    ps = p.replace(N_m=p.N_m * s, N_c=p.N_c * s, Gamma=p.Gamma * s)
    r = N.noise_analysis(ps, resolution=0.5)
    for k in ("n_m", "n_c", "traction", "y"):
        a, b = node_half.readouts[k], r.readouts[k]
        assert b.cv is not None and a.cv is not None
        assert abs(b.cv * math.sqrt(s) / a.cv - 1) < 1e-3, k
        assert abs(b.correlation_time_s / a.correlation_time_s - 1) < 1e-3, k


def test_se_of_mean(node_half):
    r = node_half.readouts["traction"]
    T = 30.0
    assert r.se_mean_s == pytest.approx(r.se_of_mean(T))
    assert r.se_of_mean(1e5) == pytest.approx(math.sqrt(r.psd_zero / (2 * 1e5)), rel=1e-3)
    assert r.psd_zero == pytest.approx(4 * r.correlation_time_s * r.std**2, rel=1e-9)
    assert r.se_of_mean(1e-6) == pytest.approx(r.std, rel=1e-3)  # a short mean: one sample
    T_short = [0.01, 0.1, 1.0, 3.0, 10.0, 30.0, 100.0]
    se = [r.se_of_mean(T) for T in T_short]
    assert all(a >= b for a, b in zip(se, se[1:]))  # falls with T
    with pytest.raises(ValueError):
        r.se_of_mean(0.0)


@pytest.mark.parametrize(
    "kw, word", [({"k_off": 0.0}, "k_off = 0"), ({"N_m": 0.0}, "N_m = 0"), ({"v_u": 0.0}, "v_u")]
)
def test_invalid_points_give_a_reason(kw, word):
    r = N.noise_analysis(node_default().replace(**kw))
    assert not r.valid and r.reason and word in r.reason
    assert r.to_json() is None and r.readouts == {}


def test_capability_in_the_registry(node_half):
    assert get_theory("population").supports(Capability.NOISE)
    with pytest.raises(CapabilityError):
        get_theory("meanfield").noise(node_default())
    j = node_half.to_json()
    assert j is not None and set(j) == set(N.READOUTS)
    assert set(j["traction"]) >= {"std", "cv", "correlation_time_s", "psd_peak_hz", "psd_peak_q"}


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mc_ros.offline.mc_stability", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_mc_stability_noise_json_and_spectrum(tmp_path):
    csv = tmp_path / "s.csv"
    base = ("--theory", "population", "--params-file", "stochastic_cycles", "--json")
    r = _cli(*base, "--noise", "--spectrum", str(csv))
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    tr = d["noise"]["traction"]
    assert 0.4 < tr["cv"] < 0.8 and tr["psd_peak_hz"] is not None
    head = csv.read_text().splitlines()[0]
    assert head.startswith("f [Hz],n_m [1/Hz]") and "traction [N^2/Hz]" in head
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert data.shape[1] == 7 and np.all(data[:, 1:] > 0)
    plain = _cli(*base)
    assert "noise" not in json.loads(plain.stdout)
    bad = _cli("--theory", "population", "-p", "k_off=0", "--noise", "--json")
    assert bad.returncode == 0
    d = json.loads(bad.stdout)
    assert d["noise"] is None and "k_off = 0" in d["noise_note"]


@pytest.mark.slow
def test_kernel_s10_cv_at_the_node_default():
    """The kernel at s = 10 (N_m, N_c, Gamma x 10; 10 s + 120 s): traction, n_m, n_c CVs
    within 10 % of the LNA's at the scaled parameters."""
    from mc_ros.sim import StochasticSimulator

    p = node_default()
    s = 10
    ps = p.replace(N_m=p.N_m * s, N_c=p.N_c * s, Gamma=p.Gamma * s)
    r = N.noise_analysis(ps)
    sim = StochasticSimulator(ps, seed=3)
    sim.advance(10.0)
    smp = sim.advance(120.0)
    for k in ("traction", "n_m", "n_c"):
        v = np.asarray(getattr(smp, k))
        cv = v.std() / abs(v.mean())
        want = r.readouts[k].cv
        assert want is not None and abs(cv / want - 1) < 0.10, (k, cv, want)
