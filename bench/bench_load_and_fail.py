#!/usr/bin/env python3
"""How often mc_analyze finds load-and-fail cycles where they are, and where they are not.

Not a test (a statistical measurement; the numbers go into docs/analysis.md, "Slips"). Every
case is analysed as mc_analyze analyses a recording (``recording_from_arrays`` + ``analyze``,
mean-field prediction on for the transient, no ensemble):

* **found**: 20 s sessions of sim_node's default (config/stochastic_cycles.yaml; the node's
  data is the simulator's), ``--seeds`` seeds: the fraction classed load_and_fail (>= 95 %
  wanted); the slip times against an independent rule on n_c (the detector never sees n_c):
  every slip should coincide with a fall of n_c (a rupture) or be a frictional slippage, and
  the clutch-count collapses (n_c from >= 3 to <= 1 within 0.1 s; n_c to 0) should be slips;
* **synthetic**: irregular and regular sawtooth series plus white or red noise whose slips
  are known: recall, precision and timing of the detected slips, and the class (a regular
  sawtooth is load_and_fail, not sustained_oscillation: shown beside the rule without the
  load-and-fail step);
* **not found** (<= 2 % wanted): red noise (Ornstein-Uhlenbeck, correlation times 0.05-0.5 s),
  Table 1 sessions of the stochastic kernel (N_c = 10, v_u = v0), the paper's points of
  test_analyze (N_c = 4, v_u = 2 v0; N_c = 30, v_u = 0.1 um/s), and the mean-field limit cycle
  (config/meanfield_limit_cycle.yaml, 7 Hz) in windows and with measurement noise;
* **ensemble**: the cost of predicted_stochastic for a 20 s and a 120 s default segment, and
  how often a default session agrees with its ensemble (agrees_stochastic);
* **population** (``--population``, needs mc_ros.core.population): the population theory's
  deviation from the kernel at s = 1 (S1_DEVIATION of mc_ros.offline.analysis.population)
  and agrees_population on default sessions.

    python bench/bench_load_and_fail.py [--seeds 40] [--fp-seeds 100] [--quick] [--population]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from mc_ros.core.params import Params, load_params  # noqa: E402
from mc_ros.core.stats import red_noise  # noqa: E402
from mc_ros.offline.analysis import Rule, analyze, recording_from_arrays  # noqa: E402
from mc_ros.offline.analysis.slips import detect_slips  # noqa: E402

DT = 0.005  # [s] sim_node's sample period (200 Hz)
ROLES = ("n_m", "n_c", "x_c", "y", "traction")
LF = "load_and_fail"


def kernel_segment(
    p: Params, seed: int, seconds: float
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(t, {role: values}) of a stochastic-kernel session from sim_node's free start."""
    from mc_ros.sim import StochasticSimulator

    s = StochasticSimulator(p, seed=seed, sample_period=DT).advance(seconds)
    return s.t, {r: getattr(s, r) for r in ROLES}


def analyse(
    t,
    sig,
    p: Params,
    model: str | None = "stochastic",
    rule: Rule | None = None,
    seed: int | None = None,
    **kw,
):
    """The one segment of arrays, as mc_analyze sees it (no ensemble unless asked; ``seed``:
    the recording's seed, as sim_node records it, which the ensemble's seeds derive from)."""
    kw.setdefault("ensemble", False)
    rec = recording_from_arrays(t, sig, params=p, model=model)
    rec.seed = seed
    return analyze(rec, rule=rule, keep_data=True, **kw).segments[0]


# -- found: the default node ---------------------------------------------------------------------


def nc_falls(t: np.ndarray, n_c: np.ndarray) -> np.ndarray:
    """Times [s] of the samples at which n_c fell (a rupture)."""
    return t[1:][np.diff(n_c) < 0]


