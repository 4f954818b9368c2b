"""``mc_sweep``: parameter sweeps and ensembles of the motor-clutch model on Dask (no ROS).

Examples::

    mc_sweep --grid N_c=2:20:10 --grid v_u=1e-7:5e-6:12:log --seeds 4 --duration 60 \\
        --out sweep.zarr                                   # local cluster, one worker per core
    mc_sweep --params-file stochastic_cycles --grid k_s=1e-4:1e-2:9:log --seeds 8 --out ks.zarr
    mc_sweep ... --scheduler tcp://127.0.0.1:8786          # an existing cluster
    mc_sweep ... --scheduler none                          # in this process, one run at a time
    mc_sweep --plot sweep.zarr                             # the map -> sweep.png
    python -m mc_ros.offline.sweep --help

Each run is ``mc_simulate`` with the point's parameters and a derived seed, analysed as
``mc_analyze`` analyses a one-segment recording; the theories' predictions come once per
point. Results go into a Zarr store, written by this process as they arrive: rerun the same
command after an interruption and only the missing runs are computed. See docs/sweeps.md.
Errors in the input are one line on stderr with exit status 2, before anything starts.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shlex
import sys
import time

import numpy as np

import mc_ros
from mc_ros.core.params import Params, load_params
from mc_ros.offline.run_settings import add_run_options, run_settings
from mc_ros.offline.sweep.execute import (
    DEFAULT_DASHBOARD,
    Outcome,
    dask_client,
    run_in_process,
    run_on_dask,
)
from mc_ros.offline.sweep.grid import Grid, derive_seed
from mc_ros.offline.sweep.run import SWEEP_MODELS, PointSpec, RunSpec
from mc_ros.offline.sweep.store import STORE_FORMAT, SweepStore
from mc_ros.util.cli import console_main
from mc_ros.util.cli_types import OneLineParser, add_parameter_options, count, positive
from mc_ros.util.errors import McRosError
from mc_ros.util.progress import Progress

__all__ = ["main", "build_parser", "SweepError", "Sweep", "plan"]

MODELS = tuple(SWEEP_MODELS)


class SweepError(McRosError):
    """Bad command-line input; the message is printed as one line."""


def build_parser() -> argparse.ArgumentParser:
    ap = OneLineParser(
        prog="mc_sweep",
        description="Sweep model parameters on a grid, with seeds, on Dask; results (the "
        "mc_analyze statistics of each run, the theories' predictions per point) "
        "in a resumable Zarr store. All values in SI units.",
    )
    ap.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="NAME=START:STOP:COUNT[:log]",
        help="a swept parameter (repeatable; one dimension each): COUNT values "
        "from START to STOP (log-spaced with :log), or NAME=V1,V2,...",
    )
    ap.add_argument(
        "--seeds",
        type=count("seeds"),
        default=1,
        metavar="N",
        help="runs per grid point (default 1)",
    )
    ap.add_argument(
        "--seed",
        type=count("seed"),
        default=None,
        help="base seed from which each run's seed is derived (default: the "
        "parameter file's seed, else 0)",
    )
    ap.add_argument(
        "--duration",
        type=positive("duration"),
        default=10.0,
        metavar="S",
        help="simulated time per run [s] (default 10)",
    )
    ap.add_argument(
        "--model",
        choices=MODELS,
        default=None,
        help="stochastic per-molecule kernel (default), mean-field ODE, or the population model",
    )
    add_parameter_options(ap, "base parameters")
    add_run_options(ap)
    ap.add_argument(
        "--transient",
        default="auto",
        metavar="SECONDS|auto",
        help="transient discarded before the analysis (as mc_analyze)",
    )
    ap.add_argument(
        "--no-limit-cycle",
        action="store_true",
        help="predictions from the linear analysis only (skip the mean-field ODE "
        "at US/U points, ~1 s each)",
    )
    ap.add_argument(
        "--keep-series",
        action="store_true",
        help="also store the time series of n_m, n_c, x_c and traction",
    )
    ap.add_argument("--out", metavar="STORE.zarr", help="the Zarr store (created, or resumed)")
    ap.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT|none",
        default=None,
        help="an existing Dask scheduler, or 'none' to run in this process "
        "(default: a local cluster on 127.0.0.1)",
    )
    ap.add_argument(
        "--workers",
        type=count("workers"),
        default=None,
        metavar="N",
        help="worker processes of the local cluster, one thread each (default: one per core)",
    )
    ap.add_argument(
        "--dashboard-address",
        default=DEFAULT_DASHBOARD,
        metavar="HOST:PORT",
        help=f"the local cluster's dashboard (default {DEFAULT_DASHBOARD})",
    )
    ap.add_argument(
        "--connect-timeout",
        type=positive("connect timeout"),
        default=10.0,
        metavar="S",
        help="give up connecting to --scheduler after S seconds (default 10)",
    )
    ap.add_argument(
        "--progress",
        choices=("auto", "always", "never"),
        default="auto",
        help="progress bar on stderr (auto: when stderr is a terminal)",
    )
    ap.add_argument(
        "--plot",
        metavar="STORE.zarr",
        help="draw the map of a store (class and frequency, theories' boundaries) "
        "instead of sweeping",
    )
    ap.add_argument(
        "--plot-out",
        "--figure",
        dest="plot_out",
        metavar="PNG",
        help="with --plot: the figure's path (default: the store's with .png); "
        "--figure is the older, deprecated spelling",
    )
    return ap


# ---------------------------------------------------------------------------------------------
# The plan: everything checked before anything starts
# ---------------------------------------------------------------------------------------------


class Sweep:
    """A checked sweep: grid, base parameters, model, timing, the store's definition."""

    def __init__(
        self,
        args,
        grid: Grid,
        base: Params,
        model: str,
        seed: int,
        sample_period: float,
        options: dict,
        transient: float | str,
    ):
        self.args, self.grid, self.base, self.model = args, grid, base, model
        self.seed, self.sample_period, self.options = seed, sample_period, options
        self.transient = transient
        self.n_time = (
            int(np.floor(args.duration / sample_period + 1e-9))
            if args.keep_series and SWEEP_MODELS[model].simulated
            else 0
        )

    @property
    def definition(self) -> dict:
        """What a rerun into the same store must match."""
        a = self.args
        return {
            "format": STORE_FORMAT,
            "grid": self.grid.to_json(),
            "seeds": a.seeds,
            "seed": self.seed,
            "model": self.model,
            "duration_s": a.duration,
            "sample_period_s": self.sample_period,
            "options": self.options,
            "transient": self.transient,
            "limit_cycle": not a.no_limit_cycle,
            "keep_series": bool(a.keep_series),
            "base_parameters": self.base.to_dict(),
        }

    def point_params(self, point: dict) -> dict[str, float]:
        return self.base.replace(**point).to_dict()

    def seeds(self) -> np.ndarray:
        """Run seeds, shape ``(*grid, seeds)``."""
        out = np.zeros(self.grid.shape + (self.args.seeds,), dtype=np.int64)
        for index, point in self.grid.points():
            for s in range(self.args.seeds):
                out[index + (s,)] = derive_seed(self.seed, point, s)
        return out

    def run_spec(self, index: tuple[int, ...], seeds: np.ndarray) -> RunSpec:
        point = dict(
            zip(self.grid.names, (a.values[i] for a, i in zip(self.grid.axes, index[:-1])))
        )
        return RunSpec(
            index=index,
            model=self.model,
            parameters=self.point_params(point),
            seed=int(seeds[index]),
            duration_s=self.args.duration,
            sample_period_s=self.sample_period,
            options=self.options,
            transient=self.transient,
            keep_series=bool(self.n_time),
        )

    def point_spec(self, index: tuple[int, ...], population: bool = True) -> PointSpec:
        point = {a.name: a.values[i] for a, i in zip(self.grid.axes, index)}
        return PointSpec(
            index=index,
            parameters=self.point_params(point),
            limit_cycle=not self.args.no_limit_cycle,
            population=population,
        )


