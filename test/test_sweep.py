"""mc_sweep: grids, seeds, equality of in-process / LocalCluster / external-cluster sweeps, a run
equals mc_simulate + the analysis, resume after a kill, bad input (one line, exit 2), plot.

Bounded: 3 x 3 x 2 sweeps of 2 s runs, loopback only, no ROS.
"""

import io
import json
import os
import signal
import socket
import subprocess
import sys
import time
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pytest
import xarray as xr  # noqa: E402

from mc_ros.core.params import ParameterError, Params
from mc_ros.offline import mc_simulate as simulate
from mc_ros.offline.sweep import mc_sweep
from mc_ros.offline.sweep.grid import Grid, derive_seed, parse_axis
from mc_ros.offline.sweep.run import PHASE_CODES, PointSpec, RunSpec, simulate_arrays, summarise
from mc_ros.offline.sweep.store import POINT_VARIABLES, RUN_VARIABLES

REPO = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
#: the sweep every equality test runs: 3 x 3 points x 2 seeds, 2 s each
SWEEP = [
    "--grid",
    "N_c=2,4,8",
    "--grid",
    "v_u=5e-7:2e-6:3",
    "--seeds",
    "2",
    "--duration",
    "2",
    "--seed",
    "7",
    "--no-limit-cycle",
    "--progress",
    "never",
]
#: values that depend on where or when a run was computed
NOT_COMPARED = {"wall_s", "computed_by", "predicted_by"}


def _main(*argv):
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = mc_sweep.main(list(argv))
    return rc, out.getvalue(), err.getvalue()


def _cli(*argv, timeout=240, check=True):
    proc = subprocess.run(
        [sys.executable, "-m", "mc_ros.offline.sweep", *argv],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=REPO,
    )
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def _load(path):
    return xr.open_zarr(path).load()


