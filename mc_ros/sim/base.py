"""The streaming interface of the motor-clutch simulators, and what both implementations share.

Three classes implement :class:`Simulator` (:data:`mc_ros.sim.MODELS`); the ROS node and
``mc_simulate`` use nothing else. The third, ``PopulationSimulator`` (:mod:`mc_ros.sim.population`),
integrates the population model.

``StochasticSimulator(params, seed=0, sample_period=0.005, max_step=2e-4, clamped=False,
initial="free")`` (:mod:`mc_ros.sim.stochastic`)
    The paper's per-molecule stochastic model (numba kernel :mod:`mc_ros.sim.kernel`, algorithm
    in docs/kernel.md: event-driven and exact). ``max_step`` [s] is the horizon of the kernel's
    rate bound (a speed setting; every value simulates the same model). ``clamped=True`` pins
    the filament (no motion, no thermal noise; for exact-statistics checks).
    ``initial="bound"`` starts with every clutch attached at zero extension instead of
    everything free.

``MeanFieldSimulator(params, seed=0, sample_period=0.005, law="linear", rtol=1e-6, atol=1e-9,
initial="fixed_point")`` (:mod:`mc_ros.sim.meanfield`)
    The ODE of Appendix A (:mod:`mc_ros.core.equations`, dimensionless) integrated with LSODA.
    ``seed`` is accepted and ignored. ``n_m``, ``n_c`` are real.

Common interface (all quantities SI):

* ``.params`` -- the current :class:`~mc_ros.core.params.Params`; ``.model`` -- the name in
  :data:`mc_ros.sim.MODELS` ("stochastic", "meanfield", "population"); ``.sample_period`` [s];
  ``.seed`` (a non-negative integer, checked by the base for every model).
* ``.t`` -- simulated time [s] since construction or the last ``reset``.
* ``.advance(duration) -> Samples`` -- simulate ``duration`` seconds and return the samples with
  ``t`` in ``(t_prev, t_prev + duration]`` on the global grid ``t = k * sample_period``
  (``k`` >= 1, counted in integers, so no drift; a duration that lands within 1e-9 sample
  periods of a grid point lands on it). Repeated calls stream; nothing accumulates. For the
  stochastic model, splitting a run at grid points gives bit-identical samples.
* ``.advance_samples(n, budget_s=None) -> Samples`` -- exactly ``n`` more grid samples; with a
  wall-clock ``budget_s`` [s] it returns after about that long with the samples completed so
  far (possibly none, possibly fewer than ``n``), keeping the partial progress of the
  interrupted sample where the model allows it (stochastic: bit-identical continuation;
  mean-field: a sample that does not finish in the budget is redone next call).
  ``.budget_exceeded`` counts the calls that ran out of budget.
* ``.set_params(params) -> list[str]`` -- new parameters from now on; the returned strings
  describe what changed (e.g. clutches removed when ``N_c`` is lowered: free ones first, then
  attached ones). For the stochastic model ``N_m`` and ``N_c`` must be integral
  (:class:`~mc_ros.core.params.ParameterError` naming the parameter otherwise).
* ``.reset(seed=None)`` -- back to the initial state at t = 0 with the current parameters (and
  a new seed if given).
* ``.get_state() -> dict`` / ``.set_state(state)`` -- a complete snapshot (numpy arrays and
  plain values, picklable); restoring it reproduces the continuation bit-identically.
* ``.regime`` -- a :class:`~mc_ros.core.labels.Regime`, "ok" or "runaway" (the clutches carry
  less than 30 % of the mean motor force over the last ~1 s, i.e. the filament slides; back to
  "ok" above 50 %), updated by ``advance``; evaluated after the first second following a
  reset. Changes are reported in ``Samples.events``.

:class:`Samples` fields (numpy arrays, one entry per sample): ``t`` [s], ``k`` (int64 sample
index), ``n_m``, ``n_c`` (attached counts), ``x_c`` [m] mean extension of the attached clutches
(0 when none), ``y`` [m] mean extension of the attached motors (0 when none), ``traction`` [N]
= sum of kappa_c x_i over the attached clutches (negative when the filament pulls retrograde),
``substrate_displacement`` [m] = traction / k_s, ``filament_position`` [m] (filament
displacement since the start; in the mean-field model x_c minus its initial value), and
``events`` (list of str). Values are instantaneous states at the sample times.

Besides :class:`Simulator` and :class:`Samples`, this module holds the parts both
implementations share (:class:`GridSimulator`: the sample-grid :class:`Clock`, the
:class:`RegimeDetector`, the argument checks); they are public for :mod:`mc_ros.sim`'s own
modules, not re-exported. No ROS import here.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from mc_ros.core.labels import Regime
from mc_ros.core.params import ParameterError, Params

__all__ = [
    "Simulator",
    "GridSimulator",
    "Samples",
    "Clock",
    "RegimeDetector",
    "SAMPLE_FIELDS",
    "DEFAULT_SAMPLE_PERIOD",
    "check_params",
    "check_seed",
    "check_positive",
    "check_duration",
    "check_sample_count",
    "check_budget",
]

DEFAULT_SAMPLE_PERIOD = 0.005  # [s] (200 Hz)
#: Array fields of :class:`Samples`, in order.
SAMPLE_FIELDS = (
    "t",
    "k",
    "n_m",
    "n_c",
    "x_c",
    "y",
    "traction",
    "substrate_displacement",
    "filament_position",
)
_GRID_TOL = 1e-9  # snap to the grid within this fraction of a sample period
_REGIME_TAU = 1.0  # [s] averaging time of the regime detector
_REGIME_WARMUP = 1.0  # [s] after reset before the regime is judged
_RUNAWAY_ENTER = 0.3
_RUNAWAY_LEAVE = 0.5


@dataclass
class Samples:
    """Samples of one ``advance`` call (SI units; see the module docstring)."""

    t: np.ndarray
    k: np.ndarray
    n_m: np.ndarray
    n_c: np.ndarray
    x_c: np.ndarray
    y: np.ndarray
    traction: np.ndarray
    substrate_displacement: np.ndarray
    filament_position: np.ndarray
    events: list = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @classmethod
    def empty(cls) -> Samples:
        z = np.zeros(0)
        return cls(
            t=z,
            k=np.zeros(0, dtype=np.int64),
            n_m=z,
            n_c=z,
            x_c=z,
            y=z,
            traction=z,
            substrate_displacement=z,
            filament_position=z,
            events=[],
        )

    @classmethod
    def concatenate(cls, parts: list[Samples]) -> Samples:
        """One :class:`Samples` from consecutive ones (events joined in order)."""
        if not parts:
            return cls.empty()
        arrays = {f: np.concatenate([getattr(p, f) for p in parts]) for f in SAMPLE_FIELDS}
        return cls(**arrays, events=[e for p in parts for e in p.events])

    def as_dict(self) -> dict:
        """The array fields by name."""
        return {f: getattr(self, f) for f in SAMPLE_FIELDS}


# ---------------------------------------------------------------------------------------------
# The interface
# ---------------------------------------------------------------------------------------------


class Simulator(abc.ABC):
    """The streaming interface of both simulators (see the module docstring)."""

    @property
    @abc.abstractmethod
    def model(self) -> str:
        """The registry name: "stochastic", "meanfield" or "population"."""

    @property
    @abc.abstractmethod
    def params(self) -> Params:
        """The current parameters."""

    @property
    @abc.abstractmethod
    def sample_period(self) -> float:
        """Spacing of the sample grid [s]."""

    @property
    @abc.abstractmethod
    def t(self) -> float:
        """Simulated time [s] since construction or the last reset."""

    @property
    @abc.abstractmethod
    def regime(self) -> Regime:
        """The running judgement of the clutch load."""

    @property
    @abc.abstractmethod
    def seed(self) -> int:
        """The random seed (ignored by the mean-field model)."""

    @property
    @abc.abstractmethod
    def budget_exceeded(self) -> int:
        """Calls of :meth:`advance_samples` that ran out of their wall-clock budget."""

    @abc.abstractmethod
    def advance(self, duration: float) -> Samples:
        """Simulate ``duration`` [s]; samples with t in (t_prev, t_prev + duration]."""

    @abc.abstractmethod
    def advance_samples(self, n: int, budget_s: float | None = None) -> Samples:
        """Up to exactly ``n`` more grid samples (fewer if ``budget_s`` [s] runs out)."""

    @abc.abstractmethod
    def set_params(self, params: Params) -> list[str]:
        """Use ``params`` from now on; returns a description of the changes."""

    @abc.abstractmethod
    def reset(self, seed: int | None = None) -> None:
        """Initial state at t = 0 with the current parameters (new seed if given)."""

    @abc.abstractmethod
    def get_state(self) -> dict:
        """Complete snapshot (copies); :meth:`set_state` restores it exactly."""

    @abc.abstractmethod
    def set_state(self, state: dict) -> None:
        """Restore a snapshot from :meth:`get_state`."""


# ---------------------------------------------------------------------------------------------
# Argument checks
# ---------------------------------------------------------------------------------------------


def check_params(params) -> Params:
    """``params`` if it is a :class:`Params`, else :class:`ParameterError`."""
    if not isinstance(params, Params):
        raise ParameterError(f"params: expected a Params object, got {type(params).__name__}")
    return params


def check_positive(name: str, value, unit: str = "s") -> float:
    """``value`` as a float if it is a positive finite number, else :class:`ParameterError`."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(f"{name}: expected a number in {unit}, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ParameterError(f"{name} = {value!r} must be a positive finite number of {unit}")
    return v


