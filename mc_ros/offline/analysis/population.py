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
#: The population theory's deviation from the stochastic kernel at s = 1 (N_m = 100, the
#: node's scale), relative, per quantity: the largest |deviation| + 2 standard errors of
#: the kernel-vs-theory comparison at s = 1 (Table 1 at N_c = 10, v_u = v0: traction
#: +16.4 +- 1.7 %, n_m -7.0 +- 0.4 %, n_c +2.8 +- 2.1 %; slow motors at N_c = 10,
#: v_u = 0.5 um/s: traction +12.4 +- 1.8 %, n_m +3.6 +- 1.7 %, n_c +1.7 +- 3.6 %; the
#: population model's validation, docs/population.md). Re-measured by
#: ``python bench/bench_load_and_fail.py --population`` once the theory is installed.
S1_DEVIATION = {"traction": 0.20, "n_m": 0.08, "n_c": 0.09}
#: standard errors of the observed mean allowed on top of S1_DEVIATION
SE_FACTOR = 3.0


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


def expected_population_classes(phase: str | None) -> list[ObservedClass]:
    """Observed classes that agree with a population phase: at a stable steady state the
    finite-N system is steady, fluctuates about it or loads and fails (noise-driven); at an
    unstable one it cycles; without a steady state it runs away."""
    O = ObservedClass
    if phase == Phase.S:
        return [O.STEADY, O.NOISY_STEADY, O.LOAD_AND_FAIL]
    if phase == Phase.SS:
        return [O.STEADY, O.NOISY_STEADY, O.DECAYING_OSCILLATION, O.LOAD_AND_FAIL]
    if phase in (Phase.US, Phase.U):
        return [O.SUSTAINED_OSCILLATION, O.LOAD_AND_FAIL]
    if phase == Phase.NFP:
        return [O.RUNAWAY]
    return []


def batch_se(values: np.ndarray | None, batches: int = 10) -> float | None:
    """Standard error of the mean of a correlated series by batch means."""
    if values is None or values.size < 4 * batches:
        return None
    m = values[: values.size // batches * batches].reshape(batches, -1).mean(axis=1)
    return float(np.std(m, ddof=1) / math.sqrt(batches))


def _standard_errors(seg, ensemble: dict | None) -> dict[str, float | None]:
    """SE of the segment's mean of each quantity: the per-run spread of the ensemble (runs as
    long as the segment), else batch means of the segment's own samples."""
    out: dict[str, float | None] = {}
    for q in S1_DEVIATION:
        spread = (ensemble or {}).get(q)
        if spread and spread.get("std") is not None and spread["n"] >= 2:
            out[q] = float(spread["std"])
        else:
            out[q] = batch_se(seg.data.get(q) if seg.data else None)
    return out


def agreement_population(
    seg, pred: dict | None, problem: str | None, ensemble: dict | None
) -> tuple[bool | None, dict]:
    """(agrees_population, agreement_population) of a segment (see the module docstring)."""
    if pred is None:
        return None, {
            "class": None,
            "frequency": None,
            "expected": None,
            "note": problem or "no population prediction",
        }
    expected = expected_population_classes(pred.get("phase"))
    if seg.observed_class is None:
        return None, {
            "class": None,
            "frequency": None,
            "expected": expected,
            "note": "not classified",
        }
    cls_ok = seg.observed_class in expected
    means = _means(seg, pred, ensemble) if pred.get("phase") in (Phase.S, Phase.SS) else {}
    agrees = bool(cls_ok and all(m["ok"] for m in means.values()))
    return agrees, {
        "class": cls_ok,
        "frequency": None,
        "expected": expected,
        "means": means,
        "note": _note(seg, pred, cls_ok, means),
    }


def _means(seg, pred: dict, ensemble: dict | None) -> dict[str, dict]:
    """Observed mean against the stable steady state, per quantity, with its tolerance."""
    fp = pred.get("fixed_point") or {}
    se = _standard_errors(seg, ensemble)
    out: dict[str, dict] = {}
    for q, rel in S1_DEVIATION.items():
        st = seg.stats.get(q)
        want = fp.get(q)
        if st is None or st.mean is None or want is None:
            continue
        tol = rel * abs(want) + SE_FACTOR * (se[q] or 0.0)
        out[q] = {
            "observed": st.mean,
            "predicted": want,
            "tolerance": tol,
            "standard_error": se[q],
            "ok": bool(abs(st.mean - want) <= tol),
        }
    return out


def _note(seg, pred: dict, cls_ok: bool, means: dict) -> str:
    """One sentence: what was compared, and why it agrees or not."""
    phase = pred.get("phase")
    names: dict[str, str] = {
        Phase.S: "stable steady state",
        Phase.SS: "stable steady state (spiral)",
        Phase.US: "unstable steady state (spiral)",
        Phase.U: "unstable steady state",
        Phase.NFP: "no steady state",
    }
    head = f"population theory: {names.get(str(phase), phase)}"
    parts = [head]
    tr = means.get("traction")
    if tr:
        rel = tr["observed"] / tr["predicted"] - 1 if tr["predicted"] else math.nan
        parts.append(
            f"traction {tr['predicted'] * 1e12:.3g} pN, observed mean "
            f"{tr['observed'] * 1e12:.3g} pN ({100 * rel:+.0f} %, tolerance "
            f"{tr['tolerance'] * 1e12:.2g} pN)"
        )
    bad = [q for q, m in means.items() if not m["ok"]]
    if bad:
        parts.append(
            f"{', '.join(bad)} outside the tolerance (the theory's s = 1 deviation "
            "plus 3 standard errors)"
        )
    cls = seg.observed_class
    if not cls_ok:
        parts.append(
            f"observed {cls}, the phase allows "
            f"{' or '.join(expected_population_classes(phase)) or 'nothing'}"
        )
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
