#!/usr/bin/env python3
"""How often mc_analyze calls noise an oscillation, and how often it finds a real one.

Not a test (a statistical measurement; the numbers go into docs/analysis.md). For x_c made of

* red noise alone (Ornstein-Uhlenbeck, correlation times ``--taus``), and
* a sinusoid (``--freqs``) plus red noise (correlation time 0.02 s) at power SNRs ``--snrs``,

sampled at 200 Hz for each segment length in ``--lengths`` [s], ``--runs`` realisations each,
it counts the classes of ``mc_ros.analyze`` (no prediction, default transient) under
the current rule and, side by side, under the baseline rule without the cycle-dependent
coherence requirement (``Rule(coherence_cycles=0)``, the rule before it existed).

    python bench/analysis_false_positives.py [--runs 50] [--seed 0]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from mc_ros.core import stats as sim_stats  # noqa: E402
from mc_ros.core.params import Params  # noqa: E402
from mc_ros.offline.analysis import Rule, analyze, recording_from_arrays  # noqa: E402

FS = 200.0  # [Hz]
SUSTAINED, DECAYING = "sustained_oscillation", "decaying_oscillation"


def red_noise(n: int, tau: float, rng: np.random.Generator) -> np.ndarray:
    return sim_stats.red_noise(n, tau, 1.0 / FS, rng)


def classes(x: np.ndarray, rules: list[Rule]) -> list[str | None]:
    t = np.arange(1, x.size + 1) / FS
    rec = recording_from_arrays(t, {"x_c": -6e-8 + 1e-8 * x}, params=Params())
    return [
        analyze(rec, rule=r, predict_=False, limit_cycle=False).segments[0].observed_class
        for r in rules
    ]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=50, help="realisations per case (default 50)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--lengths", type=float, nargs="+", default=[5.0, 10.0, 30.0])
    ap.add_argument("--taus", type=float, nargs="+", default=[0.05, 0.1, 0.2, 0.5])
    ap.add_argument("--freqs", type=float, nargs="+", default=[2.0, 7.0])
    ap.add_argument("--snrs", type=float, nargs="+", default=[0.3, 1.0])
    ap.add_argument(
        "--coherence-cycles",
        type=float,
        default=Rule().coherence_cycles,
        help="Rule.coherence_cycles of the current rule (default: the shipped one)",
    )
    a = ap.parse_args(argv)
    rng = np.random.default_rng(a.seed)
    rules = [Rule(coherence_cycles=a.coherence_cycles), Rule(coherence_cycles=0.0)]
    fp_now = fp_base = cases = 0
    print(f"{'case':38s} {'sustained now':>14s} {'baseline':>9s} {'decaying now':>13s}")
    for T in a.lengths:
        n = int(T * FS)
        for tau in a.taus:
            got = [classes(red_noise(n, tau, rng), rules) for _ in range(a.runs)]
            s_now = sum(g[0] == SUSTAINED for g in got)
            s_base = sum(g[1] == SUSTAINED for g in got)
            d_now = sum(g[0] == DECAYING for g in got)
            fp_now, fp_base, cases = fp_now + s_now, fp_base + s_base, cases + a.runs
            print(
                f"noise T={T:4.0f} s tau={tau:<5g}             {s_now:>6d}/{a.runs:<7d}"
                f"{s_base:>4d}/{a.runs:<4d} {d_now:>6d}/{a.runs}"
            )
    for T in a.lengths:
        n = int(T * FS)
        t = np.arange(1, n + 1) / FS
        for f in a.freqs:
            for snr in a.snrs:
                got = []
                for _ in range(a.runs):
                    sig = np.sqrt(2 * snr) * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
                    got.append(classes(sig + red_noise(n, 0.02, rng), rules))
                s_now = sum(g[0] == SUSTAINED for g in got)
                s_base = sum(g[1] == SUSTAINED for g in got)
                print(
                    f"{f:g} Hz + noise T={T:4.0f} s SNR={snr:<4g} ({f * T:4.0f} cycles)"
                    f"{s_now:>4d}/{a.runs:<7d}{s_base:>4d}/{a.runs}"
                )
    print(
        f"RESULT noise called sustained: {fp_now}/{cases} now, {fp_base}/{cases} baseline "
        f"(ratio {fp_now / max(fp_base, 1):.2f})"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
