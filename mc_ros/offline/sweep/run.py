"""What one task of a sweep computes: a run (simulate + analyse) or a point's predictions.

A run is set up exactly as ``mc_simulate`` sets one up (same simulator, seed, sample period,
model options, ~1 s chunks through :func:`mc_ros.offline.schedule.run_schedule`), so its
samples are those of ``mc_simulate --seed S`` with the same parameters. Its result comes from
the analysis of ``mc_analyze`` (:func:`mc_ros.offline.analysis.analyze`, one segment, no
prediction; the transient is the one mc_analyze would take): the means and CVs of n_m, n_c and
traction, the class, the spectral peak of x_c and, when the analysis measures slips, the
slip frequency. The theory predictions are computed once per grid point
(:class:`PointSpec`), not per run.

Tasks return small :class:`Result` summaries; the time series is dropped in the worker unless
``keep_series`` (then n_m, n_c, x_c and traction come back too).
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from mc_ros.core.labels import ObservedClass, Phase, TrajectoryKind
from mc_ros.core.params import Params
from mc_ros.core.theory import Theory, get_theory
from mc_ros.offline.analysis import (
    Rule,
    Segment,
    analyze,
    predict,
    recording_from_arrays,
    transient_duration,
)
from mc_ros.offline.schedule import run_schedule
from mc_ros.sim import MODELS, make_simulator

__all__ = [
    "RunSpec",
    "PointSpec",
    "Result",
    "compute",
    "simulate_arrays",
    "summarise",
    "SweepModel",
    "SWEEP_MODELS",
    "CLASS_CODES",
    "PHASE_CODES",
    "TRAJECTORY_CODES",
    "SERIES_ROLES",
    "code_of",
]

#: integer codes stored for the names (index in these tuples; -1: none / unclassified)
CLASS_CODES: tuple[str, ...] = tuple(str(c) for c in ObservedClass)
PHASE_CODES: tuple[str, ...] = tuple(str(p) for p in Phase)
TRAJECTORY_CODES: tuple[str, ...] = tuple(str(k) for k in TrajectoryKind)
#: the signals analysed (mc_analyze's roles) and the ones kept with ``--keep-series``
ANALYSED_ROLES = ("n_m", "n_c", "x_c", "y", "traction")
SERIES_ROLES = ("n_m", "n_c", "x_c", "traction")


def code_of(name: Any, names: tuple[str, ...]) -> int:
    """Index of ``name`` in ``names`` (-1 for None or an unknown name)."""
    return names.index(str(name)) if name is not None and str(name) in names else -1


@dataclass(frozen=True)
class SweepModel:
    """How a sweep computes a run of one ``--model``: with the simulator of that name
    (:data:`mc_ros.sim.MODELS`, samples analysed as mc_analyze does) or, when ``theory`` is
    set, as that theory's steady state (deterministic: one value per point, no series)."""

    name: str
    theory: str | None = None

    @property
    def simulated(self) -> bool:
        """Whether a run simulates (and has samples and a duration)."""
        return self.theory is None

    @property
    def integral_counts(self) -> bool:
        """Whether N_m and N_c must be whole numbers (the simulator counts molecules)."""
        return self.simulated and MODELS[self.name].integral_counts


#: the sweep's ``--model`` choices by name
SWEEP_MODELS: Mapping[str, SweepModel] = MappingProxyType(
    {
        m.name: m
        for m in (
            SweepModel("stochastic"),
            SweepModel("meanfield"),
            SweepModel("population", theory="population"),
        )
    }
)


@dataclass(frozen=True)
class Result:
    """What a task sends back to the client (which alone writes the store)."""

    kind: str  #: "run" or "point"
    index: tuple[int, ...]  #: position in the store (grid indices, + seed index for runs)
    values: dict[str, float]
    series: dict[str, np.ndarray] | None = None
    wall_s: float = 0.0  #: wall time of the task on its worker [s]
    cpu_s: float = 0.0  #: CPU time of the task's process meanwhile [s] (not stored)


#: significant digits kept of the population model's frequency: its eigenvalues are converged
#: to ~1e-3 (docs/population.md), while the last digits of a dense eigensolve depend on how
#: many BLAS threads ran it (the client in process vs a Dask worker, which runs BLAS on one
#: thread), and a sweep's values must not depend on where a point was computed
POPULATION_DIGITS = 10


def _significant(x: float, digits: int) -> float:
    """``x`` rounded to ``digits`` significant digits (NaN and 0 unchanged)."""
    if not math.isfinite(x) or x == 0:
        return x
    return round(x, digits - 1 - math.floor(math.log10(abs(x))))


def _num(v: Any) -> float:
    """A float, NaN for None / non-finite / not a number."""
    try:
        x = float(v)
    except (TypeError, ValueError):
        return math.nan
    return x if math.isfinite(x) else math.nan


def _cv(mean: Any, std: Any) -> float:
    m, s = _num(mean), _num(std)
    return s / abs(m) if m == m and s == s and m != 0 else math.nan


@dataclass(frozen=True)
class RunSpec:
    """One run: the full parameter set (SI), model, seed, timing and analysis settings."""

    index: tuple[int, ...]
    model: str  #: stochastic, meanfield or population
    parameters: dict[str, float]
    seed: int
    duration_s: float
    sample_period_s: float
    options: dict[str, Any] = field(default_factory=dict)
    transient: float | str = "auto"
    keep_series: bool = False

    @property
    def params(self) -> Params:
        return Params.from_mapping(self.parameters, ignore=())

    def compute(self) -> Result:
        t0, c0 = time.perf_counter(), time.process_time()
        theory = SWEEP_MODELS[self.model].theory
        if theory is not None:
            values, series = _theory_run(get_theory(theory), self.params), None
        else:
            arrays = simulate_arrays(self)
            values = summarise(arrays, self)
            series = {r: arrays[r] for r in SERIES_ROLES} if self.keep_series else None
        return Result(
            "run", self.index, values, series, time.perf_counter() - t0, time.process_time() - c0
        )


