"""Start-up: the command-line tools import only what their path needs (no timing here; the
times are measured by bench/bench_startup.py).

Each check runs in a fresh interpreter (the venv's Python) and reads ``sys.modules``: building
a tool's parser (what ``--help`` does) loads none of the heavy libraries, and the mean-field
``mc_stability`` run loads neither numba nor the ODE stack nor the population model's solvers.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

#: what no parser needs: the kernel's compiler, the solvers, plotting, the sweep's stack, MCAP,
#: ROS
HEAVY = (
    "numba",
    "scipy.integrate",
    "scipy.optimize",
    "scipy.sparse",
    "scipy.special",
    "scipy.signal",
    "scipy.stats",
    "matplotlib",
    "dask",
    "distributed",
    "zarr",
    "xarray",
    "mcap",
    "mcap_ros2",
    "rclpy",
)

#: each console script's module and the function that builds its parser
PARSERS = [
    ("mc_ros.offline.mc_stability", "build_parser"),
    ("mc_ros.offline.mc_phase_diagram", "build_parser"),
    ("mc_ros.offline.mc_simulate", "build_parser"),
    ("mc_ros.offline.mc_analyze", "build_parser"),
    ("mc_ros.offline.sweep.mc_sweep", "build_parser"),
    ("mc_ros.offline.mc_repair", "build_parser"),
    ("mc_ros.ros.replay.mc_replay", "make_parser"),
]


def loaded_after(code: str) -> set[str]:
    """The modules of :data:`HEAVY` in ``sys.modules`` after ``code`` ran in a fresh
    interpreter (``code`` may print; the last line is ours)."""
    probe = textwrap.dedent(code) + textwrap.dedent(
        f"""
        import json as _json, sys as _sys
        print(_json.dumps(sorted(m for m in {HEAVY!r} if m in _sys.modules)))
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=True
    )
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def test_the_probe_sees_a_heavy_import():
    """The check itself can fail: a parser path that imports numba is reported."""
    assert "numba" in loaded_after("import numba")
    assert "scipy.integrate" in loaded_after("import mc_ros.core.dynamics")


@pytest.mark.parametrize(("module", "builder"), PARSERS, ids=[m for m, _ in PARSERS])
def test_building_the_parser_loads_no_heavy_library(module, builder):
    code = f"import {module} as m\nm.{builder}().format_help()\n"
    assert loaded_after(code) == set()


def test_package_imports_are_lazy():
    """``import mc_ros.<package>`` loads none of them; the names come on first use."""
    code = """
    import mc_ros, mc_ros.sim, mc_ros.bag, mc_ros.offline.analysis, mc_ros.offline.sweep
    import mc_ros.core.population, mc_ros.core.theory
    """
    assert loaded_after(code) == set()
    assert "numba" in loaded_after(
        "from mc_ros.sim import StochasticSimulator\n"
        "from mc_ros.core.params import Params\n"
        "StochasticSimulator(Params(), seed=1)\n"
    )


def test_meanfield_stability_loads_only_scipy_special():
    """The default ``mc_stability`` run (the mean field's fixed point and eigenvalues) needs
    scipy.special (Lambert W) and nothing else of the list."""
    code = """
    import contextlib, io
    from mc_ros.offline import mc_stability
    with contextlib.redirect_stdout(io.StringIO()):
        assert mc_stability.main(["--json", "-p", "N_c=10"]) == 0
    """
    assert loaded_after(code) == {"scipy.special"}
