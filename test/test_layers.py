"""The layer rules of docs/architecture.md, checked on the import graph.

Two checks:

* **static**: every ``import`` / ``from ... import`` statement of every module under mc_ros/
  (an ``ast`` walk, so imports inside functions and relative imports count too, and so do
  ``importlib.import_module("...")`` calls with a literal name), resolved to a full module
  name and judged by package prefix; imports under ``if TYPE_CHECKING:`` are marked as such;
* **runtime**: the main modules, each imported in a fresh interpreter, do not load the
  packages their layer must not use (what a user pays at start-up); ``import mc_ros`` (the
  front door, lazy) loads no layer at all.

Each failure lists every violation as ``file:line: importer imports target``.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PKG = REPO / "mc_ros"

#: The layer packages, bottom first: a module may import its own layer and those before it.
LAYERS = ("util", "core", "sim", "bag", "offline", "ros")
#: Outside the layer order: the front door, which imports its names lazily (on first use).
EXEMPT = ("mc_ros",)

ROS_MSGS = (
    "std_msgs",
    "geometry_msgs",
    "rcl_interfaces",
    "diagnostic_msgs",
    "std_srvs",
    "rosgraph_msgs",
    "builtin_interfaces",
)
ROS = ("rclpy", *ROS_MSGS)
MCAP = ("mcap", "mcap_ros2", "rosbags")
#: The Foxglove SDK (a WebSocket server): from the bag layer on (mc_ros.bag.foxglove).
FOXGLOVE = ("foxglove",)

#: layer -> third-party top-level packages it must not import (the layers below it inherit).
FORBIDDEN_THIRD_PARTY: dict[str, tuple[str, ...]] = {
    "util": (*ROS, "numba", *MCAP, *FOXGLOVE, "matplotlib"),
    "core": (*ROS, "numba", *MCAP, *FOXGLOVE, "matplotlib"),
    "sim": (*ROS, *MCAP, *FOXGLOVE, "matplotlib"),
    "bag": (*ROS, "matplotlib"),
    "offline": ROS,
    "ros": (),
}


@dataclass(frozen=True)
class Import:
    """One import statement's target, where it is written."""

    path: Path
    line: int
    importer: str  # module name of the file
    target: str  # full module name imported
    names: tuple[str, ...] = ()  # for ``from target import names``
    type_only: bool = False  # under ``if TYPE_CHECKING:`` (never executed)

    def __str__(self) -> str:
        what = f"{self.target} ({', '.join(self.names)})" if self.names else self.target
        return f"{self.path.relative_to(REPO)}:{self.line}: {self.importer} imports {what}"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


@cache
def package_modules() -> frozenset[str]:
    return frozenset(module_name(p) for p in PKG.rglob("*.py"))


