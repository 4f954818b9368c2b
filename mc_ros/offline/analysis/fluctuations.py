"""The population model's fluctuations for a segment: the linear-noise approximation (LNA)
of :mod:`mc_ros.core.population.noise` at the segment's parameters and analysed duration
(``predicted_population.noise``, docs/analysis.md), and the sampling laws the population
verdict tests the observed statistics with.

:func:`predict_noise` wraps ``noise_analysis``: never raises (an unstable point, V = 0, a
limit cycle, a missing module: ``None`` and the reason), cached per parameter set and
duration. :func:`variance_se` is the standard error of a sample variance of a Gaussian
stationary series from its spectrum; :func:`band_dof` the degrees of freedom of a band
average of the Welch spectrum.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mc_ros.core.params import Params

__all__ = ["predict_noise", "noise_result", "lna_psd", "variance_se", "band_dof", "READOUTS"]

#: the read-outs the verdict compares (the LNA has also x_c, y, substrate_displacement)
READOUTS = ("traction", "n_m", "n_c")
_MISSING = "the linear-noise approximation (mc_ros.core.population.noise) is not installed"
#: the population grid's resolution of the LNA here: a third of the cost of the default 1.0;
#: at the node's default the std and the standard error of a 28 s mean of traction, n_m and
#: n_c agree with resolution 1.0 to 4 digits
RESOLUTION = 0.5


#: frequencies [Hz] at which the LNA's spectrum is evaluated for the tests (each costs a
#: sparse solve; the tests interpolate log S over log f between them)
PSD_GRID_HZ = np.concatenate([[0.0], np.geomspace(0.005, 100.0, 40)])


@dataclass
class _Stored:
    """An LNA result read back from the disk cache: its read-outs (``ReadoutNoise``)."""

    readouts: dict[str, Any]
    valid: bool = True
    reason: str | None = None


def _disk_path(key: tuple) -> Path | None:
    """The disk-cache file of a parameter set (keyed by the parameters, the resolution, the
    frequency grid and the LNA's source), or None without the module."""
    try:
        from mc_ros.core.population import noise as module
    except ImportError:
        return None
    from mc_ros.offline.analysis.population import cache_dir

    src = Path(module.__file__ or "")
    stamp = src.stat().st_mtime_ns if src.is_file() else 0
    digest = hashlib.sha1(
        repr((key, RESOLUTION, PSD_GRID_HZ.tolist(), stamp)).encode()
    ).hexdigest()[:20]
    return cache_dir() / f"lna_{digest}.json"


@functools.lru_cache(maxsize=128)
def _cached(key: tuple) -> tuple[Any, str | None, dict[str, np.ndarray] | None]:
    """(result, why not, its PSD on :data:`PSD_GRID_HZ`): in memory, on disk
    (:func:`~mc_ros.offline.analysis.population.cache_dir`), else computed."""
    try:
        from mc_ros.core.population.noise import ReadoutNoise, noise_analysis
    except ImportError:
        return None, _MISSING, None
    path = _disk_path(key)
    try:
        doc = json.loads(path.read_text()) if path is not None else None
    except (OSError, ValueError):
        doc = None
    if isinstance(doc, dict):
        try:
            if doc.get("reason"):
                return None, str(doc["reason"]), None
            ro = {q: ReadoutNoise(**v) for q, v in doc["readouts"].items()}
            stored = {q: np.asarray(v, dtype=float) for q, v in doc["psd"].items()}
            return _Stored(ro), None, stored
        except (KeyError, TypeError, ValueError):
            pass  # an old or damaged entry: computed again
    p = Params.from_mapping(dict(key), ignore=())
    try:
        res = noise_analysis(p, resolution=RESOLUTION)
    except Exception as exc:  # noqa: BLE001 - reported as the reason, never a traceback
        why = f"the linear-noise approximation failed here: {type(exc).__name__}: {exc}"
        return None, why, None
    if not getattr(res, "valid", False):
        why = str(getattr(res, "reason", None) or "not valid at these parameters")
        _store(path, {"reason": why})
        return None, why, None
    grid: dict[str, np.ndarray] | None
    try:
        grid = {k: np.asarray(v, dtype=float) for k, v in res.psd(PSD_GRID_HZ).items()}
    except Exception:  # noqa: BLE001 - the spectrum tests are then skipped
        grid = None
    if grid is not None:
        _store(
            path,
            {
                "readouts": {q: dataclasses.asdict(r) for q, r in res.readouts.items()},
                "psd": {q: v.tolist() for q, v in grid.items()},
            },
        )
    return res, None, grid


def _store(path: Path | None, doc: dict) -> None:
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(doc))
    except (OSError, TypeError, ValueError):
        pass  # no disk cache: kept in memory only


