#!/usr/bin/env python3
"""Speed of mc_analyze on a 1-hour, 200 Hz recording of all topics.

Not a test. Builds (once; ``--keep DIR`` reuses it) a bag as sim_node records it: the six sample
topics at 200 Hz for ``--seconds`` (default 3600) -- a 7 Hz limit-cycle-like x_c, y, n_m, n_c,
traction with noise, one ``/parameter_events`` change of v_u half-way -- and measures, side by
side on the same file (best of ``--repeat``):

* the mcap library's own ``iter_messages`` over the file (no decoding, file order: its
  fastest mode; the reference);
* ``mc_ros.load_recording`` (read_bag + topic mapping + arrays), target <= 1.5 x;
* ``mc_ros.analyze`` of the loaded arrays (statistics of five signals per segment,
  classification, linear prediction and the mean-field limit cycle, i.e. one ODE
  integration per limit-cycle segment, in a background thread beside the statistics),
  target < 5 s, without the stochastic ensemble (``ensemble=False``, ``mc_analyze
  --no-ensemble``); the first repeat runs with an empty prediction cache (cold), later ones
  warm;
* unless ``--no-ensemble``: once more with the stochastic ensemble (its default budget), and
  the extra time it took;
* unless ``--no-stochastic``: a 30 s recording of the node's default (the stochastic kernel,
  written by ``record_session``): analysed without the ensemble, cold (the population model
  and its linear-noise approximation) and warm, and with the ensemble.

The last line is the summary.

    python bench/bench_analyze.py [--seconds 3600] [--keep /tmp/bench_analyze_bag] [--no-ensemble]
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

V_U0, V_U1 = 1.23475e-6, 8e-6  # N_c = 4: limit cycle (US), then a stable node (S)


def build(path: Path, seconds: float) -> Path:
    from mc_ros.bag import SessionRecorder
    from mc_ros.core.params import Params

    rate, dt = 200.0, 0.005
    p = Params(N_c=4, v_u=V_U0)
    n_total = int(round(seconds * rate))
    half = n_total // 2
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    with SessionRecorder(
        path, p, publish_rate=rate, seed=0, model="stochastic", metadata={"writer": "bench_analyze"}
    ) as sw:
        k0 = 1
        block = 200  # one second per batch: chunks interleave the topics as sim_node's do
        while k0 <= n_total:
            k = np.arange(k0, min(k0 + block, n_total + 1), dtype=np.int64)
            t = k * dt
            osc = np.where(k <= half, 1.0, 0.02)
            ph = 2 * np.pi * 7.04 * t
            n = k.size

            s = SimpleNamespace()  # a Samples-like batch
            s.k = k
            s.x_c = -6.4e-8 + osc * 1.4e-8 * np.sin(ph) + 3e-9 * rng.normal(size=n)
            s.y = 1.65e-8 + osc * 7e-9 * np.sin(ph + 1.0) + 1e-9 * rng.normal(size=n)
            s.n_m = np.maximum(0, np.round(1.7 + osc * 1.4 * np.sin(ph + 2.0) + rng.normal(size=n)))
            s.n_c = np.clip(np.round(3.5 + rng.normal(size=n)), 0, 4)
            s.traction = s.n_c * p.kappa_c * s.x_c
            s.substrate_displacement = s.traction / p.k_s
            if k0 <= half + 1 < k0 + n:
                # the change takes effect with sample half + 1
                sw.write_samples(_slice(s, 0, half + 1 - k0))
                sw.parameter_event(half + 1, changed={"v_u": V_U1})
                sw.write_samples(_slice(s, half + 1 - k0, n))
            else:
                sw.write_samples(s)
            k0 += n
    print(
        f"built {path} ({seconds:g} s, {6 * n_total + 1} messages) in "
        f"{time.perf_counter() - t0:.1f} s",
        flush=True,
    )
    return path


def _slice(s, a, b):
    o = SimpleNamespace()
    for name in ("k", "x_c", "y", "n_m", "n_c", "traction", "substrate_displacement"):
        setattr(o, name, getattr(s, name)[a:b])
    return o


def time_iter_messages(mcap_path: Path, log_time_order: bool = False) -> tuple[float, int]:
    """mcap's own reader over every message (no decoding). ``log_time_order=False`` (file
    order) is its fastest mode and the reference used."""
    from mcap.reader import make_reader

    t0 = time.perf_counter()
    n = 0
    with open(mcap_path, "rb") as f:
        for _schema, _channel, _message in make_reader(f).iter_messages(
            log_time_order=log_time_order
        ):
            n += 1
    return time.perf_counter() - t0, n


def stochastic_30s(ensemble: bool) -> str:
    """mc_analyze of a 30 s recording of the node's default (the stochastic kernel, written
    as sim_node records it by record_session and read back): without the ensemble cold (the
    population model and its linear-noise approximation computed) and warm (cached), and
    with the ensemble (its default budget). Returns the summary's part."""
    from mc_ros.core.params import load_params
    from mc_ros.offline.analysis import analyze, load_recording
    from mc_ros.offline.session import record_session

    p = load_params("stochastic_cycles")[0]
    tmp = Path(tempfile.mkdtemp(prefix="bench_analyze_30s_"))
    try:
        bag = tmp / "default30"
        record_session(bag, p, [], duration=30.0, model="stochastic", seed=7)
        rec = load_recording(bag)
        times = []
        for _ in range(2):
            t0 = time.perf_counter()
            seg = analyze(rec, ensemble=False).segments[0]
            times.append(time.perf_counter() - t0)
        line = (
            f"30 s default recording: analyze without the ensemble {times[0]:.2f} s cold "
            f"(population model + LNA), {times[1]:.2f} s warm; population verdict "
            f"{seg.agrees_population}"
        )
        if ensemble:
            t0 = time.perf_counter()
            res = analyze(rec)
            t_e = time.perf_counter() - t0
            ens = res.segments[0].predicted_stochastic or {}  # None: the ensemble did not run
            line += (
                f"; with the ensemble {t_e:.2f} s ({ens.get('runs_finished', 0)} "
                f"runs, ensemble verdict {res.segments[0].agrees_stochastic}) = "
                f"{t_e / times[1]:.1f} x warm"
            )
        print(line, flush=True)
        return f"; 30 s default: {times[1]:.2f} s warm without, " + (
            f"{t_e:.2f} s with the ensemble" if ensemble else "ensemble skipped"
        )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=3600.0)
    ap.add_argument("--keep", metavar="DIR", help="build the bag here once and reuse it")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument(
        "--no-ensemble",
        action="store_true",
        help="skip the extra measurement with the stochastic ensemble",
    )
    ap.add_argument(
        "--no-stochastic",
        action="store_true",
        help="skip mc_analyze of a 30 s recording of the node's default",
    )
    args = ap.parse_args()

    import scipy.fft  # noqa: F401 - imports are not analysis time
    import scipy.integrate  # noqa: F401
    import scipy.signal  # noqa: F401

    from mc_ros.offline.analysis import analyze, load_recording
    from mc_ros.offline.analysis import prediction as core

    tmp = None
    if args.keep:
        path = Path(args.keep)
        if not path.exists():
            build(path, args.seconds)
    else:
        tmp = Path(tempfile.mkdtemp(prefix="bench_analyze_"))
        path = build(tmp / "bag", args.seconds)
    try:
        mcap_path = next(path.glob("*.mcap"))
        size = mcap_path.stat().st_size
        t_ref, t_load, t_an, t_cold = [], [], [], None
        for i in range(args.repeat):
            tr, n = time_iter_messages(mcap_path)
            t_ref.append(tr)
            t0 = time.perf_counter()
            rec = load_recording(path)
            t_load.append(time.perf_counter() - t0)
            if i == 0:
                core._linear_cached.cache_clear()
                core._limit_cycle_cached.cache_clear()
            t0 = time.perf_counter()
            res = analyze(rec, ensemble=False)
            dt = time.perf_counter() - t0
            if i == 0:
                t_cold = dt
            else:
                t_an.append(dt)
            print(
                f"repeat {i}: iter_messages {tr:.2f} s ({n} messages, {size / 1e6:.0f} MB), "
                f"load_recording {t_load[-1]:.2f} s, analyze {dt:.2f} s"
                f"{' (cold prediction cache)' if i == 0 else ''}",
                flush=True,
            )
        for s in res.segments:
            x = s.stats["x_c"]
            print(
                f"  segment {s.index} {s.start:.1f}-{s.end:.1f} s: {s.observed_class}, "
                f"f = {x.frequency_hz:.4g} Hz, predicted {(s.predicted or {}).get('phase')}, "
                f"agrees {s.agrees}"
            )
        ref, load = min(t_ref), min(t_load)
        assert t_cold is not None  # the first repeat is the cold one
        warm = min(t_an) if t_an else t_cold
        extra = ""
        if not args.no_ensemble:
            t0 = time.perf_counter()
            res = analyze(rec)
            t_ens = time.perf_counter() - t0
            e = res.ensemble
            runs = [
                s.predicted_stochastic["runs_finished"]
                for s in res.segments
                if s.predicted_stochastic
            ]
            print(
                f"with the stochastic ensemble: analyze {t_ens:.2f} s, {e['wall_time_s']:.2f} s "
                f"of it the ensembles (budget {e['budget_s']:g} s, runs finished per segment "
                f"{runs}{'' if e['complete'] else ', budget ran out'})",
                flush=True,
            )
            extra = f"; with the ensemble +{t_ens - warm:.2f} s"
        if not args.no_stochastic:
            extra += stochastic_30s(not args.no_ensemble)
        ok = load <= 1.5 * ref and t_cold < 5.0
        print(
            f"SUMMARY {args.seconds:g} s @ 200 Hz: load {load:.2f} s = {load / ref:.2f} x "
            f"mcap iter_messages ({ref:.2f} s; target <= 1.5 x); analysis of the loaded "
            f"arrays without the ensemble {t_cold:.2f} s cold, {warm:.2f} s warm (target "
            f"< 5 s){extra}: {'PASS' if ok else 'FAIL'}"
        )
        return 0 if ok else 1
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
