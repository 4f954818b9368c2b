"""colcon builds mc_ros into a workspace, and `ros2 run`'s lookup finds it.

There is no `ros2` CLI here, so the test performs the lookup `ros2 run mc_ros
mc_stability` does: ament_index_python.get_package_prefix('mc_ros') on
AMENT_PREFIX_PATH, then <prefix>/lib/mc_ros/<executable>.  The environment for
the installed script is what `source install/setup.bash` would set for this
package (its hooks: AMENT_PREFIX_PATH and PYTHONPATH).
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_prefix, get_package_share_directory
from conftest import REPO_ROOT

from mc_ros.util.cli import EXIT_INTERRUPTED  # noqa: E402

pytestmark = pytest.mark.ros

CONSOLE_SCRIPTS = (
    "sim_node",
    "mc_stability",
    "mc_phase_diagram",
    "mc_simulate",
    "mc_analyze",
    "mc_replay",
)
PACKAGE_FILES = ("package.xml", "setup.py", "setup.cfg", "resource", "mc_ros", "config")


def _prepend(env, var, entry):
    parts = [p for p in env.get(var, "").split(os.pathsep) if p]
    env[var] = os.pathsep.join([str(entry)] + parts)


def _colcon():
    # The venv's colcon script (`python -m colcon` is not an entry point).
    colcon = Path(sys.executable).parent / "colcon"
    assert colcon.is_file(), f"colcon not found next to {sys.executable}; run `make venv`"
    return colcon


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory):
    """One colcon build per test session (module): the install base of a temp workspace."""
    tmp_path = tmp_path_factory.mktemp("colcon_ws")
    src = tmp_path / "src" / "mc_ros"
    src.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "*.pyc", "*.nbi", "*.nbc")
    for name in PACKAGE_FILES:
        path = REPO_ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=ignore)
        elif path.exists():
            shutil.copy2(path, src / name)

    build_env = dict(os.environ, COLCON_HOME=str(tmp_path / "colcon_home"))
    build_env.pop("AMENT_PREFIX_PATH", None)  # not needed to build; avoids an underlay warning
    install = tmp_path / "install"
    build = subprocess.run(
        [
            str(_colcon()),
            "--log-base",
            str(tmp_path / "log"),
            "build",
            "--base-paths",
            str(tmp_path / "src"),
            "--build-base",
            str(tmp_path / "build"),
            "--install-base",
            str(install),
            "--event-handlers",
            "console_direct-",
        ],
        cwd=tmp_path,
        env=build_env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert build.returncode == 0, build.stdout + build.stderr
    return install


def _run_env(ros_env, prefix):
    """What `source install/setup.bash` sets for this package: AMENT_PREFIX_PATH, PYTHONPATH."""
    run_env = dict(ros_env)
    _prepend(run_env, "AMENT_PREFIX_PATH", prefix)
    py = f"python{sys.version_info.major}.{sys.version_info.minor}"
    _prepend(run_env, "PYTHONPATH", prefix / "lib" / py / "site-packages")
    return run_env


@pytest.mark.slow
def test_colcon_build_and_ros2_run_lookup(colcon_install, tmp_path, ros_env, monkeypatch):
    install = colcon_install
    prefix = install / "mc_ros"
    run_env = _run_env(ros_env, prefix)

    # The lookup `ros2 run` performs.
    monkeypatch.setenv("AMENT_PREFIX_PATH", run_env["AMENT_PREFIX_PATH"])
    assert Path(get_package_prefix("mc_ros")) == prefix
    share = Path(get_package_share_directory("mc_ros"))
    assert share == prefix / "share" / "mc_ros"
    assert (share / "package.xml").read_text() == (REPO_ROOT / "package.xml").read_text()
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "mc_ros").is_file()
    for preset in sorted((REPO_ROOT / "config").glob("*.yaml")):
        assert (share / "config" / preset.name).is_file(), preset.name

    for name in CONSOLE_SCRIPTS:
        exe = prefix / "lib" / "mc_ros" / name
        assert exe.is_file() and os.access(exe, os.X_OK), exe
        # Shebang: the python of the venv colcon ran in.
        interpreter = Path(exe.read_text().splitlines()[0][2:].strip())
        assert interpreter.parent == Path(sys.executable).parent, interpreter

    # The installed copy wins over the venv's editable install (cwd away from
    # the source tree: `python -c` puts the cwd first on sys.path).
    which = subprocess.run(
        [sys.executable, "-c", "import mc_ros; print(mc_ros.__file__)"],
        env=run_env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert which.returncode == 0, which.stderr
    assert Path(which.stdout.strip()).is_relative_to(prefix), which.stdout

    exe = prefix / "lib" / "mc_ros" / "mc_stability"
    result = subprocess.run(
        [str(exe), "--help"], env=run_env, cwd=tmp_path, capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "usage" in result.stdout.lower(), result.stdout


@pytest.mark.slow
def test_colcon_sim_node_runs_and_publishes(colcon_install, tmp_path, ros_env, monkeypatch):
    """`ros2 run mc_ros sim_node`: found through the ament index, it runs and publishes."""
    from sim_node_harness import NodeProcess, Probe
    from std_msgs.msg import Float64

    prefix = colcon_install / "mc_ros"
    run_env = _run_env(ros_env, prefix)
    monkeypatch.setenv("AMENT_PREFIX_PATH", run_env["AMENT_PREFIX_PATH"])
    exe = Path(get_package_prefix("mc_ros")) / "lib" / "mc_ros" / "sim_node"
    assert exe.is_file() and os.access(exe, os.X_OK), exe
    node = NodeProcess(run_env, ["-p", "publish_rate:=100.0"], argv=[str(exe)], cwd=tmp_path)
    probe = Probe("mc_ros_colcon_probe")
    try:
        probe.subscribe("/x_c", Float64)
        probe.spin_until(lambda: probe.count("/x_c") >= 20, 30, "/x_c from the installed node")
        assert node.proc.poll() is None
    finally:
        probe.close()
        assert node.stop() == EXIT_INTERRUPTED, node.output()
    assert "stochastic model at 100 Hz" in node.output()