def check_duration(duration) -> float:
    """``advance``'s duration [s]: a finite number >= 0."""
    if isinstance(duration, bool) or not isinstance(
        duration, (int, float, np.floating, np.integer)
    ):
        raise ParameterError(f"duration: expected a number of seconds, got {duration!r}")
    d = float(duration)
    if not (math.isfinite(d) and d >= 0):
        raise ParameterError(f"duration = {duration!r} must be finite and >= 0 s")
    return d


def check_sample_count(n) -> int:
    """``advance_samples`` takes a non-negative integer."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ParameterError(f"n = {n!r} must be a non-negative integer")
    return int(n)


def check_budget(budget_s) -> float | None:
    """``advance_samples``'s wall-clock budget [s]: None (no bound) or a positive number."""
    if budget_s is None:
        return None
    if (
        isinstance(budget_s, bool)
        or not isinstance(budget_s, (int, float, np.floating))
        or not (budget_s > 0 and math.isfinite(budget_s))
    ):
        raise ParameterError(
            f"budget_s = {budget_s!r} must be a positive number of seconds or None"
        )
    return float(budget_s)


# ---------------------------------------------------------------------------------------------
# The sample grid and the regime, shared by both simulators
# ---------------------------------------------------------------------------------------------


class Clock:
    """Simulated time as (k, frac): t = k * sample_period + frac, 0 <= frac < sample_period."""

    def __init__(self, sample_period: float):
        self.sp = check_positive("sample_period", sample_period)
        self.k = 0
        self.frac = 0.0
        #: exact time still to simulate in the current sample after a budget interruption
        #: (sp - frac rounds; the stochastic continuation must be bit-identical), else None
        self.left: float | None = None

    def rest(self) -> float:
        """Time [s] from now to the next grid point."""
        return self.left if self.left is not None else self.sp - self.frac

    def move(self, k: int, frac: float, left: float | None = None) -> None:
        self.k, self.frac, self.left = k, frac, left

    @property
    def t(self) -> float:
        return self.k * self.sp + self.frac

    def plan(self, duration: float) -> tuple[list[float], list[bool], int, float]:
        """Segments to simulate for ``duration``.

        Returns (segment lengths, recorded flags, new k, new frac)."""
        units = self.frac / self.sp + duration / self.sp
        n_whole = math.floor(units + _GRID_TOL)
        rem = units - n_whole
        if rem < _GRID_TOL:
            rem = 0.0
        segs: list[float] = []
        rec: list[bool] = []
        if n_whole >= 1:
            segs.append(self.rest())
            rec.append(True)
            segs.extend([self.sp] * (n_whole - 1))
            rec.extend([True] * (n_whole - 1))
            if rem > 0:
                segs.append(rem * self.sp)
                rec.append(False)
        elif rem * self.sp > self.frac:
            segs.append(rem * self.sp - self.frac)
            rec.append(False)
        new_frac = rem * self.sp if rem > 0 else 0.0
        return segs, rec, self.k + n_whole, new_frac


