"""The finite-N prediction of a segment: an ensemble of the stochastic kernel at its parameters
(``predicted_stochastic``, ``agrees_stochastic``, ``agreement_stochastic``; docs/analysis.md).

Each run is the stochastic kernel (:class:`mc_ros.sim.StochasticSimulator`, started free as
sim_node starts) at the segment's parameters and sample period, as long as the segment (at
most :data:`MAX_RUN_S`), with a seed derived from the segment (:func:`ensemble_seeds`). Every
run is observed by the same code as the recording's segments: :func:`~mc_ros.offline.analysis.
inputs.recording_from_arrays` and :func:`~mc_ros.offline.analysis.observe.observe` (the
statistics, the slip detector, the classifier), with the segment's transient. The ensemble
reports, for n_m, n_c, traction and the slip frequency, the mean and the 5-95 % range of the
per-run values, and the classes the runs were given. The runs share a wall-clock budget
(:class:`Budget`): what has not finished when it runs out is left out, and the result says so.

For a recording of another simulator or of an experiment this is the model's answer; for
mc_ros's own stochastic recordings it is a consistency check.
"""

from __future__ import annotations

import math
import time
import zlib
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from mc_ros.core.labels import ObservedClass
from mc_ros.core.params import Params
from mc_ros.offline.analysis.inputs import recording_from_arrays
from mc_ros.offline.analysis.observe import observe, segment_bounds, transient_duration

__all__ = [
    "Budget",
    "ensemble_seeds",
    "predict_stochastic",
    "agreement_stochastic",
    "QUANTITIES",
    "MAX_RUN_S",
    "DEFAULT_RUNS",
    "MIN_RUNS",
    "DEFAULT_BUDGET_S",
]

#: the per-run values the ensemble reports: key -> what it is
QUANTITIES = {
    "n_m": "mean n_m",
    "n_c": "mean n_c",
    "traction": "mean traction [N]",
    "slip_frequency_hz": "slips per second",
}
MAX_RUN_S = 120.0  #: longest run [s]
NON_NEGATIVE = ("n_m", "n_c", "slip_frequency_hz")  #: intervals clipped at 0
DEFAULT_RUNS = 8  #: runs per segment
MIN_RUNS = 4  #: fewest runs asked for
DEFAULT_BUDGET_S = 10.0  #: wall-clock budget of all the ensembles of one analysis [s]
#: joint false-disagreement rate of agrees_stochastic for a recording of the kernel itself
#: (split over the quantities compared: Bonferroni)
FALSE_DISAGREEMENT = 0.05


class Budget:
    """A wall-clock budget [s] shared by the ensembles of one analysis."""

    def __init__(self, seconds: float):
        self.seconds = float(seconds)
        self.start = time.monotonic()
        self.exhausted = False
        self.kernel_load_s: float | None = None  #: loading (or compiling) the kernel [s]

    def warm_up(self) -> None:
        """Load the numba kernel once (compiling it after its source changed: ~10 s) before
        the segments share the budget, so that the first segment does not pay for it alone."""
        if self.kernel_load_s is not None or self.left <= 0:
            return
        from mc_ros.sim import StochasticSimulator

        t0 = time.monotonic()
        StochasticSimulator(Params(N_m=1, N_c=1), seed=1).advance_samples(1, budget_s=self.left)
        self.kernel_load_s = time.monotonic() - t0

    @property
    def left(self) -> float:
        """Seconds left (>= 0)."""
        return max(0.0, self.seconds - (time.monotonic() - self.start))

    @property
    def used(self) -> float:
        """Seconds used so far."""
        return time.monotonic() - self.start


