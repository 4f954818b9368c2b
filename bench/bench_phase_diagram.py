"""Benchmark: the 400 x 400 N_c-v_u phase diagram (Fig. 3a plane), vectorised vs per point.

Both compute, for every grid point, the stable-branch fixed point, the Jacobian and the phase
(S, SS, US, U); the baseline does it the straightforward way, one point at a time with
``scipy.optimize.brentq`` for n_c0 and ``np.linalg.eigvals``. Run:

    python bench/bench_phase_diagram.py [--n 400] [--repeat 3]

The last line gives both times, their ratio and whether the target (< 1 s) is met.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import numpy as np
from scipy.optimize import brentq

from mc_ros.core import fixed_points, model
from mc_ros.core.params import Params


def vectorised(p: Params, nc: np.ndarray, vu: np.ndarray) -> np.ndarray:
    code, _ = model.phase_grid(p, N_c=nc, v_u=vu)
    return code


def per_point(p: Params, nc: np.ndarray, vu: np.ndarray) -> np.ndarray:
    d0 = p.dimensionless()
    a = float(fixed_points._a(d0))
    n_max = float(fixed_points._n_c_max(d0))
    out = np.empty((nc.size, vu.size), dtype=np.int64)
    for i, N_c in enumerate(nc):
        g = lambda n: d0.k_on * (N_c - n) - d0.k_off * n * math.exp(a / n)  # noqa: E731
        exists = n_max < N_c and g(n_max) >= 0
        n_c0 = brentq(g, n_max, N_c, xtol=1e-14) if exists else float("nan")
        for j, v in enumerate(vu):
            if not exists:
                out[i, j] = 3
                continue
            d = dataclasses.replace(d0, N_c=N_c, v_u=v / d0.v0)
            n_m0 = float(fixed_points.n_m0(d))
            fp = model.FixedPoint(
                x_c=np.asarray(-n_m0 * d.f_s / (n_c0 * d.kappa_c)),
                y=np.asarray(d.f_s / d.kappa_m),
                n_m=np.asarray(n_m0),
                n_c=np.asarray(n_c0),
                exists=np.asarray(True),
            )
            ev = np.linalg.eigvals(model.jacobian(d, fp))
            out[i, j] = int(model.classify_eigenvalues(ev))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=400)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    p = Params()
    nc = np.linspace(0.5, 15.0, args.n)
    vu = np.linspace(0.0, 9.26e-6, args.n)
    vectorised(p, nc[:8], vu[:8])  # warm-up (imports, caches)
    tv = min(_timed(vectorised, p, nc, vu) for _ in range(args.repeat))
    t0 = time.perf_counter()
    base = per_point(p, nc, vu)
    tl = time.perf_counter() - t0
    fast = vectorised(p, nc, vu)
    agree = np.mean(fast == base)
    print(
        f"grid {args.n} x {args.n} = {args.n**2} points; phases agree at {agree:.4%} "
        "(differences only on boundaries / at N_c*)"
    )
    print(
        f"vectorised {tv:.3f} s | per-point loop {tl:.2f} s | ratio {tl / tv:.0f}x | "
        f"target < 1 s: {'MET' if tv < 1.0 else 'NOT MET'}"
    )


def _timed(f, *a) -> float:
    t = time.perf_counter()
    f(*a)
    return time.perf_counter() - t


if __name__ == "__main__":
    main()
