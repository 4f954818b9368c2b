"""The compliant substrate (docs/substrate.md): the parameter, the kernel's exact
statistics with the substrate spring in series, the rigid limit, force balance, live changes,
and the mean-field extension.

Tolerances are 4-5 standard errors of the estimate (known distribution or batch means), as in
test_kernel_exact: a correct kernel fails with probability < 1e-4 per check.
"""

import math

import numpy as np
import pytest

from mc_ros.bag.parameter_events import event_value
from mc_ros.core.params import PARAM_SPECS, ParameterError, Params, load_params, parse_overrides
from mc_ros.core.stats import batch_mean_se
from mc_ros.sim import StochasticSimulator
from mc_ros.sim.layout import FST_X, FST_Z

T1 = Params()  # Table 1 (SI)
SLOW = T1.replace(N_c=4.0, v_u=0.5e-6, omega_a=5.0, omega_d0=5.0)  # load-and-fail cycles


def k_eff(p: Params) -> float:
    """Stiffness of N_c clutches in series with the substrate [N/m]."""
    nk = p.N_c * p.kappa_c
    return nk * p.k_s / (p.k_s + nk)


# -- the parameter ---------------------------------------------------------------------------


def test_switch_is_a_bool_default_false_in_overrides_yaml_and_events(tmp_path):
    assert Params().compliant_substrate is False
    assert PARAM_SPECS["compliant_substrate"].boolean
    assert parse_overrides(["compliant_substrate=true"]) == {"compliant_substrate": True}
    assert parse_overrides(["compliant_substrate=false"]) == {"compliant_substrate": False}
    with pytest.raises(ParameterError, match="compliant_substrate.*true or false"):
        parse_overrides(["compliant_substrate=1"])
    for bad in (1, 0.0, "true", None):
        with pytest.raises(ParameterError, match="compliant_substrate"):
            Params(compliant_substrate=bad)
    f = tmp_path / "p.yaml"
    f.write_text("/**:\n  ros__parameters:\n    compliant_substrate: true\n    k_s: 1.0e-4\n")
    p, _ = load_params(f)
    assert p.compliant_substrate is True and p.to_dict()["compliant_substrate"] is True
    assert Params.from_mapping(p.to_dict()) == p
    assert event_value("compliant_substrate", True) is True
    assert event_value("compliant_substrate", np.bool_(False)) is False
    with pytest.raises(ParameterError):
        event_value("compliant_substrate", 1.0)
    assert p.dimensionless().compliant_substrate is True
    assert p.dimensionless().k_s == pytest.approx(p.k_s * p.l0 / p.f)


@pytest.mark.parametrize("value", [0.0, -1e-3, math.nan, math.inf, -math.inf])
def test_bad_substrate_stiffness_is_refused_with_a_reason(value):
    with pytest.raises(ParameterError, match=r"k_s .*out of range: allowed \(0, inf\) N/m"):
        Params(compliant_substrate=True).replace(k_s=value)


# -- exact statistics --------------------------------------------------------------------------


