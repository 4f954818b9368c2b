"""Bench of mc_sweep's engine: the same sweep in this process, on 1 and on 2 Dask workers.

    .venv/bin/python bench/bench_sweep.py [--grid-size 6] [--seeds 2] [--duration 5]

Each configuration runs the same runs (stochastic, N_c x v_u grid, ``--duration`` s each)
into a fresh store, the client writing every result as mc_sweep does. The workers are
LocalCluster processes with one thread each, warmed first (the numba kernel loaded from its
cache, one short run + analysis), so the timing is the sweep only. Printed per
configuration: wall time, the runs' own compute time (sum over runs of the time on their
worker; their CPU time beside it: compute well above CPU means the cores were taken by
other processes), the speed-up over 1 worker, and the engine's overhead per run,
(workers x wall - compute) / runs: scheduling, transfer and the client's store writes. The
machine is shared: the load average is printed before and after.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from mc_ros.offline.sweep import mc_sweep  # noqa: E402
from mc_ros.offline.sweep.execute import dask_client, run_in_process, run_on_dask  # noqa: E402
from mc_ros.offline.sweep.store import SweepStore  # noqa: E402


def _warm() -> str:
    """Load the kernel and the analysis in a worker (one short run)."""
    from mc_ros.core.params import Params
    from mc_ros.offline.sweep.run import RunSpec

    RunSpec(
        index=(0,),
        model="stochastic",
        parameters=Params().to_dict(),
        seed=1,
        duration_s=1.0,
        sample_period_s=0.005,
        options={"max_step": 2e-4},
    ).compute()
    return "warm"


def _sweep(args, out: Path):
    argv = [
        "--grid",
        f"N_c=2:{2 + 2 * (args.grid_size - 1)}:{args.grid_size}",
        "--grid",
        f"v_u=2e-7:2e-6:{args.grid_size}:log",
        "--seeds",
        str(args.seeds),
        "--duration",
        str(args.duration),
        "--no-limit-cycle",
        "--out",
        str(out),
    ]
    return mc_sweep.plan(mc_sweep.build_parser().parse_args(argv)), argv


def _one(args, workers: int | None, tmp: Path) -> dict:
    """Time the sweep's runs on ``workers`` workers (None: in this process)."""
    sweep, argv = _sweep(args, tmp / f"w{workers}.zarr")
    store = mc_sweep._open_store(sweep, argv, f"bench {workers}")
    seeds = sweep.seeds()
    tasks = [sweep.run_spec(ix, seeds) for ix in store.missing_runs()]
    compute, cpu = [], []

    def write(results):
        compute.extend(r.wall_s for r in results)
        cpu.extend(r.cpu_s for r in results)
        store.write(results)

    try:
        if workers is None:
            _warm()
            t0 = time.perf_counter()
            outcome = run_in_process(tasks, write, lambda n: None)
            wall = time.perf_counter() - t0
        else:
            with dask_client(
                None, workers=workers, dashboard_address=None, connect_timeout_s=30
            ) as c:
                client: Any = c  # a distributed.Client
                client.wait_for_workers(workers)
                client.run(_warm)
                t0 = time.perf_counter()
                outcome = run_on_dask(client, tasks, write, lambda n: None)
                wall = time.perf_counter() - t0
    finally:
        store.close()
    assert not outcome.failures, outcome.failures
    n = len(tasks)
    w = workers or 1
    return {
        "workers": workers,
        "runs": n,
        "wall_s": wall,
        "compute_s": sum(compute),
        "cpu_s": sum(cpu),
        "overhead_ms": 1e3 * (w * wall - sum(compute)) / n,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid-size", type=int, default=6, help="points per axis (default 6)")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--duration", type=float, default=5.0, help="simulated s per run")
    args = ap.parse_args()
    load0 = os.getloadavg()
    print(
        f"sweep: {args.grid_size} x {args.grid_size} points (N_c, v_u) x {args.seeds} seeds "
        f"x {args.duration:g} s, stochastic, Table 1; cores {os.cpu_count()}; "
        f"load average before {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}"
    )
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for workers in (None, 1, 2):
            rows.append(_one(args, workers, Path(d)))
    load1 = os.getloadavg()
    t1 = next(r["wall_s"] for r in rows if r["workers"] == 1)
    print(
        f"{'engine':<16} {'runs':>5} {'wall [s]':>9} {'compute [s]':>12} {'cpu [s]':>8} "
        f"{'speed-up':>9} {'overhead/run [ms]':>18}"
    )
    for r in rows:
        name = "in-process" if r["workers"] is None else f"{r['workers']} worker(s)"
        speed = "" if r["workers"] is None else f"{t1 / r['wall_s']:.2f}x"
        print(
            f"{name:<16} {r['runs']:>5} {r['wall_s']:>9.2f} {r['compute_s']:>12.2f} "
            f"{r['cpu_s']:>8.2f} {speed:>9} {r['overhead_ms']:>18.1f}"
        )
    print(
        f"load average after {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f} (a 2-core machine "
        "shared with others: a load above 2 means the workers competed for the cores)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