def ensemble_seeds(
    parameters: dict[str, float],
    start: float,
    end: float,
    runs: int,
    recording_seed: int | None = None,
) -> list[int]:
    """``runs`` seeds fixed by the segment: its parameters, bounds [s] and the recording's
    seed (when recorded), never that seed itself. The same segment always gets the same
    ensemble; two recordings at the same parameters get independent ones (so the rate of
    false disagreements over sessions is the nominal one, not that of one draw)."""
    key = repr(
        (sorted(parameters.items()), round(float(start), 6), round(float(end), 6), recording_seed)
    )
    avoid = recording_seed
    base = zlib.crc32(key.encode())
    out: list[int] = []
    k = 0
    while len(out) < runs:
        s = (base + 7919 * k) % (2**31 - 1)
        k += 1
        if s != avoid and s not in out:
            out.append(s)
    return out


@dataclass
class _Run:
    seed: int
    cls: ObservedClass | None
    values: dict[str, float | None]


def _one_run(
    p: Params, seed: int, n: int, dt: float, rule, budget_s: float, keep: dict | None = None
) -> _Run | None:
    """One kernel run of ``n`` samples analysed as a recording; None if out of budget.
    ``keep``: filled with the run's analysed arrays (``t``, ``x_c``, ``traction``) and the
    Welch spectrum of its x_c and traction (``f``, ``x_c_psd``, ``traction_psd``)."""
    from mc_ros.sim import StochasticSimulator

    sim = StochasticSimulator(p, seed=seed, sample_period=dt)
    s = sim.advance_samples(n, budget_s=budget_s)
    if len(s) < n:
        return None
    rec = recording_from_arrays(
        s.t,
        {r: getattr(s, r) for r in ("n_m", "n_c", "x_c", "y", "traction")},
        params=p,
        model="stochastic",
    )
    bounds = segment_bounds(rec)  # one segment: the run has no parameter change
    b = bounds[0]
    tr = transient_duration(rule, b["end"] - b["start"], None)
    obs = observe(
        rec, b["start"], b["end"], b["parameters"], rule, transient_s=tr, last=len(bounds) == 1
    )
    if keep is not None:
        _keep_arrays(obs.data, dt, keep)
    return run_of(obs, seed)


def _keep_arrays(data: dict, dt: float, keep: dict) -> None:
    """The report's share of a run: its analysed t, x_c, traction and their Welch spectra."""
    from mc_ros.offline.analysis.signals import welch_psd

    t = data.get("t")
    if t is None or t.size < 16:
        return
    keep.update({k: data[k] for k in ("t", "x_c", "traction") if k in data})
    for role in ("x_c", "traction"):
        x = data.get(role)
        if x is None or x.size != t.size:
            continue
        xx = x - np.polyval(np.polyfit(t - t[0], x, 1), t - t[0])
        f, P, _ = welch_psd(xx, 1.0 / dt)
        keep["f"] = f
        keep[f"{role}_psd"] = P


def run_of(obs, seed: int) -> _Run:
    """One run's values (mean n_m, n_c, traction, slips per second) and class, from its
    :class:`~mc_ros.offline.analysis.observe.Observation` (or a segment observed alike)."""
    values = {
        q: (obs.stats[q].mean if q in obs.stats else None) for q in ("n_m", "n_c", "traction")
    }
    values["slip_frequency_hz"] = obs.slips.frequency_hz if obs.slips is not None else None
    return _Run(seed, obs.observed_class, values)