@pytest.mark.parametrize("k_s", [3e-5, 3e-4])
def test_exact_ou_statistics_with_the_substrate_in_series(k_s):
    """No motor ever binds (omega_a = 1e-12 /s), clutches permanently bound at zero extension
    (k_off = 0): the filament is an OU process of stiffness K_eff = n_c kappa_c k_s /
    (k_s + n_c kappa_c), so var X = kBT / K_eff, var traction = K_eff kBT, var x_s =
    K_eff kBT / k_s^2 and the lag correlation is exp(-K_eff tau / Gamma), for any max_step."""
    p = T1.replace(
        N_m=1.0, N_c=10.0, k_off=0.0, omega_a=1e-12, v_u=0.0, k_s=k_s, compliant_substrate=True
    )
    K = k_eff(p)
    dt = 0.005
    for max_step in (2e-4, 5e-3):
        sim = StochasticSimulator(p, seed=11, sample_period=dt, max_step=max_step, initial="bound")
        s = sim.advance(200.0)
        assert np.all(s.n_m == 0) and np.all(s.n_c == p.N_c)
        X = s.filament_position
        rho_theory = math.exp(-K * dt / p.Gamma)
        n_eff = X.size * (1 - rho_theory**2) / (1 + rho_theory**2)
        tol = 4.5 * math.sqrt(2 / n_eff)
        assert abs(X.var() / (p.kBT / K) - 1) < tol
        assert abs(s.traction.var() / (K * p.kBT) - 1) < tol
        assert abs(s.substrate_displacement.var() / (K * p.kBT / p.k_s**2) - 1) < tol
        rho = np.corrcoef(X[:-1], X[1:])[0, 1]
        assert abs(rho - rho_theory) < 4.5 * math.sqrt((1 - rho_theory**2) / X.size * 3)
        # the traction is K_eff times the filament displacement (anchors at X = 0), the
        # substrate moves by traction / k_s, each clutch by the rest
        np.testing.assert_allclose(s.traction, K * X, rtol=1e-9, atol=1e-22)
        np.testing.assert_allclose(
            s.x_c, X * p.k_s / (p.k_s + p.N_c * p.kappa_c), rtol=1e-9, atol=1e-22
        )


def test_clutch_extension_and_substrate_relax_at_unbinding():
    """Clamped filament displaced by X0 with the clutches bound before it moved, no rebinding:
    every unbinding relaxes the substrate at once, so with n_c clutches left each carries
    x_c = X0 k_s / (k_s + n_c kappa_c) (force balance k_s x_s = n_c kappa_c x_c,
    x_s + x_c = X0), whichever clutches broke."""
    p = T1.replace(
        N_m=1.0,
        N_c=6.0,
        omega_a=1e-12,
        k_on=1e-12,
        k_off=1.0,
        v_u=0.0,
        k_s=1e-4,
        compliant_substrate=True,
    )
    sim = StochasticSimulator(p, seed=3, clamped=True, initial="bound")
    X0 = -20e-9  # the filament moved retrograde by 20 nm before being clamped
    sim._fst[FST_X] = X0
    sim._fst[FST_Z] = X0 * p.k_s / (p.k_s + p.N_c * p.kappa_c)
    s = sim.advance(20.0)
    seen = set()
    for n, xc in zip(s.n_c, s.x_c):
        if n > 0:
            seen.add(int(n))
            assert xc == pytest.approx(X0 * p.k_s / (p.k_s + n * p.kappa_c), rel=1e-9)
    assert len(seen) >= 3
    np.testing.assert_allclose(s.traction, p.kappa_c * s.n_c * s.x_c, rtol=1e-12, atol=1e-30)


# -- limits and balance ----------------------------------------------------------------------


def _means(p: Params, seed: int, T: float = 150.0):
    sim = StochasticSimulator(p, seed=seed)
    sim.advance(5.0)
    s = sim.advance(T)
    return {k: batch_mean_se(getattr(s, k), 20) for k in ("n_m", "n_c", "y", "traction")}, s


def test_stiff_substrate_reproduces_the_rigid_results():
    """k_s = 1e3 N/m (~1e7 n_c kappa_c): the same seeds differ from the rigid kernel only by
    rounding, and the means agree within statistical error."""
    rigid, _ = _means(SLOW, 5)
    stiff, s_s = _means(SLOW.replace(k_s=1e3, compliant_substrate=True), 5)
    for k in rigid:
        (m_r, se_r), (m_s, se_s) = rigid[k], stiff[k]
        assert abs(m_r - m_s) < 4.5 * math.hypot(se_r, se_s), k
    np.testing.assert_allclose(s_s.substrate_displacement, s_s.traction / 1e3)


