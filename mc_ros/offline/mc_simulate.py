"""``mc_simulate``: batch runs of the motor-clutch simulators (no ROS needed).

Examples::

    mc_simulate --duration 60 --out run.npz                       # Table 1 defaults
    mc_simulate -p N_c=10 -p v_u=6.17e-7 --duration 30 --out run.csv  # overrides in SI units
    mc_simulate N_c=10 v_u=6.17e-7 --duration 30 --out run.csv    # the same, as plain words
    mc_simulate --params-file stochastic_cycles --duration 120 --out cycles.npz
    mc_simulate --model meanfield N_c=4 --duration 5 --out lc.npz
    mc_simulate --model meanfield N_c=10 v_u=6e-7 --duration 20 --change 10:v_u=1.2e-6 --out s.mcap
    python -m mc_ros.offline.mc_simulate --help

Outputs, chosen by the extension of ``--out``:

* ``.npz``: arrays ``t`` [s], ``k``, ``n_m``, ``n_c``, ``x_c`` [m], ``y`` [m], ``traction`` [N],
  ``substrate_displacement`` [m], ``filament_position`` [m]; the parameters as ``param_<name>``
  (SI) and ``params_json``; ``model``, ``seed``, ``sample_period``, ``events``.
* ``.csv``: one header line with units, then one row per sample.
* ``.mcap``: a rosbag2-style bag directory (the path without ``.mcap``) written with
  :mod:`mc_ros.bag` exactly as sim_node records it (a clear error if that module cannot
  be imported).

Writers are looked up in :data:`WRITERS` (extension -> factory(path, run_info) returning an
object with ``write(samples)`` and ``close()``), so a new format is a few lines.
Errors in the input are reported as one line on stderr with exit status 2.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any

import numpy as np

from mc_ros.bag.parameter_events import event_value
from mc_ros.core.params import PARAM_SPECS, Params, load_params
from mc_ros.offline.run_settings import add_run_options, run_settings
from mc_ros.offline.schedule import normalize_schedule, parse_schedule_text, run_schedule
from mc_ros.sim import MODELS, SAMPLE_FIELDS, Samples, make_simulator
from mc_ros.util.cli import console_main
from mc_ros.util.cli_types import (
    OneLineParser,
    add_parameter_options,
    count,
    parameter_overrides,
    positive,
)
from mc_ros.util.errors import McRosError
from mc_ros.util.progress import Progress

__all__ = ["main", "WRITERS", "SimulateError", "run"]

UNITS = {
    "t": "s",
    "k": "1",
    "n_m": "1",
    "n_c": "1",
    "x_c": "m",
    "y": "m",
    "traction": "N",
    "substrate_displacement": "m",
    "filament_position": "m",
}


class SimulateError(McRosError):
    """Bad command-line input; the message is printed as one line."""


# ---------------------------------------------------------------------------------------------
# Writers
# ---------------------------------------------------------------------------------------------


class SampleWriter(ABC):
    """What mc_simulate writes its output through: made from ``(path, info)``, ``write``
    each batch of samples, ``parameter_change`` at each scheduled change, ``close`` at the end."""

    #: what the summary line names when it is not the ``--out`` path (a bag's directory)
    written: Path | None = None

    @abstractmethod
    def __init__(self, path: Path, info: dict) -> None:
        """Open ``path``; ``info`` holds params, params_si, model, seed, sample_period."""

    @abstractmethod
    def write(self, s: Samples) -> None:
        """Take one batch of samples."""

    def parameter_change(self, k_next: int, changes: dict) -> None:  # noqa: B027 - optional hook
        """A scheduled change applied from sample ``k_next`` on. By default nothing is
        written: the samples themselves carry the new values."""

    @abstractmethod
    def close(self) -> None:
        """Finish the file."""


class NpzWriter(SampleWriter):
    """Collects the samples and writes one compressed ``.npz`` at close."""

    def __init__(self, path: Path, info: dict):
        self.path, self.info = path, info
        self.parts: list[Samples] = []

    def write(self, s: Samples) -> None:
        self.parts.append(s)

    def close(self) -> None:
        s = Samples.concatenate(self.parts)
        p: Params = self.info["params"]
        arrays: dict[str, Any] = {
            **s.as_dict(),
            **{f"param_{k}": np.float64(v) for k, v in p.to_dict().items()},
            "params_json": np.array(json.dumps(self.info["params_si"])),
            "model": np.array(self.info["model"]),
            "seed": np.int64(self.info["seed"]),
            "sample_period": np.float64(self.info["sample_period"]),
            "events": np.array(s.events, dtype=str),
        }
        np.savez_compressed(self.path, **arrays)


class CsvWriter(SampleWriter):
    """Streams rows to a CSV file with a header line carrying the units."""

    def __init__(self, path: Path, info: dict):
        self.f = open(path, "w", newline="")
        self.f.write(
            ",".join(f"{n} [{UNITS[n]}]" if UNITS[n] != "1" else n for n in SAMPLE_FIELDS) + "\n"
        )

    def write(self, s: Samples) -> None:
        cols = [getattr(s, n) for n in SAMPLE_FIELDS]
        for row in zip(*cols):
            self.f.write(
                ",".join(str(int(v)) if i == 1 else repr(float(v)) for i, v in enumerate(row))
                + "\n"
            )

    def close(self) -> None:
        self.f.close()


class McapWriter(SampleWriter):
    """A rosbag2-style bag (directory ``PATH`` without ``.mcap``) as sim_node records it.

    Written by :class:`mc_ros.bag.SessionRecorder`; the bag directory is the ``--out`` path
    with the ``.mcap`` suffix removed, holding ``<name>_0.mcap`` and ``metadata.yaml``.
    """

    def __init__(self, path: Path, info: dict):
        from mc_ros.bag import RecordingError, SessionRecorder

        bag = path.with_suffix("")
        self.written = bag  # what the summary line names: the bag directory
        try:
            self.recorder = SessionRecorder(
                bag,
                info["params"],
                publish_rate=1.0 / info["sample_period"],
                seed=info["seed"],
                model=info["model"],
                first_sample=None,
                metadata={"writer": "mc_simulate"},
                parameter_events_topic=False,
            )
        except RecordingError as exc:
            raise SimulateError(f"--out {str(path)!r}: {exc}") from None

    def write(self, s: Samples) -> None:
        self.recorder.write_samples(s)

    def parameter_change(self, k_next: int, changes: dict) -> None:
        """Record a ``/parameter_events`` message as sim_node does, stamped at sample k_next
        (the first sample computed with the new values)."""
        self.recorder.parameter_event(
            k_next, changed={n: event_value(n, v) for n, v in changes.items()}
        )

    def close(self) -> None:
        self.recorder.close()


#: Output formats by file extension: factory(path, info) -> a :class:`SampleWriter`.
WRITERS: dict[str, type[SampleWriter]] = {".npz": NpzWriter, ".csv": CsvWriter, ".mcap": McapWriter}


# ---------------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------------

#: the ``--model`` choices (:data:`mc_ros.sim.MODELS`)
SIM_MODELS = tuple(MODELS)  #: --model choices: the simulators' registry


def build_parser() -> argparse.ArgumentParser:
    units = ", ".join(f"{s.name} [{s.unit}]" for s in PARAM_SPECS.values())
    ap = OneLineParser(
        prog="mc_simulate",
        description="Simulate the motor-clutch model (stochastic per-molecule kernel or "
        "mean-field ODE) and write the samples. All values in SI units.",
        epilog=f"Parameters and their SI units: {units}. Outputs: t [s], n_m, n_c (counts), "
        "x_c, y [m] (mean extensions; x_c < 0 when the filament pulls retrograde), "
        "traction [N] (sum of clutch forces, signed), substrate_displacement [m] "
        "(traction / k_s), filament_position [m].",
    )
    add_parameter_options(ap, "parameters", positional=True)
    ap.add_argument(
        "--duration",
        type=positive("duration"),
        default=10.0,
        metavar="S",
        help="simulated time [s] (default 10)",
    )
    ap.add_argument("--seed", type=count("seed"), default=None, help="random seed (default 0)")
    ap.add_argument(
        "--model",
        choices=SIM_MODELS,
        default=None,
        help="stochastic per-molecule kernel (default), mean-field ODE, or the "
        "population model (the kernel's large-N limit, docs/population.md)",
    )
    add_run_options(ap)
    ap.add_argument(
        "--change",
        action="append",
        default=[],
        metavar="T:name=value[,...]",
        help="change parameters at simulated time T [s] (repeatable), e.g. "
        "--change 5:v_u=1.2e-6 --change 10:N_c=8,v_u=6e-7; recorded as "
        "/parameter_events in .mcap output, listed in the events otherwise",
    )
    ap.add_argument(
        "--out",
        metavar="PATH",
        help="output file: .npz, .csv, or .mcap (a rosbag2-style bag directory PATH "
        "without .mcap, as sim_node records); "
        "without it only a summary is printed",
    )
    ap.add_argument(
        "--progress",
        choices=("auto", "always", "never"),
        default="auto",
        help="progress bar on stderr (auto: when stderr is a terminal and the run "
        "takes more than a second)",
    )
    return ap


def run(args) -> dict:
    """Run from parsed arguments; returns a summary dict. Raises SimulateError/ParameterError."""
    params, extra = load_params(args.params_file, parameter_overrides(args))
    rs = run_settings(
        extra,
        models=SIM_MODELS,
        model=args.model,
        seed=args.seed,
        sample_period=args.sample_period,
        max_step=args.max_step,
        law=args.law,
    )
    model, seed, sp, options = rs.model, rs.seed, rs.sample_period, rs.options

    schedule = normalize_schedule(parse_schedule_text(args.change), args.duration)
    for _t, ch in schedule:
        bad = [k for k in ch if k not in PARAM_SPECS]
        if bad:
            raise SimulateError(
                f"--change: {bad[0]!r} is not a model parameter; known: {', '.join(PARAM_SPECS)}"
            )
        params.replace(**ch)  # validate values now, before anything runs
    writer: SampleWriter | None = None
    factory: type[SampleWriter] | None = None
    out = Path(args.out) if args.out else None
    if out is not None:
        factory = WRITERS.get(out.suffix.lower())
        if factory is None:
            raise SimulateError(
                f"--out {args.out!r}: unknown extension {out.suffix!r}; "
                f"use one of {', '.join(WRITERS)}"
            )
        if not out.parent.is_dir():
            raise SimulateError(f"--out {args.out!r}: directory {str(out.parent)!r} does not exist")
    sim = make_simulator(model, params, seed=seed, sample_period=sp, **options)
    info = {
        "params": params,
        "params_si": params.to_dict(),
        "model": model,
        "seed": seed,
        "sample_period": sp,
        "duration": args.duration,
        "options": options,
    }
    if out is not None and factory is not None:
        try:
            writer = factory(out, info)
        except OSError as exc:
            raise SimulateError(f"--out {args.out!r}: cannot write: {exc.strerror}") from None

    n_total = int(math.floor(args.duration / sp + 1e-9))
    chunk = max(1, int(round(1.0 / sp)))  # ~1 s of samples per call
    prog = Progress(args.duration, args.progress)
    acc = {"n_m": 0.0, "n_c": 0.0, "traction": 0.0, "y": 0.0, "x_c": 0.0}
    events: list[str] = []

    def on_samples(s: Samples) -> None:
        for key in acc:
            acc[key] += float(np.sum(getattr(s, key)))
        events.extend(s.events)
        if writer is not None:
            writer.write(s)
        prog.update(sim.t)

    def on_change(k: int, changes: dict, sim_events: list[str]) -> None:
        events.append(
            f"t = {(k - 1) * sp:g} s: "
            + ", ".join(f"{name} = {v:g}" for name, v in changes.items())
        )
        events.extend(sim_events)
        if writer is not None:
            writer.parameter_change(k, changes)

    try:
        run_schedule(
            sim, schedule, n_total, chunk=chunk, on_samples=on_samples, on_change=on_change
        )
        rest = args.duration - sim.t
        if rest > 1e-9 * sp:
            sim.advance(rest)
        prog.update(args.duration)
    finally:
        prog.close()
        if writer is not None:
            writer.close()
    means = {k: v / n_total for k, v in acc.items()} if n_total else {}
    return {
        "model": model,
        "samples": n_total,
        "t_end": sim.t,
        "regime": sim.regime,
        "means": means,
        "events": events,
        "out": str(writer.written or out) if writer is not None else None,
    }


@console_main("mc_simulate")
def main(argv: list[str] | None = None) -> int:
    summary = run(build_parser().parse_args(argv))
    m = summary["means"]
    line = (
        f"{summary['model']}: {summary['samples']} samples to t = {summary['t_end']:g} s, "
        f"regime {summary['regime']}"
    )
    if m:
        line += (
            f"; means n_m {m['n_m']:.4g}, n_c {m['n_c']:.4g}, y {m['y'] * 1e9:.4g} nm, "
            f"x_c {m['x_c'] * 1e9:.4g} nm, traction {m['traction'] * 1e12:.4g} pN"
        )
    if summary["out"]:
        line += f" -> {summary['out']}"
    print(line)
    for e in summary["events"]:
        print(f"  {e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
