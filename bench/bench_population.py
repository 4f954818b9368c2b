"""Speed of the population model (not a timed test): one point (all steady states
and the 8 rightmost eigenvalues) at the validation points, and an N_c-v_u diagram (Table 1,
N_c 1-40, v_u 0.1-10 v0) on two processes with the progress bar.

    python bench/bench_population.py            # points + 50 x 50 diagram (~3-5 min)
    python bench/bench_population.py --n 10     # a 10 x 10 diagram
    python bench/bench_population.py --n 0      # points only

Targets: < 0.5 s a point, < 5 min for 50 x 50 on the 2-core machine. Prints the load average
(the machine is shared: times scale with it).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one BLAS thread, as the diagram's workers

import numpy as np  # noqa: E402

from mc_ros.core import population as P  # noqa: E402
from mc_ros.core.params import Params, load_params  # noqa: E402
from mc_ros.util.progress import Progress  # noqa: E402


def points() -> dict[str, Params]:
    p0 = Params()
    slow = p0.replace(omega_a=5.0, omega_d0=5.0)
    return {
        "table1_Nc10_v0": p0.replace(N_c=10.0, v_u=p0.v0),
        "table1_Nc4_2v0": p0.replace(N_c=4.0, v_u=2 * p0.v0),
        "slow_Nc10_0.5um": slow.replace(N_c=10.0, v_u=0.5e-6),
        "node_default": load_params("stochastic_cycles")[0],
    }


def bench_points() -> None:
    P.analyse(Params())  # imports, caches
    for name, p in points().items():
        c0, w0 = time.process_time(), time.perf_counter()
        a = P.analyse(p)
        print(
            f"  {name:18s} cpu {time.process_time() - c0:.3f} s  wall "
            f"{time.perf_counter() - w0:.3f} s  phase {a['phase']}"
        )


def bench_diagram(n: int, processes: int) -> None:
    p = Params()
    bar = Progress(n * n, "always", unit="points", digits=0)
    t0 = time.perf_counter()
    try:
        d = P.phase_diagram(
            p,
            np.geomspace(1, 40, n),
            np.geomspace(0.1, 10, n) * p.v0,
            processes=processes,
            progress=bar.update,
        )
    finally:
        bar.close()
    dt = time.perf_counter() - t0
    ph, cnt = np.unique(d["phase"].astype(str), return_counts=True)
    print(
        f"  {n} x {n} Table 1 diagram on {processes} processes: {dt:.1f} s wall "
        f"({dt / (n * n):.3f} s a point); phases {dict(zip(ph.tolist(), cnt.tolist()))}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=50, help="diagram points per axis (0: none)")
    ap.add_argument("--processes", type=int, default=2)
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print("one point (steady states + 8 rightmost eigenvalues):")
    bench_points()
    if args.n > 0:
        bench_diagram(args.n, args.processes)
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