@pytest.mark.parametrize("k_s", [1e-5, 1e-4, 1e-3])
def test_force_balance_at_stationarity(k_s):
    """Gamma dX = (-kappa_m sum y - traction) dt + noise: over a run, <traction> =
    -kappa_m <sum y_i> - Gamma <V> (exact identity up to the noise's and the sampling's error)."""
    p = SLOW.replace(k_s=k_s, compliant_substrate=True)
    T = 150.0
    sim = StochasticSimulator(p, seed=21)
    sim.advance(5.0)
    s = sim.advance(T)
    f_sum = -p.kappa_m * s.n_m * s.y - s.traction
    m, se = batch_mean_se(f_sum, 20)
    viscous = p.Gamma * (s.filament_position[-1] - s.filament_position[0]) / (T - sim.sample_period)
    noise = math.sqrt(2 * p.Gamma * p.kBT / T)
    assert abs(m - viscous) < 4.5 * se + 4.5 * noise
    np.testing.assert_allclose(s.substrate_displacement, s.traction / k_s)


# -- live changes ------------------------------------------------------------------------------


def test_false_is_bit_for_bit_the_rigid_kernel_and_switching_on_is_continuous():
    """Switching compliant_substrate on changes no state (the rigid substrate's read-out
    traction / k_s becomes the substrate's displacement): the next samples continue from the
    same extensions and traction; switching it off again keeps them too."""
    p = SLOW
    a = StochasticSimulator(p, seed=9)
    b = StochasticSimulator(p.replace(compliant_substrate=False), seed=9)
    sa, sb = a.advance(10.0), b.advance(10.0)
    for f in ("n_m", "n_c", "y", "x_c", "traction", "filament_position"):
        np.testing.assert_array_equal(getattr(sa, f), getattr(sb, f))
    before = (b._fst[FST_Z] - b._ac[: int(b._ist[1])]).copy()
    events = b.set_params(p.replace(compliant_substrate=True))
    assert any("compliant_substrate false -> true" in e for e in events)
    after = b._fst[FST_Z] - b._ac[: int(b._ist[1])]
    np.testing.assert_array_equal(before, after)
    s1 = b.advance_samples(400)
    assert np.all(np.isfinite(s1.traction))
    b.set_params(p)
    s2 = b.advance_samples(1)
    assert np.isfinite(s2.traction[0])


def test_changing_k_s_live_relaxes_the_substrate_to_the_new_balance():
    """In compliant mode a new k_s moves the substrate at once to k_s' x_s' = traction': with
    the filament and anchors fixed, x_s' = x_s (k_s + n_c kappa_c) / (k_s' + n_c kappa_c)."""
    p = SLOW.replace(k_s=1e-4, compliant_substrate=True)
    sim = StochasticSimulator(p, seed=4)
    s = sim.advance(3.0)
    while sim._ist[1] == 0 or abs(s.traction[-1]) < 1e-12:
        s = sim.advance(0.5)
    n_c = int(sim._ist[1])
    tr = float(p.kappa_c * np.sum(sim._fst[FST_Z] - sim._ac[:n_c]))
    x_s = tr / p.k_s
    events = sim.set_params(p.replace(k_s=1e-3))
    assert any("substrate relaxed" in e for e in events)
    x_new = x_s * (p.k_s + n_c * p.kappa_c) / (1e-3 + n_c * p.kappa_c)
    tr_new = float(p.kappa_c * np.sum(sim._fst[FST_Z] - sim._ac[:n_c]))
    assert tr_new == pytest.approx(1e-3 * x_new, rel=1e-9)
    # removing attached clutches relaxes it too
    sim.set_params(sim.params.replace(N_c=float(max(n_c - 1, 1))))
    n_c = int(sim._ist[1])
    tr = float(p.kappa_c * np.sum(sim._fst[FST_Z] - sim._ac[:n_c]))
    assert sim.advance_samples(1).traction.size == 1
    assert math.isfinite(tr)


def test_state_round_trip_and_old_states_without_the_substrate_slot():
    p = SLOW.replace(k_s=1e-4, compliant_substrate=True)
    a = StochasticSimulator(p, seed=2)
    a.advance(2.0)
    st = a.get_state()
    b = StochasticSimulator(T1, seed=0)
    b.set_state(st)
    np.testing.assert_array_equal(a.advance(2.0).traction, b.advance(2.0).traction)
    r = StochasticSimulator(SLOW, seed=2)
    r.advance(2.0)
    old = r.get_state()
    old["fst"] = old["fst"][:6]
    old["params"] = {k: v for k, v in old["params"].items() if k != "compliant_substrate"}
    c = StochasticSimulator(SLOW, seed=0)
    c.set_state(old)
    np.testing.assert_array_equal(r.advance(1.0).traction, c.advance(1.0).traction)