def _transient(text: str) -> float | str:
    if text == "auto":
        return "auto"
    try:
        v = float(text)
    except ValueError:
        v = -1.0
    if not v >= 0 or v == float("inf"):
        raise SweepError(f"--transient {text!r}: expected seconds >= 0 or 'auto'")
    return v


def plan(args) -> Sweep:
    """Check the command line (grid, parameters, model, counts) -> :class:`Sweep`.
    Raises :class:`SweepError` / :class:`ParameterError` with one line naming the problem."""
    if not args.out:
        raise SweepError("--out STORE.zarr is required (or --plot STORE.zarr)")
    if not args.grid:
        raise SweepError("no --grid: give at least one swept parameter, e.g. --grid N_c=2:20:10")
    if args.seeds < 1:
        raise SweepError("--seeds must be >= 1")
    grid = Grid.parse(args.grid)
    base, extra = load_params(args.params_file, args.param)
    for item in args.param:
        name = item.partition("=")[0].strip()
        if name in grid.names:
            raise SweepError(f"-p {item!r}: {name} is swept (--grid); give it once")
    rs = run_settings(
        extra,
        models=MODELS,
        model=args.model,
        seed=args.seed,
        sample_period=args.sample_period,
        max_step=args.max_step,
        law=args.law,
    )
    model, seed, sp, options = rs.model, rs.seed, rs.sample_period, rs.options
    how = SWEEP_MODELS[model]
    if args.duration < 2 * sp and how.simulated:
        raise SweepError(f"--duration {args.duration:g} s: fewer than 2 samples of {sp:g} s")
    grid.check(base, integral_counts=how.integral_counts)
    if args.workers is not None and args.workers < 1:
        raise SweepError("--workers must be >= 1")
    if args.scheduler not in (None, "none") and "://" not in args.scheduler:
        raise SweepError(f"--scheduler {args.scheduler!r}: expected tcp://HOST:PORT or none")
    return Sweep(args, grid, base, model, seed, sp, options, _transient(args.transient))


