#!/usr/bin/env python3
"""Mean-field vs stochastic over the N_c - v_u plane at Table-1 rates (docs/kernel.md).

For each (N_c, v_u) on a coarse grid: the stochastic kernel (10 s transient, then ``--duration``
seconds) and the mean-field ODE (linear force-velocity law, started at its fixed point
perturbed by 5 %, 20 s transient, then 20 s). Prints a Markdown table of the stationary means
(n_m, n_c, traction) of both, the traction's coefficient of variation and the oscillation
frequency: for the ODE the limit-cycle frequency (spectral peak) where it oscillates, else the
damped frequency of the linearisation (SS) or '-'; for the stochastic model the spectral peak
of the traction with its quality factor Q (peak / FWHM; Q < 2 means broad-band noise).

Usage: python bench/kernel_agreement.py [--duration 60] [--nc 2,4,10,20] [--vu 0.5,1,2,5]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from mc_ros.core.model import analyse  # noqa: E402
from mc_ros.core.params import Params  # noqa: E402
from mc_ros.core.stats import spectral_peak  # noqa: E402
from mc_ros.sim import MeanFieldSimulator, StochasticSimulator  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--nc", default="2,4,10,20")
    ap.add_argument("--vu", default="0.5,1,2,5", help="v_u in units of v0")
    ap.add_argument(
        "--base",
        default="table1",
        choices=("table1", "slow"),
        help="table1: Table 1 rates; slow: omega_a = omega_d0 = 5 /s",
    )
    args = ap.parse_args(argv)
    base = Params()
    if args.base == "slow":
        base = base.replace(omega_a=5.0, omega_d0=5.0)
    v0 = Params().v0
    print(
        "| N_c | v_u/v0 | phase | n_m MF / st | n_c MF / st | traction MF / st [pN] | "
        "CV MF / st | f MF [Hz] | f st [Hz] (Q) |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for nc in (float(x) for x in args.nc.split(",")):
        for vu in (float(x) for x in args.vu.split(",")):
            p = base.replace(N_c=nc, v_u=vu * v0)
            a = analyse(p)
            t0 = time.perf_counter()
            mf = MeanFieldSimulator(p)
            mf.advance(20.0)
            m = mf.advance(20.0)
            st = StochasticSimulator(p, seed=1)
            st.advance(10.0)
            s = st.advance(args.duration)
            tr_m, tr_s = m.traction * 1e12, s.traction * 1e12
            cv_m = tr_m.std() / max(abs(tr_m.mean()), 1e-30)
            cv_s = tr_s.std() / max(abs(tr_s.mean()), 1e-30)
            if mf.regime == "runaway":
                f_m = "runaway"
            elif cv_m > 1e-3:
                f_m = f"{spectral_peak(tr_m, mf.sample_period, segment=10.0)[0]:.2f} (LC)"
            elif a.oscillation_frequency_hz:
                f_m = f"{a.oscillation_frequency_hz:.2f} (damped)"
            else:
                f_m = "-"
            f_s, q_s = spectral_peak(tr_s, st.sample_period, segment=10.0, f_min=0.05)
            print(
                f"| {nc:g} | {vu:g} | {a.phase} | {m.n_m.mean():.2f} / {s.n_m.mean():.2f} | "
                f"{m.n_c.mean():.2f} / {s.n_c.mean():.2f} | {tr_m.mean():.2f} / "
                f"{tr_s.mean():.2f} | {cv_m:.2f} / {cv_s:.2f} | {f_m} | {f_s:.2f} ({q_s:.1f}) |",
                flush=True,
            )
            print(
                f"    ({time.perf_counter() - t0:.0f} s; stochastic regime {st.regime})",
                file=sys.stderr,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
