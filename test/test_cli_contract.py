"""The contract every console script keeps (mc_ros.util.cli.console_main), on real processes.

* bad input -> exactly one line on stderr, ``PROG: error: ...``, exit status 2;
* SIGINT to the process group while it works (as a terminal sends Ctrl-C) -> exit status 130
  (sim_node and mc_replay after their clean stop), no ``Traceback`` on stderr, and no process of
  the group left (mc_sweep's local Dask cluster and the population model's worker pool
  included);
* ``-p NAME=VALUE`` and positional ``name=value`` give identical results.

Every wait is on a condition (a line, a file, a reader of a FIFO, worker CPU time) with a
deadline; the installed entry points next to ``sys.executable`` are run, each in a new session.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import psutil  # type: ignore[import-untyped]
import pytest

TEST_DIR = Path(__file__).resolve().parent
REPO = TEST_DIR.parent
BIN = Path(sys.executable).parent
FIXTURE = TEST_DIR / "data" / "sim_node_session"
SCRIPTS = (
    "mc_stability",
    "mc_phase_diagram",
    "mc_simulate",
    "mc_analyze",
    "mc_sweep",
    "mc_repair",
    "mc_replay",
    "sim_node",
)
#: Scripts that start ROS (the ``ros`` marker).
ROS_SCRIPTS = frozenset({"mc_replay", "sim_node"})
#: Exit status after SIGINT: 130 for every script (the ROS programs after their clean stop).
INTERRUPTED = dict.fromkeys(SCRIPTS, 130)


def _marks(name: str) -> list:
    return [pytest.mark.ros] if name in ROS_SCRIPTS else []


class Run:
    """A console script in a new session (its own process group), stdout and stderr
    collected by threads so that it never blocks on a full pipe."""

    def __init__(self, name: str, argv: list[str], cwd: Path, env: dict | None = None):
        exe = BIN / name
        assert exe.is_file(), f"{exe} is not installed (pip install -e .)"
        self.name = name
        self.proc = subprocess.Popen(
            [str(exe), *argv],
            cwd=cwd,
            env=env if env is not None else dict(os.environ),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        self.out: list[str] = []
        self.err: list[str] = []
        self._threads = [
            threading.Thread(target=self._read, args=(s, into), daemon=True)
            for s, into in ((self.proc.stdout, self.out), (self.proc.stderr, self.err))
        ]
        for t in self._threads:
            t.start()

    @staticmethod
    def _read(stream, into: list[str]) -> None:
        for line in stream:
            into.append(line.rstrip("\n"))

    def wait_until(self, condition: Callable[[], bool], what: str, timeout: float = 120) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            assert self.proc.poll() is None, (
                f"{self.name} ended ({self.proc.returncode}) before {what}:\n" + self.stderr()
            )
            assert time.monotonic() < deadline, f"{self.name}: no {what} in {timeout} s"
            time.sleep(0.02)

    def interrupt(self, timeout: float = 60) -> int:
        """SIGINT to the whole process group, as a terminal's Ctrl-C; the exit status, once
        every process of the group has ended."""
        os.killpg(self.proc.pid, signal.SIGINT)
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            raise AssertionError(f"{self.name} did not end {timeout} s after SIGINT") from None
        deadline = time.monotonic() + 30
        while _group_alive(self.proc.pid):
            if time.monotonic() > deadline:
                os.killpg(self.proc.pid, signal.SIGKILL)
                raise AssertionError(f"{self.name}: processes of its group outlived it")
            time.sleep(0.05)
        self.join()
        return rc

    def finish(self, timeout: float = 120) -> int:
        rc = self.proc.wait(timeout=timeout)
        self.join()
        return rc

    def join(self) -> None:
        for t in self._threads:
            t.join(timeout=10)

    def kill(self) -> None:
        if _group_alive(self.proc.pid):
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=10)

    def stderr(self) -> str:
        return "\n".join(self.err)


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    # zombies (children not yet reaped by a living parent) still count, but not ours
    return any(
        p.info["status"] != psutil.STATUS_ZOMBIE
        for p in psutil.process_iter(["status"])
        if _pgid(p) == pgid
    )


def _pgid(p: psutil.Process) -> int | None:
    try:
        return os.getpgid(p.pid)
    except (ProcessLookupError, PermissionError):
        return None


@pytest.fixture
def env(ros_env):
    """The ROS environment of conftest (loopback, the session's domain) for every script."""
    return ros_env


# ---------------------------------------------------------------------------------------------
# bad input: one line, exit 2
# ---------------------------------------------------------------------------------------------

#: (script, argv, text the line names); {missing} is a path that does not exist, {tmp} a
#: fresh directory.
BAD_INPUT = [
    ("mc_stability", ["--no-such-option"], "unrecognized arguments: --no-such-option"),
    ("mc_stability", ["N_c=-1"], "N_c"),
    ("mc_stability", ["-p", "N_c=-1"], "N_c"),
    ("mc_stability", ["--params-file", "{missing}"], "{missing}"),
    ("mc_phase_diagram", ["--no-such-option"], "unrecognized arguments"),
    ("mc_phase_diagram", ["-p", "no_such=1", "--out", "{tmp}"], "no_such"),
    ("mc_phase_diagram", ["--x", "N_c", "1", "x", "--y", "v_u", "1e-7", "2e-6"], "'x'"),
    ("mc_simulate", ["--duration", "-1"], "duration"),
    ("mc_simulate", ["-p", "N_c=x"], "N_c"),
    ("mc_analyze", ["{missing}"], "no such file"),
    ("mc_analyze", [str(FIXTURE), "-p", "no_such=1"], "no_such"),
    ("mc_sweep", ["--no-such-option"], "unrecognized arguments"),
    ("mc_sweep", ["--grid", "no_such=1:2:3", "--out", "{tmp}/s.zarr"], "no_such"),
    ("mc_sweep", ["--plot", "{missing}"], "{missing}"),
    ("mc_repair", ["{missing}", "{tmp}/out"], "no such file"),
    ("mc_repair", ["--no-such-option", "a", "b"], "unrecognized arguments"),
    ("mc_replay", ["--no-such-option"], "unrecognized arguments"),
    ("mc_replay", ["{missing}"], "no such file"),
    ("sim_node", ["--ros-args", "-p", "N_c:=-1"], "N_c"),
    ("sim_node", ["--ros-args", "--params-file", "{missing}"], "{missing}"),
]


@pytest.mark.parametrize(
    "name,argv,needle",
    [pytest.param(n, a, t, marks=_marks(n), id=f"{n}:{' '.join(a)}") for n, a, t in BAD_INPUT],
)
def test_bad_input_is_one_line_and_exit_2(name, argv, needle, tmp_path, env):
    fill = {"missing": str(tmp_path / "missing.yaml"), "tmp": str(tmp_path / "t")}
    run = Run(name, [a.format(**fill) for a in argv], cwd=tmp_path, env=env)
    rc = run.finish(timeout=120)
    err = run.stderr()
    assert rc == 2, err
    assert len(run.err) == 1, err
    assert run.err[0].startswith(f"{name}: error: "), err
    assert needle.format(**fill) in run.err[0], err
    assert "Traceback" not in err


def test_every_console_script_is_covered():
    """The scripts of setup.py are the ones tested here (a new one needs its cases)."""
    text = (REPO / "setup.py").read_text()
    block = text[text.index("console_scripts") :]
    declared = {
        line.split("=")[0].strip().strip("\"'")
        for line in block[: block.index("]")].splitlines()
        if "=" in line and ":" in line
    }
    assert declared == set(SCRIPTS)
    assert {n for n, _, _ in BAD_INPUT} == set(SCRIPTS)


# ---------------------------------------------------------------------------------------------
# Ctrl-C: one line, exit 130, no traceback from any process it started
# ---------------------------------------------------------------------------------------------


def _reading_fifo(fifo: Path) -> Callable[[], bool]:
    """True once a process has opened ``fifo`` for reading (the tool is inside its main,
    reading the file it was given); the write end is kept open so the reader blocks."""
    held: list[int] = []

    def check() -> bool:
        if held:
            return True
        try:
            held.append(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        except OSError:  # ENXIO: no reader yet
            return False
        return True

    check.held = held  # type: ignore[attr-defined]
    return check


def _workers_busy(run: Run, n: int, cpu_s: float = 0.3) -> Callable[[], bool]:
    """True once ``n`` child processes of ``run`` have each used ``cpu_s`` of CPU."""

    def check() -> bool:
        try:
            kids = psutil.Process(run.proc.pid).children(recursive=True)
            busy = [k for k in kids if sum(k.cpu_times()[:2]) >= cpu_s]
        except psutil.Error:
            return False
        return len(busy) >= n

    return check


def _assert_interrupted(run: Run, rc: int, line: str | None = None) -> None:
    err = run.stderr()
    assert rc == INTERRUPTED[run.name], err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    if line is not None:
        assert line in run.err, err


@pytest.mark.parametrize(
    "name,argv",
    [
        ("mc_stability", ["--params-file", "{fifo}"]),
        ("mc_analyze", [str(FIXTURE), "--params-file", "{fifo}"]),
        ("mc_repair", ["{fifo}", "{tmp}/out"]),
    ],
)
def test_sigint_while_reading_input(name, argv, tmp_path):
    """Interrupted while it reads the file it was given (a FIFO that never ends)."""
    fifo = tmp_path / ("input.mcap" if name == "mc_repair" else "input.yaml")
    os.mkfifo(fifo)
    fill = {"fifo": str(fifo), "tmp": str(tmp_path)}
    run = Run(name, [a.format(**fill) for a in argv], cwd=tmp_path)
    reading = _reading_fifo(fifo)
    try:
        run.wait_until(reading, "read of its input")
        rc = run.interrupt()
    finally:
        for fd in reading.held:  # type: ignore[attr-defined]
            os.close(fd)
        run.kill()
    _assert_interrupted(run, rc)
    assert len(run.err) == 1 and run.err[0].startswith(f"{name}: interrupted"), run.stderr()


def test_sigint_mc_simulate_during_a_run(tmp_path):
    out = tmp_path / "run.npz"
    run = Run(
        "mc_simulate",
        ["--duration", "1e5", "--progress", "always", "--out", str(out)],
        cwd=tmp_path,
    )
    try:
        run.wait_until(lambda: len(run.err) > 0, "progress line on stderr")
        rc = run.interrupt()
    finally:
        run.kill()
    _assert_interrupted(run, rc, "mc_simulate: interrupted")


def test_sigint_mc_phase_diagram_population_worker_pool(tmp_path):
    """``--theory population`` computes on a pool of 2 worker processes: they keep quiet."""
    run = Run(
        "mc_phase_diagram",
        ["--theory", "population", "-n", "40", "--workers", "2", "--no-plot"],
        cwd=tmp_path,
    )
    try:
        run.wait_until(_workers_busy(run, 2), "2 busy worker processes")
        rc = run.interrupt()
    finally:
        run.kill()
    _assert_interrupted(run, rc, "mc_phase_diagram: interrupted")
    assert not (tmp_path / "phase_diagrams" / "population_fig3a.npz").exists()


@pytest.mark.slow
def test_sigint_mc_sweep_local_cluster(tmp_path):
    """A LocalCluster of 2 worker processes: Ctrl-C to the group gives mc_sweep's one line,
    no worker tracebacks, and leaves no worker behind; the finished runs are kept."""
    store = tmp_path / "s.zarr"
    run = Run(
        "mc_sweep",
        [
            "--grid",
            "N_c=2,4,8,16",
            "--grid",
            "v_u=5e-7:2e-6:4",
            "--seeds",
            "4",
            "--duration",
            "20",
            "--workers",
            "2",
            "--dashboard-address",
            "127.0.0.1:0",
            "--out",
            str(store),
        ],
        cwd=tmp_path,
    )
    try:
        run.wait_until(lambda: (store / "computed_by").exists(), "first results in the store")
        run.wait_until(_workers_busy(run, 2), "2 busy Dask workers")
        rc = run.interrupt()
    finally:
        run.kill()
    _assert_interrupted(run, rc)
    assert run.err[-1].startswith("mc_sweep: interrupted; the finished runs are in the store")
    assert [line for line in run.err if line.startswith("mc_sweep:")][-1] == run.err[-1]
    assert not (store / ".mc_sweep.lock").exists()


@pytest.mark.ros
@pytest.mark.slow
def test_sigint_sim_node_clean_stop(tmp_path, env):
    run = Run("sim_node", [], cwd=tmp_path, env=env)
    try:
        run.wait_until(
            lambda: any("stochastic model at" in line for line in run.err), "its start line"
        )
        rc = run.interrupt()
    finally:
        run.kill()
    _assert_interrupted(run, rc)
    assert any("SIGINT: shutting down" in line for line in run.err + run.out), run.stderr()


@pytest.mark.ros
def test_sigint_mc_replay_clean_stop(tmp_path, env):
    run = Run("mc_replay", [str(FIXTURE), "--rate", "10", "--loop"], cwd=tmp_path, env=env)
    try:
        run.wait_until(
            lambda: any("loop 2 start_ns=" in line for line in run.err + run.out), "second loop"
        )
        rc = run.interrupt()
    finally:
        run.kill()
    _assert_interrupted(run, rc)
    assert any("interrupted" in line for line in run.err + run.out), run.stderr()


# ---------------------------------------------------------------------------------------------
# one parameter convention: -p NAME=VALUE == positional name=value
# ---------------------------------------------------------------------------------------------


def _stdout(name: str, argv: list[str], cwd: Path) -> str:
    run = Run(name, argv, cwd=cwd)
    rc = run.finish()
    assert rc == 0, run.stderr()
    return "\n".join(run.out)


def test_p_and_positional_identical_mc_stability(tmp_path):
    args = ["--json", "--boundaries"]
    by_p = _stdout("mc_stability", ["-p", "N_c=10", "-p", "v_u=6e-7", *args], tmp_path)
    positional = _stdout("mc_stability", ["N_c=10", "v_u=6e-7", *args], tmp_path)
    mixed = _stdout("mc_stability", ["N_c=10", "-p", "v_u=6e-7", *args], tmp_path)
    assert by_p == positional == mixed
    assert '"N_c": 10' in by_p


def test_p_and_positional_identical_mc_simulate(tmp_path):
    common = ["--seed", "3", "--duration", "1"]
    _stdout("mc_simulate", ["-p", "N_c=10", *common, "--out", "a.npz"], tmp_path)
    _stdout("mc_simulate", ["N_c=10", *common, "--out", "b.npz"], tmp_path)
    a, b = np.load(tmp_path / "a.npz"), np.load(tmp_path / "b.npz")
    assert sorted(a.files) == sorted(b.files)
    for k in a.files:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_p_and_positional_identical_mc_phase_diagram(tmp_path):
    common = ["--no-plot", "-n", "12", "--x", "N_c", "2", "12", "--y", "v_u", "1e-7", "2e-6"]
    _stdout("mc_phase_diagram", ["-p", "kappa_c=1e-3", *common, "--out", "a"], tmp_path)
    _stdout("mc_phase_diagram", ["kappa_c=1e-3", *common, "--out", "b"], tmp_path)
    a, b = np.load(tmp_path / "a" / "N_c_v_u.npz"), np.load(tmp_path / "b" / "N_c_v_u.npz")
    for k in a.files:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    default = np.load(_default_plane(tmp_path, common) / "N_c_v_u.npz")
    assert any(not np.array_equal(a[k], default[k]) for k in a.files), "-p changed nothing"


def _default_plane(tmp_path: Path, common: list[str]) -> Path:
    _stdout("mc_phase_diagram", [*common, "--out", "c"], tmp_path)
    return tmp_path / "c"


PARSERS = {
    "mc_stability": "mc_ros.offline.mc_stability",
    "mc_phase_diagram": "mc_ros.offline.mc_phase_diagram",
    "mc_simulate": "mc_ros.offline.mc_simulate",
    "mc_analyze": "mc_ros.offline.mc_analyze",
    "mc_sweep": "mc_ros.offline.sweep.mc_sweep",
}


@pytest.mark.parametrize("name", sorted(PARSERS))
def test_parameter_options_in_help(name):
    """One convention in every offline tool's --help: -p/--param NAME=VALUE, --params-file;
    the help speaks of the product only."""
    import importlib

    text = importlib.import_module(PARSERS[name]).build_parser().format_help()
    assert "-p NAME=VALUE, --param NAME=VALUE" in text
    assert "--params-file PATH|PRESET" in text
    assert "issue" not in text.lower()


@pytest.mark.parametrize(
    "name,argv",
    [
        ("mc_stability", ["--json", "--boundaries"]),
        ("mc_simulate", ["--duration", "0.1"]),
        ("mc_phase_diagram", ["--no-plot", "-n", "4", "--out", "pd"]),
    ],
)
def test_closed_stdout_is_quiet(name, argv, tmp_path):
    """``TOOL ... | head`` whose reader is gone: no traceback, nothing on stderr, 141."""
    proc = subprocess.Popen(
        [str(BIN / name), *argv],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    proc.stdout.close()  # type: ignore[union-attr]
    _, err = proc.communicate(timeout=120)
    assert err == "" and proc.returncode == 141, (proc.returncode, err)


def test_mc_analyze_help_names_all_its_predictions():
    from mc_ros.offline.mc_analyze import build_parser

    text = " ".join(build_parser().format_help().split())
    assert "mean field" in text and "population model" in text and "ensemble" in text
    assert "with the mean-field prediction" not in text


def test_mc_sweep_plot_out_and_its_old_spelling():
    """--plot-out PNG is the figure file of --plot; --figure (a figure name in
    mc_phase_diagram) still works for mc_sweep, deprecated."""
    from mc_ros.offline.sweep.mc_sweep import build_parser

    ap = build_parser()
    assert ap.parse_args(["--plot", "s.zarr", "--plot-out", "a.png"]).plot_out == "a.png"
    assert ap.parse_args(["--plot", "s.zarr", "--figure", "a.png"]).plot_out == "a.png"
    assert "deprecated" in ap.format_help()


@pytest.mark.parametrize(
    ("module", "new", "old", "dest", "value"),
    [
        ("mc_ros.offline.mc_stability", "--law", "--force-velocity", "law", "piecewise"),
        ("mc_ros.offline.mc_phase_diagram", "--workers", "--processes", "workers", "3"),
    ],
)
def test_one_name_per_meaning_old_spelling_kept(module, new, old, dest, value):
    """The force-velocity law is --law and the worker count --workers in every tool; the
    older spellings parse to the same setting and --help names them deprecated."""
    import importlib

    ap = importlib.import_module(module).build_parser()
    want = ap.parse_args([new, value])
    assert getattr(want, dest) == getattr(ap.parse_args([old, value]), dest)
    assert str(getattr(want, dest)) == value
    text = " ".join(ap.format_help().split())
    assert new in text and f"{old} is the older, deprecated spelling" in text