def nc_collapses(
    t: np.ndarray, n_c: np.ndarray, hi: float, lo: float, window: float = 0.1
) -> np.ndarray:
    """Times [s] at which n_c reached <= ``lo`` having been >= ``hi`` within ``window`` s
    before (the first such sample of each collapse)."""
    w = max(1, int(round(window / DT)))
    n = n_c.size
    out = []
    last = -np.inf
    for i in np.flatnonzero(n_c <= lo):
        if i == 0 or n_c[i - 1] <= lo:
            continue
        if np.max(n_c[max(0, i - w) : i]) >= hi and t[i] > last + window:
            out.append(t[i])
            last = t[i]
    return np.array(out) if n else np.empty(0)


def near(a: np.ndarray, b: np.ndarray, tol: float) -> np.ndarray:
    """For each time in ``a``: is there one in ``b`` within ``tol`` [s]?"""
    if b.size == 0:
        return np.zeros(a.size, dtype=bool)
    j = np.clip(np.searchsorted(b, a), 1, b.size - 1)
    return np.minimum(np.abs(b[j - 1] - a), np.abs(b[j] - a)) <= tol + 1e-9


def found(seeds: int) -> bool:
    p = load_params("stochastic_cycles")[0]
    classes, freqs = [], []
    conf = total = 0
    hits = {
        "n_c >= 3 to <= 1 within 0.1 s": [0, 0],
        "n_c to 0 from >= 1": [0, 0],
        "every n_c fall": [0, 0],
    }
    t0 = time.perf_counter()
    for k in range(seeds):
        t, sig = kernel_segment(p, 1000 + k, 20.0)
        seg = analyse(t, sig, p)
        classes.append(seg.observed_class)
        sl = seg.slips
        freqs.append(sl.frequency_hz)
        m = t >= seg.analysed_from
        tt, nc = t[m], sig["n_c"][m]
        falls = nc_falls(tt, nc)
        # a slip is confirmed when n_c fell during its fall (+- one sample)
        start = sl.times - sl.fall_times - DT
        ok = np.array(
            [
                np.any((falls >= a - 1e-9) & (falls <= b + DT + 1e-9))
                for a, b in zip(start, sl.times)
            ],
            dtype=bool,
        )
        conf += int(ok.sum())
        total += sl.count
        for name, ev in (
            ("n_c >= 3 to <= 1 within 0.1 s", nc_collapses(tt, nc, 3, 1)),
            ("n_c to 0 from >= 1", nc_collapses(tt, nc, 1, 0, window=DT)),
            ("every n_c fall", falls),
        ):
            hits[name][0] += int(near(ev, sl.times, 0.1 + DT).sum())
            hits[name][1] += ev.size
    n_lf = sum(c == LF for c in classes)
    f = np.array(freqs)
    print(
        f"default node (config/stochastic_cycles.yaml), {seeds} seeds x 20 s: "
        f"load_and_fail {n_lf}/{seeds} ({100 * n_lf / seeds:.0f} %, 95 % lower bound "
        f"{100 * (1 - upper95(seeds - n_lf, seeds)):.1f} %; others "
        f"{sorted({str(c) for c in classes if c != LF})}); slip frequency "
        f"{f.mean():.2f} Hz (5-95 % {np.percentile(f, 5):.2f}-{np.percentile(f, 95):.2f}) "
        f"[{time.perf_counter() - t0:.1f} s]"
    )
    print(
        f"  slips confirmed by an n_c fall during the drop: {conf}/{total} "
        f"({100 * conf / max(1, total):.1f} %; the rest: frictional slippage, no rupture)"
    )
    for name, (h, n) in hits.items():
        print(
            f"  n_c rule '{name}': {n} events, {h} at a detected slip (+-0.1 s): "
            f"{100 * h / max(1, n):.1f} %"
        )
    coll = hits["n_c >= 3 to <= 1 within 0.1 s"]
    return n_lf >= 0.95 * seeds and conf >= 0.9 * total and coll[0] >= 0.95 * coll[1]


# -- synthetic sawtooth --------------------------------------------------------------------------