def noise_result(p: Params, duration_s: float) -> tuple[Any, str | None]:
    """(the LNA's result at ``p`` -- ``readouts`` of ``ReadoutNoise`` -- or None; why not).
    The LNA is stationary: one result per parameter set, whatever ``duration_s``."""
    from mc_ros.offline.analysis.prediction import params_key

    del duration_s
    res, why, _ = _cached(params_key(p))
    return res, why


def lna_psd(p: Params, duration_s: float, f_hz: np.ndarray, readout: str) -> np.ndarray | None:
    """The LNA's one-sided PSD of ``readout`` [unit^2/Hz] at ``f_hz`` (log-log interpolation
    of :data:`PSD_GRID_HZ`, cached), or None."""
    from mc_ros.offline.analysis.prediction import params_key

    del duration_s  # stationary: the spectrum does not depend on it
    grid = _cached(params_key(p))[2]
    if grid is None or readout not in grid:
        return None
    S = np.maximum(grid[readout], 1e-300)
    f = np.asarray(f_hz, dtype=float)
    g = PSD_GRID_HZ
    out = np.exp(np.interp(np.log(np.maximum(f, g[1])), np.log(g[1:]), np.log(S[1:])))
    low = f < g[1]
    out[low] = S[0] + (S[1] - S[0]) * f[low] / g[1]
    return out


def predict_noise(p: Params, duration_s: float) -> tuple[dict | None, str | None]:
    """(``predicted_population.noise``, why null): for each read-out its ``mean``, ``std``,
    ``cv``, ``correlation_time_s``, ``psd_peak_hz``, ``psd_peak_q`` and ``se_of_mean``
    (the predicted standard error of a ``duration_s``-second mean); ``duration_s``."""
    res, why = noise_result(p, duration_s)
    if res is None:
        return None, why
    try:
        readouts: dict[str, dict] = {}
        for name, r in res.readouts.items():
            readouts[name] = {
                "mean": _f(r.mean),
                "std": _f(r.std),
                "cv": _f(r.cv),
                "correlation_time_s": _f(r.correlation_time_s),
                "psd_peak_hz": _f(r.psd_peak_hz),
                "psd_peak_q": _f(r.psd_peak_q),
                "se_of_mean": _f(r.se_of_mean(duration_s)),
            }
    except Exception as exc:  # noqa: BLE001
        return None, f"the linear-noise approximation failed here: {type(exc).__name__}: {exc}"
    return {"duration_s": float(duration_s), "readouts": readouts}, None


def _f(v) -> float | None:
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def variance_se(f_hz: np.ndarray, psd: np.ndarray, duration_s: float) -> float:
    """Standard error of the sample variance of a Gaussian stationary series of
    ``duration_s`` seconds with one-sided spectrum ``psd`` [unit^2/Hz] on ``f_hz``:
    Var(s^2) = (2 / T) int C(tau)^2 dtau = (1 / T) int_0^inf S(f)^2 df (Parseval)."""
    return float(math.sqrt(np.trapezoid(psd**2, f_hz) / duration_s))


def band_dof(n_segments: int, bins: int) -> float:
    """Degrees of freedom of the average of ``bins`` adjacent Welch bins over
    ``n_segments`` Hann segments with 50 % overlap: 2 per bin and segment, the overlap's
    correlation (Welch 1967: rho^2 = 0.167 between neighbours for Hann) and the window's between
    neighbouring bins (0.5 for Hann without zero padding) discounted."""
    k = max(1, n_segments)
    seg = 2 * k / (1 + 2 * 0.167 * (k - 1) / k)
    return float(seg * bins / (1 + 2 * 0.5**2 * (bins - 1) / bins))