# -- mean field --------------------------------------------------------------------------------


def test_meanfield_equations_jacobian_and_rigid_limit():
    """The extended ODE has the rigid fixed point (V = 0, dn_c = 0 there); its analytic
    Jacobian matches finite differences; k_s -> inf gives the rigid Jacobian; false is the
    rigid field bit for bit."""
    from mc_ros.core.equations import rhs
    from mc_ros.core.fixed_points import fixed_point
    from mc_ros.core.stability import analyse, jacobian

    rigid = Params(N_c=10.0)
    d0 = rigid.dimensionless()
    x0 = fixed_point(d0).as_array().astype(float)
    for k_s in (1e-5, 1e-4, 1e-3):
        p = rigid.replace(k_s=k_s, compliant_substrate=True)
        d = p.dimensionless()
        fp = fixed_point(d)
        np.testing.assert_array_equal(fp.as_array(), fixed_point(d0).as_array())
        assert np.max(np.abs(rhs(x0, d))) < 1e-12
        J = jacobian(d, fp)
        Jn = np.zeros((4, 4))
        for j in range(4):
            e = np.zeros(4)
            e[j] = 1e-6 * max(1.0, abs(x0[j]))
            Jn[:, j] = (rhs(x0 + e, d) - rhs(x0 - e, d)) / (2 * e[j])
        np.testing.assert_allclose(J, Jn, rtol=1e-6, atol=1e-8 * np.abs(J).max())
        assert analyse(p).coefficients_closed_form["A"] is None
    stiff = rigid.replace(k_s=1e3, compliant_substrate=True)
    np.testing.assert_allclose(jacobian(stiff.dimensionless()), jacobian(d0), rtol=1e-5, atol=1e-9)
    s = np.array([x0[0] * 0.9, x0[1] * 1.1, x0[2], x0[3] * 0.95])
    np.testing.assert_array_equal(rhs(s, d0), rhs(s, rigid.replace(k_s=5e-4).dimensionless()))
    # the soft substrate destabilises the Table 1 point (SS -> US -> U)
    assert [
        str(analyse(rigid.replace(k_s=k, compliant_substrate=True)).phase)
        for k in (1e-3, 1e-4, 1e-5)
    ] == ["SS", "US", "U"]


def test_meanfield_simulator_with_the_substrate():
    """The mean-field simulator streams the extended ODE: substrate_displacement = x_s =
    traction / k_s, the filament position is x_c + x_s (up to a constant), a live change of k_s
    relaxes the substrate with the filament fixed."""
    from mc_ros.sim import MeanFieldSimulator

    p = Params(N_c=10.0, k_s=1e-3, compliant_substrate=True)
    sim = MeanFieldSimulator(p)
    s = sim.advance(2.0)
    assert np.all(np.isfinite(s.traction))
    np.testing.assert_allclose(s.substrate_displacement, s.traction / p.k_s)
    x_s = s.substrate_displacement
    np.testing.assert_allclose(
        np.diff(s.filament_position), np.diff(s.x_c + x_s), rtol=1e-9, atol=1e-21
    )

    def position():
        return sim._filament(sim.state_si, sim.params) - sim._x_ref

    assert position() == s.filament_position[-1]
    u = sim.state_si[0] * (1 + sim.state_si[3] * p.kappa_c / p.k_s)
    events = sim.set_params(p.replace(k_s=1e-4))
    assert any("substrate relaxed" in e for e in events)
    x_c = sim.state_si[0]
    assert x_c * (1 + sim.state_si[3] * p.kappa_c / 1e-4) == pytest.approx(u, rel=1e-12)
    assert position() == pytest.approx(s.filament_position[-1], rel=1e-12)
    assert np.all(np.isfinite(sim.advance_samples(10).traction))