def sawtooth(
    rng: np.random.Generator,
    seconds: float,
    *,
    regular: bool,
    noise: str,
    snr: float,
    smooth: int = 1,
):
    """(t, traction [N], true slip times [s], their drops [N], the slip definition's
    threshold [N]: 0.2 of the noiseless load's 5-95 % range):
    loading at ~20 pN/s with intervals of mean
    0.7 s (gamma, CV 0.5; exactly 0.7 s when ``regular``), each slip releasing 40-100 % of
    the load (80 % when regular), plus noise of std mean drop / ``snr`` (white, or red with
    a 0.1 s correlation time); ``smooth`` > 1: a moving average over that many samples (a
    slower instrument)."""
    n = int(round(seconds / DT))
    t = np.arange(1, n + 1) * DT
    load = np.zeros(n)
    slips, drops = [], []
    L, k = 5e-12, 0
    rate = 20e-12
    while k < n:
        gap = 0.7 if regular else rng.gamma(4.0, 0.7 / 4.0)
        m = max(2, int(round(gap / DT)))
        r = rate if regular else rate * rng.uniform(0.7, 1.3)
        seg = L + r * DT * np.arange(1, m + 1)
        load[k : k + m] = seg[: n - k]
        k += m
        frac = 0.8 if regular else rng.uniform(0.4, 1.0)
        L = seg[-1] * (1 - frac)
        if k < n:
            slips.append(t[k])  # the first sample after the drop
            drops.append(seg[-1] * frac)
    typical = 0.8 * 0.7 * rate if regular else 0.7 * 0.7 * rate
    sd = typical / snr
    lo, hi = np.percentile(load, [5.0, 95.0])
    eps = rng.standard_normal(n) if noise == "white" else red_noise(n, 0.1, DT, rng)
    v = -(load + sd * eps)
    if smooth > 1:  # causal: the value at t[j] averages the samples up to j
        v = np.convolve(v, np.ones(smooth) / smooth, mode="valid")
        t = t[smooth - 1 :]
    return t, v, np.array(slips), np.array(drops), 0.2 * (hi - lo)


def synthetic(runs: int, rng: np.random.Generator) -> bool:
    rule = Rule()
    no_step = Rule(min_slips=10**9)  # the rule without the load-and-fail step
    p = load_params("stochastic_cycles")[0]
    ok = True
    print(f"synthetic sawtooth + noise, {runs} x 20 s each (slips known):")
    for regular, noise, snr, smooth in (
        (False, "white", 20, 1),
        (False, "red", 20, 1),
        (False, "white", 20, 3),
        (False, "white", 10, 1),
        (False, "red", 10, 1),
        (True, "white", 20, 1),
    ):
        rec_hits = prec_hits = n_true = n_det = n_lf = n_sus_old = big_hits = n_big = 0
        dt_err = []
        for _ in range(runs):
            t, v, true, drops, threshold = sawtooth(
                rng, 20.0, regular=regular, noise=noise, snr=snr, smooth=smooth
            )
            sig = {"x_c": v / (2 * p.kappa_c), "traction": v}  # x_c: any; n_c = 2
            seg = analyse(t, sig, p, model=None, predict_=False)
            n_lf += seg.observed_class == LF
            if regular:
                old = analyse(t, sig, p, model=None, predict_=False, rule=no_step)
                n_sus_old += old.observed_class == "sustained_oscillation"
            m = true >= seg.analysed_from + 0.05
            true, drops = true[m], drops[m]
            det = seg.slips.times
            tol = 0.02 + smooth * DT
            found_ = near(true, det, tol)
            rec_hits += int(found_.sum())
            big = drops >= threshold  # slips by the definition (>= 0.2 of the load range)
            big_hits += int(found_[big].sum())
            n_big += int(big.sum())
            prec_hits += int(near(det, true, tol).sum())
            n_true += true.size
            n_det += det.size
            if det.size and true.size:
                j = np.clip(np.searchsorted(true, det), 1, true.size - 1)
                err = np.where(
                    np.abs(true[j] - det) < np.abs(true[j - 1] - det),
                    det - true[j],
                    det - true[j - 1],
                )
                dt_err += list(err[np.abs(err) <= tol])
        name = f"{'regular' if regular else 'irregular'}, {noise} noise, drop/noise {snr}" + (
            f", {smooth}-sample average" if smooth > 1 else ""
        )
        rec_ = rec_hits / max(1, n_true)
        rec_big = big_hits / max(1, n_big)
        prec = prec_hits / max(1, n_det)
        extra = (
            f"; without the load-and-fail step: sustained_oscillation {n_sus_old}/{runs}"
            if regular
            else ""
        )
        print(
            f"  {name:52s} load_and_fail {n_lf}/{runs}; recall {100 * rec_big:.1f} % of the "
            f"drops >= 0.2 of the load range ({100 * rec_:.1f} % of all), precision "
            f"{100 * prec:.1f} %, time error {1e3 * np.mean(np.abs(dt_err)) if dt_err else 0:.1f}"
            f" ms{extra}"
        )
        if snr >= 20:  # the detection limit: drops of >= ~9 white-noise sd (z = 6 on diff)
            ok &= n_lf >= 0.95 * runs and rec_big >= 0.95 and prec >= 0.95
    # the detector alone on a clean regular sawtooth: every slip, exactly
    t, v, true, _, _ = sawtooth(rng, 20.0, regular=True, noise="white", snr=1e9)
    sl = detect_slips(t, v, rule)
    exact = sl.count == true.size and np.allclose(sl.times, true, atol=1e-9)
    print(
        f"  clean regular sawtooth: {sl.count} of {true.size} slips, at the true times: "
        f"{exact}; frequency {sl.frequency_hz:.4g} Hz (1 / 0.7 s = {1 / 0.7:.4g}), "
        f"period CV {sl.period_cv:.2g}"
    )
    return bool(ok and exact)


