"""argparse value types shared by the command-line tools (no ROS import).

Each returns a converter for ``add_argument(type=...)`` whose errors are one line naming the
option's value and what is allowed, e.g. ``seed must be >= 0, got -1``.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

__all__ = [
    "positive",
    "non_negative",
    "count",
    "add_parameter_options",
    "parameter_overrides",
    "parse_args",
    "OneLineParser",
]


def _number(text: str, what: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}{text!r} is not a number") from None


def _bounded(name: str, ok: Callable[[float], bool], rule: str) -> Callable[[str], float]:
    what = f"{name} " if name else ""

    def conv(text: str) -> float:
        v = _number(text, what)
        if not (math.isfinite(v) and ok(v)):
            raise argparse.ArgumentTypeError(f"{what}must be {rule}, got {text!r}")
        return v

    return conv


def positive(name: str = "") -> Callable[[str], float]:
    """A finite number > 0 (``name`` prefixes the messages)."""
    return _bounded(name, lambda v: v > 0, "a positive number")


def non_negative(name: str = "") -> Callable[[str], float]:
    """A finite number >= 0."""
    return _bounded(name, lambda v: v >= 0, ">= 0")


def count(name: str = "") -> Callable[[str], int]:
    """An integer >= 0."""
    what = f"{name} " if name else ""

    def conv(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what}{text!r} is not an integer") from None
        if v < 0:
            raise argparse.ArgumentTypeError(f"{what}must be >= 0, got {v}")
        return v

    return conv


def add_parameter_options(
    ap: argparse.ArgumentParser, what: str, *, positional: bool = False
) -> None:
    """The one parameter convention of the offline tools: ``--params-file PATH|PRESET`` and
    repeatable ``-p/--param NAME=VALUE`` (SI units); ``what`` says which parameters, e.g.
    "start parameters". ``positional`` also accepts ``name=value`` words (the older spelling
    of mc_stability, mc_simulate and mc_phase_diagram). :func:`parameter_overrides` gives
    them all, in order: positional words first, then each ``-p``."""
    ap.add_argument(
        "--params-file",
        metavar="PATH|PRESET",
        help=f"{what} from a ROS 2 parameter file or a preset name of config/ "
        "(e.g. stochastic_cycles)",
    )
    ap.add_argument(
        "-p",
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help=f"{what}: override in SI units, e.g. -p v_u=1.2e-6 (repeatable)",
    )
    if positional:
        ap.add_argument(
            "overrides",
            nargs="*",
            default=[],
            metavar="name=value",
            help="the same overrides as -p, as plain words",
        )


def parameter_overrides(args: argparse.Namespace) -> list[str]:
    """The ``NAME=VALUE`` overrides of :func:`add_parameter_options`: positional, then ``-p``."""
    return [*vars(args).get("overrides", []), *args.param]


def parse_args(
    ap: argparse.ArgumentParser, argv: list[str] | None
) -> tuple[argparse.Namespace | None, int]:
    """``(args, 0)``, or ``(None, status)`` where argparse exits instead of returning:
    ``--help`` (0) or a usage error (2, its one line already printed), so that ``main`` can
    return the status instead of raising SystemExit."""
    try:
        return ap.parse_args(argv), 0
    except SystemExit as exc:
        return None, int(exc.code or 0)


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line (``PROG: error: ...``), exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")