class RegimeDetector:
    """'runaway' when the clutches carry too little of the motor force over the last ~1 s."""

    def __init__(self) -> None:
        self.regime = Regime.OK
        self.f_m = 0.0  # mean force of the motors on the filament [N] (< 0: retrograde)
        self.f_c = 0.0  # mean force of the clutches on the filament [N]
        self.age = 0.0

    def update(self, f_m: float, f_c: float, duration: float, p: Params, t_now: float) -> list:
        """Fold in the mean forces [N] over the last ``duration`` [s]; the change events."""
        if duration <= 0:
            return []
        w = math.exp(-duration / _REGIME_TAU)
        self.f_m = w * self.f_m + (1 - w) * f_m
        self.f_c = w * self.f_c + (1 - w) * f_c
        self.age += duration
        if self.age < _REGIME_WARMUP:
            return []
        pull = -self.f_m
        share = self.f_c / pull if pull > 0.05 * p.f_s else 1.0
        new = self.regime
        if self.regime == Regime.OK and share < _RUNAWAY_ENTER:
            new = Regime.RUNAWAY
        elif self.regime == Regime.RUNAWAY and share > _RUNAWAY_LEAVE:
            new = Regime.OK
        if new == self.regime:
            return []
        old, self.regime = self.regime, new
        return [
            f"t={t_now:.6f} s: regime {old} -> {new}: the clutches carry {100 * share:.0f} % "
            f"of the mean motor force ({pull * 1e12:.3g} pN) over the last ~1 s"
        ]

    def state(self) -> dict:
        """Plain values (the regime as its string)."""
        return {"regime": str(self.regime), "f_m": self.f_m, "f_c": self.f_c, "age": self.age}

    def restore(self, s: dict) -> None:
        self.regime = Regime(s["regime"])
        self.f_m, self.f_c, self.age = s["f_m"], s["f_c"], s["age"]