def _from_base(importer: str, path: Path, node: ast.ImportFrom) -> str:
    """The absolute module of ``from [.]*module import ...``."""
    if not node.level:
        return node.module or ""
    package = importer.split(".") if path.name == "__init__.py" else importer.split(".")[:-1]
    base = package[: len(package) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    """ids of the nodes in the bodies of ``if TYPE_CHECKING:`` / ``if typing.TYPE_CHECKING:``."""
    inside: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and (
            (isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING")
            or (isinstance(node.test, ast.Attribute) and node.test.attr == "TYPE_CHECKING")
        ):
            inside |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    return inside


def _imports_of(path: Path, source: str | None = None) -> list[Import]:
    """Every import in the module at ``path`` (or in ``source``, as if it were that file)."""
    importer = module_name(path)
    found = []
    text = path.read_text() if source is None else source
    tree = ast.parse(text, str(path))
    typing_only = _type_checking_nodes(tree)
    for node in ast.walk(tree):
        t = id(node) in typing_only
        if isinstance(node, ast.Import):
            found += [Import(path, node.lineno, importer, a.name, (), t) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _from_base(importer, path, node)
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                if sub in package_modules():  # ``from mc_ros.bag import reader``: a module
                    found.append(Import(path, node.lineno, importer, sub, (), t))
                else:
                    found.append(Import(path, node.lineno, importer, base, (alias.name,), t))
        elif (
            isinstance(node, ast.Call)
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
            and (
                (isinstance(node.func, ast.Attribute) and node.func.attr == "import_module")
                or (
                    isinstance(node.func, ast.Name)
                    and node.func.id in ("import_module", "__import__")
                )
            )
        ):
            found.append(Import(path, node.lineno, importer, node.args[0].value))
    return found


@cache
def all_imports() -> tuple[Import, ...]:
    return tuple(imp for path in sorted(PKG.rglob("*.py")) for imp in _imports_of(path))


def layer_of(module: str) -> str | None:
    """``mc_ros.offline.analysis.core`` -> ``offline``; None outside the layer packages."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "mc_ros" and parts[1] in LAYERS else None


def _is_in(module: str, packages: tuple[str, ...]) -> bool:
    return any(module == p or module.startswith(p + ".") for p in packages)


def _report(violations: list[Import], rule: str) -> None:
    if violations:
        pytest.fail(f"{rule}:\n" + "\n".join(f"  {v}" for v in violations), pytrace=False)


# --- static rules: each takes the imports and returns the violations ---------------------


def layer_order(imports: Iterable[Import]) -> list[Import]:
    """A module imports mc_ros modules of its own layer or of the layers before it only."""
    bad = []
    for imp in imports:
        src, dst = layer_of(imp.importer), layer_of(imp.target)
        if src is not None and dst is not None and LAYERS.index(dst) > LAYERS.index(src):
            bad.append(imp)
    return bad


def imports_of_ros(imports: Iterable[Import]) -> list[Import]:
    """Only mc_ros.ros itself imports mc_ros.ros (it is reached through its console scripts)."""
    return [
        imp
        for imp in imports
        if _is_in(imp.target, ("mc_ros.ros",)) and not _is_in(imp.importer, ("mc_ros.ros",))
    ]


def ros_imports_offline(imports: Iterable[Import]) -> list[Import]:
    """The ROS glue (sim_node, mc_replay) and the offline tools both sit on the bag layer:
    what the node needs from a recording lives in mc_ros.bag, not in mc_ros.offline."""
    return [
        imp
        for imp in imports
        if layer_of(imp.importer) == "ros" and layer_of(imp.target) == "offline"
    ]


def exempt_imports_layer(imports: Iterable[Import]) -> list[Import]:
    """mc_ros/__init__.py is imported by every module: it imports no layer, except for type
    checkers (``if TYPE_CHECKING:``); its names are imported on first use (``__getattr__``)."""
    return [
        imp
        for imp in imports
        if imp.importer in EXEMPT
        and imp.target.startswith("mc_ros.")
        and imp.target not in EXEMPT
        and not imp.type_only
    ]


def third_party(imports: Iterable[Import], layer: str) -> list[Import]:
    """Imports by ``layer`` of the third-party packages it must not use."""
    forbidden = FORBIDDEN_THIRD_PARTY[layer]
    return [
        imp for imp in imports if layer_of(imp.importer) == layer and _is_in(imp.target, forbidden)
    ]


def _parent(module: str) -> str:
    return module.rpartition(".")[0]


def _shares_a_subpackage(a: str, b: str) -> bool:
    """Both in one package below a layer (mc_ros.offline.analysis.*): one unit that may share
    private helpers. Modules directly in a layer package (mc_ros.core.*) are separate."""
    return _parent(a) == _parent(b) and _parent(a).count(".") >= 2


def private_imports(imports: Iterable[Import]) -> list[Import]:
    """``from mc_ros.x import _name`` in another module: a helper that should be public (or
    live where it is used). A smell rather than a layer break. Allowed inside one sub-package
    of a layer (see :func:`_shares_a_subpackage`); dunders such as ``__version__`` are fine."""
    return [
        imp
        for imp in imports
        if imp.target.startswith("mc_ros")
        and imp.target != imp.importer
        and imp.target not in EXEMPT
        and not _shares_a_subpackage(imp.target, imp.importer)
        and any(n.startswith("_") and not n.startswith("__") for n in imp.names)
    ]


def import_cycles(
    imports: Iterable[Import], modules: frozenset[str] | None = None
) -> list[list[Import]]:
    """Cycles of imports between mc_ros modules (module-level and function-level imports alike;
    ``if TYPE_CHECKING:`` ones never run, and the front door imports its names on first use,
    so neither counts): one shortest cycle, as its imports in order, for each set of modules
    that reach each other (a strongly connected component of the import graph). ``modules``:
    the mc_ros modules (default: the package's)."""
    modules = package_modules() if modules is None else modules
    edges: dict[str, dict[str, Import]] = {}
    for imp in imports:
        a, b = imp.importer, imp.target
        if imp.type_only or a == b or a in EXEMPT or b in EXEMPT or b not in modules:
            continue
        edges.setdefault(a, {}).setdefault(b, imp)
    # Tarjan's strongly connected components, iteratively
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, iter(sorted(edges.get(root, {}))))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(edges.get(child, {})))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    m = stack.pop()
                    on_stack.discard(m)
                    component.append(m)
                    if m == node:
                        break
                if len(component) > 1:
                    components.append(sorted(component))
    cycles = []
    for component in sorted(components):
        inside = set(component)
        start = component[0]
        # breadth first from start back to start, inside the component
        previous: dict[str, str] = {}
        frontier = [start]
        found = None
        while frontier and found is None:
            nxt = []
            for m in frontier:
                for t in sorted(edges.get(m, {})):
                    if t not in inside:
                        continue
                    if t == start:
                        found = m
                        break
                    if t not in previous:
                        previous[t] = m
                        nxt.append(t)
                if found is not None:
                    break
            frontier = nxt
        assert found is not None
        path = [found]
        while path[-1] != start:
            path.append(previous[path[-1]])
        path.reverse()
        cycles.append([edges[a][b] for a, b in zip(path, path[1:] + [start])])
    return cycles


def _cycle_text(cycle: list[Import]) -> str:
    """``a -> b -> a`` and, below, where each of those imports is written."""
    chain = " -> ".join([imp.importer for imp in cycle] + [cycle[0].importer])
    return chain + "".join(f"\n      {imp}" for imp in cycle)


def test_the_walk_sees_the_package():
    """Guard against a walk that finds nothing (and so passes every rule)."""
    assert {"mc_ros.core.params", "mc_ros.ros.node", "mc_ros.bag.reader"} <= package_modules()
    targets = {imp.target for imp in all_imports()}
    assert {"numpy", "rclpy", "mc_ros.core.params"} <= targets


def test_resolution_of_relative_imports():
    here = PKG / "offline" / "analysis" / "x.py"
    tree = ast.parse("from ..session import a\nfrom . import core\nfrom ... import ros\n")
    bases = [_from_base("mc_ros.offline.analysis.x", here, n) for n in tree.body]
    assert bases == ["mc_ros.offline.session", "mc_ros.offline.analysis", "mc_ros"]


def test_the_rules_catch_a_bad_module():
    """Each rule flags its break in a made-up mc_ros/core/x.py, line by line."""
    source = (
        "import numpy\n"
        "def f():\n"
        "    import rclpy.serialization\n"  # 3: ROS in core, inside a function
        "    from ..bag import reader\n"  # 4: a later layer, relative
        "    from mc_ros.ros.node import main\n"  # 5: mc_ros.ros
        "    from mc_ros.core.params import _private\n"  # 6: private, another module
        "    importlib.import_module('matplotlib.pyplot')\n"  # 7: literal dynamic import
    )
    imports = _imports_of(PKG / "core" / "x.py", source)
    lines = lambda found: sorted(imp.line for imp in found)  # noqa: E731
    assert lines(third_party(imports, "core")) == [3, 7]
    assert lines(layer_order(imports)) == [4, 5]
    assert lines(imports_of_ros(imports)) == [5]
    assert lines(private_imports(imports)) == [6]
    ros = _imports_of(PKG / "ros" / "x.py", "from mc_ros.offline import session\n")
    assert lines(ros_imports_offline(ros)) == [1] and not layer_order(ros)
    assert str(imports[1]) == "mc_ros/core/x.py:3: mc_ros.core.x imports rclpy.serialization"
    door = "if TYPE_CHECKING:\n    from mc_ros.sim import make_simulator\nimport mc_ros.bag\n"
    front = _imports_of(PKG / "__init__.py", door)
    assert sorted((imp.line, imp.type_only) for imp in front) == [(2, True), (3, False)]
    assert lines(exempt_imports_layer(front)) == [3]


def test_the_cycle_rule_catches_a_cycle():
    """A made-up cycle through a function-level import is found and reported as a path; an
    ``if TYPE_CHECKING:`` import closes none."""
    a = _imports_of(PKG / "bag" / "x.py", "from mc_ros.bag import reader\n")
    b = _imports_of(
        PKG / "bag" / "reader.py",
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import mc_ros.bag.y\n"
        "def f():\n    from mc_ros.bag.y import g\n",
    )
    c = _imports_of(PKG / "bag" / "y.py", "import mc_ros.bag.x\n")
    modules = package_modules() | {"mc_ros.bag.x", "mc_ros.bag.y"}
    (cycle,) = import_cycles(a + b + c, modules)
    assert not import_cycles(a + b[:2] + c, modules)  # without the function's import: none
    assert [imp.importer for imp in cycle] == ["mc_ros.bag.reader", "mc_ros.bag.y", "mc_ros.bag.x"]
    assert _cycle_text(cycle).splitlines()[0] == (
        "mc_ros.bag.reader -> mc_ros.bag.y -> mc_ros.bag.x -> mc_ros.bag.reader"
    )
    assert "mc_ros/bag/reader.py:5: mc_ros.bag.reader imports mc_ros.bag.y" in _cycle_text(cycle)


def test_no_import_cycles():
    cycles = import_cycles(all_imports())
    if cycles:
        pytest.fail(
            "import cycles between mc_ros modules:\n"
            + "\n".join(f"  {_cycle_text(c)}" for c in cycles),
            pytrace=False,
        )


def test_every_module_is_in_a_layer_package():
    stray = sorted(m for m in package_modules() if m not in EXEMPT and layer_of(m) is None)
    assert not stray, f"modules outside the layer packages {LAYERS}: {stray}"


def test_layer_order():
    _report(layer_order(all_imports()), f"imports against the layer order {' < '.join(LAYERS)}")


def test_nothing_imports_mc_ros_ros():
    _report(imports_of_ros(all_imports()), "imports of mc_ros.ros from outside it")


def test_ros_does_not_import_offline():
    _report(ros_imports_offline(all_imports()), "mc_ros.ros importing mc_ros.offline")


def test_exempt_modules_import_no_layer():
    _report(exempt_imports_layer(all_imports()), "mc_ros/__init__.py importing a layer")


@pytest.mark.parametrize("layer", [layer for layer in LAYERS if FORBIDDEN_THIRD_PARTY[layer]])
def test_layer_third_party_imports(layer):
    forbidden = ", ".join(FORBIDDEN_THIRD_PARTY[layer])
    _report(third_party(all_imports(), layer), f"mc_ros.{layer} must not import {forbidden}")


def test_util_imports_only_the_standard_library():
    bad = [
        imp
        for imp in all_imports()
        if layer_of(imp.importer) == "util"
        and imp.target.split(".")[0] not in sys.stdlib_module_names | {"mc_ros"}
    ]
    _report(bad, "mc_ros.util imports beyond the standard library")


def test_no_private_names_imported_across_modules():
    _report(private_imports(all_imports()), "private names imported from another mc_ros module")


# --- runtime: what a fresh interpreter loads ---------------------------------------------

#: module -> top-level packages it must not load (transitively) when imported. The layer's
#: rule, plus start-up promises: mc_stability / mc_phase_diagram never load numba or mcap,
#: and mc_replay loads rclpy only once playing starts (argument and bag errors need no ROS),
#: the Foxglove SDK only with --foxglove.
RUNTIME_EXTRA: dict[str, tuple[str, ...]] = {
    "mc_ros": ("numpy", "scipy", "numba", "matplotlib", "dask", "mcap", *FOXGLOVE, *ROS)
    + tuple(f"mc_ros.{layer}" for layer in LAYERS),
    "mc_ros.core": (),
    "mc_ros.core.params": (),
    "mc_ros.core.model": (),
    "mc_ros.core.dynamics": (),
    "mc_ros.core.stats": (),
    "mc_ros.offline.mc_stability": ("numba", "mcap"),
    "mc_ros.offline.mc_phase_diagram": ("numba", "mcap"),
    "mc_ros.sim.kernel": (),
    "mc_ros.sim": (),
    "mc_ros.offline.mc_simulate": (),
    "mc_ros.bag": (),
    "mc_ros.offline.analysis": (),
    "mc_ros.offline.mc_analyze": (),
    "mc_ros.offline.session": (),
    "mc_ros.ros.replay": ("rclpy", "foxglove"),
    "mc_ros.bag.foxglove": (),
}


def _runtime_forbidden(module: str) -> tuple[str, ...]:
    if module in EXEMPT:  # the front door: its own list
        return RUNTIME_EXTRA[module]
    layer = layer_of(module)
    assert layer is not None, module
    return tuple(dict.fromkeys(FORBIDDEN_THIRD_PARTY[layer] + RUNTIME_EXTRA[module]))


@cache
def _runtime_loads() -> dict[str, subprocess.CompletedProcess]:
    """Import each module of :data:`RUNTIME_EXTRA` in its own fresh interpreter, all started at
    once (about half the wall time of one after the other on 2 cores): module -> the process,
    whose stdout lists the forbidden packages that were loaded."""
    procs = {}
    for module in RUNTIME_EXTRA:
        code = (
            f"import sys, {module}\n"
            f"bad = [m for m in {_runtime_forbidden(module)!r} if m in sys.modules]\n"
            "print(','.join(bad))"
        )
        procs[module] = subprocess.Popen(
            [sys.executable, "-c", code],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=REPO,
        )
    done = {}
    for module, proc in procs.items():
        out, err = proc.communicate(timeout=180)
        done[module] = subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
    return done


@pytest.mark.parametrize("module", sorted(RUNTIME_EXTRA))
def test_module_does_not_load_forbidden_packages(module):
    proc = _runtime_loads()[module]
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "", f"importing {module} loads {proc.stdout.strip()}"
