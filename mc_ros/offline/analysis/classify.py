"""The classification rule (docs/analysis.md): what a recorded segment is, and whether that
agrees with the mean-field prediction.

:class:`Rule` holds the thresholds, :func:`classify_signals` names a segment's class
(:class:`~mc_ros.core.labels.ObservedClass`) from its signal statistics,
:func:`expected_classes` lists the classes a prediction allows and :func:`agreement` compares
the two. numpy only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from mc_ros.core.labels import ObservedClass, Phase, TrajectoryKind
from mc_ros.offline.analysis.signals import SignalStats
from mc_ros.offline.analysis.slips import Slips, detect_slips, load_and_fail, slip_signal
from mc_ros.sim import MODELS

__all__ = ["CLASSES", "Rule", "classify_signals", "expected_classes", "agreement", "segment_slips"]

#: The classes the analysis assigns, in output order.
CLASSES: tuple[ObservedClass, ...] = (
    ObservedClass.STEADY,
    ObservedClass.NOISY_STEADY,
    ObservedClass.DECAYING_OSCILLATION,
    ObservedClass.SUSTAINED_OSCILLATION,
    ObservedClass.RUNAWAY,
    ObservedClass.LOAD_AND_FAIL,
)


@dataclass(frozen=True)
class Rule:
    """Thresholds of the classification and transient rules (docs/analysis.md)."""

    #: steady: std of x_c <= steady_rel_std * |mean of x_c|
    steady_rel_std: float = 1e-3
    #: an oscillation is present: spectral contrast >= this, prominence >= min_prominence,
    #: and at least min_cycles cycles
    min_contrast: float = 4.0
    min_prominence: float = 0.1
    min_cycles: int = 4
    #: decaying: median cycle amplitude of the last third / first third < this, the middle
    #: third in between, and log amplitude / cycle number correlation <= -0.8 (>= 6 cycles)
    decay_ratio: float = 0.75
    #: sustained: coherence (band-passed autocorrelation envelope at 5 periods) >= this
    min_coherence: float = 0.4
    #: ... and, for a noisy signal, >= this / sqrt(cycles): the coherence of pure noise
    #: measured over few cycles scatters up to ~4 / sqrt(cycles) (docs/analysis.md); below
    #: 13 cycles no noisy oscillation is called sustained (0: no such requirement)
    coherence_cycles: float = 3.5
    #: slips (load and fail, docs/analysis.md): a drop of the load |traction| with an
    #: increment below median - slip_z robust standard deviations, extended over the
    #: neighbouring increments below median - slip_z_extend of them; drops closer than
    #: slip_merge_s [s] are one slip; a slip releases >= slip_min_drop of the load's
    #: 5-95 % range
    slip_z: float = 6.0
    slip_z_extend: float = 3.0
    slip_merge_s: float = 0.02
    slip_min_drop: float = 0.2
    #: load_and_fail: >= min_slips slips, the load rising between them in >= slip_min_rising
    #: of the intervals, median fall <= slip_max_asymmetry x median interval, and straight
    #: ramps between the slips explaining >= sawtooth_min_r2 of the load's variance
    min_slips: int = 4
    slip_min_rising: float = 2.0 / 3.0
    slip_max_asymmetry: float = 0.1
    sawtooth_min_r2: float = 0.5
    #: runaway: the clutches carry < this fraction of the mean motor force (filament slides)
    runaway_force_ratio: float = 0.3
    #: runaway: |drift| * T > this many detrended standard deviations, |x_c| growing
    runaway_drift_sigmas: float = 10.0
    #: transient: "auto" = 3 / min |Re lambda| of the linear analysis, within
    #: [transient_min_s, transient_max_fraction * segment]; a number = fixed seconds
    transient: float | str = "auto"
    transient_factor: float = 3.0
    transient_min_s: float = 0.5
    transient_default_s: float = 2.0
    transient_max_fraction: float = 0.3
    #: agreement: observed and limit-cycle frequency within this relative tolerance
    frequency_tolerance: float = 0.1
    #: segments with fewer analysed samples than this are not classified
    min_samples: int = 32

    def to_json(self) -> dict:
        """The thresholds as the ``rule`` object of the JSON document."""
        return asdict(self)


def expected_classes(pred: dict) -> list[ObservedClass]:
    """Observed classes that agree with a prediction."""
    mf = pred.get("mean_field_class")
    O = ObservedClass
    if mf == TrajectoryKind.LIMIT_CYCLE:
        return [O.SUSTAINED_OSCILLATION]
    if mf == TrajectoryKind.RUNAWAY:
        return [O.RUNAWAY]
    if mf == TrajectoryKind.STEADY or (mf is None and pred.get("phase") == Phase.S):
        return [O.STEADY, O.NOISY_STEADY]
    if mf == TrajectoryKind.DECAYING_OSCILLATION or (mf is None and pred.get("phase") == Phase.SS):
        return [O.STEADY, O.NOISY_STEADY, O.DECAYING_OSCILLATION]
    return [O.SUSTAINED_OSCILLATION, O.RUNAWAY]


def segment_slips(sel: Mapping[str, Any], params: Mapping[str, float], rule: Rule) -> Slips | None:
    """The slips of an analysed stretch (``sel``: ``t`` and the roles), from the traction or,
    without it, from kappa_c n_c x_c; None without either."""
    src = slip_signal(sel, params)
    if src is None:
        return None
    name, t, traction = src
    return detect_slips(t, traction, rule, signal=name)


def classify_signals(
    stats: dict[str, SignalStats],
    sel: Mapping[str, Any],
    params: dict[str, float],
    rule: Rule,
    *,
    slips: Slips | None | bool = True,
) -> tuple[ObservedClass | None, dict]:
    """(class, evidence) of one segment from its signal statistics (rule in docs/analysis.md).

    ``sel``: the analysed arrays (``t`` and roles), used for the force balance and the slips.
    ``slips``: the segment's :class:`~mc_ros.offline.analysis.slips.Slips` if already
    detected (None: none to be had), True (default) to detect them here. The steps are tried
    in order (runaway, steady, load and fail, no spectral peak, decaying envelope); the first
    that decides gives the class, otherwise the coherence decides. ``evidence`` collects each
    step's numbers and the ``reason``.
    """
    x = stats.get("x_c")
    ev: dict[str, Any] = {}
    if x is None or x.n < rule.min_samples or x.std is None:
        ev["reason"] = "too few samples"
        return None, ev
    if slips is True:
        slips = segment_slips(sel, params, rule) if "t" in sel else None
    cls = (
        _runaway(x, sel, params, rule, ev)
        or _steady(x, rule, ev)
        or _load_and_fail(slips or None, rule, ev)
        or _without_peak(x, sel["x_c"], rule, ev)
        or _decaying(x, rule, ev)
    )
    if cls is not None:
        return cls, ev
    return _by_coherence(x, rule, ev), ev


def _runaway(
    x: SignalStats, sel: Mapping[str, Any], params: dict[str, float], rule: Rule, ev: dict[str, Any]
) -> ObservedClass | None:
    """Step 1, runaway: the clutches carry too little of the motor force, or x_c drifts away."""
    T = float(sel["t"][-1] - sel["t"][0]) if sel["t"].size > 1 else 0.0
    ratio = None
    force: Mapping[str, np.ndarray] | None = sel.get("force")
    if (
        force is None
        and all(k in sel for k in ("traction", "n_m", "y"))
        and sel["traction"].size == sel["n_m"].size == sel["y"].size > 1
    ):
        force = sel
    if force is not None:
        f_c = abs(float(np.mean(force["traction"])))
        f_m = abs(float(np.mean(force["n_m"] * force["y"]))) * float(params["kappa_m"])
        if f_m > 0:
            ratio = f_c / f_m
    ev["clutch_force_fraction"] = ratio
    if ratio is not None and ratio < rule.runaway_force_ratio:
        ev["reason"] = (
            f"the clutches carry {100 * ratio:.0f} % of the mean motor force "
            f"(< {100 * rule.runaway_force_ratio:.0f} %): the filament slides"
        )
        return ObservedClass.RUNAWAY
    xv = sel["x_c"]
    m = max(1, xv.size // 10)
    growing = abs(float(np.mean(xv[-m:]))) > 2 * abs(float(np.mean(xv[:m])))
    drift_sig = (
        abs(x.drift_per_s or 0.0) * T / x.detrended_std
        if x.detrended_std
        else (math.inf if x.drift_per_s else 0.0)
    )
    ev["drift_sigmas"] = drift_sig if math.isfinite(drift_sig) else None
    if growing and drift_sig > rule.runaway_drift_sigmas:
        ev["reason"] = (
            f"x_c drifts by {drift_sig:.0f} standard deviations of its fluctuation "
            "and keeps growing"
        )
        return ObservedClass.RUNAWAY
    return None


def _steady(x: SignalStats, rule: Rule, ev: dict[str, Any]) -> ObservedClass | None:
    """Step 2, steady: the standard deviation of x_c is a tiny fraction of its mean."""
    std, mean = x.std, x.mean
    assert std is not None and mean is not None  # classify_signals: x.std set, so is x.mean
    rel = std / abs(mean) if mean else (0.0 if std == 0 else math.inf)
    ev["relative_std"] = rel if math.isfinite(rel) else None
    if std <= rule.steady_rel_std * abs(mean) or std == 0.0:
        ev["reason"] = f"std of x_c is {rel:.1e} of its mean (<= {rule.steady_rel_std:g})"
        return ObservedClass.STEADY
    return None


def _load_and_fail(slips: Slips | None, rule: Rule, ev: dict[str, Any]) -> ObservedClass | None:
    """Step 3, load and fail: repeated slow loading of |traction| ended by fast drops (the
    slips; :mod:`~mc_ros.offline.analysis.slips`), whatever the spectrum says."""
    if slips is None:
        return None
    ev.update(slips.evidence())
    ok, why = load_and_fail(slips, rule)
    if ok:
        ev["reason"] = why
        return ObservedClass.LOAD_AND_FAIL
    return None


def _without_peak(
    x: SignalStats, xv: np.ndarray, rule: Rule, ev: dict[str, Any]
) -> ObservedClass | None:
    """Step 4, an oscillation at all? Without a spectral peak: steady if the last quarter has
    settled, noisy_steady otherwise."""
    n_cyc = int(x.cycle_amplitudes.size)
    ev.update(
        contrast=_f(x.contrast),
        prominence=_f(x.prominence),
        cycles=n_cyc,
        coherence=_f(x.coherence),
    )
    if (
        (x.contrast or 0) >= rule.min_contrast
        and (x.prominence or 0) >= rule.min_prominence
        and n_cyc >= rule.min_cycles
    ):
        return None
    tail = xv[-max(2, xv.size // 4) :]
    tail_rel = float(np.std(tail)) / abs(float(np.mean(tail))) if np.mean(tail) else math.inf
    ev["tail_relative_std"] = tail_rel if math.isfinite(tail_rel) else None
    if tail_rel <= rule.steady_rel_std:
        ev["reason"] = (
            "relaxes without oscillating: std of x_c over the last quarter is "
            f"{tail_rel:.1e} of its mean (<= {rule.steady_rel_std:g})"
        )
        return ObservedClass.STEADY
    ev["reason"] = (
        f"fluctuating without a spectral peak (contrast {_g(x.contrast)}, "
        f"prominence {_g(x.prominence)}, {n_cyc} cycles)"
    )
    return ObservedClass.NOISY_STEADY


def _decaying(x: SignalStats, rule: Rule, ev: dict[str, Any]) -> ObservedClass | None:
    """Step 5, decaying envelope: the cycle amplitude falls steadily (>= 6 cycles)."""
    n_cyc = int(x.cycle_amplitudes.size)
    if n_cyc < 6:
        return None
    k = n_cyc // 3
    a0 = float(np.median(x.cycle_amplitudes[:k]))
    a1 = float(np.median(x.cycle_amplitudes[-k:]))
    r = a1 / a0 if a0 > 0 else 1.0
    am = float(np.median(x.cycle_amplitudes[k:-k])) if n_cyc - 2 * k > 0 else 0.5 * (a0 + a1)
    la = np.log(np.maximum(x.cycle_amplitudes, 1e-300))
    corr = float(np.corrcoef(np.arange(n_cyc), la)[0, 1]) if np.std(la) > 0 else 0.0
    ev["amplitude_ratio"] = r
    ev["amplitude_trend"] = corr
    if r < rule.decay_ratio and a1 < am < a0 and corr <= -0.8:
        ev["reason"] = f"cycle amplitude falls to {r:.2f} of its start within the segment"
        return ObservedClass.DECAYING_OSCILLATION
    return None


def _by_coherence(x: SignalStats, rule: Rule, ev: dict[str, Any]) -> ObservedClass | None:
    """Step 6, coherent (sustained) or noise-driven and damped; None (not classified) when a
    clean peak has too few cycles to tell."""
    n_cyc = int(x.cycle_amplitudes.size)
    if x.coherence is None:  # fewer than ~11 periods: coherence over 5 periods not measurable
        if x.clean and n_cyc >= 6:
            ev["reason"] = (
                f"clean cycles at {x.frequency_hz:.3g} Hz whose amplitude does not "
                f"decay ({n_cyc} cycles; too few to measure the coherence)"
            )
            return ObservedClass.SUSTAINED_OSCILLATION
        ev["reason"] = (
            f"spectral peak at {x.frequency_hz:.3g} Hz, but {n_cyc} cycles are too "
            "few to tell a sustained oscillation from a damped one or from noise "
            "(the coherence needs ~11 periods; a longer segment decides)"
        )
        ev["inconclusive"] = True
        return None if x.clean else ObservedClass.NOISY_STEADY
    coh = x.coherence
    need = (
        rule.min_coherence
        if x.clean
        else max(rule.min_coherence, rule.coherence_cycles / math.sqrt(n_cyc))
    )
    ev["coherence_needed"] = need
    if coh >= need:
        ev["reason"] = (
            f"spectral peak at {x.frequency_hz:.3g} Hz, coherent over 5 periods "
            f"({coh:.2f} >= {need:.2g})"
        )
        return ObservedClass.SUSTAINED_OSCILLATION
    if coh >= rule.min_coherence:
        ev["reason"] = (
            f"spectral peak at {x.frequency_hz:.3g} Hz, coherence {coh:.2f}, but "
            f"{n_cyc} noisy cycles are too few to tell a sustained oscillation from "
            f"noise (coherence {need:.2g} needed; a longer segment decides)"
        )
        ev["inconclusive"] = True
        return ObservedClass.NOISY_STEADY
    ev["reason"] = (
        f"spectral peak at {x.frequency_hz:.3g} Hz but the oscillation loses "
        f"coherence within 5 periods ({_g(x.coherence)} < {rule.min_coherence:g}): "
        "noise-driven, damped"
    )
    return ObservedClass.DECAYING_OSCILLATION


def _f(v) -> float | None:
    """A finite float, or None."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def _g(v) -> str:
    """Two digits, or "n/a" for None."""
    return "n/a" if v is None else f"{v:.2g}"


