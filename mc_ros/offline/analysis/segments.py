"""Segmentation of a recorded session and its analysis, segment by segment (docs/analysis.md).

:func:`analyze` takes a :class:`~mc_ros.offline.analysis.inputs.Recording` (or a path) and
returns an :class:`Analysis`: one :class:`Segment` per stretch of constant model parameters
(:func:`~mc_ros.offline.analysis.observe.segment_bounds`), each with the observed statistics,
slips and class (:mod:`~mc_ros.offline.analysis.observe`) and three
predictions, each with whether it agrees: the paper's mean-field theory
(:mod:`~mc_ros.offline.analysis.prediction`), the population theory
(:mod:`~mc_ros.offline.analysis.population`) and an ensemble of the stochastic kernel
(:mod:`~mc_ros.offline.analysis.ensemble`). ``Analysis.to_json()`` is the ``mc_analyze
--json`` document.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mc_ros.core.labels import ObservedClass
from mc_ros.core.params import Params
from mc_ros.offline.analysis import ensemble as _ensemble
from mc_ros.offline.analysis import population as _population
from mc_ros.offline.analysis.classify import Rule, agreement
from mc_ros.offline.analysis.inputs import ROLES, Recording, load_recording
from mc_ros.offline.analysis.observe import observe, segment_bounds, transient_duration
from mc_ros.offline.analysis.prediction import limit_cycles_in_background, predict
from mc_ros.offline.analysis.signals import SignalStats
from mc_ros.offline.analysis.slips import Slips

__all__ = ["Segment", "Analysis", "analyze", "segment_bounds", "transient_duration"]


@dataclass
class Segment:
    """One stretch of constant model parameters: observed, predicted, compared."""

    index: int
    start: float
    end: float
    parameters: dict[str, float]
    changed: dict[str, float]
    transient_s: float
    analysed_from: float
    samples: int
    observed_class: ObservedClass | None
    stats: dict[str, SignalStats]
    evidence: dict
    predicted: dict | None
    agrees: bool | None
    agreement: dict
    #: analysed arrays (``t`` and the roles; ``force``: the force-balance inputs)
    data: dict[str, Any] = field(default_factory=dict, repr=False)
    reset: bool = False  #: the segment starts at a ~/reset of the simulation
    slips: Slips | None = None  #: the slips of the traction (None: no traction)
    #: the population theory (mc_stability --theory population --json), its agreement
    predicted_population: dict | None = None
    agrees_population: bool | None = None
    agreement_population: dict = field(default_factory=dict)
    #: the ensemble of the stochastic kernel at the segment's parameters, its agreement
    predicted_stochastic: dict | None = None
    #: the ensemble's runs for the report (arrays and spectra; with keep_data only)
    ensemble_runs: list[dict] = field(default_factory=list, repr=False)
    agrees_stochastic: bool | None = None
    agreement_stochastic: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        """The segment's object in the ``segments`` list of the JSON document."""
        signals = {r: self.stats[r].public() if r in self.stats else None for r in ROLES}
        pred = None
        if self.predicted is not None:
            pred = {
                k: self.predicted.get(k)
                for k in ("phase", "hopf_distance_v_u", "oscillation_frequency_hz", "limit_cycle")
            }
            pred.update({k: v for k, v in self.predicted.items() if k not in pred})
        return {
            "index": self.index,
            "start": self.start,
            "end": self.end,
            "parameters": dict(self.parameters),
            "changed": dict(self.changed),
            "reset": self.reset,
            "transient_s": self.transient_s,
            "analysed_from": self.analysed_from,
            "samples": self.samples,
            "observed": {
                "class": self.observed_class,
                "signals": signals,
                "evidence": self.evidence,
                "slips": self.slips.public() if self.slips is not None else None,
            },
            "predicted": pred,
            "agrees": self.agrees,
            "agreement": self.agreement,
            "predicted_population": self.predicted_population,
            "agrees_population": self.agrees_population,
            "agreement_population": self.agreement_population,
            "predicted_stochastic": self.predicted_stochastic,
            "agrees_stochastic": self.agrees_stochastic,
            "agreement_stochastic": self.agreement_stochastic,
        }


