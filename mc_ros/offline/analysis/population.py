"""The population theory's prediction of a segment (``predicted_population``,
``agrees_population``, ``agreement_population``; docs/analysis.md).

The theory is the registry's ``population`` (:func:`mc_ros.core.theory.get_theory`; the
large-N limit of the stochastic kernel: densities of motors and clutches over extension).
``predicted_population`` is exactly what ``mc_stability --theory population --json`` prints
(the theory's result, :meth:`~mc_ros.core.theory.TheoryResult.to_json`), cached per parameter
set; it is null, with the reason, where the theory fails at the parameters.

Agreement: the observed class must be one the phase allows (at a stable steady state the
finite-N system fluctuates about it and may load and fail, noise-driven), and at a stable
steady state the observed means of traction, n_m and n_c must lie within
:data:`S1_DEVIATION` (the theory's measured deviation from the kernel at s = 1) plus three
standard errors of the observed mean (from the stochastic ensemble's spread when it ran, else
from batch means of the segment) of the theory's values.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
from pathlib import Path

import numpy as np

from mc_ros.core.labels import ObservedClass, Phase
from mc_ros.core.params import Params
from mc_ros.core.theory import get_theory

__all__ = [
    "MODULE",
    "available",
    "predict_population",
    "expected_population_classes",
    "agreement_population",
    "S1_DEVIATION",
    "population_phase_grid",
    "population_phase_grid_cached",
    "cache_dir",
]

#: the registry name of the population theory, and the package its grids are keyed by
THEORY = "population"
MODULE = "mc_ros.core.population"
#: The population theory's finite-size bias at s = 1 (N_m = 100, the node's scale), relative,
#: per quantity: the largest |kernel mean / theory - 1| + 2 standard errors measured with
#: 24 kernel sessions of 30 s (bench/bench_power.py's true rows): Table 1 at N_c = 10,
#: v_u = v0: traction -14.2 +- 0.4 %, n_m -7.3 +- 0.1 %, n_c +0.0 +- 0.6 %; the node's
#: default: traction +0.1 +- 1.7 %, n_m -1.2 +- 0.2 %, n_c +1.2 +- 1.5 %.
S1_DEVIATION = {"traction": 0.15, "n_m": 0.076, "n_c": 0.042}


def available() -> tuple[bool, str]:
    """(available, why not): the population theory is part of the package, always
    (True, ""); the ``available`` member of mc_analyze's JSON."""
    return True, ""


@functools.lru_cache(maxsize=256)
def _cached(key: tuple) -> dict:
    p = Params.from_mapping(dict(key), ignore=())
    try:
        return {"ok": get_theory(THEORY).analyse(p).to_json()}
    except Exception as exc:  # noqa: BLE001 - reported, the other theories go on
        return {"error": f"{type(exc).__name__}: {exc}"}


def predict_population(p: Params) -> tuple[dict | None, str | None]:
    """(``predicted_population``, problem): the theory's document for ``p`` (cached), or None
    with the reason (the theory failed at these parameters)."""
    from mc_ros.offline.analysis.prediction import params_key

    res = _cached(params_key(p))
    if "error" in res:
        return None, f"the population theory failed here: {res['error']}"
    return dict(res["ok"]), None


#: load_and_fail is consistent with a stable steady state only with few bound clutches:
#: the theory's n_c at most this (measured with the kernel, docs/analysis.md "Class table":
#: load_and_fail in 120/120 30 s sessions at n_c0 = 2.1-3.7, in 0/120 at n_c0 = 9.0-10.9)
LOAD_AND_FAIL_MAX_N_C = 4.0
#: the population verdict's family-wise false-alarm rate, and the class check's share of it
FAMILY_ALPHA = 0.05
CLASS_ALPHA = 0.01


def expected_population_classes(
    phase: str | None, n_c0: float | None = None
) -> list[ObservedClass]:
    """Observed classes that agree with a population phase (docs/analysis.md, "Class
    table"): at a stable steady state the finite-N system is steady or fluctuates about it,
    and with few bound clutches (the theory's n_c ``n_c0`` <= :data:`LOAD_AND_FAIL_MAX_N_C`)
    it may load and fail (noise-driven); at a stable spiral the fluctuations may also ring
    (decaying_oscillation); at an unstable one it cycles; without a steady state it runs away.
    """
    O = ObservedClass
    few = n_c0 is None or n_c0 <= LOAD_AND_FAIL_MAX_N_C
    lf = [O.LOAD_AND_FAIL] if few else []
    if phase == Phase.S:
        return [O.STEADY, O.NOISY_STEADY, *lf]
    if phase == Phase.SS:
        return [O.STEADY, O.NOISY_STEADY, O.DECAYING_OSCILLATION, *lf]
    if phase in (Phase.US, Phase.U):
        return [O.SUSTAINED_OSCILLATION, *lf]
    if phase == Phase.NFP:
        return [O.RUNAWAY]
    return []