# -- not found -------------------------------------------------------------------------------------


def upper95(k: int, n: int) -> float:
    """One-sided 95 % upper bound of a rate seen k times in n (Clopper-Pearson)."""
    from scipy.stats import beta

    return 1.0 if k >= n else float(beta.ppf(0.95, k + 1, n - k))


def not_found(seeds: int, fp_seeds: int, runs: int, rng: np.random.Generator, quick: bool) -> bool:
    ok = True
    P = Params()
    n = int(20.0 / DT)
    t = np.arange(1, n + 1) * DT
    total = 0
    for tau in (0.05, 0.1, 0.2, 0.5):
        c = 0
        for _ in range(runs):
            e = red_noise(n, tau, DT, rng)
            sig = {"x_c": -6e-8 + 1e-8 * e, "traction": -2e-11 + 5e-12 * e}
            c += analyse(t, sig, P, model=None, predict_=False).observed_class == LF
        total += c
        print(f"red noise tau = {tau:g} s, {runs} x 20 s: load_and_fail {c}/{runs}")
        ok &= c <= 0.02 * runs
    print(
        f"  red noise in all: {total}/{4 * runs} (95 % upper bound "
        f"{100 * upper95(total, 4 * runs):.1f} %)"
    )
    for name, p, m in (
        ("Table 1 (N_c = 10, v_u = v0)", Params(N_c=10, v_u=P.v0), fp_seeds),
        ("N_c = 4, v_u = 2 v0", Params(N_c=4, v_u=2 * P.v0), seeds),
        ("N_c = 30, v_u = 0.1 um/s", Params(N_c=30, v_u=0.1e-6), seeds),
    ):
        t0 = time.perf_counter()
        cls = [analyse(*kernel_segment(p, 2000 + k, 20.0), p).observed_class for k in range(m)]
        c = sum(x == LF for x in cls)
        print(
            f"stochastic kernel, {name}, {m} seeds x 20 s: load_and_fail {c}/{m} (95 % upper "
            f"bound {100 * upper95(c, m):.1f} %; classes {sorted({str(x) for x in cls})}) "
            f"[{time.perf_counter() - t0:.1f} s]"
        )
        ok &= c <= 0.02 * m
    ok &= _mean_field(runs, rng, quick)
    return ok


