"""A plain ``pip install .`` (no colcon, no AMENT_PREFIX_PATH) finds the shipped presets.

The package is installed, without its dependencies, into a fresh venv whose ``sys.path`` also
sees this test venv's site-packages (numpy, scipy, ...) through a ``.pth`` line; the installed
copy, not the source tree, is what runs.
"""

import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def plain_venv(tmp_path_factory):
    venv = tmp_path_factory.mktemp("plain") / "venv"
    subprocess.run(
        [sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120
    )
    py = venv / "bin" / "python"
    site = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    (Path(site) / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    build = tmp_path_factory.mktemp("build")
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps", str(REPO)],
        check=True,
        timeout=600,
        cwd=build,
        env={k: v for k, v in os.environ.items() if k != "PIP_REQUIRE_VIRTUALENV"},
    )
    return venv


def _env():
    env = {k: v for k, v in os.environ.items() if k not in ("AMENT_PREFIX_PATH", "PYTHONPATH")}
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


def test_presets_found_after_plain_pip_install(plain_venv, tmp_path):
    py = plain_venv / "bin" / "python"
    code = (
        "import mc_ros, sys; from mc_ros.core.params import list_presets, preset_path; "
        "print(mc_ros.__file__); print(preset_path('stochastic_cycles')); "
        "print(','.join(list_presets()))"
    )
    out = subprocess.run(
        [str(py), "-c", code],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=_env(),
        timeout=120,
        check=True,
    ).stdout.splitlines()
    assert str(plain_venv) in out[0], "the installed copy must run, not the source tree"
    assert out[1] == str(plain_venv / "share" / "mc_ros" / "config" / "stochastic_cycles.yaml")
    assert {"stochastic_cycles", "table1_literal"} <= set(out[2].split(","))
    r = subprocess.run(
        [
            str(plain_venv / "bin" / "mc_simulate"),
            "--params-file",
            "stochastic_cycles",
            "--duration",
            "0.05",
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=_env(),
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert "stochastic: 10 samples" in r.stdout
