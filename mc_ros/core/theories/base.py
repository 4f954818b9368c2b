"""The contract every theory of the motor-clutch model fulfils (:class:`Theory`), its typed
answers (:class:`TheoryResult`, :class:`PhaseGrid`), what it can do (:class:`Capability`) and
its errors. The registry is :mod:`mc_ros.core.theory`.

Shaped after ``scipy.integrate.OdeSolver``: one abstract base, one module per theory, class
attributes that say what a theory offers. A theory lists its capabilities in
:attr:`Theory.capabilities`; a method it does not offer raises :class:`CapabilityError`, so a
caller asks ``Capability.BOUNDARIES in theory.capabilities`` instead of probing for
attributes. SI units at the interface (N, m, s).
"""

from __future__ import annotations

import enum
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import numpy as np

from mc_ros.core.labels import Phase
from mc_ros.core.params import Params
from mc_ros.util.errors import McRosError

__all__ = [
    "Capability",
    "Theory",
    "TheoryResult",
    "PhaseGrid",
    "TheoryError",
    "UnknownTheoryError",
    "CapabilityError",
    "json_safe",
    "fmt",
]


class TheoryError(McRosError, ValueError):
    """A theory cannot answer the request (the message names the theory and why)."""


class UnknownTheoryError(TheoryError):
    """A theory name that is not registered; the message lists the known names."""


class CapabilityError(TheoryError, NotImplementedError):
    """A theory was asked for something its :attr:`Theory.capabilities` does not list."""


class Capability(enum.Flag):
    """What a theory offers beyond :meth:`Theory.analyse` (which every theory has)."""

    NONE = 0
    #: :attr:`TheoryResult.steady_states` lists every steady state with its phase
    STEADY_STATES = enum.auto()
    #: :meth:`Theory.boundaries`: phase boundaries crossing the parameter point
    BOUNDARIES = enum.auto()
    #: :meth:`Theory.phase_grid`: the phase on a grid of two parameters
    PHASE_GRID = enum.auto()
    #: :meth:`Theory.integrate`: a classified trajectory of the theory's dynamics
    INTEGRATE = enum.auto()
    #: :meth:`Theory.noise`: stationary fluctuations (linear-noise approximation)
    NOISE = enum.auto()

    @property
    def label(self) -> str:
        """The capability in messages: ``steady states``, ``boundaries``, ..."""
        return (self.name or "none").lower().replace("_", " ")


def json_safe(obj: Any) -> Any:
    """``obj`` with NaN and infinities replaced by None, lists for tuples (JSON-safe)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj


def fmt(x: Any) -> str:
    """A value in a text table: ``-`` for None, 6 significant digits for floats."""
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.6g}"
    return str(x)


#: members of every result's JSON, in :attr:`TheoryResult.layout` by these names
_COMMON = (
    "theory",
    "phase",
    "fixed_point",
    "steady_states",
    "eigenvalues",
    "oscillation_frequency_hz",
    "error",
    "note",
)
#: members emitted only when set
_OPTIONAL = frozenset({"error", "note"})
#: the phase names in code order (0 S, 1 SS, 2 US, 3 U, 4 NFP)
PHASE_ORDER: tuple[str, ...] = tuple(str(ph) for ph in Phase)


@dataclass(frozen=True)
class TheoryResult:
    """One theory's answer for one parameter point; the same fields for every theory.

    ``fixed_point`` is the steady state the theory reports (the stable one if there is one):
    x_c [m], y [m], n_m, n_c and whatever else the theory computes (traction [N], ...).
    ``eigenvalues`` are [re, im] pairs in 1/s, rightmost first for the population model, in
    the paper's order for the mean field. ``error`` says why there is no steady state (the
    phase is then NFP), ``note`` what the numbers do not cover. ``details`` holds the
    theory's own members (the paper's quartic coefficients, ...) and ``layout`` the order of
    the members in :meth:`to_json`; ``boundaries`` and ``trajectory`` are the JSON members
    :meth:`Theory.boundaries` and :meth:`Theory.integrate` added (see :meth:`with_boundaries`).
    """

    theory: str
    phase: Phase
    fixed_point: dict[str, float] | None
    steady_states: list[dict[str, Any]]
    eigenvalues: list[list[float]]
    oscillation_frequency_hz: float | None
    error: str | None = None
    note: str | None = None
    details: Mapping[str, Any] = field(default_factory=dict)
    layout: tuple[str, ...] = _COMMON
    boundaries: Mapping[str, Any] | None = None
    trajectory: Mapping[str, Any] | None = None

    @property
    def ok(self) -> bool:
        """Whether the theory found a steady state to analyse (no :attr:`error`)."""
        return self.error is None

    def with_boundaries(self, members: Mapping[str, Any]) -> TheoryResult:
        """This result with the members of :meth:`Theory.boundaries` added to its JSON."""
        return replace(self, boundaries=dict(members))

    def with_trajectory(self, trajectory: Mapping[str, Any]) -> TheoryResult:
        """This result with :meth:`Theory.integrate`'s trajectory as ``trajectory``."""
        return replace(self, trajectory=dict(trajectory))

    def _common(self) -> dict[str, Any]:
        return {
            "theory": self.theory,
            "phase": self.phase,
            "fixed_point": self.fixed_point,
            "steady_states": self.steady_states,
            "eigenvalues": self.eigenvalues,
            "oscillation_frequency_hz": self.oscillation_frequency_hz,
            "error": self.error,
            "note": self.note,
        }

    def to_json(self) -> dict[str, Any]:
        """The JSON object (``mc_stability --json``): the members of :attr:`layout` (a member
        of :attr:`details` only when present, ``error``/``note`` only when set), then the
        boundaries' members and ``trajectory``. NaN and infinities are null."""
        common = self._common()
        out: dict[str, Any] = {}
        for key in self.layout:
            if key in common:
                if key in _OPTIONAL and common[key] is None:
                    continue
                out[key] = common[key]
            elif key in self.details:
                out[key] = self.details[key]
        if self.boundaries is not None:
            out.update(self.boundaries)
        if self.trajectory is not None:
            out["trajectory"] = dict(self.trajectory)
        return json_safe(out)