def agreement(
    observed: str | None,
    stats: dict[str, SignalStats],
    pred: dict | None,
    model: str | None,
    rule: Rule,
    evidence: dict | None = None,
) -> tuple[bool | None, dict]:
    """(agrees, the ``agreement`` object) of an observed class and a prediction: the class is
    among :func:`expected_classes`, and a sustained oscillation's frequency is within
    ``rule.frequency_tolerance`` of the mean-field limit cycle's; None when either is
    missing or the evidence is inconclusive."""
    if observed is None or pred is None:
        return None, {"class": None, "frequency": None, "note": "not classified"}
    expected = pred["expected_classes"]
    cls_ok = observed in expected
    if not cls_ok and (evidence or {}).get("inconclusive"):
        return None, {
            "class": None,
            "frequency": None,
            "expected": expected,
            "note": (
                f"inconclusive: a spectral peak, but too few cycles to confirm "
                f"or rule out the predicted {' or '.join(expected)}"
            ),
        }
    freq_ok = None
    note = ""
    lc = pred.get("limit_cycle")
    x = stats.get("x_c")
    if cls_ok and observed == ObservedClass.SUSTAINED_OSCILLATION and lc and x and x.frequency_hz:
        rel = x.frequency_hz / lc["frequency_hz"] - 1
        freq_ok = abs(rel) <= rule.frequency_tolerance
        note = (
            f"frequency {x.frequency_hz:.4g} Hz vs mean-field limit cycle "
            f"{lc['frequency_hz']:.4g} Hz ({100 * rel:+.1f} %)"
        )
    if not cls_ok:
        note = (
            f"observed {observed}, the mean-field theory predicts "
            f"{' or '.join(expected)} (phase {pred['phase']})"
        )
        if pred.get("fixed_point_exists") is False:
            note += (
                "; it has no fixed point here (NFP) because it closes the equations on the "
                "mean extensions while each molecule binds unloaded and carries its own "
                "load (docs/kernel.md), so it does not apply here: compare with the "
                "population theory and the stochastic ensemble"
            )
        elif model is not None and model in MODELS and MODELS[model].integral_counts:
            note += (
                "; the stochastic model (finite N_m, N_c) does not follow the mean-field "
                "prediction here"
            )
    elif freq_ok is False:
        note += ": outside the tolerance"
    agrees = bool(cls_ok and freq_ok is not False)
    return agrees, {"class": cls_ok, "frequency": freq_ok, "expected": expected, "note": note}
