"""The theory registry (mc_ros.core.theory): one contract for the paper's mean field and the
population model, checked against the models' own functions and mc_stability's output."""

import dataclasses
import json
from collections.abc import Mapping
from typing import Any

import numpy as np
import pytest
from conftest import run_module as run

from mc_ros.core import model, population
from mc_ros.core.labels import Phase
from mc_ros.core.params import Params
from mc_ros.core.theory import (
    THEORIES,
    Capability,
    CapabilityError,
    PhaseGrid,
    Theory,
    TheoryResult,
    UnknownTheoryError,
    get_theory,
    theory_names,
)
from mc_ros.offline import mc_stability
from mc_ros.util.errors import McRosError

#: the members of ``mc_stability --json`` before the registry, in order
MEANFIELD_KEYS = [
    "phase",
    "fixed_point_exists",
    "fixed_point",
    "unstable_branch_n_c",
    "coefficients",
    "coefficients_closed_form",
    "eigenvalues",
    "oscillation_frequency_hz",
    "hopf_frequency_hz",
    "saddle_node_N_c",
    "parameters",
    "dimensionless",
]
POPULATION_KEYS = [
    "theory",
    "phase",
    "eigenvalues",
    "oscillation_frequency_hz",
    "fixed_point",
    "steady_states",
    "coefficients",
]
ALL = Capability.STEADY_STATES | Capability.BOUNDARIES | Capability.PHASE_GRID
ALL |= Capability.INTEGRATE


def stability_json(*args: str) -> dict:
    return json.loads(run("mc_ros.offline.mc_stability", "--json", *args).stdout)


def test_the_registry_lists_both_theories_under_their_names():
    assert theory_names() == ("meanfield", "population")
    assert tuple(THEORIES) == theory_names()
    for name, theory in THEORIES.items():
        assert isinstance(theory, Theory) and theory.name == name and theory.description
        assert get_theory(name) is theory
    with pytest.raises(TypeError):
        THEORIES["other"] = THEORIES["meanfield"]  # type: ignore[index]


def test_an_unknown_name_is_a_one_line_mc_ros_error_naming_the_known_ones():
    with pytest.raises(UnknownTheoryError) as info:
        get_theory("noise")
    assert isinstance(info.value, McRosError)
    msg = str(info.value)
    assert "\n" not in msg and "'noise'" in msg
    assert "meanfield" in msg and "population" in msg


def test_every_theory_answers_with_the_same_typed_result_and_json():
    p = Params(N_c=10.0)
    results = {name: t.analyse(p) for name, t in THEORIES.items()}
    fields = {name: [f.name for f in dataclasses.fields(r)] for name, r in results.items()}
    assert fields["meanfield"] == fields["population"]
    for name, res in results.items():
        assert type(res) is TheoryResult and res.theory == name and res.ok
        assert isinstance(res.phase, Phase)
        doc = res.to_json()
        assert json.loads(json.dumps(doc, allow_nan=False)) == doc  # JSON-safe, no NaN
        for key in ("phase", "fixed_point", "eigenvalues", "oscillation_frequency_hz"):
            assert key in doc
        # the steady states carry their phase; the reported fixed point is one of them
        assert res.steady_states and all("phase" in s for s in res.steady_states)
        fp = res.fixed_point
        assert fp is not None
        assert any(all(s[k] == fp[k] for k in fp) for s in res.steady_states)


def test_the_mean_field_result_is_the_papers_analysis():
    p = Params(N_c=10.0, v_u=6.0e-7)
    res = get_theory("meanfield").analyse(p)
    paper = model.analyse(p)
    assert res.phase == paper.phase == Phase.US  # beyond the Hopf point of Fig. 3b
    assert res.fixed_point == paper.fixed_point
    assert res.eigenvalues == paper.eigenvalues_per_s
    assert res.oscillation_frequency_hz == paper.oscillation_frequency_hz
    assert res.details["coefficients"] == paper.coefficients
    # y0 = f_s / kappa_m [m]; force balance at the fixed point: n_c kappa_c x_c = -n_m f_s
    assert res.fixed_point["y"] == pytest.approx(p.f_s / p.kappa_m)
    fp = res.fixed_point
    assert fp["n_c"] * p.kappa_c * fp["x_c"] == pytest.approx(-fp["n_m"] * p.f_s)
    assert list(res.to_json()) == MEANFIELD_KEYS