def _mean_field(runs: int, rng: np.random.Generator, quick: bool) -> bool:
    from mc_ros.sim import MeanFieldSimulator

    p = load_params("meanfield_limit_cycle")[0]
    total = 40.0 if quick else 80.0
    t0 = time.perf_counter()
    s = MeanFieldSimulator(p, sample_period=DT).advance(total)
    sig_all = {r: getattr(s, r) for r in ROLES}
    windows = [(a, a + 20.0) for a in np.arange(0.0, total - 19.9, 5.0)]
    c = 0
    for a, b in windows:
        m = (s.t > a) & (s.t <= b)
        c += (
            analyse(
                s.t[m] - a, {r: v[m] for r, v in sig_all.items()}, p, model="meanfield"
            ).observed_class
            == LF
        )
    print(
        f"mean-field limit cycle (config/meanfield_limit_cycle.yaml), {len(windows)} windows "
        f"of 20 s: load_and_fail {c}/{len(windows)} [{time.perf_counter() - t0:.1f} s]"
    )
    ok = c == 0
    m = (s.t > 0) & (s.t <= 20.0)
    for snr in (10.0, 1.0):
        c = 0
        for _ in range(runs):
            sig = {}
            for r, v in sig_all.items():
                v = v[m]
                sig[r] = v + np.std(v) / np.sqrt(snr) * rng.standard_normal(v.size)
            c += analyse(s.t[m], sig, p, model="meanfield").observed_class == LF
        print(
            f"mean-field limit cycle + white noise at power SNR {snr:g}, {runs} x 20 s: "
            f"load_and_fail {c}/{runs}"
        )
        ok &= c <= 0.02 * runs
    return ok


# -- the ensemble, the population theory -----------------------------------------------


def ensemble(seeds: int) -> None:
    p = load_params("stochastic_cycles")[0]
    for seconds in (20.0, 120.0):
        t, sig = kernel_segment(p, 3000, seconds)
        t0 = time.perf_counter()
        seg = analyse(t, sig, p, ensemble=True, ensemble_budget_s=60.0)
        ens = seg.predicted_stochastic
        print(
            f"ensemble of a {seconds:g} s default segment: {ens['runs_finished']} runs in "
            f"{ens['wall_time_s']:.2f} s (analysis with it {time.perf_counter() - t0:.2f} s)"
        )
    agree = 0
    for k in range(seeds):
        seg = analyse(
            *kernel_segment(p, 4000 + k, 20.0),
            p,
            seed=4000 + k,
            ensemble=True,
            ensemble_budget_s=60.0,
        )
        agree += bool(seg.agrees_stochastic)
    print(
        f"default node, {seeds} seeds x 20 s (each with its own ensemble): "
        f"agrees_stochastic {agree}/{seeds} (95 % expected)"
    )
    _false_disagreement(p, 120)


def _false_disagreement(p: Params, sessions: int) -> None:
    """The rate at which a kernel session falls outside agrees_stochastic's intervals, by
    resampling ``sessions`` sessions: ensembles of n, one more as the recording."""
    from mc_ros.offline.analysis.ensemble import FALSE_DISAGREEMENT, prediction_interval

    vals = []
    for k in range(sessions):
        seg = analyse(*kernel_segment(p, 9000 + k, 20.0), p, predict_=False)
        vals.append(
            [
                seg.stats["n_m"].mean,
                seg.stats["n_c"].mean,
                seg.stats["traction"].mean,
                seg.slips.frequency_hz,
            ]
        )
    V = np.array(vals)
    rng = np.random.default_rng(1)
    level = 1 - FALSE_DISAGREEMENT / (V.shape[1] + 1)  # the quantities and the class
    for n in (4, 8, 16):
        bad, draws = 0, 2000
        for _ in range(draws):
            idx = rng.choice(sessions, n + 1, replace=False)
            ens, obs = V[idx[:-1]], V[idx[-1]]
            for q in range(V.shape[1]):
                spread = {"n": n, "mean": ens[:, q].mean(), "std": ens[:, q].std(ddof=1)}
                interval = prediction_interval(spread, level)
                assert interval is not None  # n >= 2 runs
                lo, hi = interval
                if not lo <= obs[q] <= hi:
                    bad += 1
                    break
        print(
            f"  false disagreement of a kernel session with an ensemble of {n} runs "
            f"(resampling {sessions} sessions): {100 * bad / draws:.1f} % (nominal "
            f"{100 * FALSE_DISAGREEMENT:.0f} %)"
        )