def _assert_same_results(a, b):
    assert set(a.data_vars) == set(b.data_vars)
    for name in a.data_vars:
        if name in NOT_COMPARED:
            continue
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    assert (a.computed_by.values > 0).all() and (b.computed_by.values > 0).all()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The sweep run in this process (``--scheduler none``): the reference."""
    path = tmp_path_factory.mktemp("sweep") / "ref.zarr"
    rc, out, err = _main(*SWEEP, "--scheduler", "none", "--out", str(path))
    assert rc == 0, err
    assert "computed 18 runs and 9 points" in out
    return path


# -- grids and seeds ------------------------------------------------------------------------


def test_grid_forms():
    a = parse_axis("N_c=2:20:10")
    assert a.values == tuple(float(v) for v in range(2, 21, 2))
    b = parse_axis("v_u=1e-7:5e-6:12:log")
    assert len(b.values) == 12 and b.log and b.values[0] == 1e-7 and b.values[-1] == 5e-6
    np.testing.assert_allclose(np.diff(np.log(b.values)), np.log(50) / 11)
    assert parse_axis("k_s=1e-3,2e-3").values == (1e-3, 2e-3)
    g = Grid.parse(["N_c=2,4", "v_u=1e-7:2e-7:3"])
    assert g.shape == (2, 3) and g.size == 6 and g.names == ("N_c", "v_u")
    assert list(g.points())[4] == ((1, 1), {"N_c": 4.0, "v_u": 1.5e-7})


@pytest.mark.parametrize(
    "item, words",
    [
        ("N_c=2:20:12", "not an integer"),  # 3.63... clutches
        ("N_m=10.5", "not an integer"),
        ("N_c=1:100:5:log", "not an integer"),
        ("bogus=1,2", "unknown parameter 'bogus'"),
        ("v_u=-1e-7:1e-6:3", "out of range"),
        ("k_on=0,1", "out of range"),
        ("N_c=2:20", "expected name=start:stop:count"),
        ("N_c=2:20:x", "count 'x' is not an integer"),
        ("N_c", "expected name="),
        ("v_u=0:1e-6:3:log", "log grid needs start and stop > 0"),
        ("v_u=1e-7,abc", "'abc' is not a number"),
        ("N_c=2,2", "repeated values"),
    ],
)
def test_bad_grid_refused(item, words):
    with pytest.raises(ParameterError, match=words.replace("(", r"\(").replace(".", r"\.")):
        parse_axis(item)


def test_seed_depends_on_the_point_and_index_only():
    s = derive_seed(7, {"N_c": 4.0, "v_u": 1e-6}, 1)
    assert s == derive_seed(7, {"v_u": 1e-6, "N_c": 4.0}, 1)  # order of the axes: no matter
    assert 0 <= s < 2**63
    others = {
        derive_seed(7, {"N_c": 4.0, "v_u": 1e-6}, 0),
        derive_seed(8, {"N_c": 4.0, "v_u": 1e-6}, 1),
        derive_seed(7, {"N_c": 6.0, "v_u": 1e-6}, 1),
        derive_seed(7, {"N_c": 4.0, "v_u": np.nextafter(1e-6, 1)}, 1),
    }
    assert s not in others and len(others) == 4
    # the same point in another grid: the same seeds
    a = mc_sweep.plan(
        mc_sweep.build_parser().parse_args(
            ["--grid", "N_c=2,4", "--grid", "v_u=1e-6", "--seeds", "2", "--out", "x"]
        )
    ).seeds()
    b = mc_sweep.plan(
        mc_sweep.build_parser().parse_args(
            ["--grid", "N_c=4,9", "--grid", "v_u=1e-6,2e-6", "--seeds", "3", "--out", "x"]
        )
    ).seeds()
    np.testing.assert_array_equal(a[1, 0], b[0, 0, :2])


# -- bad input: one line, exit 2, nothing created -------------------------------------------


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--grid", "N_c=2:20:12"], "N_c = 3.6363636363636367 is not an integer"),
        (["--grid", "kappa=1,2"], "unknown parameter 'kappa'"),
        (["--grid", "omega_a=-1,1"], "omega_a = -1.0 is out of range"),
        (["--grid", "v_u=1:2:3:lg"], "expected name=start:stop:count[:log]"),
        (["--grid", "N_c=2,4", "-p", "N_m=50.5"], "N_m = 50.5 is not an integer"),
        (["--grid", "N_c=2,4", "-p", "nope=1"], "unknown parameter 'nope'"),
        (["--grid", "N_c=2,4", "-p", "N_c=3"], "N_c is swept"),
        (["--grid", "N_c=2,4", "--grid", "N_c=5"], "N_c is given twice"),
        (["--grid", "N_c=2,4", "--seeds", "0"], "--seeds must be >= 1"),
        (["--grid", "N_c=2,4", "--transient", "soon"], "--transient 'soon'"),
        (["--grid", "N_c=2,4", "--scheduler", "somewhere"], "expected tcp://HOST:PORT or none"),
        (["--grid", "N_c=2,4", "--duration", "-1"], "duration must be a positive number"),
        ([], "no --grid"),
    ],
)
def test_bad_input_one_line_exit_2(tmp_path, argv, words):
    out = tmp_path / "s.zarr"
    rc, stdout, err = _main("--scheduler", "none", *argv, "--out", str(out))
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith("mc_sweep: error:"), err
    assert words in err
    assert not out.exists()


def test_unreachable_scheduler_one_line_no_hang(tmp_path):
    with socket.socket() as s:  # a free port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.monotonic()
    proc = _cli(
        "--grid",
        "N_c=2,4",
        "--scheduler",
        f"tcp://127.0.0.1:{port}",
        "--connect-timeout",
        "2",
        "--out",
        str(tmp_path / "s.zarr"),
        check=False,
        timeout=60,
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "cannot connect within 2 s" in proc.stderr
    assert time.monotonic() - t0 < 30
    assert not (tmp_path / "s.zarr").exists()


def test_other_sweep_into_the_same_store_refused(reference):
    before = json.loads((reference / "zarr.json").read_text())["attributes"]["invocations"]
    for change, words in (
        (["--grid", "N_c=2,4,9"], "grid N_c=2,4,8 v_u=5e-7:2e-6:3 there, N_c=2,4,9"),
        (["-p", "k_s=2e-3"], "base parameter k_s = 0.001 there, 0.002 here"),
        (["--duration", "3"], "duration_s 2.0 there, 3.0 here"),
    ):
        argv = list(SWEEP)
        if change[0] == "--grid":
            argv[1] = change[1]
        elif change[0] == "--duration":
            argv[argv.index("--duration") + 1] = change[1]
        else:
            argv += change
        rc, _, err = _main(*argv, "--scheduler", "none", "--out", str(reference))
        assert rc == 2 and err.count("\n") == 1, err
        assert "holds another sweep" in err and words in err, err
    after = json.loads((reference / "zarr.json").read_text())["attributes"]["invocations"]
    assert after == before  # refused before anything was written


# -- the store ------------------------------------------------------------------------------


def test_store_layout(reference):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no consolidated-metadata or other warnings
        ds = xr.open_zarr(reference)
    assert dict(ds.sizes) == {"N_c": 3, "v_u": 3, "seed": 2}
    for name in RUN_VARIABLES:
        assert ds[name].dims == ("N_c", "v_u", "seed"), name
    for name in POINT_VARIABLES:
        assert ds[name].dims == ("N_c", "v_u"), name
    for name in ds.variables:
        assert ds[name].encoding["chunks"] == (1,) * ds[name].ndim, name
    np.testing.assert_array_equal(ds.N_c.values, [2.0, 4.0, 8.0])
    assert ds.attrs["base_parameters"] == Params().to_dict()
    assert ds.attrs["mc_ros_version"] == __import__("mc_ros").__version__
    assert ds.attrs["command_line"].startswith("mc_sweep --grid N_c=2,4,8")
    assert ds.attrs["sweep"]["seeds"] == 2 and ds.attrs["sweep"]["model"] == "stochastic"
    ds = ds.load()
    assert (ds.computed_by.values == 1).all() and (ds.predicted_by.values == 1).all()
    for name in ("n_m_mean", "n_c_mean", "traction_mean", "n_m_cv", "frequency_hz"):
        assert np.isfinite(ds[name].values).all(), name
    assert (ds.observed_class.values >= 0).all()
    # seeds as derived, stored
    assert ds.run_seed.values[1, 2, 1] == derive_seed(7, {"N_c": 4.0, "v_u": 2e-6}, 1)
    # the paper's phase per point, as predict gives it
    from mc_ros.offline.analysis import predict

    p = Params(N_c=2.0, v_u=5e-7)
    assert PHASE_CODES[int(ds.paper_phase.values[0, 0])] == predict(p, limit_cycle=False)["phase"]


def test_run_equals_mc_simulate_and_the_analysis(reference, tmp_path):
    ds = _load(reference)
    i, j, s = 2, 1, 1
    seed = int(ds.run_seed.values[i, j, s])
    point = {"N_c": float(ds.N_c.values[i]), "v_u": float(ds.v_u.values[j])}
    npz = tmp_path / "run.npz"
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = simulate.main(
            [
                f"N_c={point['N_c']!r}",
                f"v_u={point['v_u']!r}",
                "--duration",
                "2",
                "--seed",
                str(seed),
                "--out",
                str(npz),
            ]
        )
    assert rc == 0, err.getvalue()
    z = np.load(npz)
    spec = RunSpec(
        index=(i, j, s),
        model="stochastic",
        parameters=Params().replace(**point).to_dict(),
        seed=seed,
        duration_s=2.0,
        sample_period_s=0.005,
        options={"max_step": 2e-4},
    )
    arrays = simulate_arrays(spec)
    for role in ("t", "n_m", "n_c", "x_c", "y", "traction"):
        np.testing.assert_array_equal(arrays[role], z[role], err_msg=role)
    # mc_simulate's means over all samples
    for role in ("n_m", "n_c", "traction"):
        want = float(out.getvalue().split(f"{role} ")[1].split()[0].rstrip(","))
        scale = 1e12 if role == "traction" else 1.0
        assert float(np.mean(z[role])) * scale == pytest.approx(want, rel=1e-3)
    # the stored result is the analysis of mc_simulate's samples
    from_npz = summarise({r: z[r] for r in ("t", "n_m", "n_c", "x_c", "y", "traction")}, spec)
    for name, value in from_npz.items():
        if name in ds:
            np.testing.assert_array_equal(ds[name].values[i, j, s], value, err_msg=name)


def test_meanfield_run_equals_mc_simulate(tmp_path):
    out = tmp_path / "mf.zarr"
    rc, _, err = _main(
        "--grid",
        "N_c=10",
        "-p",
        "v_u=6e-7",
        "--model",
        "meanfield",
        "--duration",
        "2",
        "--no-limit-cycle",
        "--scheduler",
        "none",
        "--progress",
        "never",
        "--out",
        str(out),
    )
    assert rc == 0, err
    ds = _load(out)
    npz = tmp_path / "mf.npz"
    with redirect_stdout(io.StringIO()), redirect_stderr(io.StringIO()):
        assert (
            simulate.main(
                ["N_c=10", "v_u=6e-7", "--model", "meanfield", "--duration", "2", "--out", str(npz)]
            )
            == 0
        )
    z = np.load(npz)
    spec = RunSpec(
        index=(0, 0),
        model="meanfield",
        parameters=Params(N_c=10.0, v_u=6e-7).to_dict(),
        seed=0,
        duration_s=2.0,
        sample_period_s=0.005,
        options={"law": "linear"},
    )
    from_npz = summarise({r: z[r] for r in ("t", "n_m", "n_c", "x_c", "y", "traction")}, spec)
    for name in ("n_m_mean", "n_c_mean", "traction_mean", "traction_cv", "observed_class"):
        np.testing.assert_array_equal(ds[name].values[0, 0], from_npz[name], err_msg=name)


def test_keep_series_and_point_predictions(tmp_path):
    out = tmp_path / "series.zarr"
    rc, _, err = _main(
        "--grid",
        "N_c=4",
        "--grid",
        "v_u=1.5e-6",
        "--seeds",
        "2",
        "--duration",
        "1",
        "--keep-series",
        "--scheduler",
        "none",
        "--progress",
        "never",
        "--out",
        str(out),
    )
    assert rc == 0, err
    ds = _load(out)
    assert ds.traction_series.dims == ("N_c", "v_u", "seed", "time")
    assert ds.traction_series.encoding["chunks"] == (1, 1, 1, 200)
    spec = RunSpec(
        index=(0, 0, 1),
        model="stochastic",
        parameters=Params(N_c=4.0, v_u=1.5e-6).to_dict(),
        seed=int(ds.run_seed.values[0, 0, 1]),
        duration_s=1.0,
        sample_period_s=0.005,
        options={"max_step": 2e-4},
    )
    arrays = simulate_arrays(spec)
    np.testing.assert_array_equal(ds.traction_series.values[0, 0, 1], arrays["traction"])
    np.testing.assert_array_equal(ds.time.values, arrays["t"])
    # predictions with the mean-field ODE (no --no-limit-cycle): as PointSpec computes them
    want = PointSpec(index=(0, 0), parameters=spec.parameters).compute().values
    for name, value in want.items():
        np.testing.assert_array_equal(ds[name].values[0, 0], value, err_msg=name)


# -- Dask ---------------------------------------------------------------------------------------


@pytest.mark.slow
def test_local_cluster_equals_in_process(reference, tmp_path):
    out = tmp_path / "local.zarr"
    proc = _cli(*SWEEP, "--workers", "2", "--dashboard-address", "127.0.0.1:0", "--out", str(out))
    assert "dashboard http://127.0.0.1:" in proc.stderr
    assert "a local cluster of 2 worker(s)" in proc.stderr
    _assert_same_results(_load(reference), _load(out))


def _computed_chunks(store: Path) -> int:
    d = store / "computed_by" / "c"
    return sum(len(files) for _, _, files in os.walk(d)) if d.is_dir() else 0


@pytest.mark.slow
def test_resume_after_kill_computes_only_the_missing_runs(reference, tmp_path):
    out = tmp_path / "killed.zarr"
    argv = [
        sys.executable,
        "-m",
        "mc_ros.offline.sweep",
        *SWEEP,
        "--scheduler",
        "none",
        "--out",
        str(out),
    ]
    proc = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while _computed_chunks(out) < 4 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL, "finished before it could be killed"
    first = _load(out).computed_by.values
    n_first = int((first == 1).sum())
    assert 4 <= n_first < 18
    again = _cli(*SWEEP, "--scheduler", "none", "--out", str(out))
    assert f"computed {18 - n_first} runs" in again.stdout
    assert f"({n_first} runs already in the store)" in again.stdout
    ds = _load(out)
    by = ds.computed_by.values
    np.testing.assert_array_equal(by[first == 1], 1)  # the runs done before the kill: kept
    assert int((by == 2).sum()) == 18 - n_first and (by > 0).all()
    assert [e["invocation"] for e in ds.attrs["invocations"]] == [1, 2]
    _assert_same_results(_load(reference), ds)
    assert not (out / ".mc_sweep.lock").exists()


def _start(cmd, log):
    return subprocess.Popen(
        cmd, cwd=REPO, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
    )


def _stop(proc):
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)


@pytest.mark.slow
def test_external_scheduler_and_workers_on_loopback_one_killed(reference, tmp_path):
    """A real ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1; one worker is
    killed (SIGKILL) once runs arrive: Dask reschedules its runs, the values are the same."""
    sched_file = tmp_path / "scheduler.json"
    log = open(tmp_path / "dask.log", "w")
    sched = _start(
        [
            str(BIN / "dask"),
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--dashboard-address",
            "127.0.0.1:0",
            "--scheduler-file",
            str(sched_file),
        ],
        log,
    )
    workers = []
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            assert sched.poll() is None, (tmp_path / "dask.log").read_text()
            time.sleep(0.1)
        time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for extra in ([], ["--no-nanny"]):
            workers.append(
                _start(
                    [
                        str(BIN / "dask"),
                        "worker",
                        address,
                        "--host",
                        "127.0.0.1",
                        "--nthreads",
                        "1",
                        "--no-dashboard",
                        *extra,
                    ],
                    log,
                )
            )
        out = tmp_path / "external.zarr"
        sweep = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "mc_ros.offline.sweep",
                *SWEEP,
                "--scheduler",
                address,
                "--out",
                str(out),
            ],
            cwd=REPO,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        while (
            _computed_chunks(out) < 1 and sweep.poll() is None and time.monotonic() < deadline + 120
        ):
            time.sleep(0.01)
        workers[1].send_signal(signal.SIGKILL)  # the worker without a nanny: gone for good
        stdout, stderr = sweep.communicate(timeout=240)
        assert sweep.returncode == 0, stderr
        assert f"on {address}" in stderr and "computed 18 runs" in stdout
        _assert_same_results(_load(reference), _load(out))
    finally:
        for w in workers:
            _stop(w)
        _stop(sched)
        log.close()


# -- plot -----------------------------------------------------------------------------------


def test_plot_draws_the_map(reference, tmp_path):
    fig = tmp_path / "map.png"
    rc, out, err = _main("--plot", str(reference), "--figure", str(fig))
    assert rc == 0, err
    assert fig.stat().st_size > 10_000 and fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rc, _, err = _main("--plot", str(tmp_path / "nothing.zarr"))
    assert rc == 2 and "not a sweep store" in err