def predict_stochastic(
    seg,
    rule,
    budget: Budget,
    share_s: float,
    *,
    runs: int = DEFAULT_RUNS,
    sample_period: float,
    recording_seed: int | None = None,
    keep: list[dict] | None = None,
) -> dict:
    """The ``predicted_stochastic`` object of a segment (``seg``: a
    :class:`~mc_ros.offline.analysis.segments.Segment`) within ``share_s`` seconds of
    ``budget``. Raises :class:`~mc_ros.core.params.ParameterError` for parameters the kernel
    cannot run (non-integral N_m or N_c). ``keep``: a list that receives, per finished run,
    its arrays and spectra (for the report's figures; not in the JSON)."""
    p = Params.from_mapping(seg.parameters, ignore=())
    length = min(seg.end - seg.start, MAX_RUN_S)
    n = max(1, int(math.floor(length / sample_period + 1e-9)))
    seeds = ensemble_seeds(seg.parameters, seg.start, seg.end, runs, recording_seed)
    run_rule = replace(rule, transient=seg.transient_s)
    t0 = time.monotonic()
    done: list[_Run] = []
    for seed in seeds:
        left = min(budget.left, share_s - (time.monotonic() - t0))
        if left <= 0:
            break
        kept: dict | None = {} if keep is not None else None
        r = _one_run(p, seed, n, sample_period, run_rule, left, kept)
        if r is None:
            break
        done.append(r)
        if keep is not None and kept:
            keep.append(kept)
    wall = time.monotonic() - t0
    out: dict[str, Any] = {
        "runs": len(seeds),
        "runs_finished": len(done),
        "complete": len(done) == len(seeds),
        "seeds": seeds,
        "duration_s": n * sample_period,
        "sample_period": sample_period,
        "transient_s": seg.transient_s,
        "wall_time_s": wall,
        "budget_s": share_s,
    }
    out.update(summarise_runs(done))
    if not out["complete"]:
        budget.exhausted = True
        out["note"] = (
            f"budget ran out: {len(done)} of {len(seeds)} runs finished in "
            f"{wall:.2f} s (--ensemble-budget)"
        )
    return out


def summarise_runs(done: list[_Run]) -> dict[str, Any]:
    """The ensemble's members of ``predicted_stochastic`` from its finished runs: the spread
    of each of :data:`QUANTITIES`, ``classes`` (class -> runs) and ``majority_class``."""
    out: dict[str, Any] = {q: _spread([r.values[q] for r in done]) for q in QUANTITIES}
    classes: dict[str, int] = {}
    for r in done:
        key = str(r.cls) if r.cls is not None else "null"
        classes[key] = classes.get(key, 0) + 1
    out["classes"] = dict(sorted(classes.items(), key=lambda kv: -kv[1]))
    out["majority_class"] = next(iter(out["classes"]), None)
    return out