def simulate_arrays(spec: RunSpec) -> dict[str, np.ndarray]:
    """The run's samples ``{"t", "n_m", "n_c", "x_c", "y", "traction"}``, as mc_simulate
    computes them (same simulator construction, chunks of ~1 s, ``floor(duration / dt)``
    samples)."""
    sim = make_simulator(
        spec.model, spec.params, seed=spec.seed, sample_period=spec.sample_period_s, **spec.options
    )
    sp = spec.sample_period_s
    n_total = int(math.floor(spec.duration_s / sp + 1e-9))
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("t",) + ANALYSED_ROLES}

    def on_samples(s) -> None:
        for k in parts:
            parts[k].append(np.asarray(getattr(s, k), dtype=float))

    run_schedule(sim, [], n_total, chunk=max(1, int(round(1.0 / sp))), on_samples=on_samples)
    return {k: np.concatenate(v) if v else np.zeros(0) for k, v in parts.items()}


def analysis_rule(p: Params, duration_s: float, transient: float | str) -> Rule:
    """mc_analyze's rule for a one-segment recording of ``duration_s`` at ``p``: the default
    thresholds, and the transient mc_analyze would take (``auto``: from the linear
    prediction's slowest rate)."""
    if transient != "auto":
        return Rule(transient=float(transient))
    pred = predict(p, limit_cycle=False)  # the linear analysis only: milliseconds, cached
    return Rule(transient=transient_duration(Rule(), duration_s, pred))


def _slip_frequency(seg: Segment) -> float:
    """The analysis's slip frequency [Hz] (NaN without traction)."""
    return math.nan if seg.slips is None else _num(seg.slips.frequency_hz)


def summarise(arrays: dict[str, np.ndarray], spec: RunSpec) -> dict[str, float]:
    """The stored result of a run: mc_analyze's analysis of its samples, one segment."""
    p = spec.params
    t = arrays["t"]
    rec = recording_from_arrays(
        t, {r: arrays[r] for r in ANALYSED_ROLES}, params=p, model=spec.model
    )
    rule = analysis_rule(p, float(t[-1]) if t.size else 0.0, spec.transient)
    seg = analyze(rec, rule=rule, predict_=False).segments[0]
    st = seg.stats
    out: dict[str, float] = {}
    for role in ("n_m", "n_c", "traction"):
        s = st.get(role)
        out[f"{role}_mean"] = _num(s.mean if s else None)
        out[f"{role}_cv"] = _cv(s.mean, s.std) if s else math.nan
    x = st.get("x_c")
    out["x_c_mean"] = _num(x.mean if x else None)
    out["frequency_hz"] = _num(x.frequency_hz if x else None)
    out["prominence"] = _num(x.prominence if x else None)
    out["observed_class"] = code_of(seg.observed_class, CLASS_CODES)
    out["slip_frequency_hz"] = _slip_frequency(seg)
    out["transient_s"] = float(seg.transient_s)
    out["run_seed"] = spec.seed
    return out


def _theory_run(theory: Theory, p: Params) -> dict[str, float]:
    """A theory's steady state as a "run" (deterministic; no analysis)."""
    res = theory.analyse(p)
    fp = res.fixed_point or {}
    nan = math.nan
    return {
        "n_m_mean": _num(fp.get("n_m")),
        "n_m_cv": nan,
        "n_c_mean": _num(fp.get("n_c")),
        "n_c_cv": nan,
        "traction_mean": _num(fp.get("traction")),
        "traction_cv": nan,
        "x_c_mean": _num(fp.get("x_c")),
        "frequency_hz": _num(res.oscillation_frequency_hz),
        "prominence": nan,
        "observed_class": -1,
        "slip_frequency_hz": nan,
        "transient_s": nan,
        "run_seed": 0,
    }


@dataclass(frozen=True)
class PointSpec:
    """The theory predictions at one grid point (the paper's mean field; the population model
    unless ``population`` is False)."""

    index: tuple[int, ...]
    parameters: dict[str, float]
    limit_cycle: bool = True  #: integrate the mean-field ODE at US/U points (~1 s each)
    population: bool = True

    def compute(self) -> Result:
        t0 = time.perf_counter()
        p = Params.from_mapping(self.parameters, ignore=())
        with warnings.catch_warnings():  # LSODA's notes near a runaway: the class tells
            warnings.simplefilter("ignore")
            pred = predict(p, limit_cycle=self.limit_cycle)
        lc = pred.get("limit_cycle") or {}
        values = {
            "paper_phase": code_of(pred.get("phase"), PHASE_CODES),
            "paper_frequency_hz": _num(pred.get("oscillation_frequency_hz")),
            "paper_limit_cycle_hz": _num(lc.get("frequency_hz")),
            "paper_mean_field_class": code_of(pred.get("mean_field_class"), TRAJECTORY_CODES),
            "population_phase": -1,
            "population_frequency_hz": math.nan,
        }
        if self.population:
            res = get_theory("population").analyse(p)
            values["population_phase"] = code_of(res.phase, PHASE_CODES)
            values["population_frequency_hz"] = _significant(
                _num(res.oscillation_frequency_hz), POPULATION_DIGITS
            )
        return Result("point", self.index, values, None, time.perf_counter() - t0)


def compute(task: RunSpec | PointSpec) -> Result:
    """Run one task (the function the Dask workers execute)."""
    return task.compute()