# ---------------------------------------------------------------------------------------------
# Running
# ---------------------------------------------------------------------------------------------


def _command_line(argv) -> str:
    return " ".join(shlex.quote(a) for a in ["mc_sweep", *argv])


def _open_store(sweep: Sweep, argv, scheduler_text: str) -> SweepStore:
    return SweepStore.open(
        sweep.args.out,
        sweep.definition,
        coords={a.name: a.values for a in sweep.grid.axes},
        seeds=sweep.seeds(),
        n_time=sweep.n_time,
        command_line=_command_line(argv),
        scheduler=scheduler_text,
        attrs={
            "base_parameters": sweep.base.to_dict(),
            "mc_ros_version": mc_ros.__version__,
            "model": sweep.model,
            "duration_s": sweep.args.duration,
            "title": "mc_sweep results (docs/sweeps.md)",
        },
    )


def execute(sweep: Sweep, argv, log=sys.stderr) -> dict:
    """Run the sweep's missing tasks; returns a summary dict. Raises SchedulerError,
    SweepStoreError."""
    args = sweep.args
    SweepStore.check(args.out, sweep.definition)  # refuse a foreign store before any start
    local = args.scheduler is None
    in_process = args.scheduler == "none"
    workers = args.workers or _cores()
    where = (
        "this process"
        if in_process
        else f"a local cluster of {workers} worker(s)"
        if local
        else args.scheduler
    )
    with (
        contextlib.nullcontext()
        if in_process
        else dask_client(
            None if local else args.scheduler,
            workers=workers,
            dashboard_address=args.dashboard_address,
            connect_timeout_s=args.connect_timeout,
        )
    ) as client:
        if client is not None:
            print(f"mc_sweep: dashboard {client.dashboard_link}", file=log, flush=True)
        store = _open_store(sweep, argv, where)
        try:
            return _run(sweep, store, client, where, log)
        finally:
            store.close()


def _cores() -> int:
    return max(
        1,
        len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1),
    )


def _run(sweep: Sweep, store: SweepStore, client, where: str, log) -> dict:
    seeds = sweep.seeds()
    points = [sweep.point_spec(ix) for ix in store.missing_points()]
    runs = [sweep.run_spec(ix, seeds) for ix in store.missing_runs()]
    total_runs = sweep.grid.size * sweep.args.seeds
    print(
        f"mc_sweep: {len(runs)} of {total_runs} runs and {len(points)} of "
        f"{sweep.grid.size} points to compute, on {where} (invocation {store.invocation})",
        file=log,
        flush=True,
    )
    tasks = points + runs
    prog = Progress(len(tasks), sweep.args.progress, unit="tasks", digits=0, stream=log)
    t0 = time.monotonic()
    try:
        if client is None:
            outcome = run_in_process(tasks, store.write, prog.update)
        else:
            outcome = run_on_dask(client, tasks, store.write, prog.update)
    finally:
        prog.close()
    computed_runs = int(np.count_nonzero(store.computed_by() == store.invocation))
    return {
        "outcome": outcome,
        "runs": len(runs),
        "points": len(points),
        "computed_runs": computed_runs,
        "total_runs": total_runs,
        "already": total_runs - len(runs),
        "wall_s": time.monotonic() - t0,
        "where": where,
        "out": str(sweep.args.out),
        "invocation": store.invocation,
    }


def _report(summary: dict) -> int:
    outcome: Outcome = summary["outcome"]
    print(
        f"mc_sweep: computed {summary['computed_runs']} runs and {summary['points']} points "
        f"({summary['already']} runs already in the store) in {summary['wall_s']:.1f} s on "
        f"{summary['where']} -> {summary['out']}"
    )
    for line in outcome.failures:
        print(f"mc_sweep: failed: {line}", file=sys.stderr)
    if outcome.failures:
        print(
            f"mc_sweep: {len(outcome.failures)} task(s) failed; rerun the same command to "
            "retry them",
            file=sys.stderr,
        )
        return 1
    return 0


@console_main(
    "mc_sweep",
    interrupted="interrupted; the finished runs are in the store: rerun the same command "
    "to compute the rest",
)
def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    if args.plot:
        from mc_ros.offline.sweep.plot import plot_store

        print(f"mc_sweep: map -> {plot_store(args.plot, args.plot_out)}")
        return 0
    return _report(execute(plan(args), argv))


if __name__ == "__main__":
    sys.exit(main())
