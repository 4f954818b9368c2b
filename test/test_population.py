"""The population model (mc_ros.core.population, docs/population.md): exact solutions, grid
convergence, phases, bad input, time integration; the kernel comparison at s = 30 and the
k_off = 0 cycle are ``slow``. CLI and simulator tests of ``--theory population`` and
``--model population`` are here too (the node's keys: test_node.py-style, ``ros``)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from mc_ros.core import population as P
from mc_ros.core.labels import Phase, TrajectoryKind
from mc_ros.core.params import Params, load_params
from mc_ros.core.population.operators import steady_operators
from mc_ros.core.population.steady import clutch_unit, motor_lattice, motor_unit

V_H = 7.89e-6  #: the k_off = 0 case's Hopf speed of the cubic (docs/kernel.md) [m/s]


def table1(**kw) -> Params:
    p = Params()
    return p.replace(**{"N_c": 10.0, "v_u": p.v0, **kw})


def slow_motors(**kw) -> Params:
    return Params().replace(**{"omega_a": 5.0, "omega_d0": 5.0, **kw})


def node_default() -> Params:
    return load_params("stochastic_cycles")[0]


def koff0(v_u: float) -> Params:
    return Params().replace(
        k_off=0.0, omega_a=3.5, omega_d0=3.5, f_d=2.4e-12, N_c=2.0, N_m=100.0, v_u=v_u
    )


# ------------------------------------------------------------------------------------------
# exact solutions and convergence
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("V", [-1e-9, -1e-7, -3e-6])
def test_clutch_steady_state_matches_exact_formula(V):
    p = table1()
    ops = steady_operators(p, V, 1.0)
    u = clutch_unit(ops, V)
    L = u.sum()
    n_c = p.k_on * p.N_c * L / (1 + p.k_on * L)
    c = p.k_on * (p.N_c - n_c) * u  # cell masses
    g = ops.gc
    q_exact, n_c_exact = P.clutch_steady_exact(p, V, g.centres)
    assert abs(n_c - n_c_exact) / n_c_exact < 2e-4
    xs = np.linspace(g.faces[0], 0, 200001)
    qx, _ = P.clutch_steady_exact(p, V, xs)
    m1 = np.trapezoid(xs * qx, xs)
    assert abs(g.centres @ c - m1) / abs(m1) < 1e-3
    dens = c / g.widths
    assert np.max(np.abs(dens - q_exact)) / np.max(q_exact) < 5e-3


def test_motor_grid_tends_to_exact_lattice_chain_at_small_V():
    p = table1()
    T, y = motor_lattice(p)
    ops = steady_operators(p, -1e-13, 1.0)
    u = motor_unit(ops, -1e-13)
    assert abs(u.sum() - T.sum()) / T.sum() < 1e-5
    assert abs(ops.gm.centres @ u / u.sum() - y @ T / T.sum()) / (y @ T / T.sum()) < 1e-4


@pytest.mark.parametrize("make", [table1, node_default], ids=["table1", "node"])
def test_grid_convergence_N_to_2N(make):
    p = make()
    s1 = P.steady_states(p, 1.0)[0]
    s2 = P.steady_states(p, 2.0)[0]
    for f in ("n_m", "n_c", "y", "traction"):
        a, b = getattr(s1, f), getattr(s2, f)
        assert abs(a - b) / abs(b) < 1e-4, (f, a, b)
    e1 = P.stability(p, s1)["eigenvalues"][0]
    e2 = P.stability(p, s2)["eigenvalues"][0]
    assert abs(e1.real - e2.real) / abs(e2) < 1e-3
    assert abs(abs(e1.imag) - abs(e2.imag)) / abs(e2) < 1e-3


def test_force_balance_and_fields():
    p = table1()
    (s,) = P.steady_states(p)
    Fm = -p.kappa_m * s.n_m * s.y  # Gamma V = F_m + F_c, traction = -F_c
    assert abs(p.Gamma * s.filament_velocity - (Fm - s.traction)) < 1e-9 * abs(Fm)
    assert s.filament_velocity < 0 and s.traction < 0 and s.x_c < 0


@pytest.mark.parametrize(
    "make", [lambda: table1(N_c=4.0, v_u=2 * Params().v0), node_default], ids=["table1", "node"]
)
def test_refined_eigenvalues_equal_dense(make):
    p = make()
    s = P.steady_states(p)[0]
    d = P.stability(p, s, "dense")["eigenvalues"][:8]
    r = P.stability(p, s)["eigenvalues"][:8]
    for x in r:
        assert np.min(np.abs(d - x)) < 1e-7 * abs(x)


# ------------------------------------------------------------------------------------------
# analyse: keys, phases, bad input
# ------------------------------------------------------------------------------------------

FP_KEYS = {"x_c", "y", "n_m", "n_c", "traction", "filament_velocity"}


def test_analyse_document_and_phases():
    a = P.analyse(table1())
    assert a["theory"] == "population" and a["coefficients"] is None
    assert a["phase"] == Phase.SS and isinstance(a["phase"], Phase)
    assert len(a["eigenvalues"]) == 8 and all(e[0] < 0 for e in a["eigenvalues"])
    assert set(a["fixed_point"]) == FP_KEYS
    assert [set(s) for s in a["steady_states"]] == [FP_KEYS | {"phase"}]
    json.dumps(a)  # plain JSON
    b = P.analyse(node_default())
    assert b["phase"] == Phase.SS and 0.3 < b["oscillation_frequency_hz"] < 0.6
    assert abs(b["fixed_point"]["traction"] + 21.1e-12) < 0.3e-12  # the kernel holds ~-21 pN


def test_koff0_steady_state_is_the_spring_at_rest():
    c = P.analyse(koff0(0.6 * V_H))
    assert c["phase"] in (Phase.U, Phase.US) and "k_off = 0" in c["note"]
    fp = c["fixed_point"]
    assert fp["filament_velocity"] == 0.0 and fp["n_c"] == 2.0
    assert abs(fp["traction"] + 55.47e-12) < 0.05e-12  # RESULTS.md section 4


def test_classify_phase_names():
    assert P.classify_phase(np.array([-1.0, -2 + 1j, -2 - 1j])) == "S"
    assert P.classify_phase(np.array([-1 + 2j, -1 - 2j, -3.0])) == "SS"
    assert P.classify_phase(np.array([1 + 2j, 1 - 2j, -3.0])) == "US"
    assert P.classify_phase(np.array([0.5, -1 + 2j, -1 - 2j])) == "U"


def test_bad_input_is_NFP_not_traceback():
    a = P.analyse(table1(v_u=0.0))
    assert a["phase"] == Phase.NFP and "v_u" in a["error"] and a["fixed_point"] is None
    with pytest.raises(P.PopulationError):
        P.steady_states("not params")


def test_compliant_substrate_is_said_not_ignored():
    a = P.analyse(table1(compliant_substrate=True))
    assert "compliant_substrate" in a.get("note", "") and a["phase"] == Phase.SS


def test_no_hopf_point_for_koff_positive_along_v_u():
    h = P.hopf_points_vu(slow_motors(N_c=10.0), n=6)
    assert h["parameter"] == "v_u" and h["n_grid"] == 6 and h["hopf"] == []
    assert h["searched"][0] < h["searched"][1]


def test_phase_diagram_grid_and_progress():
    p = Params()
    seen = []
    d = P.phase_diagram(p, [4.0, 20.0], [0.5 * p.v0, 2 * p.v0], processes=1, progress=seen.append)
    assert d["phase"].shape == (2, 2) and set(d["phase"].ravel()) <= {"S", "SS"}
    assert seen == [1, 2, 3, 4] and np.all(d["leading_real"] < 0)


# ------------------------------------------------------------------------------------------
# time integration
# ------------------------------------------------------------------------------------------


def test_integration_returns_to_stable_steady_state():
    p = node_default()
    ss = P.steady_states(p)[0]
    tr = P.integrate(p, 6.0, initial="steady", perturb=0.05, resolution=0.5)
    assert tr.cls in (TrajectoryKind.STEADY, TrajectoryKind.DECAYING_OSCILLATION)
    assert abs(tr.traction[-1] - ss.traction) < 0.003 * abs(ss.traction)
    assert abs(tr.n_m[-1] - ss.n_m) < 0.003 * ss.n_m
    assert tr.lost_fraction < 1e-6
    assert set(tr.to_json()) >= {"class", "frequency_hz", "amplitude_x_c", "t_end_s"}


@pytest.mark.slow
def test_koff0_limit_cycle_frequency():
    """k_off = 0 case of docs/kernel.md: the kernel cycles at 1.80 Hz (v_u = 0.6 v_H)."""
    tr = P.integrate(koff0(0.6 * V_H), 12.0, initial="bound", resolution=0.5)
    assert tr.cls == TrajectoryKind.LIMIT_CYCLE
    assert abs(tr.frequency_hz - 1.80) < 0.1 * 1.80


# ------------------------------------------------------------------------------------------
# the kernel at s = 30 against the stable steady state (>= 6 points)
# ------------------------------------------------------------------------------------------

KERNEL_POINTS = {
    "table1_Nc10_v0": lambda: table1(),
    "table1_Nc4_2v0": lambda: table1(N_c=4.0, v_u=2 * Params().v0),
    "table1_Nc20_v0": lambda: table1(N_c=20.0),
    "slow_Nc10_0.5um": lambda: slow_motors(N_c=10.0, v_u=0.5e-6),
    "slow_Nc20_2um": lambda: slow_motors(N_c=20.0, v_u=2.0e-6),
    "node_default": node_default,
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(KERNEL_POINTS))
def test_kernel_s30_agrees_with_stable_steady_state(name):
    from mc_ros.sim import StochasticSimulator

    p = KERNEL_POINTS[name]()
    s = 30
    ps = p.replace(N_m=round(p.N_m * s), N_c=round(p.N_c * s), Gamma=p.Gamma * s)
    sim = StochasticSimulator(ps, seed=11)
    sim.advance(5.0)
    smp = sim.advance(30.0)
    fp = P.analyse(p)["fixed_point"]
    for f, v in (
        ("n_m", smp.n_m / s),
        ("n_c", smp.n_c / s),
        ("y", smp.y),
        ("traction", smp.traction / s),
    ):
        b = v[: len(v) // 20 * 20].reshape(20, -1).mean(1)
        se = b.std(ddof=1) / math.sqrt(20)
        assert abs(v.mean() - fp[f]) <= 0.03 * abs(fp[f]) + 4 * se, (f, v.mean(), fp[f], se)


# ------------------------------------------------------------------------------------------
# interfaces: mc_stability --theory population, mc_simulate --model population, the simulator
# ------------------------------------------------------------------------------------------


def _cli(module: str, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=timeout
    )


def test_mc_stability_theory_population_json():
    r = _cli(
        "mc_ros.offline.mc_stability",
        "--theory",
        "population",
        "--params-file",
        "stochastic_cycles",
        "--json",
    )
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert set(d) >= {
        "theory",
        "phase",
        "eigenvalues",
        "oscillation_frequency_hz",
        "fixed_point",
        "steady_states",
        "coefficients",
    }
    assert d["theory"] == "population" and d["phase"] == "SS" and d["coefficients"] is None
    assert len(d["eigenvalues"]) == 8 and set(d["fixed_point"]) == FP_KEYS
    assert d == json.loads(json.dumps(P.analyse(node_default())))  # exactly analyse(p)
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("args, needle", [(["v_u=0"], "v_u"), (["N_m=0", "v_u=0"], None)])
def test_mc_stability_population_no_steady_state_is_clear(args, needle):
    r = _cli("mc_ros.offline.mc_stability", "--theory", "population", *args, "--json", timeout=60)
    assert r.returncode == 0 and "Traceback" not in r.stderr
    d = json.loads(r.stdout)
    if needle:
        assert d["phase"] == "NFP" and needle in d["error"] and needle in r.stderr
    else:  # N_m = 0: the clutches at rest, a stable node
        assert d["phase"] == "S" and d["fixed_point"]["traction"] == 0.0


def test_mc_stability_population_bad_parameter_is_usage_error():
    r = _cli(
        "mc_ros.offline.mc_stability", "--theory", "population", "N_c=-1", "--json", timeout=60
    )
    assert r.returncode == 2 and "N_c" in r.stderr and "Traceback" not in r.stderr


def test_mc_stability_population_boundaries_and_table():
    r = _cli(
        "mc_ros.offline.mc_stability",
        "--theory",
        "population",
        "--boundaries",
        "N_c=4",
        f"v_u={2 * Params().v0}",
    )
    assert r.returncode == 0, r.stderr
    assert "phase                     SS" in r.stdout and "Hopf v_u [m/s]            -" in r.stdout


def test_mc_simulate_model_population(tmp_path):
    out = tmp_path / "pop.npz"
    r = _cli(
        "mc_ros.offline.mc_simulate",
        "--model",
        "population",
        "--params-file",
        "stochastic_cycles",
        "--duration",
        "2",
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("population: 400 samples")
    z = np.load(out)
    assert str(z["model"]) == "population" and z["traction"].shape == (400,)
    assert np.all(np.isfinite(z["traction"])) and z["traction"][-1] < 0


def test_population_simulator_interface():
    from mc_ros.sim import MODELS, PopulationSimulator, make_simulator

    assert MODELS["population"] is PopulationSimulator
    p = node_default()
    sim = make_simulator("population", p, sample_period=0.01)
    a = sim.advance(1.0)
    assert sim.model == "population" and len(a) == 100 and a.k[0] == 1
    assert abs(a.t[-1] - 1.0) < 1e-12 and abs(sim.t - 1.0) < 1e-12
    state = sim.get_state()
    b1 = sim.advance_samples(20)
    sim.set_state(state)
    b2 = sim.advance_samples(20)
    np.testing.assert_array_equal(b1.traction, b2.traction)
    ev = sim.set_params(p.replace(N_c=1.0))
    assert any("N_c" in e for e in ev) and any("reduced" in e for e in ev)
    c = sim.advance_samples(50, budget_s=5.0)
    assert len(c) == 50 and np.all(c.n_c <= 1.0 + 1e-9)
    sim.reset()
    assert sim.t == 0.0


# ------------------------------------------------------------------------------------------
# sim_node's /diagnostics
# ------------------------------------------------------------------------------------------


@pytest.mark.ros
def test_node_diagnostics_population_keys(ros_env):
    from diagnostic_msgs.msg import DiagnosticArray
    from sim_node_harness import NodeProcess, Probe, diag_values

    node = NodeProcess(ros_env, [])
    probe = Probe()
    try:
        probe.subscribe("/diagnostics", DiagnosticArray, depth=10)

        def last():
            msgs = [diag_values(m) for _, m in probe.received.get("/diagnostics", [])]
            return msgs[-1] if msgs else {}

        probe.spin_until(
            lambda: last().get("predicted_phase_population") not in (None, "pending"),
            60,
            "the population prediction",
        )
        d = last()
        expected = P.analyse(node_default())
        assert d["predicted_phase_population"] == expected["phase"]
        assert (
            abs(float(d["predicted_traction_population"]) - expected["fixed_point"]["traction"])
            < 1e-3 * 21e-12
        )
        (r,) = probe.set_parameters("/sim_node", [("N_c", 8)])
        assert r.successful, r.reason
        want = P.analyse(node_default().replace(N_c=8.0))["fixed_point"]["traction"]
        probe.spin_until(
            lambda: (
                last().get("predicted_traction_population") not in (None, "pending")
                and abs(float(last()["predicted_traction_population"]) - want) < 1e-3 * abs(want)
            ),
            60,
            "the population prediction after N_c = 8",
        )
    finally:
        probe.close()
        node.stop()
