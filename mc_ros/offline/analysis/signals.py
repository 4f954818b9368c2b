"""Observed statistics of one sampled signal (numpy/scipy only; see docs/analysis.md).

:func:`signal_stats` returns the public per-signal numbers of ``mc_analyze --json``
(``mean``, ``std``, ``frequency_hz``, ``prominence``, ``amplitude``, ``decay_time_s``,
``drift_per_s``) and, in :class:`SignalStats`, the intermediate quantities the classification
rule uses (cycle amplitudes, coherence, spectral contrast).

Definitions (all on the analysed stretch, after the transient):

* ``drift_per_s``: least-squares slope [unit/s]; the oscillation measures below use the
  linearly detrended signal.
* ``frequency_hz``: the highest local maximum of the Welch power spectrum (Hann windows of
  ``nperseg`` = the largest power of two <= n/4, between 256 and 16384 samples, 50 % overlap,
  zero padding to 4 x min(nperseg, 8192), parabolic interpolation of log power) above
  2 frequency bins; for a clean signal (see amplitude) with at least 4 cycles (upward
  crossings, with hysteresis, of the signal band-passed to [0.5 f, 1.6 f]) the mean cycle
  frequency instead, if within 5 % of the spectral peak.
* ``prominence``: the fraction of the detrended signal's power (Welch, f > 0) within
  +-max(2 bins, 10 % of f) of that peak; 1 for a pure sinusoid, about 2 w / (fs / 2) for
  white noise.
* ``amplitude``: half the peak-to-peak range per cycle of the detrended signal, median over
  the cycles, when the signal is clean (the part above 10 f is < 2 % of its standard
  deviation); otherwise (noisy) half the peak-to-peak range of the median cycle (cycles
  resampled to 64 phases, median over cycles per phase). Without cycles, half the
  peak-to-peak range of the whole detrended stretch (of the raw one below 8 samples).
* ``decay_time_s``: lag at which the envelope (|Hilbert transform|) of the autocorrelation
  (unbiased, of the detrended signal, lags up to 0.4 of the stretch or 0.8 x 2^15 samples)
  first falls below 1/e;
  if it never does, the extrapolation of an exponential fit of the envelope (so values longer
  than the stretch mean "sustained"; None when the envelope does not decay at all).

Evidence for the classification (:class:`SignalStats`, not in the per-signal JSON object):
``contrast`` (mean power density in the peak band over that of the flanking bands
[f - 3w, f - w) and (f + w, f + 3w]), ``coherence`` (the autocorrelation envelope, at
5 periods, of the signal band-passed to [0.5 f, 1.6 f]: ~1 for a sustained oscillation even in
white noise, exp(-5 gamma / f) for noise-driven oscillations damped at rate gamma), the cycle
amplitudes and times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["SignalStats", "signal_stats", "uniform", "welch_psd", "PUBLIC_KEYS"]

PUBLIC_KEYS = (
    "mean",
    "std",
    "frequency_hz",
    "prominence",
    "amplitude",
    "decay_time_s",
    "drift_per_s",
)
_NPERSEG_MIN, _NPERSEG_MAX = 256, 16384
#: lag of the coherence measure, in periods of the dominant frequency
COHERENCE_PERIODS = 5
#: longest autocorrelation lag computed for decay_time_s [samples]
MAX_ACF_LAG = 1 << 15
#: the uniform grid of unevenly stamped samples holds at most this many points per sample
#: (plus 1024); beyond, only the longest stretch without a gap > 10 periods is analysed
MAX_GRID_FACTOR = 4


@dataclass
class SignalStats:
    """Statistics of one signal over one stretch (SI units of the signal)."""

    n: int
    mean: float | None = None
    std: float | None = None
    frequency_hz: float | None = None
    prominence: float | None = None
    amplitude: float | None = None
    decay_time_s: float | None = None
    drift_per_s: float | None = None
    # -- evidence for the classification (not in the public per-signal JSON object)
    spectral_frequency_hz: float | None = None
    contrast: float | None = None  #: peak power density / density of the flanking bands
    cycle_times: np.ndarray = field(default_factory=lambda: np.empty(0))  #: cycle starts [s]
    cycle_amplitudes: np.ndarray = field(default_factory=lambda: np.empty(0))
    #: envelope of the autocorrelation of the band-passed signal at 5 periods (1 = coherent)
    coherence: float | None = None
    detrended_std: float | None = None
    clean: bool = False
    psd: tuple[np.ndarray, np.ndarray] | None = None  #: (f [Hz], power density)

    def public(self) -> dict:
        """The per-signal object of the JSON output (floats or None)."""
        return {k: _num(getattr(self, k)) for k in PUBLIC_KEYS}


def _num(v):
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def uniform(t: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """(t, v, dt, resampled): the samples on a uniform grid (linear interpolation if the
    stamps are not evenly spaced within 1 %, e.g. gaps from a paused node). The grid is
    bounded by the data: if it would exceed ``MAX_GRID_FACTOR`` x the samples (+1024), only the
    longest stretch without a gap > 10 median periods is kept."""
    t = np.asarray(t, dtype=float)
    v = np.asarray(v, dtype=float)
    if t.size < 2:
        return t, v, math.nan, False
    d = np.diff(t)
    dt = float(t[-1] - t[0]) / (t.size - 1)
    if dt > 0 and float(np.max(np.abs(d - dt))) <= 0.01 * dt:
        return t, v, dt, False  # evenly spaced (the usual case): no median needed
    dt = float(np.median(d))
    if not dt > 0:
        ok = np.concatenate([[True], d > 0])
        t, v = t[ok], v[ok]
        if t.size < 2:
            return t, v, math.nan, False
        d = np.diff(t)
        dt = float(np.median(d))
    if np.all(np.abs(d - dt) <= 0.01 * dt):
        return t, v, dt, False
    n = int(math.floor((t[-1] - t[0]) / dt)) + 1
    if n > MAX_GRID_FACTOR * t.size + 1024:
        # gaps would dominate the grid (a wild stamp, a long pause): memory stays bounded by
        # the data -- keep the longest stretch without a gap of more than 10 sample periods
        cut = np.flatnonzero(d > 10 * dt) + 1
        starts = np.concatenate([[0], cut])
        ends = np.concatenate([cut, [t.size]])
        j = int(np.argmax(ends - starts))
        t, v = t[starts[j] : ends[j]], v[starts[j] : ends[j]]
        if t.size < 2:
            return t, v, math.nan, False
        n = int(math.floor((t[-1] - t[0]) / dt)) + 1  # <= 10 (t.size - 1) + 1
    tu = t[0] + dt * np.arange(n)
    return tu, np.interp(tu, t, v), dt, True


def _line(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Least-squares (slope, intercept) of y against x."""
    xm, ym = float(np.mean(x)), float(np.mean(y))
    dx = x - xm
    sxx = float(np.dot(dx, dx))
    slope = float(np.dot(dx, y - ym)) / sxx if sxx > 0 else 0.0
    return slope, ym - slope * xm


