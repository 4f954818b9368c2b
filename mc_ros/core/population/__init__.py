"""The population model: the large-N limit of the stochastic kernel (docs/population.md).

Scale N_m, N_c and Gamma by s together; as s -> infinity the kernel's per-molecule jump
process converges to deterministic population balances over extension (equations P1-P8 of
docs/population.md, numbered after docs/kernel.md's (1)-(6)):

* motors: a density rho(y, t) over extension y, drifting with the filament velocity V,
  stepping +-sigma at the kernel's rates, detaching at omega_d0 exp(kappa_m |y| / f_d),
  binding at y = 0 at rate omega_a (N_m - n_m);
* clutches: a density q(x, t), drifting with V, detaching at k_off exp(kappa_c |x| / F_b),
  binding at x = 0 at rate k_on (N_c - n_c) (k_off = 0: exactly two numbers, n_c and S_c);
* the filament: Gamma V = -kappa_m int y rho dy - kappa_c int x q dx (no noise).

The theory registry offers it as ``mc_ros.core.theory.get_theory("population")`` (a typed
result with the mean field's field names). Public interface of the package (SI units):

* :func:`analyse` ``(p) -> dict`` -- what ``mc_stability --theory population --json`` prints;
* :func:`steady_states`, :func:`stability`, :func:`integrate` (-> :class:`Trajectory`),
  :func:`hopf_points_vu`, :func:`hopf_points_Nc`, :func:`phase_diagram`,
  :func:`clutch_steady_exact` (the exact clutch density at constant V < 0),
  :func:`classify_phase`, :class:`SteadyState`, :class:`PopulationError`.

Modules: :mod:`.grid` (grids, rates, finite-volume stencils), :mod:`.operators` (V-adapted
operators), :mod:`.steady` (roots of the force balance), :mod:`.stability` (Jacobian,
eigenvalues, phase), :mod:`.analysis` (analyse, Hopf points, phase diagram), :mod:`.dynamics`
(time integration and trajectory classes). numpy/scipy only, no numba, no ROS. The model is for
a rigid substrate: ``compliant_substrate = true`` is reported in ``analyse``'s ``note``.
"""

from __future__ import annotations

import sys
import types
from typing import TYPE_CHECKING

from mc_ros.util.lazy import lazy_exports

#: name -> the module that defines it, imported on first use (PEP 562): scipy's sparse,
#: optimize and integrate load only when the model is used, not with ``import``.
_EXPORTS: dict[str, str] = {
    "THEORY": "analysis",
    "analyse": "analysis",
    "hopf_points_Nc": "analysis",
    "hopf_points_vu": "analysis",
    "phase_diagram": "analysis",
    "Trajectory": "dynamics",
    "integrate": "dynamics",
    "PopulationError": "grid",
    "classify_phase": "stability",
    "stability": "stability",
    "SteadyState": "steady",
    "clutch_steady_exact": "steady",
    "steady_states": "steady",
}

if TYPE_CHECKING:
    from mc_ros.core.population.analysis import (
        THEORY,
        analyse,
        hopf_points_Nc,
        hopf_points_vu,
        phase_diagram,
    )
    from mc_ros.core.population.dynamics import Trajectory, integrate
    from mc_ros.core.population.grid import PopulationError
    from mc_ros.core.population.stability import classify_phase, stability
    from mc_ros.core.population.steady import SteadyState, clutch_steady_exact, steady_states

__all__ = [
    "analyse",
    "steady_states",
    "stability",
    "integrate",
    "hopf_points_vu",
    "hopf_points_Nc",
    "phase_diagram",
    "clutch_steady_exact",
    "classify_phase",
    "SteadyState",
    "Trajectory",
    "PopulationError",
    "THEORY",
]


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, __all__)


class _Package(types.ModuleType):
    """This package's module: ``stability`` stays the function when the submodule of that name
    loads (the import system sets the submodule as the parent's attribute)."""

    def __setattr__(self, name: str, value: object) -> None:
        if name == "stability" and isinstance(value, types.ModuleType):
            value = value.stability
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
