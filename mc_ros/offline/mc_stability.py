"""``mc_stability``: linear stability analysis of one parameter point (paper, Results and
Appendices A-D). Also ``python -m mc_ros.offline.mc_stability`` and
``ros2 run mc_ros mc_stability``.

``--theory NAME`` picks a theory of the registry (:mod:`mc_ros.core.theory`): ``meanfield``
(the default) is the paper's mean-field ODE, ``population`` the population model
(:mod:`mc_ros.core.population`, docs/population.md). The JSON is the theory's
:meth:`~mc_ros.core.theory.TheoryResult.to_json` plus, on request and where the theory offers
them, its boundaries (``--boundaries``: ``boundaries`` for the mean field; ``hopf_v_u`` [m/s],
``hopf_N_c`` with the ranges searched for the population model) and ``trajectory``
(``--integrate``).

Parameters are given as ``-p name=value`` (or plain ``name=value``) in SI units on top of
the defaults or a ``--params-file`` (a ROS 2 parameter YAML file or a preset name from config/).
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from mc_ros.core.params import PARAM_SPECS, ParameterError, Params, list_presets, load_params
from mc_ros.core.theory import Capability, Theory, get_theory, theory_names
from mc_ros.util.cli import console_main
from mc_ros.util.cli_types import OneLineParser, add_parameter_options, parameter_overrides

EXIT_USAGE = 2
#: ``--theory`` choices: the registered theories (:data:`mc_ros.core.theory.THEORIES`)
THEORIES = theory_names()


def build_parser() -> argparse.ArgumentParser:
    specs = "\n".join(
        f"  {s.name:<9} [{s.unit}] {s.description}; range {s.range_text()}"
        for s in PARAM_SPECS.values()
    )
    ap = OneLineParser(
        prog="mc_stability",
        description="Fixed point, quartic coefficients, eigenvalues and phase (S, SS, US, U) "
        "of the mean-field motor-clutch model (Ghosh et al., arXiv:2011.13767).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=f"parameters (SI units, defaults: Table 1 with the printed scales):\n{specs}\n\n"
        "example: mc_stability -p N_c=10 -p v_u=6.0e-7 --boundaries --integrate --json\n"
        f"presets: {', '.join(list_presets())}",
    )
    add_parameter_options(ap, "parameters", positional=True)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument(
        "--theory",
        choices=THEORIES,
        default="meanfield",
        help="meanfield: the paper's ODE (default); population: its large-N "
        "kernel limit over molecule extensions (docs/population.md)",
    )
    ap.add_argument(
        "--boundaries",
        action="store_true",
        help="add the Hopf, node/spiral and saddle-node boundaries crossing this N_c",
    )
    ap.add_argument(
        "--v-u-max",
        type=float,
        default=None,
        metavar="M_PER_S",
        help="upper end of the v_u search for --boundaries [m/s] (default 15 v0)",
    )
    ap.add_argument(
        "--integrate", action="store_true", help="integrate the ODE and classify the trajectory"
    )
    ap.add_argument(
        "--force-velocity",
        choices=("linear", "piecewise"),
        default="linear",
        help="force-velocity law for --integrate (default linear, as Appendix A)",
    )
    ap.add_argument(
        "--method",
        choices=("LSODA", "Radau", "BDF", "RK45"),
        default="LSODA",
        help="scipy solver for --integrate (the piecewise law always uses RK45)",
    )
    return ap


def theory_json(theory: Theory, p: Params, args: argparse.Namespace) -> dict:
    """``mc_stability --theory NAME``'s object: the theory's result at ``p`` plus, as asked
    and offered (:attr:`~mc_ros.core.theory.Theory.capabilities`), its boundaries
    (``--boundaries``, searched up to ``--v-u-max``) and classified trajectory
    (``--integrate`` with ``--force-velocity`` and ``--method`` where they apply)."""
    res = theory.analyse(p)
    if not res.ok:
        print(f"mc_stability: {theory.name}: no steady state: {res.error}", file=sys.stderr)
    for flag, capability in (
        (args.boundaries, Capability.BOUNDARIES),
        (args.integrate, Capability.INTEGRATE),
    ):
        if flag and not theory.supports(capability):
            print(f"mc_stability: {theory.name}: no {capability.label}", file=sys.stderr)
    if args.boundaries and res.ok and theory.supports(Capability.BOUNDARIES):
        res = res.with_boundaries(theory.boundaries(p, args.v_u_max))
    if args.integrate and res.ok and theory.supports(Capability.INTEGRATE):
        res = res.with_trajectory(theory.integrate(p, law=args.force_velocity, method=args.method))
    return res.to_json()


@console_main("mc_stability")
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    p, _extra = load_params(args.params_file, parameter_overrides(args))
    if args.v_u_max is not None and not (math.isfinite(args.v_u_max) and args.v_u_max > 0):
        raise ParameterError(f"--v-u-max = {args.v_u_max!r} must be > 0 m/s")
    theory = get_theory(args.theory)
    out = theory_json(theory, p, args)
    if args.json:
        json.dump(out, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(theory.table(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