def welch_psd(x: np.ndarray, fs: float, pad: int = 4) -> tuple[np.ndarray, np.ndarray, int]:
    """(f, P, nperseg): Welch power spectral density (Hann windows, 50 % overlap, each
    segment's mean removed, ``pad``-fold zero padding; one-sided, scipy's "density" scaling).
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    nper = 1 << int(math.floor(math.log2(max(n / 4, 1))))
    nper = min(max(nper, _NPERSEG_MIN), _NPERSEG_MAX, n)
    step = max(1, nper // 2)
    nseg = 1 + (n - nper) // step
    win = np.hanning(nper + 1)[:-1] if nper > 1 else np.ones(1)  # periodic Hann (scipy's)
    nfft = pad * min(nper, 8192)  # long segments: bins fine enough, pad less
    nfft = max(nfft, nper)
    acc: np.ndarray | None = None
    for i0 in range(0, nseg, 64):  # blocks of segments: bounded memory
        idx = np.arange(i0, min(nseg, i0 + 64)) * step
        seg = np.lib.stride_tricks.sliding_window_view(x, nper)[idx]
        seg = (seg - seg.mean(axis=1, keepdims=True)) * win
        p = np.sum(np.abs(np.fft.rfft(seg, nfft, axis=1)) ** 2, axis=0)
        acc = p if acc is None else acc + p
    assert acc is not None  # nseg >= 1
    P = acc / (nseg * fs * np.sum(win**2))
    if nfft % 2 == 0:
        P[1:-1] *= 2
    else:
        P[1:] *= 2
    f = np.fft.rfftfreq(nfft, 1.0 / fs)
    return f, P, nper


def _parabolic_peak(f: np.ndarray, P: np.ndarray, i: int) -> float:
    if 0 < i < P.size - 1 and P[i - 1] > 0 and P[i] > 0 and P[i + 1] > 0:
        a, b, c = np.log(P[i - 1]), np.log(P[i]), np.log(P[i + 1])
        den = a - 2 * b + c
        if den < 0:
            return float(f[i] + 0.5 * (a - c) / den * (f[1] - f[0]))
    return float(f[i])


def _sos(kind: str, freqs, fs: float, order: int = 2):
    from scipy.signal import butter

    return butter(order, freqs, btype=kind, fs=fs, output="sos")


def _filt(sos, x: np.ndarray) -> np.ndarray:
    from scipy.signal import sosfiltfilt

    return sosfiltfilt(sos, x, padtype="odd", padlen=min(x.size - 1, 3 * 50))


def _crossings(b: np.ndarray, t: np.ndarray, hyst: float) -> np.ndarray:
    """Times of upward zero crossings of ``b`` that follow a dip below ``-hyst`` (vectorised:
    between the last sample below -hyst and the next one above +hyst, the first crossing)."""
    state = np.zeros(b.size, dtype=np.int8)
    state[b < -hyst] = -1
    state[b > hyst] = 1
    idx = np.nonzero(state)[0]
    if idx.size < 2:
        return np.empty(0)
    s = state[idx]
    j = np.nonzero((s[:-1] == -1) & (s[1:] == 1))[0]
    if j.size == 0:
        return np.empty(0)
    lo = idx[j]
    n = b.size
    pos = np.where(b >= 0, np.arange(n), n)
    next_nonneg = np.minimum.accumulate(pos[::-1].copy())[::-1]
    k = next_nonneg[lo] - 1  # b[k] < 0 <= b[k + 1]
    b0, b1 = b[k], b[k + 1]
    den = np.where(b1 != b0, b1 - b0, 1.0)
    frac = np.where(b1 != b0, -b0 / den, 0.0)
    return t[k] + frac * (t[k + 1] - t[k])


def _acf_envelope(x: np.ndarray, max_lag: int) -> np.ndarray:
    """Hilbert envelope of the unbiased autocorrelation (1 at lag 0), lags 0..max_lag."""
    from scipy.fft import irfft, next_fast_len, rfft
    from scipy.signal import hilbert

    n = x.size
    max_lag = min(max_lag, n - 1)
    nfft = next_fast_len(n + max_lag + 1, real=True)
    F = rfft(x, nfft)
    r = irfft(F.real**2 + F.imag**2, nfft)[: max_lag + 1]
    r = r / (n - np.arange(max_lag + 1))
    if not r[0] > 0:
        return np.zeros(max_lag + 1)
    r = r / r[0]
    # mirror to an even function before the Hilbert transform (lag 0 in the middle)
    full = np.concatenate([r[:0:-1], r])
    env = np.abs(hilbert(full))[max_lag:]
    return np.minimum(env, 1.0)


def signal_stats(t: np.ndarray, v: np.ndarray, *, keep_psd: bool = False) -> SignalStats:
    """All statistics of one signal (see the module docstring)."""
    t, v, dt, _ = uniform(t, v)
    n = int(v.size)
    st = SignalStats(n=n)
    if n == 0:
        return st
    finite = np.isfinite(v)
    if not finite.all():
        t, v = t[finite], v[finite]
        n = st.n = int(v.size)
        if n == 0:
            return st
    st.mean = float(np.mean(v))
    st.std = float(np.std(v))
    if n < 8 or not dt > 0:
        st.amplitude = 0.5 * float(np.ptp(v))
        return st
    fs = 1.0 / dt
    tt = t - t[0]
    slope, icpt = _line(tt, v)
    st.drift_per_s = float(slope)
    x = v - (slope * tt + icpt)
    st.detrended_std = float(np.std(x))
    scale = max(abs(st.mean), float(np.max(np.abs(v))))
    if not st.detrended_std > 1e-12 * scale or st.detrended_std == 0.0:
        st.amplitude = 0.5 * float(np.ptp(x))
        st.prominence = 0.0
        return st
    # -- spectrum --------------------------------------------------------------------------
    f, P, nper = welch_psd(x, fs)
    if keep_psd:
        st.psd = (f, P)
    df_bin = fs / nper
    total = float(np.sum(P[1:]))
    search = f >= 2 * df_bin
    i_peak = None
    if total > 0 and np.count_nonzero(search) >= 3:
        Ps = np.where(search, P, -np.inf)
        # local maxima only (a red-noise spectrum falling from DC has none at its edge)
        loc = np.zeros(P.size, dtype=bool)
        loc[1:-1] = (P[1:-1] >= P[:-2]) & (P[1:-1] > P[2:])
        cand = np.nonzero(loc & search)[0]
        if cand.size:
            i_peak = int(cand[np.argmax(Ps[cand])])
    if i_peak is None:
        st.prominence = 0.0
        st.amplitude = 0.5 * float(np.ptp(x))
        st.decay_time_s = _decay_time(x, dt)
        return st
    f_spec = _parabolic_peak(f, P, i_peak)
    st.spectral_frequency_hz = f_spec
    w = max(2 * df_bin, 0.1 * f_spec)
    band = (f >= f_spec - w) & (f <= f_spec + w) & (f > 0)
    st.prominence = float(np.sum(P[band]) / total)
    flank = ((f >= f_spec - 3 * w) & (f < f_spec - w)) | ((f > f_spec + w) & (f <= f_spec + 3 * w))
    flank &= f >= df_bin
    peak_density = float(np.mean(P[band]))
    flank_density = float(np.mean(P[flank])) if np.any(flank) else 0.0
    st.contrast = peak_density / flank_density if flank_density > 0 else math.inf
    # -- cycles ------------------------------------------------------------------------------
    nyq = 0.5 * fs
    freq = f_spec
    lo, hi = 0.5 * f_spec, min(1.6 * f_spec, 0.95 * nyq)
    cycles = np.empty(0)
    b = None
    if lo < hi and n > 30:
        try:
            b = _filt(_sos("bandpass", [lo, hi], fs), x)
            cycles = _crossings(b, tt, 0.3 * float(np.std(b)))
        except ValueError:
            b, cycles = None, np.empty(0)
    f_cyc = (cycles.size - 1) / (cycles[-1] - cycles[0]) if cycles.size >= 4 else None
    # -- amplitude per cycle -----------------------------------------------------------------
    src = x
    if 10 * freq < 0.95 * nyq and n > 30:
        smooth10 = _filt(_sos("lowpass", 10 * freq, fs, order=4), x)
        resid = float(np.std(x - smooth10))
        st.clean = resid <= 0.02 * st.detrended_std
        if not st.clean and 4 * freq < 0.95 * nyq:
            src = _filt(_sos("lowpass", 4 * freq, fs, order=4), x)
    else:
        st.clean = True
    # a clean signal: the mean cycle frequency (exact for a periodic signal); a noisy one:
    # the spectral peak (cycle counts slip with noise)
    if st.clean and f_cyc is not None and abs(f_cyc / f_spec - 1) <= 0.05:
        freq = float(f_cyc)
    st.frequency_hz = float(freq)
    if cycles.size >= 2:
        edges = np.minimum(np.searchsorted(tt, cycles), n - 1)
        hi_ = np.maximum.reduceat(src, edges)[:-1]
        lo_ = np.minimum.reduceat(src, edges)[:-1]
        keep = np.diff(edges) >= 2
        amps = 0.5 * (hi_ - lo_)[keep]
        st.cycle_times = tt[edges[:-1][keep]] + t[0]
        st.cycle_amplitudes = amps
        if st.clean or amps.size < 3:
            st.amplitude = float(np.median(amps)) if amps.size else 0.5 * float(np.ptp(src))
        else:
            st.amplitude = _folded_amplitude(tt, x, cycles, freq)
    else:
        st.amplitude = 0.5 * float(np.ptp(src))
    st.decay_time_s = _decay_time(x, dt)
    if b is not None:
        per = 1.0 / (freq * dt)  # samples per period
        hi5 = int(round((COHERENCE_PERIODS + 0.5) * per))
        # lags to 1.5 x the late window: the Hilbert transform's edge effects stay beyond it
        if hi5 <= n // 2 and per >= 2:
            env = _acf_envelope(b, min(n // 2, int(1.5 * hi5)))
            early = env[int(round(0.5 * per)) : int(round(1.5 * per)) + 1]
            late = env[int(round((COHERENCE_PERIODS - 0.5) * per)) : hi5 + 1]
            if early.size and late.size and np.mean(early) > 0:
                st.coherence = float(min(np.mean(late) / np.mean(early), 1.0))
    return st


def _folded_amplitude(
    tt: np.ndarray, x: np.ndarray, cycles: np.ndarray, freq: float, bins: int = 64
) -> float:
    """Half the peak-to-peak range of the median cycle: each cycle (between consecutive
    crossings, lasting 0.7 to 1.3 periods) resampled to ``bins`` phases, median over cycles."""
    period = 1.0 / freq
    phase = np.arange(bins) / bins
    c0, c1 = cycles[:-1], cycles[1:]
    ok = (c1 - c0 >= 0.7 * period) & (c1 - c0 <= 1.3 * period)
    if np.count_nonzero(ok) < 3:
        return 0.5 * float(np.ptp(x))
    c0, c1 = c0[ok], c1[ok]
    if c0.size > 4000:  # plenty for a median waveform; bounded work for long recordings
        pick = np.linspace(0, c0.size - 1, 4000).astype(int)
        c0, c1 = c0[pick], c1[pick]
    times = c0[:, None] + phase[None, :] * (c1 - c0)[:, None]
    wave = np.median(np.interp(times.ravel(), tt, x).reshape(times.shape), axis=0)
    return 0.5 * float(np.ptp(wave))


def _decay_time(x: np.ndarray, dt: float) -> float | None:
    n = x.size
    max_lag = min(n // 2, MAX_ACF_LAG)
    if max_lag < 4:
        return None
    env = _acf_envelope(x, max_lag)
    # the last fifth of the lags carries the edge effects of the Hilbert transform
    use = max(4, int(0.8 * max_lag))
    env = env[: use + 1]
    lags = np.arange(use + 1) * dt
    below = np.nonzero(env < math.exp(-1))[0]
    if below.size:
        j = int(below[0])
        e0, e1 = env[j - 1], env[j]
        frac = (e0 - math.exp(-1)) / (e0 - e1) if e0 != e1 else 0.0
        return float(lags[j - 1] + frac * dt)
    ok = env > 0.05
    if np.count_nonzero(ok) < 4:
        return None
    slope = np.polyfit(lags[ok], np.log(env[ok]), 1)[0]
    return float(-1.0 / slope) if slope < 0 else None
