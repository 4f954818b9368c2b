"""What a recording shows between two times: the observation half of the analysis
(docs/analysis.md), shared by :func:`~mc_ros.offline.analysis.segments.analyze` (each segment
of a recording) and the stochastic ensemble (:mod:`~mc_ros.offline.analysis.ensemble`, each of
its kernel runs), so that both are observed by the same code.

:func:`segment_bounds` cuts a recording at its parameter changes and resets,
:func:`transient_duration` is what is discarded at a segment's start, and :func:`observe`
gives the analysed stretch's statistics (:mod:`~mc_ros.offline.analysis.signals`), slips
(:mod:`~mc_ros.offline.analysis.slips`) and class (:mod:`~mc_ros.offline.analysis.classify`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mc_ros.core.labels import ObservedClass
from mc_ros.offline.analysis.classify import Rule, classify_signals, segment_slips
from mc_ros.offline.analysis.inputs import ROLES, Recording
from mc_ros.offline.analysis.signals import SignalStats, signal_stats
from mc_ros.offline.analysis.slips import Slips

__all__ = ["Observation", "observe", "segment_bounds", "transient_duration", "slowest_rate"]


def segment_bounds(rec: Recording) -> list[dict]:
    """``[{"start", "end", "parameters", "changed", "reset"}]``: cut at every effective
    model-parameter change (same value again: no cut; several changes at one time: one cut)
    and at every ``~/reset`` (the simulation restarts from its initial state)."""
    end = rec.duration
    current = dict(rec.start_parameters)
    segs: list[dict[str, Any]] = [
        {"start": 0.0, "end": end, "parameters": dict(current), "changed": {}, "reset": False}
    ]
    first_t = min((float(s.t[0]) for s in rec.signals.values() if len(s)), default=0.0)
    events = [(ch.t, 1, ch) for ch in rec.changes] + [(float(t), 0, None) for t in rec.resets]
    for t, _, ch in sorted(events, key=lambda e: (e[0], e[1])):
        if ch is not None and current.get(ch.name) == ch.value:
            continue
        if ch is not None:
            current[ch.name] = ch.value
        last = segs[-1]
        if t <= max(last["start"], first_t) or t <= last["start"] + 1e-9:
            last["parameters"] = dict(current)
            if ch is None:
                last["reset"] = True
            else:
                last["changed"][ch.name] = ch.value
            continue
        if t > end:
            continue  # after the last sample: nothing to analyse
        last["end"] = t
        segs.append(
            {
                "start": t,
                "end": end,
                "parameters": dict(current),
                "changed": {} if ch is None else {ch.name: ch.value},
                "reset": ch is None,
            }
        )
    return segs


def slowest_rate(population: dict | None) -> float | None:
    """The population model's slowest relaxation rate [1/s]: -Re of its rightmost eigenvalue
    at a stable steady state (phase S or SS), else None."""
    if not population or str(population.get("phase")) not in ("S", "SS"):
        return None
    re = [float(e[0]) for e in population.get("eigenvalues") or []]
    top = max(re, default=0.0)
    return -top if top < 0 else None


def transient_duration(
    rule: Rule, length: float, pred: dict | None, population: dict | None = None
) -> float:
    """Seconds discarded at the start of a segment of ``length`` seconds: ``rule.transient``
    if fixed, else 3 / the slowest relaxation rate -- of the population model
    (``population``, its ``predicted_population``) at a stable steady state, else of the
    mean-field ``pred`` -- within [``transient_min_s``, ``transient_max_fraction`` x length]."""
    cap = rule.transient_max_fraction * length
    if rule.transient != "auto":
        return float(min(float(rule.transient), length))
    slow = slowest_rate(population) or (pred or {}).get("slowest_rate_per_s")
    if slow:
        t = rule.transient_factor / slow
    else:
        t = rule.transient_default_s
    return float(min(max(t, rule.transient_min_s), cap))


@dataclass
class Observation:
    """What :func:`observe` found in the analysed stretch of a segment."""

    analysed_from: float  #: start of the analysed stretch (after the transient) [s]
    samples: int  #: samples of x_c analysed
    stats: dict[str, SignalStats]  #: statistics of each analysed role
    #: analysed arrays (``t`` and the roles; ``force``: the force-balance inputs)
    data: dict[str, Any] = field(repr=False)
    slips: Slips | None  #: the slips of the traction (None: no traction)
    observed_class: ObservedClass | None
    evidence: dict


def observe(
    rec: Recording,
    start: float,
    end: float,
    parameters: dict[str, float],
    rule: Rule,
    *,
    transient_s: float,
    last: bool,
) -> Observation:
    """The stretch of ``rec`` from ``start + transient_s`` to ``end`` [s] (``end`` included if
    ``last``: the recording's last segment) at the model ``parameters``: its statistics, the
    force-balance inputs, its slips and its class under ``rule``."""
    t_from = start + transient_s
    stats, sel = _select(rec, t_from, end, last)
    force = _force_inputs(rec, sel, t_from, end, last)
    if force is not None:
        sel["force"] = force
    slips = _slips(rec, sel, t_from, end, last, parameters, rule)
    cls, ev = classify_signals(stats, sel, parameters, rule, slips=slips)
    return Observation(t_from, int(sel["t"].size), stats, sel, slips, cls, ev)


def _slips(
    rec: Recording,
    sel: dict[str, Any],
    t_from: float,
    end: float,
    last: bool,
    params: dict[str, float],
    rule: Rule,
) -> Slips | None:
    """The slips of the analysed stretch: of the traction on its own stamps, else of
    kappa_c n_c x_c (:func:`~mc_ros.offline.analysis.classify.segment_slips`)."""
    s = rec.signals.get("traction")
    if s is not None and len(s):
        m = _in_segment(s.t, t_from, end, last)
        if np.count_nonzero(m) >= 8:
            return segment_slips({"t": s.t[m], "traction": s.values[m]}, params, rule)
    return segment_slips({k: v for k, v in sel.items() if k != "traction"}, params, rule)


def _in_segment(t: np.ndarray, t_from: float, end: float, last: bool) -> np.ndarray:
    """Mask of the analysed samples: from ``t_from`` [s] to ``end`` (included if ``last``)."""
    return (t >= t_from) & ((t <= end) if last else (t < end))


def _select(
    rec: Recording, t_from: float, end: float, last: bool
) -> tuple[dict[str, SignalStats], dict[str, Any]]:
    """(statistics of each analysed role, analysed arrays: ``t`` of x_c and every role)."""
    stats: dict[str, SignalStats] = {}
    sel: dict[str, Any] = {}
    for role, s in rec.signals.items():
        mask = _in_segment(s.t, t_from, end, last)
        if role == "x_c":
            sel["t"] = s.t[mask]
        sel[role] = s.values[mask]
        if role in ROLES:
            stats[role] = signal_stats(s.t[mask], s.values[mask])
    return stats, sel


def _force_inputs(
    rec: Recording, sel: dict[str, Any], t_from: float, end: float, last: bool
) -> dict[str, np.ndarray] | None:
    """The force-balance inputs (traction, n_m, y) on x_c's samples (interpolated when their
    stamps differ), only where all three were recorded (a truncated topic ends early); None
    without them or with fewer than 2 such samples."""
    if not (all(r in rec.signals for r in ("traction", "n_m", "y")) and sel["t"].size):
        return None
    ok = np.ones(sel["t"].size, dtype=bool)
    force = {}
    for role in ("traction", "n_m", "y"):
        s = rec.signals[role]
        same = (
            sel[role].size == sel["t"].size
            and s.t.size
            and np.array_equal(s.t[_in_segment(s.t, t_from, end, last)], sel["t"])
        )
        if same:
            force[role] = sel[role]
        elif s.t.size:
            force[role] = np.interp(sel["t"], s.t, s.values)
            ok &= (sel["t"] >= s.t[0]) & (sel["t"] <= s.t[-1])
        else:
            ok[:] = False
    if np.count_nonzero(ok) >= 2:
        return {r: v[ok] for r, v in force.items()}
    return None