def check_seed(seed: object) -> int:
    """A simulator's seed: a non-negative integer (:class:`ParameterError` otherwise)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"seed = {seed!r} must be a non-negative integer")
    return int(seed)


class GridSimulator(Simulator):
    """What every simulator shares, owned here: the parameters, the checked seed and sample
    period, the sample-grid :class:`Clock`, the :class:`RegimeDetector` and the budget counter.

    A subclass checks and stores its own options, then calls ``super().__init__``, which
    checks the shared arguments and calls :meth:`reset`; :meth:`reset` sets a new seed if
    given, calls the subclass's :meth:`_reset_model` (its model state at t = 0) and restarts
    the clock and the regime detector. :meth:`_grid_state` / :meth:`_restore_grid_state` are
    the shared part of the snapshots."""

    #: whether N_m and N_c must be whole numbers (the simulator counts molecules)
    integral_counts: ClassVar[bool] = False
    #: the run options of the command lines (``--max-step``, ``--law``) it takes, by keyword
    run_options: ClassVar[frozenset[str]] = frozenset()
    #: whether sim_node offers it as a live model (its ``model`` parameter's choices)
    live: ClassVar[bool] = True

    def __init__(
        self, params: Params, seed: int = 0, sample_period: float = DEFAULT_SAMPLE_PERIOD
    ) -> None:
        self._params = check_params(params)
        self._seed = check_seed(seed)
        self._sample_period = check_positive("sample_period", sample_period)
        self._budget_exceeded = 0
        self._clock = Clock(self._sample_period)
        self._regime = RegimeDetector()
        self.reset()

    @abc.abstractmethod
    def _reset_model(self) -> None:
        """The model's own state at t = 0 with the current parameters and seed."""

    def reset(self, seed: int | None = None) -> None:
        """Initial state at t = 0 with the current parameters (new seed if given)."""
        if seed is not None:
            self._seed = check_seed(seed)
        self._reset_model()
        self._clock = Clock(self._sample_period)
        self._regime = RegimeDetector()

    @property
    def params(self) -> Params:
        return self._params

    @property
    def seed(self) -> int:
        return self._seed

    @property
    def sample_period(self) -> float:
        return self._sample_period

    @property
    def t(self) -> float:
        return self._clock.t

    @property
    def regime(self) -> Regime:
        return self._regime.regime

    @property
    def budget_exceeded(self) -> int:
        return self._budget_exceeded

    def _grid_state(self) -> dict:
        """The shared part of :meth:`get_state`: model, parameters, seed, grid clock, regime."""
        return {
            "model": self.model,
            "params": self._params.to_dict(),
            "seed": self.seed,
            "sample_period": self._sample_period,
            "k": self._clock.k,
            "frac": self._clock.frac,
            "left": self._clock.left,
            "regime": self._regime.state(),
        }

    def _restore_grid_state(self, state: dict) -> None:
        """Restore what :meth:`_grid_state` saved (refusing another model's snapshot)."""
        if state.get("model") != self.model:
            raise ParameterError(f"state is for model {state.get('model')!r}, not {self.model!r}")
        self._params = Params.from_mapping(state["params"])
        self._seed = int(state["seed"])
        self._sample_period = float(state["sample_period"])
        self._clock = Clock(self._sample_period)
        self._clock.move(int(state["k"]), float(state["frac"]), state.get("left"))
        self._regime = RegimeDetector()
        self._regime.restore(state["regime"])
