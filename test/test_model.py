"""Mean-field model and linear stability, checked against the paper's own numbers.

All parameters are stated in SI units; the defaults are Table 1 with the printed scales
(Gamma = 3.7879e-6 N s/m, kBT = 4.1250e-21 J).
"""

import dataclasses
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mc_ros.core import dynamics, model
from mc_ros.core.params import Params

P = Params()
V0 = P.v0  # 617.373 nm/s


def grid_fig3a(n=400):
    """Fig. 3a parameter space: N_c in [N_c*, 15], v_u in [0, 9.26e-6 m/s]."""
    d = P.dimensionless()
    sn = float(model.saddle_node_N_c(d))
    NC, VU = np.meshgrid(np.linspace(sn, 15.0, n), np.linspace(0.0, 9.26e-6, n), indexing="ij")
    return dataclasses.replace(d, N_c=NC, v_u=VU / d.v0)


def test_appendix_c_coefficient_limits_over_fig3a_space():
    d = grid_fig3a()
    fp = model.fixed_point(d)
    assert fp.exists.all()
    A, B, C, D = model.coefficients(d, fp)
    paper = {
        "A": (8.35772, 10.2638),
        "B": (-2.53967, 13.2611),
        "C": (-0.0142965, 4.15717),
        "D": (0.0, 0.0129296),
    }
    for name, c in zip("ABCD", (A, B, C, D)):
        lo, hi = paper[name]
        if lo != 0.0:
            assert c.min() == pytest.approx(lo, rel=1e-3), name
        assert c.max() == pytest.approx(hi, rel=1e-3), name
    assert abs(D.min()) < 1e-12  # D -> 0 at the saddle node and at v_u = 0


def test_closed_form_coefficients_of_appendix_b_equal_the_jacobian_ones():
    d = grid_fig3a(60)
    fp = model.fixed_point(d)
    for a, b in zip(model.coefficients(d, fp), model.coefficients_closed_form(d, fp)):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-14)


def test_eq_pbnosp_is_the_quartic_discriminant():
    rng = np.random.default_rng(1)
    A, B, C, D = rng.normal(size=(4, 200))
    lhs = (
        2 * A * D * (-9 * A**2 * B * C + 2 * A * B**3 + 3 * A * C**2 + 40 * B**2 * C)
        + D**2 * (27 * A**4 - 144 * A**2 * B + 192 * A * C + 128 * B**2)
        + C**2 * (4 * A**3 * C - A**2 * B**2 - 18 * A * B * C + 4 * B**3 + 27 * C**2)
    )
    rhs = 16 * D * (B**4 + 9 * B * C**2 + 16 * D**2)
    np.testing.assert_allclose(lhs - rhs, -model.discriminant(A, B, C, D), atol=1e-9)
    # and the discriminant vanishes exactly at double roots
    r = rng.normal(size=(3, 50))
    roots = np.stack([r[0], r[0], r[1], r[2]])
    c = np.array([np.poly(roots[:, i]) for i in range(50)])
    np.testing.assert_allclose(model.discriminant(*c[:, 1:].T), 0.0, atol=1e-9)


def test_saddle_node_equivalences_of_results_section():
    d = P.dimensionless()
    sn = float(model.saddle_node_N_c(d))
    assert 0.9 < sn < 1.0  # N_c* < 1 for Table 1 (the paper's diagrams start below 1)
    # no fixed point just below, two branches just above
    below = model.fixed_point(dataclasses.replace(d, N_c=sn * (1 - 1e-6)))
    assert not below.exists
    st_, un, ok = model.n_c0_branches(dataclasses.replace(d, N_c=sn * (1 + 1e-6)))
    assert ok and un < st_
    # at N_c*: Eq. (trans_nc0), its derivative, D = 0 (Eq. perpunspb) and
    # N_c n_c0 F_b = n_m0 f_s (N_c - n_c0) all hold together
    at = dataclasses.replace(d, N_c=sn)
    fp = model.fixed_point(at)
    n, m = float(fp.n_c), float(fp.n_m)
    e = np.exp(m * d.f_s / (n * d.F_b))
    assert d.k_on * (sn - n) == pytest.approx(d.k_off * n * e, rel=1e-6)
    deriv = -d.k_on - (d.k_off * e - d.k_off * m * d.f_s / (n * d.F_b) * e)
    assert abs(deriv) < 1e-6 * d.k_on
    D = float(model.coefficients(at, fp)[3])
    assert abs(D) < 1e-9
    assert sn * n * d.F_b == pytest.approx(m * d.f_s * (sn - n), rel=1e-6)


