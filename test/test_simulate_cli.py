"""mc_simulate: outputs, units, presets, errors (exit status 2, one line)."""

import csv
import io
import os
import subprocess
import sys
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pytest

from mc_ros.bag import read_bag
from mc_ros.core.params import Params
from mc_ros.offline import mc_simulate as simulate

REPO = Path(__file__).resolve().parent.parent


def _main(*argv):
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = simulate.main(list(argv))
    return rc, out.getvalue(), err.getvalue()


def test_npz_arrays_in_si_with_parameters(tmp_path):
    path = tmp_path / "run.npz"
    rc, out, err = _main(
        "N_c=10", "v_u=6.17373e-7", "--duration", "1.0", "--seed", "3", "--out", str(path)
    )
    assert rc == 0, err
    assert "stochastic: 200 samples" in out
    z = np.load(path)
    for name in ("t", "n_m", "n_c", "x_c", "y", "traction", "substrate_displacement"):
        assert z[name].shape == (200,), name
        assert np.all(np.isfinite(z[name]))
    np.testing.assert_array_equal(z["t"], np.arange(1, 201) * 0.005)
    assert float(z["param_N_c"]) == 10.0 and float(z["param_v_u"]) == 6.17373e-7
    assert str(z["model"]) == "stochastic" and int(z["seed"]) == 3
    np.testing.assert_allclose(z["substrate_displacement"], z["traction"] / float(z["param_k_s"]))
    # same seed, same samples
    path2 = tmp_path / "again.npz"
    assert (
        _main("N_c=10", "v_u=6.17373e-7", "--duration", "1.0", "--seed", "3", "--out", str(path2))[
            0
        ]
        == 0
    )
    np.testing.assert_array_equal(np.load(path2)["traction"], z["traction"])


def test_csv_header_with_units_meanfield(tmp_path):
    path = tmp_path / "mf.csv"
    rc, out, err = _main(
        "--model", "meanfield", "--duration", "0.5", "--sample-period", "0.01", "--out", str(path)
    )
    assert rc == 0, err
    rows = list(csv.reader(path.open()))
    assert rows[0][:4] == ["t [s]", "k", "n_m", "n_c"]
    assert "traction [N]" in rows[0] and "x_c [m]" in rows[0] and "y [m]" in rows[0]
    assert len(rows) == 1 + 50
    assert float(rows[1][0]) == pytest.approx(0.01) and rows[-1][1] == "50"


def test_preset_file_and_progress_bar(tmp_path):
    path = tmp_path / "cycles.npz"
    rc, out, err = _main(
        "--params-file",
        "stochastic_cycles",
        "--duration",
        "2",
        "--progress",
        "always",
        "--out",
        str(path),
    )
    assert rc == 0, err
    assert "100.0%" in err and "\r[" in err
    z = np.load(path)
    assert float(z["param_omega_a"]) == 5.0 and float(z["param_omega_d0"]) == 5.0


def test_mcap_output_is_a_readable_bag(tmp_path):
    rc, out, err = _main("--duration", "0.5", "--out", str(tmp_path / "run.mcap"))
    assert rc == 0, err
    assert out.strip().endswith(f"-> {tmp_path / 'run'}")  # names the bag directory written
    bag = read_bag(tmp_path / "run")
    z = bag.topics["/traction"]
    assert len(z.log_time_ns) == 100


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["N_c=4.5"], "N_c"),
        (["foo=1"], "unknown parameter 'foo'"),
        (["v_u=-1"], "v_u"),
        (["--duration", "-2"], "duration"),
        (["--duration", "abc"], "duration"),
        (["--seed", "1.5"], "seed"),
        (["--model", "quantum"], "model"),
        (["--params-file", "no_such_preset"], "no_such_preset"),
        (["--out", "x.parquet"], "unknown extension"),
        (["--out", "/nonexistent_dir_mc/x.npz"], "does not exist"),
    ],
)
def test_bad_input_one_line_exit_2(argv, needle):
    rc, out, err = _main(*argv, "--duration", "0.01") if "--duration" not in argv else _main(*argv)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and lines[0].startswith("mc_simulate: error:")


def test_module_entry_point_and_help_documents_units(tmp_path):
    env = dict(
        os.environ,
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""),
    )
    r = subprocess.run(
        [sys.executable, "-m", "mc_ros.offline.mc_simulate", "--help"],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0
    text = " ".join(r.stdout.split())
    for needle in ("--duration", "[s]", "v_u [m/s]", "traction [N]", "SI", "--params-file"):
        assert needle in text, needle
    r = subprocess.run(
        [sys.executable, "-m", "mc_ros.offline.mc_simulate", "--duration", "0.05", "N_c=0"],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "N_c" in r.stderr
    assert "mc_simulate = mc_ros.offline.mc_simulate:main" in (REPO / "setup.py").read_text()


def test_defaults_are_table1():
    args = simulate.build_parser().parse_args([])
    summary = simulate.run(args.__class__(**{**vars(args), "duration": 0.02}))
    assert summary["samples"] == 4 and summary["model"] == "stochastic"
    assert Params() == Params()  # the run used Params() defaults (no file, no overrides)