def batch_se(values: np.ndarray | None, batches: int = 10) -> float | None:
    """Standard error of the mean of a correlated series by batch means."""
    if values is None or values.size < 4 * batches:
        return None
    m = values[: values.size // batches * batches].reshape(batches, -1).mean(axis=1)
    return float(np.std(m, ddof=1) / math.sqrt(batches))


def _analysed_duration(seg) -> float:
    return max(0.0, float(seg.end - seg.analysed_from))


def attach_noise(seg, pred: dict | None) -> dict | None:
    """``pred`` with ``noise`` (the LNA at the segment's parameters and analysed duration,
    :func:`~mc_ros.offline.analysis.fluctuations.predict_noise`) and, when null,
    ``noise_note`` (why)."""
    if pred is None:
        return None
    from mc_ros.offline.analysis.fluctuations import predict_noise

    out = dict(pred)
    if str(pred.get("phase")) not in (Phase.S, Phase.SS):
        out["noise"] = None
        out["noise_note"] = (
            f"no linear-noise approximation at phase {pred.get('phase')}: it needs a "
            "stable steady state (none here, or a limit cycle)"
        )
        return out
    dur = _analysed_duration(seg)
    noise, why = predict_noise(Params.from_mapping(seg.parameters, ignore=()), dur or 1.0)
    out["noise"] = noise
    if noise is None:
        out["noise_note"] = why
    return out


def _standard_errors(seg, pred: dict) -> dict[str, tuple[float | None, str]]:
    """(SE of the segment's mean, its source) per quantity: the LNA's standard error of a
    mean over the analysed duration, else batch means of the segment's own samples."""
    noise = (pred.get("noise") or {}).get("readouts") or {}
    out: dict[str, tuple[float | None, str]] = {}
    for q in S1_DEVIATION:
        se = (noise.get(q) or {}).get("se_of_mean")
        if se:
            out[q] = (float(se), "lna")
        else:
            out[q] = (batch_se(seg.data.get(q) if seg.data else None), "batch_means")
    return out


def _p_normal(z: float) -> float:
    return float(math.erfc(abs(z) / math.sqrt(2)))


#: fewest finished ensemble runs whose mean measures the finite-size bias
MIN_BIAS_RUNS = 4


def _mean_tests(seg, pred: dict, ensemble: dict | None = None) -> dict[str, dict]:
    """The means of traction, n_m, n_c against the stable steady state plus the theory's
    finite-size bias, two-sided normal p. The bias is measured by the ensemble's kernel runs
    at the segment's parameters when at least :data:`MIN_BIAS_RUNS` finished (``bias_source:
    ensemble``: z = |observed - run mean| / (SE sqrt(1 + 1/n))), else allowed for
    (``allowance``: z = (|observed - predicted| - allowance) / SE, allowance =
    :func:`bias_allowance`); SE the standard error of the mean."""
    fp = pred.get("fixed_point") or {}
    se = _standard_errors(seg, pred)
    out: dict[str, dict] = {}
    for q, rel in bias_allowance(seg.parameters).items():
        st = seg.stats.get(q)
        want = fp.get(q)
        if st is None or st.mean is None or want is None:
            continue
        s_q, source = se[q]
        spread = (ensemble or {}).get(q) or {}
        n = int(spread.get("n") or 0)
        if n >= MIN_BIAS_RUNS and spread.get("mean") is not None:
            if s_q is None:
                s_q, source = spread.get("std"), "ensemble"
            bias = float(spread["mean"]) - want
            s_tot = s_q * math.sqrt(1 + 1 / n) if s_q else None
            allow = 0.0
            excess = abs(st.mean - want - bias)
            bias_source = "ensemble"
        else:
            bias, s_tot, bias_source = None, s_q, "allowance"
            allow = rel * abs(want)
            excess = max(0.0, abs(st.mean - want) - allow)
        z = excess / s_tot if s_tot else (math.inf if excess > 0 else 0.0)
        out[q] = {
            "observed": st.mean,
            "predicted": want,
            "bias": bias,
            "bias_source": bias_source,
            "allowance": allow,
            "standard_error": s_tot,
            "standard_error_source": source,
            "tolerance": allow + 3.0 * (s_tot or 0.0),
            "z": z,
            "p_value": _p_normal(z) if math.isfinite(z) else 0.0,
        }
    return out


def bias_allowance(parameters: dict[str, float]) -> dict[str, float]:
    """The population theory's finite-size bias allowed for, relative, per quantity:
    :data:`S1_DEVIATION` (measured at the node's scale, s = N_m / 100 = 1) divided by the
    square root of the segment's scale s = N_m / 100 (the kernel's traction deviates by
    -13.4, -9.2, -6.7 % at s = 1, 2, 4 at Table 1, N_c = 10: about 1 / sqrt(s);
    docs/analysis.md)."""
    s = max(float(parameters.get("N_m", 100.0)) / 100.0, 1.0)
    return {q: d / math.sqrt(s) for q, d in S1_DEVIATION.items()}


def _fluctuation_tests(seg, pred: dict) -> dict[str, dict]:
    """The observed standard deviations of traction, n_m, n_c against the LNA's, and the
    traction's Welch spectrum against the LNA's S(f) in bands (empty without the LNA)."""
    from mc_ros.offline.analysis.fluctuations import lna_psd, noise_result
    from mc_ros.offline.analysis.spectral_tests import spectrum_test, std_test

    if not pred.get("noise"):
        return {}
    dur = _analysed_duration(seg) or 1.0
    p = Params.from_mapping(seg.parameters, ignore=())
    res, _ = noise_result(p, dur)
    if res is None or not seg.data:
        return {}
    out: dict[str, dict] = {}
    t = seg.data.get("t")
    for q in S1_DEVIATION:
        x = seg.data.get(q)
        if x is None or t is None or x.size != t.size or x.size < 64:
            continue
        r = std_test(t, x, res, q, lambda f, q=q: lna_psd(p, dur, f, q))
        if r is not None:
            out[f"std_{q}"] = r
    x = seg.data.get("traction")
    if x is not None and t is not None and x.size == t.size and x.size >= 256:
        r = spectrum_test(t, x, lambda f: lna_psd(p, dur, f, "traction"))
        if r is not None:
            out["spectrum_traction"] = r
    return out


def holm(p_values: dict[str, float], alpha: float) -> dict[str, bool]:
    """Holm's step-down procedure: which hypotheses are rejected at family-wise ``alpha``."""
    order = sorted(p_values, key=lambda k: p_values[k])
    m = len(order)
    rejected: dict[str, bool] = {k: False for k in order}
    for i, k in enumerate(order):
        if p_values[k] <= alpha / (m - i):
            rejected[k] = True
        else:
            break
    return rejected


def agreement_population(
    seg, pred: dict | None, problem: str | None, ensemble: dict | None = None
) -> tuple[bool | None, dict]:
    """(agrees_population, agreement_population) of a segment (docs/analysis.md): the class
    check (:func:`expected_population_classes`, charged :data:`CLASS_ALPHA`) and, at a stable
    steady state, the tests of the means, standard deviations and spectrum, combined by Holm
    at :data:`FAMILY_ALPHA` - :data:`CLASS_ALPHA`. ``ensemble`` (``predicted_stochastic``):
    its runs' means measure the finite-size bias of the means."""
    if pred is None:
        return None, {
            "class": None,
            "frequency": None,
            "expected": None,
            "note": problem or "no population prediction",
        }
    n_c0 = (pred.get("fixed_point") or {}).get("n_c")
    expected = expected_population_classes(pred.get("phase"), n_c0)
    if seg.observed_class is None:
        return None, {
            "class": None,
            "frequency": None,
            "expected": expected,
            "note": "not classified",
        }
    cls_ok = seg.observed_class in expected
    stable = pred.get("phase") in (Phase.S, Phase.SS)
    means = _mean_tests(seg, pred, ensemble) if stable else {}
    tests = {f"mean_{q}": m for q, m in means.items()}
    tests.update(_fluctuation_tests(seg, pred) if stable else {})
    alpha = FAMILY_ALPHA - CLASS_ALPHA
    rejected = holm({k: float(v["p_value"]) for k, v in tests.items()}, alpha)
    for k, v in tests.items():
        v["ok"] = not rejected[k]
    for q, m in means.items():
        m["ok"] = tests[f"mean_{q}"]["ok"]
    agrees: bool | None = bool(cls_ok and all(v["ok"] for v in tests.values()))
    if not cls_ok and (seg.evidence or {}).get("inconclusive"):
        agrees = None  # too few cycles to tell the class: inconclusive, as the mean field's
    return agrees, {
        "class": cls_ok,
        "frequency": None,
        "expected": expected,
        "means": means,
        "tests": tests,
        "family_alpha": FAMILY_ALPHA,
        "class_alpha": CLASS_ALPHA,
        "note": _note(seg, pred, cls_ok, means, tests, expected),
    }


def _note(
    seg, pred: dict, cls_ok: bool, means: dict, tests: dict, expected: list[ObservedClass]
) -> str:
    """One sentence: what was compared, and why it agrees or not."""
    phase = pred.get("phase")
    names: dict[str, str] = {
        Phase.S: "stable steady state",
        Phase.SS: "stable steady state (spiral)",
        Phase.US: "unstable steady state (spiral)",
        Phase.U: "unstable steady state",
        Phase.NFP: "no steady state",
    }
    parts = [f"population theory: {names.get(str(phase), phase)}"]
    tr = means.get("traction")
    if tr:
        rel = tr["observed"] / tr["predicted"] - 1 if tr["predicted"] else math.nan
        se = tr["standard_error"]
        bias = (
            f"finite-size bias {tr['bias'] * 1e12:+.2g} pN from the ensemble's runs"
            if tr["bias_source"] == "ensemble"
            else f"bias allowance {tr['allowance'] * 1e12:.2g} pN"
        )
        parts.append(
            f"traction {tr['predicted'] * 1e12:.3g} pN, observed mean "
            f"{tr['observed'] * 1e12:.3g} pN ({100 * rel:+.0f} %; {bias}, SE "
            f"{se * 1e12 if se else math.nan:.2g} pN from {tr['standard_error_source']})"
        )
    bad = [k for k, v in tests.items() if not v["ok"]]
    if bad:
        parts.append(
            f"rejected at a family-wise {100 * FAMILY_ALPHA:g} % (Holm): "
            + ", ".join(f"{k} (p = {tests[k]['p_value']:.2g})" for k in bad)
        )
    elif tests:
        parts.append(f"{len(tests)} tests pass at a family-wise {100 * FAMILY_ALPHA:g} % (Holm)")
    if not pred.get("noise") and phase in (Phase.S, Phase.SS):
        parts.append(f"fluctuations not tested ({pred.get('noise_note') or 'no LNA'})")
    cls = seg.observed_class
    if not cls_ok:
        parts.append(f"observed {cls}, the phase allows {' or '.join(expected) or 'nothing'}")
    elif cls == ObservedClass.LOAD_AND_FAIL and phase in (Phase.S, Phase.SS):
        f = seg.slips.frequency_hz if seg.slips is not None else None
        nc = seg.parameters.get("N_c")
        parts.append(
            f"the load-and-fail cycles{f' at {f:.2g} Hz' if f else ''} are "
            f"noise-driven at N_c = {nc:g}: the theory has a stable steady state "
            "here, no limit cycle"
        )
    elif phase in (Phase.US, Phase.U):
        parts.append(
            "means not compared at an unstable steady state (a cycle's mean is not the fixed point)"
        )
    return "; ".join(parts)


def population_phase_grid(p: Params, N_c: np.ndarray, v_u: np.ndarray) -> np.ndarray:
    """The population theory's phase codes (0 S, 1 SS, 2 US, 3 U, 4 NFP; rows along ``N_c``)
    on a grid (:meth:`~mc_ros.core.theory.Theory.phase_grid`, two worker processes) -- the
    report's hook for drawing its boundaries."""
    grid = get_theory(THEORY).phase_grid(
        p, {"N_c": np.asarray(N_c, float), "v_u": np.asarray(v_u, float)}, processes=2
    )
    return grid.codes().astype(float)


def cache_dir() -> Path:
    """Where the population phase grids are kept between runs: ``$MC_ROS_CACHE``, else
    ``$XDG_CACHE_HOME/mc_ros`` (``~/.cache/mc_ros``)."""
    root = os.environ.get("MC_ROS_CACHE")
    if root:
        return Path(root)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "mc_ros"


_GRIDS: dict[str, np.ndarray] = {}


def population_phase_grid_cached(
    p: Params, N_c: np.ndarray, v_u: np.ndarray
) -> tuple[np.ndarray | None, str]:
    """(:func:`population_phase_grid`, why not): cached in memory and on disk
    (:func:`cache_dir`, keyed by the parameters, the grid and the theory's source)."""
    from mc_ros.core import population as package

    src = Path(package.__file__ or "")
    stamp = src.stat().st_mtime_ns if src.is_file() else 0
    key = hashlib.sha1(
        repr(
            (
                sorted(p.to_dict().items()),
                np.round(N_c, 9).tolist(),
                np.round(v_u, 15).tolist(),
                stamp,
            )
        ).encode()
    ).hexdigest()[:20]
    if key in _GRIDS:
        return _GRIDS[key], ""
    path = cache_dir() / f"population_grid_{key}.npy"
    try:
        codes = np.load(path)
    except (OSError, ValueError):
        try:
            codes = population_phase_grid(p, N_c, v_u)
        except Exception as exc:  # noqa: BLE001 - a figure without the overlay
            return None, f"the population theory's grid failed: {type(exc).__name__}: {exc}"
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            np.save(path, codes)
        except OSError:
            pass  # no disk cache: kept in memory only
    _GRIDS[key] = codes
    return codes, ""