@dataclass
class Analysis:
    """The result of :func:`analyze`: the recording, its segments, the rule applied."""

    recording: Recording
    segments: list[Segment]
    rule: Rule
    warnings: list[str] = field(default_factory=list)
    #: the stochastic ensembles' cost: enabled, budget_s, wall_time_s, complete, runs
    ensemble: dict = field(default_factory=lambda: {"enabled": False})

    def to_json(self) -> dict:
        """The ``mc_analyze --json`` document (JSON-safe: non-finite numbers are null)."""
        rec = self.recording
        return _clean(
            {
                "segments": [s.to_json() for s in self.segments],
                "recording": {
                    "path": rec.path,
                    "model": rec.model,
                    "seed": rec.seed,
                    "duration_s": rec.duration,
                    "messages": rec.messages,
                    "time_origin_ns": rec.origin_ns,
                    "topics": rec.topics,
                    "missing_topics": rec.missing_roles,
                    "unknown_topics": rec.unknown_topics,
                    "truncated": rec.truncated,
                    "recovery": rec.recovery,
                    "bytes_lost": rec.bytes_lost,
                    "ignored_parameter_events": rec.ignored_changes,
                },
                "parameter_source": rec.parameter_source,
                "rule": self.rule.to_json(),
                "ensemble": dict(self.ensemble),
                "population_theory": {
                    "module": _population.MODULE,
                    "available": _population.available()[0],
                },
                "warnings": list(self.warnings),
            }
        )


def _clean(o):
    """JSON-safe: numpy scalars to Python, non-finite floats to None."""
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, (np.floating, float)):
        v = float(o)
        return v if math.isfinite(v) else None
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    return o


def analyze(
    source: Recording | str,
    *,
    rule: Rule | None = None,
    predict_: bool = True,
    limit_cycle: bool = True,
    keep_data: bool = False,
    ensemble: bool = True,
    ensemble_budget_s: float = _ensemble.DEFAULT_BUDGET_S,
    ensemble_runs: int = _ensemble.DEFAULT_RUNS,
    **load_options,
) -> Analysis:
    """Analyse a recording (a :class:`Recording` or a path, loaded with ``load_options``).

    ``predict_=False`` skips the predictions (observed statistics only); ``limit_cycle=False``
    skips the mean-field ODE (linear analysis only). ``ensemble=False`` skips the stochastic
    ensemble; otherwise ``ensemble_runs`` kernel runs per segment within
    ``ensemble_budget_s`` seconds of wall time for all segments together. ``keep_data``
    keeps each segment's analysed arrays in ``Segment.data`` (for figures).
    """
    rec = source if isinstance(source, Recording) else load_recording(source, **load_options)
    rule = rule or Rule()
    bounds = segment_bounds(rec)
    warnings = list(rec.warnings)
    for note in rec.ignored_changes:
        warnings.append(note)
    background = (
        limit_cycles_in_background(b["parameters"] for b in bounds)
        if predict_ and limit_cycle
        else contextlib.nullcontext()
    )
    with background:
        segments = _segments(rec, bounds, rule, predict_, warnings)
    budget = _ensemble.Budget(ensemble_budget_s) if predict_ and ensemble else None
    for i, seg in enumerate(segments):
        if predict_:
            p = Params.from_mapping(seg.parameters, ignore=())
            seg.predicted = predict(p, limit_cycle=limit_cycle)
            seg.agrees, seg.agreement = agreement(
                seg.observed_class, seg.stats, seg.predicted, rec.model, rule, seg.evidence
            )
            if budget is not None:
                _stochastic(
                    seg, rec, rule, budget, len(segments) - i, ensemble_runs, warnings, keep_data
                )
            else:
                seg.agreement_stochastic = {
                    "class": None,
                    "frequency": None,
                    "expected": None,
                    "note": "stochastic ensemble off (--no-ensemble)",
                }
            _population_theory(seg, p)
        else:
            seg.agreement_population = seg.agreement_stochastic = {
                "class": None,
                "frequency": None,
                "expected": None,
                "note": "no prediction (--no-predict)",
            }
        if not keep_data:
            seg.data = {}
            seg.ensemble_runs = []
    a = Analysis(recording=rec, segments=segments, rule=rule, warnings=warnings)
    if budget is not None:
        a.ensemble = {
            "enabled": True,
            "budget_s": budget.seconds,
            "wall_time_s": budget.used,
            "kernel_load_s": budget.kernel_load_s,
            "complete": not budget.exhausted,
            "runs_per_segment": ensemble_runs,
        }
        if budget.exhausted:
            warnings.append(
                f"stochastic ensemble: the budget of {budget.seconds:g} s ran out; "
                "the finished runs are reported (see each segment's "
                "predicted_stochastic.runs_finished; --ensemble-budget)"
            )
    return a