@dataclass(frozen=True)
class PhaseGrid:
    """The phase on a grid of two parameters (SI values), rows along the first axis.

    ``phase`` holds phase names (S, SS, US, U, NFP; NFP where there is no steady state),
    ``frequency_hz`` the leading oscillation frequency (NaN where none) and ``leading_real``
    the real part of the rightmost eigenvalue [1/s] when the theory computes it (its zero
    contour is the Hopf line), else None."""

    axes: tuple[str, str]
    values: tuple[np.ndarray, np.ndarray]
    phase: np.ndarray
    frequency_hz: np.ndarray
    leading_real: np.ndarray | None = None

    def codes(self, names: tuple[str, ...] = PHASE_ORDER) -> np.ndarray:
        """The phase as integer codes: the index in ``names`` (default S SS US U NFP; names
        not in ``names`` get ``len(names) - 1``)."""
        index = {n: i for i, n in enumerate(names)}
        last = len(names) - 1
        flat = [index.get(str(s), last) for s in self.phase.ravel()]
        return np.array(flat, dtype=int).reshape(self.phase.shape)


class Theory(ABC):
    """A theory of the motor-clutch model: the answer for one parameter point and, as its
    :attr:`capabilities` say, steady states, phase boundaries, phase grids and a trajectory.

    Subclasses set the class attributes and implement :meth:`analyse` and :meth:`table`, plus
    the methods of the capabilities they list; the others raise :class:`CapabilityError`.
    """

    #: the registry name (``--theory NAME``)
    name: ClassVar[str]
    #: one line for ``--help`` and listings
    description: ClassVar[str]
    #: what the theory offers beyond :meth:`analyse`
    capabilities: ClassVar[Capability] = Capability.NONE
    #: the parameters :meth:`phase_grid` can vary (None: any two of ``Params``)
    grid_parameters: ClassVar[frozenset[str] | None] = None
    #: a grid's points per axis that takes a few seconds to a minute (CLI defaults)
    default_grid_points: ClassVar[int] = 12

    def supports(self, capability: Capability) -> bool:
        """Whether :attr:`capabilities` lists ``capability``."""
        return capability in self.capabilities

    def _refuse(self, capability: Capability) -> CapabilityError:
        return CapabilityError(f"theory {self.name!r} has no {capability.label}")

    @abstractmethod
    def analyse(self, p: Params) -> TheoryResult:
        """The theory's answer at ``p``; never raises for parameters outside its reach (the
        reason is :attr:`TheoryResult.error`)."""

    def steady_states(self, p: Params) -> list[dict[str, Any]]:
        """Every steady state at ``p`` with its ``phase`` (SI: x_c [m], y [m], n_m, n_c)."""
        if not self.supports(Capability.STEADY_STATES):
            raise self._refuse(Capability.STEADY_STATES)
        return self.analyse(p).steady_states

    def boundaries(self, p: Params, v_u_max: float | None = None) -> dict[str, Any]:
        """The phase boundaries crossing ``p`` (searched up to ``v_u_max`` [m/s] along v_u):
        the JSON members :meth:`TheoryResult.with_boundaries` adds."""
        raise self._refuse(Capability.BOUNDARIES)

    def phase_grid(
        self,
        p: Params,
        axes: Mapping[str, np.ndarray],
        *,
        processes: int = 1,
        progress: Callable[[int], None] | None = None,
    ) -> PhaseGrid:
        """The phase on the grid of the two parameters of ``axes`` (name -> SI values, in
        order), the others those of ``p``; ``processes`` worker processes where the theory
        can use them, ``progress(done)`` after points finish."""
        raise self._refuse(Capability.PHASE_GRID)

    def integrate(self, p: Params, *, law: str = "linear", method: str = "LSODA") -> dict[str, Any]:
        """A classified trajectory of the theory's dynamics at ``p`` as JSON (``class``,
        ``frequency_hz``, ``amplitude_x_c`` [m], ...). ``law`` (force-velocity law) and
        ``method`` (scipy solver) apply where the theory has that choice."""
        raise self._refuse(Capability.INTEGRATE)

    def noise(self, p: Params, *, duration_s: float | None = None) -> Any:
        """Stationary fluctuations at ``p`` (N_m, N_c as counts): a result with ``valid``,
        ``reason``, ``readouts`` (n_m, n_c, x_c, y, traction, substrate_displacement: ``std``,
        ``cv``, ``correlation_time_s``, ``psd_peak_hz``, ``psd_peak_q``), ``psd(f_hz)`` and
        ``to_json()``; ``duration_s`` adds the standard error of a mean over that time."""
        raise self._refuse(Capability.NOISE)

    @abstractmethod
    def table(self, doc: Mapping[str, Any]) -> str:
        """:meth:`TheoryResult.to_json`'s object as text lines (``mc_stability``)."""

    def _check_axes(self, axes: Mapping[str, np.ndarray]) -> tuple[str, str]:
        names = tuple(axes)
        if len(names) != 2:
            raise TheoryError(f"theory {self.name!r}: a phase grid has two axes, got {names}")
        allowed = self.grid_parameters
        if allowed is not None and not set(names) <= allowed:
            raise TheoryError(
                f"theory {self.name!r}: a phase grid varies only {', '.join(sorted(allowed))}"
                f", not {', '.join(n for n in names if n not in allowed)}"
            )
        return names[0], names[1]
