"""How one simulation run is set up from the command line and a parameter file.

``mc_simulate`` and ``mc_sweep`` both run "a simulator with these parameters and this seed";
:func:`run_settings` is the one place that decides the model, the seed, the sample period and
the simulator options from the command-line values and the non-model keys of a parameter file
(``model``, ``seed``, ``sample_period`` or ``publish_rate``, ``force_velocity``), so that a
sweep's run equals the ``mc_simulate`` run with the same parameters and seed.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from mc_ros.core.params import ParameterError
from mc_ros.sim import DEFAULT_MAX_STEP, DEFAULT_SAMPLE_PERIOD, MODELS
from mc_ros.util.cli_types import positive

__all__ = ["RunSettings", "run_settings", "add_run_options"]


@dataclass(frozen=True)
class RunSettings:
    """A run's simulator choice: model name, seed, sample period [s] and simulator options."""

    model: str
    seed: int
    sample_period: float
    options: dict[str, Any] = field(default_factory=dict)


def run_settings(
    extra: Mapping[str, Any],
    *,
    models: Sequence[str],
    model: str | None = None,
    seed: int | None = None,
    sample_period: float | None = None,
    max_step: float | None = None,
    law: str | None = None,
) -> RunSettings:
    """The run's settings: command-line values (None: not given) before the parameter file's
    ``extra`` keys before the defaults. ``models``: the models the caller can run. Raises
    :class:`ParameterError` naming a model the caller cannot run."""
    name = model or str(extra.get("model", "stochastic"))
    if name not in models:
        raise ParameterError(
            f"model {name!r} from the parameter file: expected " + " or ".join(models)
        )
    if sample_period is not None:
        sp = float(sample_period)
    elif "sample_period" in extra:
        sp = float(extra["sample_period"])
    elif "publish_rate" in extra:
        sp = 1.0 / float(extra["publish_rate"])
    else:
        sp = DEFAULT_SAMPLE_PERIOD
    options: dict[str, Any] = {}
    takes = MODELS[name].run_options  # what the simulator of that name accepts
    if "max_step" in takes and max_step is not None:
        options["max_step"] = max_step
    if "law" in takes:
        options["law"] = law or str(extra.get("force_velocity", "linear"))
    return RunSettings(name, seed if seed is not None else int(extra.get("seed", 0)), sp, options)


def add_run_options(ap: argparse.ArgumentParser) -> None:
    """``--sample-period``, ``--max-step`` and ``--law``: the simulator options that
    :func:`run_settings` takes (the same for ``mc_simulate`` and ``mc_sweep``)."""
    ap.add_argument(
        "--sample-period",
        type=positive("sample period"),
        default=None,
        metavar="S",
        help=f"time between samples [s] (default: the parameter "
        f"file's, else {DEFAULT_SAMPLE_PERIOD}, i.e. 200 Hz)",
    )
    ap.add_argument(
        "--max-step",
        type=positive("max step"),
        default=DEFAULT_MAX_STEP,
        metavar="S",
        help="stochastic kernel: horizon of its rate bound, a speed setting only "
        f"(exact for any value) [s] (default {DEFAULT_MAX_STEP:g})",
    )
    ap.add_argument(
        "--law",
        choices=("linear", "piecewise"),
        default=None,
        help="mean-field force-velocity law (default: the parameter file's "
        "force_velocity, else linear, Appendix A)",
    )