def test_the_population_result_is_the_population_models_document():
    p = Params(N_c=10.0)
    res = get_theory("population").analyse(p)
    doc = population.analyse(p)
    assert res.to_json() == doc
    assert list(res.to_json()) == POPULATION_KEYS + (["note"] if "note" in doc else [])
    # the steady state's traction is the clutches' load n_c kappa_c x_c [N]
    fp = res.fixed_point
    assert fp["traction"] == pytest.approx(-fp["n_c"] * p.kappa_c * fp["x_c"], rel=1e-6) or fp[
        "traction"
    ] == pytest.approx(fp["n_c"] * p.kappa_c * fp["x_c"], rel=1e-6)


def test_a_failed_population_point_says_why_in_the_same_fields():
    res = get_theory("population").analyse(Params(v_u=0.0))  # motors that do not step
    assert not res.ok and res.phase == Phase.NFP and res.fixed_point is None
    assert res.error is not None and "v_u" in res.error
    doc = res.to_json()
    assert doc["error"] == res.error and doc["steady_states"] == []


def test_capabilities_are_declared_and_an_absent_one_refuses_by_its_type():
    for theory in THEORIES.values():
        # the linear-noise approximation is the population model's alone
        want = ALL | (Capability.NOISE if theory.name == "population" else Capability.NONE)
        assert theory.capabilities == want
        assert all(theory.supports(c) == (c in want) for c in Capability if c)

    class SteadyOnly(Theory):
        """A theory offering steady states and nothing else (as a linear-noise analysis might
        start)."""

        name = "steady_only"
        description = "the mean field's steady state only"
        capabilities = Capability.STEADY_STATES

        def analyse(self, p: Params) -> TheoryResult:
            return dataclasses.replace(get_theory("meanfield").analyse(p), theory=self.name)

        def table(self, doc: Mapping[str, Any]) -> str:
            return f"{doc['phase']}\n"

    t = SteadyOnly()
    p = Params()
    assert t.supports(Capability.STEADY_STATES) and not t.supports(Capability.BOUNDARIES)
    assert t.steady_states(p)[0]["phase"] == Phase.US
    for call in (
        lambda: t.boundaries(p),
        lambda: t.phase_grid(p, {"N_c": [1.0, 2.0], "v_u": [1e-7, 2e-7]}),
        lambda: t.integrate(p),
        lambda: t.noise(p),
    ):
        with pytest.raises(CapabilityError) as info:
            call()
        assert isinstance(info.value, McRosError) and "steady_only" in str(info.value)
    # mc_stability's dispatch asks the type, not the object: the result comes without them
    args = mc_stability.build_parser().parse_args(["--boundaries", "--integrate"])
    out = mc_stability.theory_json(t, p, args)
    assert "boundaries" not in out and "trajectory" not in out and out["phase"] == "US"

    class Incomplete(Theory):
        name = "incomplete"
        description = "no analyse"

    with pytest.raises(TypeError):
        Incomplete()  # type: ignore[abstract]


def test_the_mean_field_phase_grid_is_the_phase_of_each_point():
    theory = get_theory("meanfield")
    p = Params()
    N_c, v_u = np.array([0.5, 3.0, 10.0]), np.array([3e-7, 1.2e-6, 6e-6])
    grid = theory.phase_grid(p, {"N_c": N_c, "v_u": v_u})
    assert isinstance(grid, PhaseGrid) and grid.axes == ("N_c", "v_u")
    for i, nc in enumerate(N_c):
        for j, vu in enumerate(v_u):
            res = theory.analyse(p.replace(N_c=float(nc), v_u=float(vu)))
            want = res.phase if res.fixed_point is not None else Phase.NFP
            assert grid.phase[i, j] == want, (nc, vu)
    flipped = theory.phase_grid(p, {"v_u": v_u, "N_c": N_c})
    assert (flipped.phase == grid.phase.T).all()
    assert (grid.codes() == np.vectorize(list(map(str, Phase)).index)(grid.phase)).all()


