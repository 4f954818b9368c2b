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

import numpy as np

from mc_ros.core.params import PARAM_SPECS, ParameterError, Params, list_presets, load_params
from mc_ros.core.theories.base import fmt
from mc_ros.core.theory import DEFAULT_THEORY, Capability, Theory, get_theory, theory_names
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
        default=DEFAULT_THEORY,
        help="meanfield: the paper's ODE; population: its large-N kernel limit over "
        "molecule extensions (docs/population.md); default %(default)s",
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
        "--law",
        "--force-velocity",
        dest="law",
        choices=("linear", "piecewise"),
        default="linear",
        help="force-velocity law for --integrate (default linear, as Appendix A), as "
        "mc_simulate's and mc_sweep's --law; --force-velocity is the older, deprecated spelling",
    )
    ap.add_argument(
        "--method",
        choices=("LSODA", "Radau", "BDF", "RK45"),
        default="LSODA",
        help="scipy solver for --integrate (the piecewise law always uses RK45)",
    )
    ap.add_argument(
        "--noise",
        action="store_true",
        help="add the linear-noise approximation (population theory): std, cv, "
        "correlation time and spectral peak of each read-out (docs/noise.md)",
    )
    ap.add_argument(
        "--spectrum",
        metavar="FILE.csv",
        default=None,
        help="with --noise (implied): write f [Hz] and the one-sided PSD of every read-out",
    )
    return ap


#: --spectrum: frequencies [Hz]
SPECTRUM_HZ = (0.01, 100.0, 400)


def add_noise(theory: Theory, p: Params, out: dict, spectrum: str | None) -> str | None:
    """Add ``noise`` (each read-out's ``std``, ``cv``, ``correlation_time_s``,
    ``psd_peak_hz``, ``psd_peak_q``; null with ``noise_note`` when not valid) to ``out``;
    write the spectrum CSV if asked. Returns the reason when there are no numbers."""
    if not theory.supports(Capability.NOISE):
        print(f"mc_stability: {theory.name}: no {Capability.NOISE.label}", file=sys.stderr)
        return None
    res = theory.noise(p)
    out["noise"] = res.to_json()
    if not res.valid:
        out["noise_note"] = res.reason
        print(f"mc_stability: {theory.name}: no noise analysis: {res.reason}", file=sys.stderr)
        return res.reason
    if res.note:
        out["noise_note"] = res.note
    if spectrum is not None:
        lo, hi, n = SPECTRUM_HZ
        f = np.geomspace(lo, hi, int(n))
        G = res.psd(f)
        units = {k: (f"{r.unit}^2/Hz" if r.unit else "1/Hz") for k, r in res.readouts.items()}
        header = ",".join(["f [Hz]"] + [f"{k} [{units[k]}]" for k in G])
        try:
            np.savetxt(
                spectrum,
                np.column_stack([f, *G.values()]),
                delimiter=",",
                header=header,
                comments="",
                fmt="%.8g",
            )
        except OSError as exc:
            raise ParameterError(f"--spectrum {spectrum}: {exc.strerror or exc}") from None
    return None


def noise_table(doc: dict) -> str:
    """The ``noise`` member as text lines."""
    if doc.get("noise") is None:
        return f"  noise: none ({doc.get('noise_note', 'not computed')})\n"
    lines = [
        "  noise (linear-noise approximation; one-sided PSD)",
        f"    {'read-out':<23}{'std':>13}{'cv':>11}{'tau [s]':>11}{'peak [Hz]':>11}{'Q':>11}",
    ]
    for k, r in doc["noise"].items():
        lines.append(
            f"    {k:<23}{fmt(r['std']):>13} {fmt(r['cv']):>10} {fmt(r['correlation_time_s']):>10}"
            f" {fmt(r['psd_peak_hz']):>10} {fmt(r['psd_peak_q']):>10}"
        )
    if doc.get("noise_note"):
        lines.append(f"  noise note: {doc['noise_note']}")
    return "".join(line + "\n" for line in lines)


def theory_json(theory: Theory, p: Params, args: argparse.Namespace) -> dict:
    """``mc_stability --theory NAME``'s object: the theory's result at ``p`` plus, as asked
    and offered (:attr:`~mc_ros.core.theory.Theory.capabilities`), its boundaries
    (``--boundaries``, searched up to ``--v-u-max``) and classified trajectory
    (``--integrate`` with ``--law`` and ``--method`` where they apply)."""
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
        res = res.with_trajectory(theory.integrate(p, law=args.law, method=args.method))
    return res.to_json()


@console_main("mc_stability")
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    p, _extra = load_params(args.params_file, parameter_overrides(args))
    if args.v_u_max is not None and not (math.isfinite(args.v_u_max) and args.v_u_max > 0):
        raise ParameterError(f"--v-u-max = {args.v_u_max!r} must be > 0 m/s")
    theory = get_theory(args.theory)
    out = theory_json(theory, p, args)
    noise = (args.noise or args.spectrum is not None) and theory.supports(Capability.NOISE)
    if args.noise or args.spectrum is not None:
        add_noise(theory, p, out, args.spectrum)
    if args.json:
        json.dump(out, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(theory.table(out))
        if noise:
            sys.stdout.write(noise_table(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
