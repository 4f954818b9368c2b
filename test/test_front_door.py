"""The front door: ``import mc_ros`` gives the names of its ``__all__``, each the object of the
module that defines it, imported on first use; each is used here for real. README.md's Python
examples run as written. The 0.1 module paths are gone (removed in 0.3.0)."""

import importlib
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mc_ros

REPO = Path(__file__).resolve().parent.parent
FIXTURE = REPO / "test" / "data" / "sim_node_session"

#: The module paths of mc_ros 0.1, removed in 0.3.0 (CHANGELOG.md).
OLD_PATHS = (
    "mc_ros.params",
    "mc_ros.model",
    "mc_ros.dynamics",
    "mc_ros.sim_stats",
    "mc_ros.kernel",
    "mc_ros.simulator",
    "mc_ros.pacing",
    "mc_ros.progress",
    "mc_ros.cli_types",
    "mc_ros.recording",
    "mc_ros.recording.reader",
    "mc_ros.recording.samples",
    "mc_ros.session",
    "mc_ros.simulate",
    "mc_ros.stability",
    "mc_ros.phase_diagram",
    "mc_ros.analyze",
    "mc_ros.analysis",
    "mc_ros.analysis.recording",
    "mc_ros.analysis.core",
    "mc_ros.node",
    "mc_ros.replay",
)


def test_all_names_the_exports_and_each_is_its_module_object():
    exports = mc_ros._EXPORTS
    assert mc_ros.__all__ == ["__version__", *exports]
    assert len(set(mc_ros.__all__)) == len(mc_ros.__all__)
    for name, module in exports.items():
        assert getattr(mc_ros, name) is vars(importlib.import_module(module))[name], name
    assert set(mc_ros.__all__) <= set(dir(mc_ros))
    with pytest.raises(AttributeError, match="no attribute 'simulator'"):
        mc_ros.simulator  # noqa: B018


def test_star_import_gives_every_name():
    namespace: dict = {}
    exec("from mc_ros import *", namespace)
    assert set(mc_ros.__all__) <= set(namespace)


def test_version_is_the_package_version():
    setup = (REPO / "setup.py").read_text()
    package_xml = (REPO / "package.xml").read_text()
    assert mc_ros.__version__ == "0.3.0"
    assert f'version="{mc_ros.__version__}"' in setup
    assert f"<version>{mc_ros.__version__}</version>" in package_xml


def test_import_is_lazy():
    """A fresh ``import mc_ros`` loads no layer and none of the heavy packages; the first use
    of a name loads its module (and only what that module needs)."""
    code = (
        "import sys, mc_ros\n"
        "heavy = ('numpy', 'scipy', 'numba', 'matplotlib', 'dask', 'mcap', 'rclpy')\n"
        "print(sorted(m for m in sys.modules if m.startswith('mc_ros.') or m in heavy))\n"
        "mc_ros.Params\n"
        "print('numba' in sys.modules, 'mc_ros.core.params' in sys.modules)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True
    ).stdout.splitlines()
    assert out == ["[]", "False True"]


def test_params_and_errors():
    p = mc_ros.Params(N_c=10.0, v_u=6.0e-7)
    assert (p.N_c, p.v_u) == (10.0, 6.0e-7)
    with pytest.raises(mc_ros.ParameterError) as err:
        mc_ros.Params(N_c=-1.0)
    assert isinstance(err.value, mc_ros.McRosError) and "N_c" in str(err.value)


@pytest.mark.parametrize(
    "model", ["stochastic", "meanfield", pytest.param("population", marks=pytest.mark.slow)]
)
def test_make_simulator_streams_samples(model):
    sim = mc_ros.make_simulator(model, mc_ros.Params(N_c=10.0), seed=3)
    s = sim.advance(0.1)
    assert s.t.size == 20 and s.t[-1] == pytest.approx(0.1)  # 200 Hz by default
    assert np.all(s.n_c >= 0) and np.all(np.isfinite(s.traction))
    with pytest.raises(mc_ros.McRosError, match="model"):
        mc_ros.make_simulator("nope", mc_ros.Params())


def test_read_bag_reads_the_committed_recording():
    bag = mc_ros.read_bag(FIXTURE)
    assert {"/n_m", "/n_c", "/x_c", "/y", "/traction", "/parameter_events"} <= set(bag.topics)
    (change,) = bag.parameter_changes
    assert (change.node, change.name, change.kind) == ("/sim_node", "v_u", "changed")
    assert len(bag["/x_c"]) > 900  # 5 s at 200 Hz


def test_analyze_the_committed_recording_and_arrays():
    result = mc_ros.analyze(FIXTURE, ensemble=False, limit_cycle=False)
    first, second = result.segments
    assert first.end == second.start == pytest.approx(2.525)
    assert second.parameters["v_u"] == 2 * first.parameters["v_u"]
    rec = mc_ros.load_recording(FIXTURE)
    assert rec.arrays()["x_c"].size == len(mc_ros.read_bag(FIXTURE)["/x_c"])
    t = np.arange(1, 801) * 0.005
    arrays = mc_ros.recording_from_arrays(t, {"x_c": 1e-7 * np.sin(2 * np.pi * 2.0 * t)})
    (seg,) = mc_ros.analyze(arrays, predict_=False).segments
    assert seg.stats["x_c"].frequency_hz == pytest.approx(2.0, rel=0.05)


def test_theory_registry_analyses_params():
    """Both theories through the registry, against the model modules they wrap: at Table 1
    with N_c = 10 the paper's theory and the population model find a stable spiral (SS)."""
    from mc_ros.core.model import analyse as paper_analyse

    assert set(mc_ros.THEORIES) >= {"meanfield", "population"}
    p = mc_ros.Params(N_c=10.0)
    paper = mc_ros.get_theory("meanfield").analyse(p)
    assert paper.theory == "meanfield" and paper.phase == paper_analyse(p).phase
    population = mc_ros.THEORIES["population"].analyse(p)
    assert population.theory == "population" and population.phase == "SS"
    assert population.fixed_point is not None and population.fixed_point["traction"] < 0
    assert set(paper.to_json()) >= {"phase", "eigenvalues", "fixed_point"}  # as mc_stability
    assert population.to_json()["theory"] == "population"
    with pytest.raises(mc_ros.McRosError, match="meanfield"):
        mc_ros.get_theory("nope")


@pytest.mark.parametrize("old", OLD_PATHS)
def test_0_1_paths_are_gone(old):
    with pytest.raises(ImportError):
        importlib.import_module(old)


def readme_python_blocks() -> list[str]:
    text = (REPO / "README.md").read_text()
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


@pytest.mark.slow
def test_readme_python_examples_use_the_front_door_and_run():
    blocks = readme_python_blocks()
    assert blocks, "README.md has no ```python example"
    for code in blocks:
        imports = re.findall(r"^\s*(?:from|import)\s+(mc_ros\S*)", code, flags=re.M)
        assert set(imports) <= {"mc_ros"}, f"README imports beyond the front door: {imports}"
        proc = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=300
        )
        assert proc.returncode == 0, f"README example failed:\n{code}\n{proc.stderr}"