def test_the_population_phase_grid_is_the_phase_of_each_point_and_names_its_plane():
    theory = get_theory("population")
    p = Params()
    N_c, v_u = np.array([2.0, 10.0]), np.array([4e-7, 1.2e-6])
    grid = theory.phase_grid(p, {"N_c": N_c, "v_u": v_u}, processes=1)
    assert grid.leading_real is not None and grid.phase.shape == (2, 2)
    for i, nc in enumerate(N_c):
        for j, vu in enumerate(v_u):
            assert grid.phase[i, j] == theory.analyse(p.replace(N_c=nc, v_u=vu)).phase
    flipped = theory.phase_grid(p, {"v_u": v_u, "N_c": N_c}, processes=1)
    assert flipped.axes == ("v_u", "N_c") and (flipped.phase == grid.phase.T).all()
    assert theory.grid_parameters == {"N_c", "v_u"}
    with pytest.raises(McRosError, match="N_m"):
        theory.phase_grid(p, {"N_m": N_c, "v_u": v_u})


def test_mc_stability_prints_the_registrys_json_for_the_mean_field():
    out = stability_json("N_c=10", "v_u=6.0e-7", "--boundaries")
    p = Params(N_c=10.0, v_u=6.0e-7)
    theory = get_theory("meanfield")
    want = theory.analyse(p).with_boundaries(theory.boundaries(p)).to_json()
    assert out == json.loads(json.dumps(want))
    assert list(out) == MEANFIELD_KEYS + ["boundaries"]
    lo, hi = out["boundaries"]["v_u_searched"]
    assert out["boundaries"]["hopf_v_u"] and all(
        lo <= v <= hi for v in out["boundaries"]["hopf_v_u"]
    )


def test_mc_stability_k_off_0_adds_the_cubic_of_appendix_d():
    out = stability_json("k_off=0")
    d = Params(k_off=0.0).dimensionless()
    cubic = [float(c) for c in model.coefficients_koff0(d)]
    assert list(out) == MEANFIELD_KEYS + ["coefficients_cubic", "coefficients_cubic_closed_form"]
    assert list(out["coefficients_cubic"].values()) == pytest.approx(cubic)
    assert out["coefficients_cubic_closed_form"] == pytest.approx(out["coefficients_cubic"])


def test_mc_stability_prints_the_registrys_json_for_the_population_model():
    out = stability_json("--theory", "population", "N_c=10")
    assert out == json.loads(json.dumps(population.analyse(Params(N_c=10.0))))
    assert out["theory"] == "population" and out["phase"] == "SS"
    assert list(out)[: len(POPULATION_KEYS)] == POPULATION_KEYS


@pytest.mark.slow
def test_mc_stability_population_boundaries_and_trajectory():
    out = stability_json("--theory", "population", "N_c=4", "--boundaries", "--integrate")
    assert list(out)[len(POPULATION_KEYS) :] == [
        *(["note"] if "note" in out else []),
        "hopf_v_u",
        "hopf_N_c",
        "hopf_frequency_hz",
        "v_u_searched",
        "N_c_searched",
        "trajectory",
    ]
    lo, hi = out["v_u_searched"]
    assert all(lo <= v <= hi for v in out["hopf_v_u"])
    assert len(out["hopf_frequency_hz"]["v_u"]) == len(out["hopf_v_u"])
    t = out["trajectory"]
    f = t["frequency_hz"]
    assert t["period_s"] == (pytest.approx(1.0 / f) if f else None)
