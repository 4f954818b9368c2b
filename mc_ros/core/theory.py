"""The theories of the motor-clutch model by name: one contract, one registry.

Every theory is a :class:`Theory` (:mod:`mc_ros.core.theories.base`): :meth:`Theory.analyse`
gives a :class:`TheoryResult` with the same fields for every theory and one
:meth:`TheoryResult.to_json`; steady states, boundaries, a phase grid and a trajectory are
offered as :attr:`Theory.capabilities` lists them (a :class:`Capability` flag), and a method a
theory does not offer raises :class:`CapabilityError`.

>>> from mc_ros.core.theory import get_theory, Capability
>>> theory = get_theory("population")
>>> Capability.BOUNDARIES in theory.capabilities
True

:data:`THEORIES` maps each name to its theory: ``meanfield`` (the paper's ODE) and
``population`` (the population model). A new theory is a module in
:mod:`mc_ros.core.theories` and one line in :data:`THEORIES`.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from mc_ros.core.theories.base import (
    Capability,
    CapabilityError,
    PhaseGrid,
    Theory,
    TheoryError,
    TheoryResult,
    UnknownTheoryError,
)
from mc_ros.core.theories.meanfield import MeanFieldTheory
from mc_ros.core.theories.population import PopulationTheory

__all__ = [
    "THEORIES",
    "DEFAULT_THEORY",
    "get_theory",
    "theory_names",
    "Theory",
    "TheoryResult",
    "PhaseGrid",
    "Capability",
    "TheoryError",
    "UnknownTheoryError",
    "CapabilityError",
]

#: every theory by its name (read-only)
THEORIES: Mapping[str, Theory] = MappingProxyType(
    {t.name: t for t in (MeanFieldTheory(), PopulationTheory())}
)
#: the theory the command lines use unless told otherwise
DEFAULT_THEORY = MeanFieldTheory.name


def theory_names() -> tuple[str, ...]:
    """The registered names, in registry order (``--theory`` choices)."""
    return tuple(THEORIES)


def get_theory(name: str) -> Theory:
    """The theory registered as ``name``; :class:`UnknownTheoryError` (an
    :class:`~mc_ros.util.errors.McRosError`) names the known ones otherwise."""
    try:
        return THEORIES[name]
    except KeyError:
        raise UnknownTheoryError(
            f"theory = {name!r}: expected one of {', '.join(THEORIES)}"
        ) from None