def _stochastic(
    seg: Segment,
    rec: Recording,
    rule: Rule,
    budget: _ensemble.Budget,
    left: int,
    runs: int,
    warnings: list[str],
    keep_data: bool = False,
) -> None:
    """The segment's stochastic ensemble and its agreement, within its share of ``budget``
    (what is left over the ``left`` segments still to do); ``keep_data``: keep its runs'
    arrays and spectra in ``seg.ensemble_runs`` (the report's figures)."""
    from mc_ros.core.params import ParameterError

    t = seg.data.get("t")
    # the runs are sampled as the recording was (its stamps; 0.004999999999 is 0.005 s)
    dt = (
        float(f"{float(np.median(np.diff(t))):.9g}")
        if t is not None and t.size > 1
        else rec.sample_period
    )
    if not dt or not dt > 0:
        seg.agreement_stochastic = {
            "class": None,
            "frequency": None,
            "expected": None,
            "note": "no sample period to run the kernel at",
        }
        return
    budget.warm_up()
    try:
        seg.predicted_stochastic = _ensemble.predict_stochastic(
            seg,
            rule,
            budget,
            budget.left / max(1, left),
            runs=runs,
            sample_period=dt,
            recording_seed=rec.seed,
            keep=seg.ensemble_runs if keep_data else None,
        )
    except ParameterError as exc:
        seg.agreement_stochastic = {
            "class": None,
            "frequency": None,
            "expected": None,
            "note": f"the stochastic kernel cannot run here: {exc}",
        }
        warnings.append(f"segment {seg.index}: no stochastic ensemble ({exc})")
        return
    seg.agrees_stochastic, seg.agreement_stochastic = _ensemble.agreement_stochastic(
        seg, seg.predicted_stochastic
    )


def _population_theory(seg: Segment, p: Params) -> None:
    """The segment's population-theory prediction and its agreement."""
    pred, problem = _population.predict_population(p)
    seg.predicted_population = _population.attach_noise(seg, pred)
    seg.agrees_population, seg.agreement_population = _population.agreement_population(
        seg, seg.predicted_population, problem, seg.predicted_stochastic
    )


def _transient_population(rec: Recording, p: Params, rule: Rule, predict_: bool) -> dict | None:
    """The population prediction the automatic transient is taken from: for a recording of
    the stochastic kernel or of an unknown source (the population model is the kernel's
    large-N limit); None for a recording of the mean-field ODE (its own slowest rate
    applies) or without predictions."""
    if not predict_ or rec.model == "meanfield" or rule.transient != "auto":
        return None
    return _population.predict_population(p)[0]


def _segments(
    rec: Recording, bounds: list[dict], rule: Rule, predict_: bool, warnings: list[str]
) -> list[Segment]:
    """The segments of ``bounds``: statistics, class and (linear) prediction of each."""
    segments: list[Segment] = []
    for i, b in enumerate(bounds):
        p = Params.from_mapping(b["parameters"], ignore=())
        pred = predict(p, limit_cycle=False) if predict_ else None
        length = b["end"] - b["start"]
        tr = transient_duration(rule, length, pred, _transient_population(rec, p, rule, predict_))
        last = i == len(bounds) - 1
        obs = observe(rec, b["start"], b["end"], b["parameters"], rule, transient_s=tr, last=last)
        cls, ev, n = obs.observed_class, obs.evidence, obs.samples
        agrees, agreed = agreement(cls, obs.stats, pred, rec.model, rule, ev)
        if cls is None and ev.get("inconclusive"):
            warnings.append(
                f"segment {i} ({b['start']:.3f}-{b['end']:.3f} s) not classified: "
                f"{ev.get('reason')}"
            )
        elif cls is None:
            warnings.append(
                f"segment {i} ({b['start']:.3f}-{b['end']:.3f} s): {n} samples "
                "after the transient, too few to classify"
            )
        seg = Segment(
            index=i,
            start=float(b["start"]),
            end=float(b["end"]),
            parameters=b["parameters"],
            changed=b["changed"],
            transient_s=tr,
            analysed_from=obs.analysed_from,
            samples=n,
            observed_class=cls,
            stats=obs.stats,
            evidence=ev,
            predicted=pred,
            agrees=agrees,
            agreement=agreed,
            data=obs.data,
            reset=bool(b.get("reset")),
            slips=obs.slips,
        )
        segments.append(seg)
    return segments
