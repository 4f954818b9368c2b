"""mc_stability and mc_phase_diagram as a user runs them: real processes, real files."""

import json

import numpy as np
import pytest
from conftest import run_module as run

from mc_ros.core import model
from mc_ros.core.params import Params


def stability_json(*args):
    return json.loads(run("mc_ros.offline.mc_stability", "--json", *args).stdout)


def test_json_of_the_default_point_has_the_documented_keys_and_paper_values():
    out = stability_json()
    assert out["phase"] == "US" and out["fixed_point_exists"] is True
    fp = out["fixed_point"]
    assert set(fp) == {"x_c", "y", "n_m", "n_c"}
    assert fp["y"] == pytest.approx(4.96e-12 / 0.3e-3)  # y0 = f_s / kappa_m [m]
    assert fp["x_c"] < 0
    assert set(out["coefficients"]) == {"A", "B", "C", "D"}
    assert len(out["eigenvalues"]) == 4 and all(len(e) == 2 for e in out["eigenvalues"])
    # the complex pair in 1/s: imaginary part / 2 pi is the reported frequency
    im = max(abs(e[1]) for e in out["eigenvalues"])
    assert out["oscillation_frequency_hz"] == pytest.approx(im / (2 * np.pi))
    assert out["oscillation_frequency_hz"] == pytest.approx(7.07, abs=0.05)


def test_boundaries_at_n_c_10_bracket_the_fig3b_hopf_point():
    out = stability_json("N_c=10", "--boundaries")
    b = out["boundaries"]
    assert len(b["hopf_v_u"]) == 1 and 0.4e-6 < b["hopf_v_u"][0] < 0.8e-6
    assert b["saddle_node_N_c"] == pytest.approx(0.97843, rel=1e-4)
    assert all(v > 0 for v in b["node_spiral_v_u"])
    # just above the Hopf v_u the point is a stable spiral, just below an unstable one
    vh = b["hopf_v_u"][0]
    assert stability_json("N_c=10", f"v_u={vh * 1.01}")["phase"] == "SS"
    assert stability_json("N_c=10", f"v_u={vh * 0.99}")["phase"] == "US"


def test_integrate_reports_the_limit_cycle():
    out = stability_json("--integrate")
    t = out["trajectory"]
    assert t["class"] == "limit_cycle"
    assert t["frequency_hz"] == pytest.approx(7.0, rel=0.03)
    assert 5e-9 < t["amplitude_x_c"] < 40e-9


def test_no_fixed_point_below_the_saddle_node():
    out = stability_json("N_c=0.5")
    assert out["phase"] == "U" and out["fixed_point_exists"] is False
    assert out["fixed_point"] is None and out["oscillation_frequency_hz"] is None


def test_params_file_preset_and_readable_table():
    out = stability_json("--params-file", "fig7_koff0")
    assert out["parameters"]["k_off"] == 0.0
    assert out["coefficients_cubic"]["C'"] == pytest.approx(
        out["coefficients_cubic_closed_form"]["C'"], rel=1e-10
    )
    text = run("mc_ros.offline.mc_stability", "N_c=10").stdout
    assert "phase" in text and "eigenvalue [1/s]" in text


@pytest.mark.parametrize(
    "args,fragment",
    [
        (["v_u=-1e-6"], "v_u"),
        (["N_c=four"], "N_c"),
        (["nonsense=1"], "unknown parameter"),
        (["v_u"], "name=value"),
        (["--params-file", "no_such_preset"], "no_such_preset"),
    ],
)
def test_bad_input_is_one_clear_line_and_exit_status_2(args, fragment):
    proc = run("mc_ros.offline.mc_stability", *args, check=False)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0] and "Traceback" not in proc.stderr


def test_phase_diagram_writes_data_and_figures(tmp_path):
    run(
        "mc_ros.offline.mc_phase_diagram",
        "--figure",
        "fig3a",
        "--figure",
        "fig7a",
        "-n",
        "60",
        "--out",
        str(tmp_path),
    )
    for name in ("fig3a", "fig7a"):
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000
    d = np.load(tmp_path / "fig3a.npz")
    assert d["phase"].shape == (60, 60) and set(np.unique(d["phase"])) == {0, 1, 2, 3}
    # data agree with the per-point analysis at a sample point (rows are v_u, columns N_c)
    i, j = 10, 30
    p = Params(N_c=float(d["x"][j]), v_u=float(d["y"][i]))
    assert model.PHASE_NAMES[d["phase"][i, j]] == model.analyse(p).phase


def test_phase_diagram_custom_plane_and_bad_axis(tmp_path):
    run(
        "mc_ros.offline.mc_phase_diagram",
        "--x",
        "N_c",
        "1",
        "12",
        "--y",
        "Omega",
        "0.05",
        "0.3",
        "-n",
        "20",
        "--no-plot",
        "--out",
        str(tmp_path),
    )
    d = np.load(tmp_path / "N_c_Omega.npz")
    assert d["phase"].shape == (20, 20)
    proc = run(
        "mc_ros.offline.mc_phase_diagram",
        "--x",
        "N_q",
        "1",
        "2",
        "--y",
        "v_u",
        "0",
        "1e-6",
        "--out",
        str(tmp_path),
        check=False,
    )
    assert proc.returncode == 2 and "N_q" in proc.stderr


def test_boundaries_search_reaches_a_thousandth_of_v0():
    """At N_c = 15 the U/US node-spiral boundary lies at v_u ~ 0.9 nm/s
    (1.4e-3 v0), below the old linear search's first point (3.75e-3 v0)."""
    b = stability_json("N_c=15", "--boundaries")["boundaries"]
    v0 = Params().v0
    low = [v for v in b["node_spiral_v_u"] if v < 3.75e-3 * v0]
    assert len(low) == 1 and 0.8e-9 < low[0] < 1.0e-9, b
    lo, hi = b["v_u_searched"]
    assert lo == pytest.approx(1e-4 * v0) and hi == pytest.approx(15 * v0)
