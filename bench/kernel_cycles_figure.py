#!/usr/bin/env python3
"""Figure: where the stochastic traction visibly cycles (docs/figures/kernel_cycles.png).

Three stochastic runs (seed 3, 30 s after a 5 s transient), traction [pN] with the attached
clutch count on a second axis, and the traction power spectra:

(a) Table 1 rates (N_c = 4, v_u = 2 v0, the mean-field Fig. 3a limit-cycle point): noise
    around a mean, no cycle;
(b) slow motor kinetics omega_a = omega_d0 = 5 /s, v_u = 0.1 um/s, N_c = 4: slow,
    irregular load-and-fail;
(c) the sim_node default config/stochastic_cycles.yaml (as (b) with v_u = 0.5 um/s):
    a clear ~0.4 Hz load-and-fail sawtooth.

Usage: python bench/kernel_cycles_figure.py [--out docs/figures/kernel_cycles.png]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.signal import welch  # noqa: E402

from mc_ros.core.params import Params, load_params  # noqa: E402
from mc_ros.core.stats import cycle_frequency, spectral_peak  # noqa: E402
from mc_ros.sim import StochasticSimulator  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "figures" / "kernel_cycles.png"))
    ap.add_argument("--duration", type=float, default=30.0)
    args = ap.parse_args(argv)
    t1 = Params()
    default, _ = load_params("stochastic_cycles")
    cases = [
        ("(a) Table 1 rates: N_c = 4, v_u = 2 v0 = 1.23 um/s", t1),
        (
            "(b) omega_a = omega_d0 = 5 /s, v_u = 0.1 um/s, N_c = 4",
            t1.replace(omega_a=5.0, omega_d0=5.0, v_u=0.1e-6),
        ),
        ("(c) sim_node default (stochastic_cycles): as (b) with v_u = 0.5 um/s", default),
    ]
    fig, axes = plt.subplots(
        len(cases), 2, figsize=(11, 7.5), gridspec_kw={"width_ratios": [3.2, 1]}
    )
    for row, (title, p) in zip(axes, cases):
        sim = StochasticSimulator(p, seed=3)
        sim.advance(5.0)
        s = sim.advance(args.duration)
        tr = s.traction * 1e12
        ax = row[0]
        ax.plot(s.t, tr, lw=0.6, color="C0")
        ax.set_ylabel("traction [pN]", color="C0")
        ax2 = ax.twinx()
        ax2.step(s.t, s.n_c, where="post", lw=0.6, color="C3", alpha=0.6)
        ax2.set_ylabel("n_c", color="C3")
        ax2.set_ylim(-0.2, p.N_c + 0.5)
        f_pk, q = spectral_peak(tr, sim.sample_period, segment=10.0, f_min=0.05)
        fc = cycle_frequency(tr, sim.sample_period)
        ax.set_title(
            f"{title}\nmean {tr.mean():.1f} pN, CV {tr.std() / abs(tr.mean()):.2f}, "
            f"cycles {fc:.2f} Hz, spectral peak {f_pk:.2f} Hz (Q {q:.1f})",
            fontsize=9,
        )
        f, P = welch(tr - tr.mean(), fs=1 / sim.sample_period, nperseg=int(10 / sim.sample_period))
        row[1].loglog(f[1:], P[1:], lw=0.8)
        row[1].set_xlim(0.08, 50)
        row[1].set_ylabel("PSD [pN^2/Hz]")
    axes[-1][0].set_xlabel("t [s]")
    axes[-1][1].set_xlabel("f [Hz]")
    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
