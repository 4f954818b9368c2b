"""The parameter object: SI defaults, Appendix A scales, validation, presets."""

import math
from pathlib import Path

import pytest
import yaml

from mc_ros.core.params import (
    PARAM_SPECS,
    ParameterError,
    Params,
    list_presets,
    load_params,
    parse_overrides,
    read_params_file,
)

CONFIG = Path(__file__).resolve().parent.parent / "config"


def test_defaults_reproduce_printed_scales_of_appendix_a():
    p = Params()
    assert p.l0 == pytest.approx(1.76392e-9, rel=5e-6)
    assert p.tau == pytest.approx(0.00285714, rel=5e-6)
    assert p.v0 == pytest.approx(617.373e-9, rel=5e-6)
    assert p.f == pytest.approx(2.33854e-12, rel=5e-6)
    # v_u default is v_u~ = 2, the Fig. 3a inset
    assert p.dimensionless().v_u == pytest.approx(2.0, rel=1e-5)


def test_table1_literal_gamma_gives_the_other_length_scale():
    p = Params.table1_literal()
    assert p.Gamma == pytest.approx(893 * p.kBT / 1e-12)
    assert p.l0 == pytest.approx(1.7887e-9, rel=1e-4)
    q, _ = load_params("table1_literal")
    assert q.Gamma == pytest.approx(p.Gamma, rel=1e-6)


def test_dimensionless_values_follow_appendix_a_definitions():
    p = Params(N_c=10.0, v_u=1e-6)
    d = p.dimensionless()
    assert d.kappa_m == pytest.approx(p.kappa_m * p.l0 / p.f)
    assert d.kappa_c == pytest.approx(p.kappa_c * p.l0 / p.f)
    assert d.f_s == pytest.approx(p.f_s / p.f)
    assert d.omega == pytest.approx(40.0 / 350.0)
    assert d.k_on == pytest.approx(1.0 / 350.0)
    assert d.v_u == pytest.approx(1e-6 / p.v0)


@pytest.mark.parametrize(
    "name,value,fragment",
    [
        ("k_on", -1.0, "k_on"),
        ("Gamma", 0.0, "Gamma"),
        ("N_c", math.nan, "N_c"),
        ("v_u", math.inf, "v_u"),
        ("f_s", "4.96e-12", "expected a number"),
        ("N_m", True, "expected a number"),
        ("N_c", 1e9, "N_c"),
    ],
)
def test_bad_values_are_refused_with_name_value_and_range(name, value, fragment):
    with pytest.raises(ParameterError) as exc:
        Params().replace(**{name: value})
    msg = str(exc.value)
    assert fragment in msg and name in msg
    if not isinstance(value, (str, bool)):
        assert "allowed" in msg and PARAM_SPECS[name].unit in msg


def test_zero_is_allowed_where_it_means_something():
    assert Params(k_off=0.0).k_off == 0.0  # Appendix D
    assert Params(v_u=0.0).v_u == 0.0
    assert Params(v_b=0.0).v_b == 0.0


def test_unknown_parameter_is_named():
    with pytest.raises(ParameterError, match="unknown parameter 'kappa'"):
        Params().replace(kappa=1.0)
    with pytest.raises(ParameterError, match="not of the form"):
        parse_overrides(["v_u"])
    with pytest.raises(ParameterError, match="'fast' is not a number"):
        parse_overrides(["v_u=fast"])


def test_every_preset_is_a_ros2_parameter_file_that_loads():
    names = list_presets()
    for required in ("default", "table1_literal", "fig3a_inset", "fig3b_hopf", "fig7_koff0"):
        assert required in names
    for path in CONFIG.glob("*.yaml"):
        doc = yaml.safe_load(path.read_text())
        params = doc["/**"]["ros__parameters"]
        for key, value in params.items():
            spec = PARAM_SPECS.get(key)
            if spec is None:
                continue
            # counts are integers, switches YAML bools, everything else a YAML float (rcl types
            # them the same way)
            kind = bool if spec.boolean else int if spec.count else float
            assert type(value) is kind or (kind is float and isinstance(value, float)), (
                path.name,
                key,
                value,
            )
        load_params(path)  # validates


def test_default_preset_equals_built_in_defaults():
    p, _ = load_params("default")
    assert p == Params()


def test_params_file_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    v_u: -1.0\n")
    with pytest.raises(ParameterError, match="bad.yaml.*v_u"):
        load_params(bad)
    bad.write_text("just text")
    with pytest.raises(ParameterError, match="mapping"):
        read_params_file(bad)
    bad.write_text("a: [1,\n")
    with pytest.raises(ParameterError, match="not valid YAML"):
        read_params_file(bad)
    with pytest.raises(ParameterError, match="no parameter file or preset"):
        load_params(tmp_path / "missing.yaml")


def test_node_specific_section_overrides_wildcard(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text(
        "/**:\n  ros__parameters:\n    N_c: 4\n    v_u: 1.0e-6\n"
        "sim_node:\n  ros__parameters:\n    N_c: 12\n"
    )
    p, _ = load_params(f)
    assert p.N_c == 12 and p.v_u == 1e-6


def test_substrate_presets_load_with_the_switch_on():
    """config/chan_odde_2008.yaml, soft_substrate.yaml and stiff_substrate.yaml:
    Chan & Odde's values, the substrate compliant; every other preset keeps it off."""
    for name, k_s in (
        ("chan_odde_2008", 1e-3),
        ("soft_substrate", 5e-4),
        ("stiff_substrate", 5e-2),
    ):
        p, _ = load_params(name)
        assert p.compliant_substrate is True and p.k_s == k_s
        assert (p.N_m, p.N_c, p.f_s, p.v_u, p.k_on, p.k_off, p.F_b, p.kappa_c) == (
            75,
            75,
            2e-12,
            1.2e-7,
            1.0,
            0.1,
            2e-12,
            5e-3,
        )
    for path in CONFIG.glob("*.yaml"):
        if path.stem not in ("chan_odde_2008", "soft_substrate", "stiff_substrate"):
            assert load_params(path)[0].compliant_substrate is False, path.name