def test_stable_branch_has_positive_D_and_unstable_branch_negative_D():
    d = dataclasses.replace(P.dimensionless(), N_c=6.0)
    for branch, sign in (("stable", 1), ("unstable", -1)):
        fp = model.fixed_point(d, branch)
        assert np.sign(float(model.coefficients(d, fp)[3])) == sign
        np.testing.assert_allclose(model.rhs(fp.as_array(), d), 0.0, atol=1e-12)


def test_fig3a_inset_point_oscillates_at_about_7_hz():
    res = model.analyse(P)  # N_c = 4, v_u = 1.23475e-6 m/s (v_u~ = 2)
    assert res.phase == "US"
    assert res.oscillation_frequency_hz == pytest.approx(7.07, abs=0.05)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tc = dynamics.classify(P)
    assert tc.cls == "limit_cycle"
    assert tc.frequency_hz == pytest.approx(7.0, rel=0.03)
    # Fig. 3a inset: |x_c| within 0-80 nm
    x0 = res.fixed_point["x_c"]
    assert 0 < abs(x0) - tc.amplitude_x_c and abs(x0) + tc.amplitude_x_c < 80e-9


def test_fig3b_supercritical_hopf_at_n_c_10():
    p = P.replace(N_c=10.0)
    hopf = model.boundaries(p)["hopf_v_u"]
    assert len(hopf) == 1 and 0.4e-6 < hopf[0] < 0.8e-6
    v_h = hopf[0]
    assert model.analyse(p.replace(v_u=1.05 * v_h)).phase == "SS"
    assert model.analyse(p.replace(v_u=0.95 * v_h)).phase == "US"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cycles = [dynamics.classify(p.replace(v_u=s * v_h)) for s in (0.94, 0.76, 0.6)]
    assert all(c.cls == "limit_cycle" for c in cycles)
    a = [c.amplitude_x_c for c in cycles]
    f = [c.frequency_hz for c in cycles]
    # supercritical: amplitude grows from zero like sqrt(distance): 4x the distance, 2x the size
    assert a[0] < a[1] < a[2]
    assert a[1] / a[0] == pytest.approx(2.0, rel=0.15)
    # the frequency falls as the cycle grows
    assert f[0] > f[1] > f[2]


def test_hopf_frequency_formula_matches_integrated_cycle_near_the_line():
    p = P.replace(N_c=10.0)
    v_h = model.boundaries(p)["hopf_v_u"][0]
    on_line = model.analyse(p.replace(v_u=v_h))
    f_hopf = on_line.hopf_frequency_hz
    # on the line sqrt(C/A) is the imaginary part of the critical pair
    assert f_hopf == pytest.approx(on_line.oscillation_frequency_hz, rel=1e-6)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tc = dynamics.classify(p.replace(v_u=0.99 * v_h))
    assert tc.cls == "limit_cycle"
    assert tc.frequency_hz == pytest.approx(f_hopf, rel=0.01)


@pytest.mark.slow
def test_solvers_agree_on_the_limit_cycle():
    p = P.replace(N_c=10.0, v_u=0.6e-6)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = {m: dynamics.classify(p, method=m, rtol=1e-8) for m in ("LSODA", "Radau", "BDF")}
    ref = out["LSODA"]
    assert ref.cls == "limit_cycle"
    for m, tc in out.items():
        assert tc.cls == "limit_cycle", m
        assert tc.frequency_hz == pytest.approx(ref.frequency_hz, rel=2e-3), m
        assert tc.amplitude_x_c == pytest.approx(ref.amplitude_x_c, rel=5e-3), m