def population(seeds: int) -> None:
    from mc_ros.offline.analysis import population as pop

    if not pop.available()[0]:
        print(f"population: {pop.available()[1]}")
        return
    P = Params()
    slow: dict[str, Any] = dict(omega_a=5.0, omega_d0=5.0)
    points = (
        ("Table 1 N_c = 10, v_u = v0", Params(N_c=10, v_u=P.v0)),
        ("Table 1 N_c = 4, v_u = 2 v0", Params(N_c=4, v_u=2 * P.v0)),
        ("slow motors N_c = 10, v_u = 0.5 um/s", Params(N_c=10, v_u=0.5e-6, **slow)),
        ("node default", load_params("stochastic_cycles")[0]),
    )
    worst = {q: 0.0 for q in pop.S1_DEVIATION}
    for name, p in points:
        pred, why = pop.predict_population(p)
        if pred is None or not pred.get("fixed_point"):
            print(f"population at {name}: {why or 'no fixed point'}")
            continue
        fp = pred["fixed_point"]
        runs = [kernel_segment(p, 5000 + k, 65.0) for k in range(8)]
        parts = []
        for q in pop.S1_DEVIATION:
            m = np.array([np.mean(sig[q][t > 5.0]) for t, sig in runs])
            rel, se = m.mean() / fp[q] - 1, m.std(ddof=1) / np.sqrt(m.size) / abs(fp[q])
            worst[q] = max(worst[q], abs(rel) + 2 * se)
            parts.append(f"{q} {100 * rel:+.1f} +- {100 * se:.1f} %")
        print(
            f"kernel (s = 1, 8 x 60 s) vs population at {name} (phase {pred['phase']}): "
            + ", ".join(parts)
        )
    print(
        "population: largest |deviation| + 2 SE at s = 1: "
        + ", ".join(f"{q} {100 * v:.1f} %" for q, v in worst.items())
        + f" (S1_DEVIATION in use: {pop.S1_DEVIATION})"
    )
    p = load_params("stochastic_cycles")[0]
    agree = sum(
        bool(analyse(*kernel_segment(p, 6000 + k, 20.0), p, seed=6000 + k).agrees_population)
        for k in range(seeds)
    )
    print(f"default node, {seeds} seeds x 20 s: agrees_population {agree}/{seeds}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--seeds",
        type=int,
        default=40,
        help="kernel seeds of the default node and the paper's points (>= 20)",
    )
    ap.add_argument(
        "--fp-seeds",
        type=int,
        default=100,
        help="kernel seeds of the Table 1 sessions (false positives)",
    )
    ap.add_argument("--runs", type=int, default=50, help="noise realisations per case")
    ap.add_argument("--seed", type=int, default=0, help="of the synthetic noise")
    ap.add_argument("--quick", action="store_true", help="fewer realisations (a smoke run)")
    ap.add_argument(
        "--population",
        action="store_true",
        help="also measure the population theory against the kernel",
    )
    a = ap.parse_args(argv)
    rng = np.random.default_rng(a.seed)
    runs = 10 if a.quick else a.runs
    seeds = min(a.seeds, 5) if a.quick else a.seeds
    t0 = time.perf_counter()
    ok = found(seeds)
    ok &= synthetic(max(10, runs // 2), rng)
    ok &= not_found(seeds, min(a.fp_seeds, 10) if a.quick else a.fp_seeds, runs, rng, a.quick)
    ensemble(max(4, seeds // 2))
    if a.population:
        population(max(4, seeds // 2))
    print(
        f"SUMMARY load_and_fail rates: {'PASS' if ok else 'FAIL'} "
        f"[{time.perf_counter() - t0:.0f} s]"
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
