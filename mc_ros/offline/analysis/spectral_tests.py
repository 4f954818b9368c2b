"""The population verdict's tests of the fluctuations (docs/analysis.md, "The population
verdict"): an observed standard deviation against the linear-noise approximation's, and the
observed Welch spectrum against the LNA's S(f) in bands. Each gives a two-sided p-value under
the null "the recording is the model at these parameters", allowing for the LNA's own error
at the node's scale (:data:`LNA_ERROR`, relative).

* standard deviation: for a Gaussian stationary series of T seconds, the sample variance has
  Var(s^2) = (1 / T) int_0^inf S(f)^2 df, so log(s / sigma) has standard error
  SE(s^2) / (2 sigma^2); z = (|log(s / sigma)| - log(1 + e)) / SE, normal p;
* spectrum: Welch (Hann, 50 % overlap, no padding, K segments) averaged over the bins of
  each of :data:`BANDS` logarithmic bands; under the null nu R ~ chi^2(nu) with R the band
  average over that of S(f) and nu its degrees of freedom
  (:func:`~mc_ros.offline.analysis.fluctuations.band_dof`); R is moved towards 1 by the
  allowance, each band's two-sided chi^2 p-value, Bonferroni over the bands.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mc_ros.offline.analysis.fluctuations import band_dof, variance_se

__all__ = ["std_test", "spectrum_test", "LNA_ERROR", "BANDS", "welch_bands"]

#: the LNA's relative error at the node's scale (s = 1) allowed for, per test
LNA_ERROR = {"std": 0.15, "spectrum": 0.3}
BANDS = 6  #: logarithmic bands of the spectrum test
F_MAX_HZ = 10.0  #: highest frequency of the spectrum test [Hz]


def _uniform(t: np.ndarray, x: np.ndarray) -> tuple[float, np.ndarray]:
    dt = float(np.median(np.diff(t)))
    tt = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    xx = np.interp(tt, t, x) if tt.size != t.size or not np.allclose(tt, t) else x
    return dt, xx - np.polyval(np.polyfit(tt - tt[0], xx, 1), tt - tt[0])


def std_test(t: np.ndarray, x: np.ndarray, res: Any, readout: str, psd) -> dict | None:
    """The observed standard deviation of ``x`` against the LNA's ``res.readouts[readout]``
    (``psd(f)``: the LNA's one-sided PSD of the read-out)."""
    r = res.readouts.get(readout)
    if r is None or not r.std:
        return None
    duration = float(t[-1] - t[0])
    dt, xx = _uniform(t, x)
    f = np.concatenate([[0.0], np.geomspace(1e-3, 0.5 / dt, 400)])
    S = psd(f)
    if S is None:
        return None
    sigma = float(r.std)
    se_var = variance_se(f, S, duration)
    se_log = se_var / (2 * sigma**2)
    obs = float(np.std(xx))
    if not obs > 0 or not se_log > 0:
        return None
    dev = abs(math.log(obs / sigma))
    z = max(0.0, dev - math.log1p(LNA_ERROR["std"])) / se_log
    return {
        "observed": obs,
        "predicted": sigma,
        "allowance": LNA_ERROR["std"],
        "standard_error_log": se_log,
        "z": z,
        "p_value": float(math.erfc(z / math.sqrt(2))),
    }


def welch_bands(
    x: np.ndarray, fs: float, duration: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """(band edges [Hz], band-averaged Welch PSD, bins per band, the bins' frequencies'
    band index, segments K): Hann segments of 2^k samples (about duration / 8), no padding."""
    from scipy.signal import welch

    n = x.size
    nper = 1 << int(math.floor(math.log2(max(n / 8, 16))))
    f, P = welch(x, fs=fs, window="hann", nperseg=nper, noverlap=nper // 2, detrend="constant")
    K = 1 + (n - nper) // (nper // 2)
    lo = 2 * f[1]
    hi = min(F_MAX_HZ, 0.5 * fs)
    edges = np.geomspace(lo, hi, BANDS + 1)
    idx = np.searchsorted(edges, f, side="right") - 1
    idx[(f < lo) | (f >= hi)] = -1
    bins = np.array([np.count_nonzero(idx == b) for b in range(BANDS)])
    avg = np.array([P[idx == b].mean() if bins[b] else math.nan for b in range(BANDS)])
    del duration
    return edges, avg, bins, idx, K


def spectrum_test(t: np.ndarray, x: np.ndarray, psd) -> dict | None:
    """The observed Welch spectrum of ``x`` against the LNA's S(f) (``psd(f)``), in bands."""
    from scipy.signal import welch
    from scipy.stats import chi2

    dt, xx = _uniform(t, x)
    fs = 1.0 / dt
    edges, avg, bins, idx, K = welch_bands(xx, fs, float(t[-1] - t[0]))
    nper = 1 << int(math.floor(math.log2(max(xx.size / 8, 16))))
    f, _ = welch(xx[:nper], fs=fs, nperseg=nper)
    S = psd(f)
    if S is None:
        return None
    a = LNA_ERROR["spectrum"]
    bands = []
    p_min = 1.0
    for b in range(BANDS):
        if not bins[b]:
            continue
        s_b = float(S[idx == b].mean())
        if not s_b > 0:
            continue
        R = float(avg[b]) / s_b
        R_adj = R / (1 + a) if R > 1 + a else (R * (1 + a) if R < 1 / (1 + a) else 1.0)
        nu = band_dof(K, int(bins[b]))
        c = chi2.cdf(nu * R_adj, nu)
        p = float(min(1.0, 2 * min(c, 1 - c)))
        p_min = min(p_min, p)
        bands.append(
            {"f_hz": [float(edges[b]), float(edges[b + 1])], "ratio": R, "dof": nu, "p_value": p}
        )
    if not bands:
        return None
    return {"bands": bands, "allowance": a, "p_value": float(min(1.0, p_min * len(bands)))}
