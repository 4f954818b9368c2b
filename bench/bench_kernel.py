#!/usr/bin/env python3
"""Benchmark of the stochastic kernel against a straightforward NumPy implementation.

Runs in one process, side by side, at the Table-1 defaults with N_c = 10 and v_u = 1 v0
(v0 = Params().v0), at the default accuracy setting (max_step, see mc_ros.sim.stochastic):

* the numba kernel (mc_ros.sim.kernel via mc_ros.sim.StochasticSimulator): real-time factor
  (simulated seconds per wall second, numba compile time excluded and reported separately),
  events and stops per second;
* ``NumpyReference`` below: the *same scheme* (rates frozen for at most max_step, exact
  Ornstein-Uhlenbeck filament between stops, Gillespie event choice), written per molecule with
  NumPy arrays the straightforward way (state array per molecule, vectorised rate evaluation,
  cumulative sum and searchsorted for the event);
* cost growth of the kernel with N_m and N_c (10x each).

The last line is the verdict: kernel and NumPy real-time factors, their ratio, and whether the
bars (>= 300x real time on one core, >= 50x the NumPy baseline) are met.

Usage: python bench/bench_kernel.py [--duration S] [--numpy-duration S]
numba compiles into a temporary cache directory here, so the compile time is real.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("NUMBA_CACHE_DIR", tempfile.mkdtemp(prefix="mc_ros_bench_numba_"))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from mc_ros.core.params import Params  # noqa: E402
from mc_ros.sim import DEFAULT_MAX_STEP, StochasticSimulator  # noqa: E402

EVENT_KEYS = (
    "motor_attach",
    "motor_detach",
    "step_forward",
    "step_back",
    "clutch_attach",
    "clutch_detach",
)


class NumpyReference:
    """The kernel's scheme, per molecule, in plain NumPy (for the benchmark only)."""

    def __init__(self, p: Params, seed: int, max_step: float):
        self.p = p
        self.max_step = max_step
        self.rng = np.random.default_rng(seed)
        self.m_att = np.zeros(int(p.N_m), dtype=bool)
        self.m_y = np.zeros(int(p.N_m))
        self.c_att = np.zeros(int(p.N_c), dtype=bool)
        self.c_x = np.zeros(int(p.N_c))
        self.events = 0
        self.stops = 0

    def rates(self):
        p = self.p
        y, x = self.m_y, self.c_x
        f = p.kappa_m * y
        v = np.where(f <= 0, p.v_u, np.where(f <= p.f_s, p.v_u * (1 - f / p.f_s), -p.v_b))
        step = np.where(self.m_att, np.abs(v) / p.sigma, 0.0)
        detach = np.where(
            self.m_att, p.omega_d0 * np.exp(np.minimum(p.kappa_m * np.abs(y) / p.f_d, 50.0)), 0.0
        )
        m_on = np.where(self.m_att, 0.0, p.omega_a)
        c_off = np.where(
            self.c_att, p.k_off * np.exp(np.minimum(p.kappa_c * np.abs(x) / p.F_b, 50.0)), 0.0
        )
        c_on = np.where(self.c_att, 0.0, p.k_on)
        return np.concatenate([m_on, detach, step, c_on, c_off]), np.sign(v)

    def run(self, duration: float) -> None:
        p = self.p
        N_m, N_c = self.m_att.size, self.c_att.size
        remaining = duration
        while remaining > 0:
            self.stops += 1
            r, direction = self.rates()
            total = r.sum()
            tau = self.rng.standard_exponential() / total if total > 0 else math.inf
            dt = min(remaining, self.max_step)
            fire = tau < dt
            if fire:
                dt = tau
            # exact Ornstein-Uhlenbeck move of the filament
            K = p.kappa_m * self.m_att.sum() + p.kappa_c * self.c_att.sum()
            F = -p.kappa_m * self.m_y[self.m_att].sum() - p.kappa_c * self.c_x[self.c_att].sum()
            xi = self.rng.standard_normal()
            if K > 0:
                oma = -math.expm1(-K * dt / p.Gamma)
                du = F / K * oma + math.sqrt(p.kBT / K * oma * (2 - oma)) * xi
            else:
                du = math.sqrt(2 * p.kBT * dt / p.Gamma) * xi
            self.m_y[self.m_att] += du
            self.c_x[self.c_att] += du
            remaining = remaining - dt if (fire or dt < remaining) else 0.0
            if not fire:
                continue
            self.events += 1
            cum = np.cumsum(r)
            e = min(int(np.searchsorted(cum, self.rng.random() * total, side="right")), r.size - 1)
            block, i = (
                divmod(e, N_m) if e < 3 * N_m else (3 + (e - 3 * N_m) // N_c, (e - 3 * N_m) % N_c)
            )
            if block == 0:
                self.m_att[i] = True
                self.m_y[i] = 0.0
            elif block == 1:
                self.m_att[i] = False
            elif block == 2:
                self.m_y[i] += p.sigma * direction[i]
            elif block == 3:
                self.c_att[i] = True
                self.c_x[i] = 0.0
            else:
                self.c_att[i] = False


def time_kernel(p: Params, duration: float, warmup: float = 1.0, seed: int = 1):
    sim = StochasticSimulator(p, seed=seed)
    sim.advance(warmup)
    c0 = sim.counters
    t0 = time.perf_counter()
    sim.advance(duration)
    wall = time.perf_counter() - t0
    c1 = sim.counters
    events = sum(c1[k] - c0[k] for k in EVENT_KEYS)
    stops = c1["stops"] - c0["stops"]
    return duration / wall, events / wall, stops / wall, events / duration, wall / stops


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--duration",
        type=float,
        default=60.0,
        help="simulated seconds for the kernel at the benchmark point [s]",
    )
    ap.add_argument(
        "--numpy-duration",
        type=float,
        default=2.0,
        help="simulated seconds for the NumPy baseline [s]",
    )
    args = ap.parse_args(argv)

    base = Params()
    p = base.replace(N_c=10.0, v_u=base.v0)
    print(
        f"benchmark point: Table-1 defaults with N_c = 10, v_u = v0 = {base.v0:.6g} m/s; "
        f"max_step = {DEFAULT_MAX_STEP:g} s; numba cache dir {os.environ['NUMBA_CACHE_DIR']}"
    )

    t0 = time.perf_counter()
    StochasticSimulator(p, seed=0).advance(0.001)
    compile_s = time.perf_counter() - t0
    print(f"numba compile (first call, fresh cache): {compile_s:.2f} s (excluded below)")

    rtf, eps, sps, ev_per_sim_s, wall_per_stop = time_kernel(p, args.duration)
    print(
        f"kernel: {rtf:.0f}x real time, {eps:.3g} events/s, {sps:.3g} stops/s "
        f"({ev_per_sim_s:.0f} events per simulated s, {wall_per_stop * 1e9:.0f} ns per stop)"
    )

    ref = NumpyReference(p, seed=1, max_step=DEFAULT_MAX_STEP)
    ref.run(0.2)  # warm-up
    e0, s0 = ref.events, ref.stops
    t0 = time.perf_counter()
    ref.run(args.numpy_duration)
    wall = time.perf_counter() - t0
    rtf_np = args.numpy_duration / wall
    print(
        f"numpy reference: {rtf_np:.2f}x real time, {(ref.events - e0) / wall:.3g} events/s, "
        f"{(ref.stops - s0) / wall:.3g} stops/s "
        f"({wall / (ref.stops - s0) * 1e6:.1f} us per stop)"
    )

    print("cost growth of the kernel (same point, counts scaled):")
    for label, q in (
        ("N_m x10", p.replace(N_m=10 * p.N_m)),
        ("N_c x10", p.replace(N_c=10 * p.N_c)),
        ("N_m x10, N_c x10", p.replace(N_m=10 * p.N_m, N_c=10 * p.N_c)),
    ):
        dur = max(args.duration / 20, 1.0)
        r, e, s, ev, wps = time_kernel(q, dur)
        print(
            f"  {label:17s}: {r:8.1f}x real time ({rtf / r:5.1f}x the cost), "
            f"{ev:8.0f} events per simulated s, {wps * 1e9:6.0f} ns per stop"
        )

    ratio = rtf / rtf_np
    ok = rtf >= 300 and ratio >= 50
    print(
        f"RESULT kernel {rtf:.0f}x real time, numpy {rtf_np:.2f}x real time, ratio {ratio:.0f}x; "
        f"bars (>= 300x real time, >= 50x numpy): {'MET' if ok else 'NOT MET'}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
