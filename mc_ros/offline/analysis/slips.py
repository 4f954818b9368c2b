"""Load-and-fail cycles: slips in the traction (docs/analysis.md, "Slips"). numpy only.

A **slip** is a fast drop of the load |traction|: one clutch rupture, a cascade of them, or a
frictional slippage of the filament. :func:`detect_slips` finds them as events in the
increments of the load, without a spectrum (load-and-fail cycles are irregular):

1. the load L = traction * sign(mean traction) (positive, rising while the clutches stretch);
2. its increments d = diff(L) and their robust scale s = 1.4826 MAD(d) (the loading ramps and
   the noise; the rare drops do not move the median);
3. an **event** is a run of increments below median(d) - ``slip_z_extend`` s that contains one
   below median(d) - ``slip_z`` s (6 robust standard deviations: ~1e-9 per sample for
   Gaussian increments, so red or white noise of any colour gives none); events closer than
   ``slip_merge_s`` merge (a rupture cascade is one slip);
4. a **slip** is an event that drops the load by at least ``slip_min_drop`` of its 5-95 %
   range (and by 6 s).

:func:`load_and_fail` then decides the class from the slips (``min_slips`` of them, the load
rising between them in most intervals, each fall short against the intervals, and the
sawtooth -- straight ramps between the slips -- explaining most of the load's variance).
n_c is not used: the slip times can be checked against the clutch count independently
(bench/bench_load_and_fail.py).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mc_ros.offline.analysis.signals import uniform

__all__ = ["Slips", "detect_slips", "slip_signal", "load_and_fail", "SLIP_KEYS"]

#: The public keys of ``observed.slips`` (magnitudes in N, N/s; times in s).
SLIP_KEYS = (
    "count",
    "frequency_hz",
    "period_cv",
    "mean_drop",
    "mean_peak",
    "loading_rate",
    "times",
)


@dataclass
class Slips:
    """The slips of one stretch of traction (magnitudes of the load |traction|, SI)."""

    count: int = 0
    frequency_hz: float | None = None  #: slips per second of the analysed stretch
    period_cv: float | None = None  #: CV of the times between slips (>= 3 slips)
    mean_drop: float | None = None  #: [N] mean load released by a slip
    mean_peak: float | None = None  #: [N] mean load just before a slip
    loading_rate: float | None = None  #: [N/s] load gained per second between slips
    times: np.ndarray = field(default_factory=lambda: np.empty(0))  #: [s] of each slip
    # -- evidence (not in the public object)
    signal: str = "traction"  #: what the load was taken from
    duration_s: float = 0.0  #: the analysed stretch [s]
    drops: np.ndarray = field(default_factory=lambda: np.empty(0))  #: [N] per slip
    fall_times: np.ndarray = field(default_factory=lambda: np.empty(0))  #: [s] per slip
    rising_fraction: float | None = None  #: intervals in which the load rose
    asymmetry: float | None = None  #: median fall time / median interval
    sawtooth_r2: float | None = None  #: variance explained by ramps between the slips
    noise_scale: float | None = None  #: [N] robust scale of the load increments
    load_range: float | None = None  #: [N] 5-95 % range of the load

    def public(self) -> dict:
        """The ``observed.slips`` object of the JSON document."""
        out: dict[str, Any] = {k: getattr(self, k) for k in SLIP_KEYS}
        out["times"] = [float(v) for v in self.times]
        return out

    def evidence(self) -> dict:
        """The slip numbers the classification used (for ``observed.evidence``)."""
        return {
            "slips": self.count,
            "slip_rising_fraction": self.rising_fraction,
            "slip_asymmetry": self.asymmetry,
            "sawtooth_r2": self.sawtooth_r2,
            "slip_signal": self.signal,
        }


def slip_signal(
    sel: Mapping[str, Any], params: Mapping[str, float]
) -> tuple[str, np.ndarray, np.ndarray] | None:
    """(name, t [s], traction [N]) of an analysed stretch: the traction topic, else
    kappa_c n_c x_c (the same quantity in both simulators) when n_c was recorded on x_c's
    stamps; None without either."""
    t = sel.get("t")
    if t is None:
        return None
    tr = sel.get("traction")
    if tr is not None and tr.size == t.size and tr.size:
        return "traction", t, tr
    n_c, x_c = sel.get("n_c"), sel.get("x_c")
    if n_c is not None and x_c is not None and n_c.size == x_c.size == t.size and t.size:
        return "kappa_c n_c x_c", t, float(params["kappa_c"]) * n_c * x_c
    return None


def detect_slips(t: np.ndarray, traction: np.ndarray, rule, *, signal: str = "traction") -> Slips:
    """The slips of ``traction`` [N] at times ``t`` [s] (thresholds from ``rule``, a
    :class:`~mc_ros.offline.analysis.classify.Rule`); see the module docstring."""
    t, v, dt, _ = uniform(t, traction)
    ok = np.isfinite(v)
    t, v = t[ok], v[ok]
    out = Slips(signal=signal, duration_s=float(t[-1] - t[0]) if t.size > 1 else 0.0)
    if t.size < 8 or not out.duration_s > 0:
        return out
    L = v if float(np.mean(v)) > 0 else -v  # load: rising while the clutches stretch
    d = np.diff(L)
    med = float(np.median(d))
    lo, hi = np.percentile(L, [5.0, 95.0])
    out.load_range = float(hi - lo)
    s = 1.4826 * float(np.median(np.abs(d - med)))
    s = max(s, 1e-9 * max(out.load_range, float(np.max(np.abs(L)))), 1e-300)
    out.noise_scale = s
    ev = _events(d, med, s, rule, dt)
    if ev.size == 0:
        return _summary(out, t, L, ev)
    drops = L[ev[:, 0]] - L[ev[:, 1] + 1]
    keep = drops >= max(rule.slip_min_drop * out.load_range, rule.slip_z * s)
    return _summary(out, t, L, ev[keep])


def _events(d: np.ndarray, med: float, s: float, rule, dt: float) -> np.ndarray:
    """(k, 3) int array of events: first and last increment index, index of the largest."""
    ext = d < med - rule.slip_z_extend * s
    if not np.any(ext):
        return np.empty((0, 3), dtype=np.int64)
    core = d < med - rule.slip_z * s
    e = np.concatenate([[False], ext, [False]]).astype(np.int8)
    starts = np.flatnonzero(np.diff(e) == 1)
    ends = np.flatnonzero(np.diff(e) == -1) - 1  # inclusive
    has_core = np.add.reduceat(core.astype(np.int64), starts) > 0
    starts, ends = starts[has_core], ends[has_core]
    if starts.size == 0:
        return np.empty((0, 3), dtype=np.int64)
    gap = max(1, int(round(rule.slip_merge_s / dt))) if dt > 0 else 1
    new = np.concatenate([[True], starts[1:] - ends[:-1] - 1 > gap])
    first = starts[new]
    last = ends[np.concatenate([np.flatnonzero(new)[1:] - 1, [ends.size - 1]])]
    # the largest single drop within each event: its time is the slip's time
    big = np.array(
        [i0 + int(np.argmin(d[i0 : i1 + 1])) for i0, i1 in zip(first, last)], dtype=np.int64
    )
    return np.stack([first, last, big], axis=1)


def _summary(out: Slips, t: np.ndarray, L: np.ndarray, ev: np.ndarray) -> Slips:
    """Fill the counts, rates and the sawtooth evidence of ``out`` from the events ``ev``."""
    n = int(ev.shape[0])
    out.count = n
    out.frequency_hz = n / out.duration_s
    if n == 0:
        return out
    i0, i1, ib = ev[:, 0], ev[:, 1], ev[:, 2]
    out.times = t[ib + 1]
    peaks = L[i0]
    out.drops = peaks - L[i1 + 1]
    out.fall_times = t[i1 + 1] - t[i0]
    out.mean_drop = float(np.mean(out.drops))
    out.mean_peak = float(np.mean(peaks))
    if n >= 2:
        a, b = i1[:-1] + 1, i0[1:]  # loading: after one slip, up to the start of the next
        rise = L[b] - L[a]
        span = t[b] - t[a]
        out.rising_fraction = float(np.mean(rise > 0))
        out.loading_rate = float(np.sum(rise) / np.sum(span)) if np.sum(span) > 0 else None
        out.asymmetry = float(np.median(out.fall_times) / np.median(np.diff(out.times)))
    if n >= 3:
        gaps = np.diff(out.times)
        out.period_cv = float(np.std(gaps) / np.mean(gaps)) if np.mean(gaps) > 0 else None
    out.sawtooth_r2 = _ramps_r2(t, L, i0, i1)
    return out


def _ramps_r2(t: np.ndarray, L: np.ndarray, i0: np.ndarray, i1: np.ndarray) -> float | None:
    """Fraction of the variance of L explained by a straight line on each stretch between
    slips (the falls themselves excluded): 1 for a clean sawtooth, small for noise."""
    keep = np.ones(L.size, dtype=bool)
    lab = np.zeros(L.size, dtype=np.int64)
    for a, b in zip(i0, i1):
        keep[a + 1 : b + 1] = False  # samples inside a fall
    lab[i1 + 1] = 1
    lab = np.cumsum(lab)[keep]
    x, y = t[keep] - t[0], L[keep]
    if y.size < 3:
        return None
    tot = float(np.sum((y - y.mean()) ** 2))
    if not tot > 0:
        return None
    k = lab.max() + 1
    cnt = np.bincount(lab, minlength=k).astype(float)
    sx, sy = np.bincount(lab, x, k), np.bincount(lab, y, k)
    sxx, sxy, syy = (
        np.bincount(lab, x * x, k),
        np.bincount(lab, x * y, k),
        np.bincount(lab, y * y, k),
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        vxx = sxx - sx * sx / cnt
        vxy = sxy - sx * sy / cnt
        vyy = syy - sy * sy / cnt
        res = np.where(vxx > 0, vyy - vxy * vxy / np.where(vxx > 0, vxx, 1.0), 0.0)
    res = np.where(cnt > 0, np.maximum(res, 0.0), 0.0)
    return float(max(0.0, 1.0 - float(np.sum(res)) / tot))


def load_and_fail(sl: Slips | None, rule) -> tuple[bool, str]:
    """(is load-and-fail, reason): at least ``rule.min_slips`` slips, the load rising between
    them in >= ``rule.slip_min_rising`` of the intervals, the median fall no longer than
    ``rule.slip_max_asymmetry`` of the median interval, and straight ramps between the slips
    explaining >= ``rule.sawtooth_min_r2`` of the load's variance."""
    if sl is None:
        return False, "no traction (nor n_c and x_c) to look for slips in"
    if sl.count < rule.min_slips:
        return False, f"{sl.count} slips (< {rule.min_slips})"
    checks = [
        (
            sl.rising_fraction is not None and sl.rising_fraction >= rule.slip_min_rising,
            f"the load rises between slips in {_pct(sl.rising_fraction)} of the intervals "
            f"(< {_pct(rule.slip_min_rising)})",
        ),
        (
            sl.asymmetry is not None and sl.asymmetry <= rule.slip_max_asymmetry,
            f"the falls last {_g(sl.asymmetry)} of the intervals (> {rule.slip_max_asymmetry:g})",
        ),
        (
            sl.sawtooth_r2 is not None and sl.sawtooth_r2 >= rule.sawtooth_min_r2,
            f"ramps between the slips explain {_pct(sl.sawtooth_r2)} of the variance "
            f"(< {_pct(rule.sawtooth_min_r2)})",
        ),
    ]
    for ok, why in checks:
        if not ok:
            return False, f"{sl.count} slips, but {why}"
    return True, (
        f"load and fail: {sl.count} slips ({_g3(sl.frequency_hz)} Hz); |traction| "
        f"loads at {_g3(sl.loading_rate, 1e12)} pN/s to {_g3(sl.mean_peak, 1e12)} pN "
        f"and drops by {_g3(sl.mean_drop, 1e12)} pN in "
        f"{1e3 * float(np.median(sl.fall_times)):.3g} ms (fall / interval "
        f"{_g(sl.asymmetry)}); ramps between the slips explain "
        f"{_pct(sl.sawtooth_r2)} of the variance"
    )


def _pct(v: float | None) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{100 * v:.0f} %"


def _g(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.2g}"


def _g3(v: float | None, scale: float = 1.0) -> str:
    return "n/a" if v is None else f"{v * scale:.3g}"