@pytest.mark.parametrize(
    "N_c,v_u_tilde,phase,cls",
    [
        (12.0, 12.0, "S", "steady"),
        (10.0, 5.0, "SS", "decaying_oscillation"),
        (10.0, 1.5, "SS", "decaying_oscillation"),
        (4.0, 2.0, "US", "limit_cycle"),
        (10.0, 0.9, "US", "limit_cycle"),
        (0.9, 2.0, "U", "runaway"),  # below N_c*: no fixed point
    ],
)
def test_trajectory_class_agrees_with_linear_prediction_away_from_boundaries(
    N_c, v_u_tilde, phase, cls
):
    p = P.replace(N_c=N_c, v_u=v_u_tilde * V0)
    assert model.analyse(p).phase == phase
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert dynamics.classify(p).cls == cls


def test_vectorised_phase_grid_matches_per_point_eigenvalues():
    nc = np.linspace(1.0, 15.0, 41)
    vu = np.linspace(0.05e-6, 9.26e-6, 43)
    code, _ = model.phase_grid(P, N_c=nc, v_u=vu)
    for i in range(0, 41, 4):
        for j in range(0, 43, 3):
            assert (
                model.PHASE_NAMES[code[i, j]]
                == model.analyse(P.replace(N_c=nc[i], v_u=vu[j])).phase
            )
    assert set(np.unique(code)) == {0, 1, 2, 3}  # the Fig. 3a plane has all four phases


def test_k_off_zero_cubic_matches_appendix_d_and_the_4d_system():
    p = P.replace(k_off=0.0, N_c=10.0, v_u=0.5e-6)
    d = p.dimensionless()
    np.testing.assert_allclose(
        model.coefficients_koff0(d),
        model.coefficients_koff0_closed_form(d, epsilon=1.0),
        rtol=1e-12,
    )
    # the quartic factorises as cubic x (lambda + k_on~): the n_c row decouples
    a, b, c = model.coefficients_koff0(d)
    quartic = np.polymul([1, a, b, c], [1, d.k_on])
    np.testing.assert_allclose(model.coefficients(d), quartic[1:], rtol=1e-10)
    # the cubic Hopf line: A'B' = C'
    hv = model.boundaries(p)["hopf_v_u"]
    assert hv
    dh = dataclasses.replace(d, v_u=hv[0] / d.v0)
    a, b, c = model.coefficients_koff0(dh)
    assert a * b == pytest.approx(c, rel=1e-9)


# -- property tests -----------------------------------------------------------------------------

params_st = st.builds(
    lambda N_c, vu, wa, kon, koff, fd: P.replace(
        N_c=N_c, v_u=vu, omega_a=wa, k_on=kon, k_off=koff, f_d=fd
    ),
    st.floats(1.5, 40.0),
    st.floats(1e-8, 2e-5),
    st.floats(5.0, 400.0),
    st.floats(0.1, 10.0),
    st.floats(0.01, 1.0),
    st.floats(1.5e-12, 5e-12),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(params_st)
def test_analytic_jacobian_matches_finite_differences(p):
    d = p.dimensionless()
    fp = model.fixed_point(d)
    if not fp.exists:
        return
    x0 = fp.as_array().astype(float)
    J = model.jacobian(d, fp)
    Jn = np.zeros((4, 4))
    for j in range(4):
        h = 1e-6 * max(1.0, abs(x0[j]))
        e = np.zeros(4)
        e[j] = h
        Jn[:, j] = (model.rhs(x0 + e, d) - model.rhs(x0 - e, d)) / (2 * h)
    scale = np.max(np.abs(J))
    np.testing.assert_allclose(J, Jn, atol=1e-6 * scale)


@settings(max_examples=60, deadline=None)
@given(params_st)
def test_closed_forms_match_jacobian_everywhere(p):
    d = p.dimensionless()
    fp = model.fixed_point(d)
    if not fp.exists:
        return
    for a, b in zip(model.coefficients(d, fp), model.coefficients_closed_form(d, fp)):
        assert float(a) == pytest.approx(float(b), rel=1e-8, abs=1e-12)