def _spread(values: list[float | None]) -> dict | None:
    """Mean, standard deviation and 5-95 % range of the per-run values (None without any)."""
    v = np.array([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if v.size == 0:
        return None
    lo, hi = np.percentile(v, [5.0, 95.0])
    return {
        "mean": float(v.mean()),
        "std": float(v.std(ddof=1)) if v.size > 1 else None,
        "range": [float(lo), float(hi)],
        "n": int(v.size),
    }


def _observed_values(seg) -> dict[str, float | None]:
    """The segment's own values of :data:`QUANTITIES`."""
    out: dict[str, float | None] = {
        q: (seg.stats[q].mean if q in seg.stats else None) for q in ("n_m", "n_c", "traction")
    }
    out["slip_frequency_hz"] = seg.slips.frequency_hz if seg.slips is not None else None
    return out


def prediction_interval(spread: dict, level: float) -> tuple[float, float] | None:
    """Two-sided ``level`` prediction interval of one more run (Student t, from the runs'
    mean and standard deviation); None with fewer than 2 runs."""
    from scipy.stats import t as student

    n, sd = spread["n"], spread["std"]
    if n < 2 or sd is None:
        return None
    half = float(student.ppf(0.5 + level / 2, n - 1)) * sd * math.sqrt(1 + 1 / n)
    return spread["mean"] - half, spread["mean"] + half


def agreement_stochastic(seg, pred: dict | None) -> tuple[bool | None, dict]:
    """(agrees_stochastic, agreement_stochastic): the observed class is one the runs were
    given, and each observed value (mean n_m, n_c, traction, slip frequency) lies in the
    runs' prediction interval for one more run, at a joint level of 95 % (Bonferroni over the
    quantities compared). None when not classified or fewer than 2 runs finished."""
    if pred is None:
        return None, {
            "class": None,
            "frequency": None,
            "expected": None,
            "note": "no stochastic ensemble",
        }
    expected = list(pred["classes"])
    if seg.observed_class is None or pred["runs_finished"] < 2:
        why = (
            "not classified"
            if seg.observed_class is None
            else f"{pred.get('note') or 'too few runs'}; 2 runs needed to compare"
        )
        return None, {"class": None, "frequency": None, "expected": expected, "note": why}
    obs = _observed_values(seg)
    compared = [q for q in QUANTITIES if obs[q] is not None and pred.get(q) and pred[q]["n"] >= 2]
    # Bonferroni over the quantities and the class check
    level = 1 - FALSE_DISAGREEMENT / (len(compared) + 1)
    checks: dict[str, dict] = {}
    # a slip frequency is a count over the analysed time: not resolved finer than one slip
    counted = pred["duration_s"] - pred["transient_s"]
    floor = {"slip_frequency_hz": 1.0 / counted if counted > 0 else 0.0}
    for q in compared:
        value = float(obs[q])  # type: ignore[arg-type]  # not None: see compared
        lo, hi = prediction_interval(pred[q], level) or (-math.inf, math.inf)
        half = max(0.5 * (hi - lo), floor.get(q, 0.0))
        lo, hi = pred[q]["mean"] - half, pred[q]["mean"] + half
        if q in NON_NEGATIVE:
            lo = max(lo, 0.0)
        ok = bool(lo - 1e-12 * abs(lo) <= value <= hi + 1e-12 * abs(hi))
        checks[q] = {"observed": value, "interval": [lo, hi], "ok": ok}
    class_p = class_p_value(str(seg.observed_class), pred["classes"])
    cls_ok = class_p > 1 - level
    freq = checks.get("slip_frequency_hz", {}).get("ok")
    agrees = cls_ok and all(c["ok"] for c in checks.values())
    note = _note(seg, pred, cls_ok, checks, level)
    return agrees, {
        "class": cls_ok,
        "frequency": freq,
        "expected": expected,
        "quantities": checks,
        "class_p_value": class_p,
        "class_runs": pred["classes"].get(str(seg.observed_class), 0),
        "level": level,
        "note": note,
    }


def class_p_value(observed: str, classes: dict[str, int]) -> float:
    """Conformal p-value of the observed class among the runs' ``classes`` (class -> runs):
    the recording and the n runs are exchangeable under the null, each scored by how many of
    the n + 1 share its class; p = the fraction of the n + 1 scoring as low as the
    recording. Exact for any class distribution; at least 1 / (n + 1)."""
    counts = dict(classes)
    counts[observed] = counts.get(observed, 0) + 1
    total = sum(counts.values())
    own = counts[observed]
    return sum(c for c in counts.values() if c <= own) / total


def _note(seg, pred: dict, cls_ok: bool, checks: dict, level: float) -> str:
    """One sentence: what was compared, and why it agrees or not."""
    k = pred["runs_finished"]
    cls = str(seg.observed_class)
    got = pred["classes"].get(cls, 0)
    head = (
        f"{cls} in {got} of {k} kernel runs at these parameters"
        if cls_ok
        else f"observed {cls}, but the {k} kernel runs gave "
        + ", ".join(f"{c} ({m})" for c, m in pred["classes"].items())
    )
    if cls_ok and not got:
        head += f" (an unseen class is not significant with {k} runs: p >= 1/{k + 1})"
    bad = [q for q, c in checks.items() if not c["ok"]]
    parts = []
    for q, c in checks.items():
        scale, unit = (1e12, " pN") if q == "traction" else (1.0, " Hz" if "freq" in q else "")
        lo, hi = c["interval"]
        parts.append(
            f"{q} {c['observed'] * scale:.3g}{unit} "
            f"{'in' if c['ok'] else 'OUTSIDE'} [{lo * scale:.3g}, {hi * scale:.3g}]"
        )
    tail = (
        f"; {', '.join(parts)} ({100 * level:.1f} % prediction intervals of one more run)"
        if parts
        else ""
    )
    if not pred["complete"]:
        tail += f"; {pred['note']}"
    verdict = "agrees" if cls_ok and not bad else "disagrees"
    return f"{verdict}: {head}{tail}"
