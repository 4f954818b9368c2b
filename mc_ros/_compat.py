"""The import paths of mc_ros 0.1, kept as aliases through 0.2.x (see CHANGELOG.md).

mc_ros 0.2.0 moved every module into a layer package (docs/architecture.md). An old path such
as ``mc_ros.simulator`` or ``mc_ros.recording.reader`` still imports: :class:`AliasFinder`
(installed by ``mc_ros/__init__.py``) resolves it to the module's new home, so that both names
are the *same* module object (one set of classes, one state). ``python -m mc_ros.simulate``
runs the new module's code. Each use emits a :class:`DeprecationWarning` naming the new path.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
import warnings
from types import ModuleType

__all__ = ["ALIASES", "AliasFinder", "install"]

#: old module -> new module (submodules of an old package follow their package).
ALIASES: dict[str, str] = {
    "mc_ros.params": "mc_ros.core.params",
    "mc_ros.model": "mc_ros.core.model",
    "mc_ros.dynamics": "mc_ros.core.dynamics",
    "mc_ros.sim_stats": "mc_ros.core.stats",
    "mc_ros.kernel": "mc_ros.sim.kernel",
    "mc_ros.simulator": "mc_ros.sim",
    "mc_ros.pacing": "mc_ros.sim.pacing",
    "mc_ros.progress": "mc_ros.util.progress",
    "mc_ros.cli_types": "mc_ros.util.cli_types",
    "mc_ros.recording": "mc_ros.bag",
    "mc_ros.recording.samples": "mc_ros.bag.streams",
    "mc_ros.session": "mc_ros.offline.session",
    "mc_ros.simulate": "mc_ros.offline.mc_simulate",
    "mc_ros.stability": "mc_ros.offline.mc_stability",
    "mc_ros.phase_diagram": "mc_ros.offline.mc_phase_diagram",
    "mc_ros.analyze": "mc_ros.offline.mc_analyze",
    "mc_ros.analysis": "mc_ros.offline.analysis",
    "mc_ros.analysis.recording": "mc_ros.offline.analysis.inputs",
    "mc_ros.analysis.core": "mc_ros.offline.analysis",  # split into classify/prediction/segments
    "mc_ros.node": "mc_ros.ros.node",
    "mc_ros.replay": "mc_ros.ros.replay",
}


def new_name(old: str) -> str | None:
    """The new module path of an old one (``mc_ros.recording.reader`` -> ``mc_ros.bag.reader``)."""
    for prefix in sorted(ALIASES, key=len, reverse=True):
        if old == prefix or old.startswith(prefix + "."):
            return ALIASES[prefix] + old[len(prefix) :]
    return None


class _AliasLoader(importlib.abc.Loader):
    def __init__(self, target: str):
        self.target = target

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        warnings.warn(
            f"{spec.name} moved to {self.target} in mc_ros 0.2.0; the old path goes in 0.3.0",
            DeprecationWarning,
            stacklevel=2,
        )
        return importlib.import_module(self.target)

    def exec_module(self, module: ModuleType) -> None:
        """Nothing to run: the target module is already imported."""

    def get_code(self, fullname: str):
        """The target's code, so that ``python -m OLD`` runs the new module."""
        spec = importlib.util.find_spec(self.target)
        if spec is None or spec.loader is None:
            return None
        return spec.loader.get_code(self.target)  # type: ignore[attr-defined]


class AliasFinder(importlib.abc.MetaPathFinder):
    """Finds the old module paths listed in :data:`ALIASES`."""

    def find_spec(self, fullname, path=None, target=None):
        new = new_name(fullname)
        if new is None or fullname.startswith("mc_ros._compat"):
            return None
        return importlib.machinery.ModuleSpec(fullname, _AliasLoader(new))


def install() -> None:
    """Put :class:`AliasFinder` on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, AliasFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, AliasFinder())
