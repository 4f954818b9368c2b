"""Small statistics helpers for simulated time series (used by tests, bench/ and docs/).

No ROS import. All functions take plain numpy arrays.
"""

from __future__ import annotations

import numpy as np

__all__ = ["batch_mean_se", "cycle_frequency", "spectral_peak", "acf_time", "red_noise"]


def batch_mean_se(x, n_batches: int = 20) -> tuple[float, float]:
    """Mean of a correlated stationary series and its standard error by batch means.

    The series is cut into ``n_batches`` consecutive blocks; the standard error is the standard
    deviation of the block means over sqrt(n_batches). Valid when a block is much longer than
    the correlation time.
    """
    x = np.asarray(x, dtype=float)
    m = x.size // n_batches
    if m < 1:
        raise ValueError("series shorter than the number of batches")
    b = x[: m * n_batches].reshape(n_batches, m).mean(axis=1)
    return float(x.mean()), float(b.std(ddof=1) / np.sqrt(n_batches))


def cycle_frequency(x, dt: float, hysteresis: float = 0.5) -> float:
    """Cycles per second of a noisy oscillating series, by hysteresis crossings.

    A cycle is counted each time the series goes from below ``mean - h`` to above
    ``mean + h`` with ``h = hysteresis * std(x)``; the hysteresis makes the count insensitive to
    noise riding on the oscillation. Returns count / duration [Hz].
    """
    x = np.asarray(x, dtype=float)
    if x.size < 2:
        return 0.0
    m, h = x.mean(), hysteresis * x.std()
    state = 0  # -1 below, +1 above
    ups = 0
    for v in x:
        if v > m + h:
            if state == -1:
                ups += 1
            state = 1
        elif v < m - h:
            state = -1
    return ups / (x.size * dt)


def spectral_peak(x, dt: float, segment: float = 20.0, f_min: float = 0.0) -> tuple[float, float]:
    """Frequency [Hz] of the maximum of the Welch power spectrum and its quality factor.

    Segments of ``segment`` seconds with a Hann window, 50 % overlap. The quality factor is
    peak frequency / full width at half maximum (0 when the peak is at the lowest bin).
    """
    from scipy.signal import welch

    x = np.asarray(x, dtype=float)
    nper = int(min(x.size, max(8, round(segment / dt))))
    f, P = welch(x - x.mean(), fs=1.0 / dt, nperseg=nper)
    ok = f > f_min
    f, P = f[ok], P[ok]
    i = int(np.argmax(P))
    half = P[i] / 2
    lo = i
    while lo > 0 and P[lo] > half:
        lo -= 1
    hi = i
    while hi < P.size - 1 and P[hi] > half:
        hi += 1
    width = f[hi] - f[lo]
    q = float(f[i] / width) if width > 0 and lo > 0 else 0.0
    return float(f[i]), q


def acf_time(x, dt: float, max_lag: int | None = None) -> float:
    """Integrated autocorrelation time [s] (sum of the ACF up to its first zero crossing)."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    n = x.size
    max_lag = n // 4 if max_lag is None else max_lag
    f = np.fft.rfft(x, 2 * n)
    acf = np.fft.irfft(f * np.conj(f))[:max_lag] / (x.var() * n)
    zero = np.argmax(acf <= 0) if np.any(acf <= 0) else max_lag
    return float(dt * (0.5 + acf[1:zero].sum()))


def red_noise(n: int, tau: float, dt: float, rng: np.random.Generator) -> np.ndarray:
    """``n`` samples, ``dt`` [s] apart, of a stationary unit-variance Ornstein-Uhlenbeck process
    with correlation time ``tau`` [s] (exact AR(1) update): the null model against which the
    oscillation detectors of mc_ros.offline.analysis are calibrated (docs/analysis.md)."""
    a = np.exp(-dt / tau)
    e = rng.standard_normal(n) * np.sqrt(1.0 - a * a)
    x = np.empty(n)
    x[0] = rng.standard_normal()
    for i in range(1, n):
        x[i] = a * x[i - 1] + e[i]
    return x
