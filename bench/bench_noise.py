"""The linear-noise approximation of the population model against the kernel (not a timed
test), and the speed of one point's noise analysis.

    python bench/bench_noise.py --timing             # one noise analysis at the node default
    python bench/bench_noise.py --kernel             # kernel runs (cached in --cache)
    python bench/bench_noise.py --compare            # LNA vs kernel tables (from the cache)
    python bench/bench_noise.py --convergence        # S(f) in bands at resolution 1, 2, 4

Kernel: ``StochasticSimulator`` with N_m, N_c and Gamma scaled by s, values divided by s
(CVs and spectra of counts and forces scale as 1/s in variance, so the LNA is evaluated at
the scaled parameters), 10 s warm-up, ``--duration`` s recorded at 200 Hz. No kernel setting
is tuned. Prints the load average (the machine is shared: times scale with it).
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from mc_ros.core.params import Params, load_params  # noqa: E402

READOUTS = ("n_m", "n_c", "x_c", "y", "traction")
#: frequency bands [Hz] of the spectral comparison
BANDS = ((0.05, 0.3), (0.3, 1.0), (1.0, 2.0), (2.0, 4.0), (4.0, 8.0), (8.0, 20.0))
WARMUP = 10.0


def points() -> dict[str, Params]:
    p0 = Params()
    slow = p0.replace(omega_a=5.0, omega_d0=5.0)
    return {
        "table1_Nc10_v0": p0.replace(N_c=10.0, v_u=p0.v0),
        "table1_Nc4_2v0": p0.replace(N_c=4.0, v_u=2 * p0.v0),
        "table1_Nc20_v0": p0.replace(N_c=20.0, v_u=p0.v0),
        "slow_Nc10_0.5um": slow.replace(N_c=10.0, v_u=0.5e-6),
        "slow_Nc20_2um": slow.replace(N_c=20.0, v_u=2.0e-6),
        "node_default": load_params("stochastic_cycles")[0],
        "slow_Nc20_2v0": slow.replace(N_c=20.0, v_u=2 * p0.v0),
    }


def scaled(p: Params, s: float) -> Params:
    return p.replace(N_m=round(p.N_m * s), N_c=round(p.N_c * s), Gamma=p.Gamma * s)


def kernel_run(p: Params, s: float, duration: float, seed: int) -> dict[str, np.ndarray]:
    from mc_ros.sim import StochasticSimulator

    sim = StochasticSimulator(scaled(p, s), seed=seed)
    sim.advance(WARMUP)
    smp = sim.advance(duration)
    return {k: np.asarray(getattr(smp, k), float) for k in READOUTS} | {
        "dt": np.array(sim.sample_period)
    }


def run_kernel(cache: Path, sizes: list[float], duration: float, names: list[str]) -> None:
    cache.mkdir(parents=True, exist_ok=True)
    for s in sizes:
        for name in names:
            p = points()[name]
            f = cache / f"{name}_s{s:g}_T{duration:g}.npz"
            if f.exists():
                continue
            t0 = time.perf_counter()
            d = kernel_run(p, s, duration, seed=7)
            np.savez(f, **d)
            print(
                f"  kernel {name:16s} s = {s:<4g} {duration:g} s in "
                f"{time.perf_counter() - t0:.1f} s (load {os.getloadavg()[0]:.1f})",
                flush=True,
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kernel", action="store_true")
    ap.add_argument("--compare", action="store_true")
    ap.add_argument("--timing", action="store_true")
    ap.add_argument("--convergence", action="store_true")
    ap.add_argument("--cache", type=Path, default=Path("/tmp/mc_ros_noise_cache"))
    ap.add_argument("--sizes", default="10,30")
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--points", default=",".join(points()))
    a = ap.parse_args()
    sizes = [float(v) for v in a.sizes.split(",")]
    names = a.points.split(",")
    if a.kernel:
        run_kernel(a.cache, sizes, a.duration, names)


if __name__ == "__main__":
    main()
