"""``mc_stability``: linear stability analysis of one parameter point (paper, Results and
Appendices A-D). Also ``python -m mc_ros.offline.mc_stability`` and
``ros2 run mc_ros mc_stability``.

``--theory meanfield`` (the default) is the paper's mean-field ODE; ``--theory population``
the population model (:mod:`mc_ros.core.population`, docs/population.md), whose JSON is
:func:`mc_ros.core.population.analyse`'s document plus, on request, ``hopf_v_u`` [m/s],
``hopf_N_c`` with the ranges searched (``--boundaries``) and ``trajectory`` (``--integrate``).

Parameters are given as ``name=value`` in SI units on top of the defaults or a
``--params-file`` (a ROS 2 parameter YAML file or a preset name from config/).
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import warnings

from mc_ros.core import model
from mc_ros.core.params import PARAM_SPECS, ParameterError, Params, list_presets, load_params

EXIT_USAGE = 2
#: ``--theory`` choices: the paper's ODE (default) and the population model
THEORIES = ("meanfield", "population")
#: --integrate with the population model: simulated time [s] and grid resolution
POPULATION_T_END = 20.0
POPULATION_RESOLUTION = 0.5
#: --boundaries with the population model: points of each Hopf scan
POPULATION_HOPF_POINTS = 16


def build_parser() -> argparse.ArgumentParser:
    specs = "\n".join(
        f"  {s.name:<9} [{s.unit}] {s.description}; range {s.range_text()}"
        for s in PARAM_SPECS.values()
    )
    ap = argparse.ArgumentParser(
        prog="mc_stability",
        description="Fixed point, quartic coefficients, eigenvalues and phase (S, SS, US, U) "
        "of the mean-field motor-clutch model (Ghosh et al., arXiv:2011.13767).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=f"parameters (SI units, defaults: Table 1 with the printed scales):\n{specs}\n\n"
        "example: mc_stability N_c=10 v_u=6.0e-7 --boundaries --integrate --json",
    )
    ap.add_argument(
        "overrides",
        nargs="*",
        metavar="name=value",
        help="parameter override in SI units, e.g. v_u=1.2e-6",
    )
    ap.add_argument(
        "--params-file",
        metavar="YAML",
        help=f"ROS 2 parameter file or preset name ({', '.join(list_presets())})",
    )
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


def result_json(p: Params, res: model.StabilityResult) -> dict:
    """The JSON object of ``mc_stability --json`` (without the optional parts)."""
    return {
        "phase": res.phase,
        "fixed_point_exists": res.fixed_point_exists,
        "fixed_point": res.fixed_point,
        "unstable_branch_n_c": res.unstable_branch_n_c,
        "coefficients": res.coefficients,
        "coefficients_closed_form": res.coefficients_closed_form,
        "eigenvalues": res.eigenvalues_per_s,
        "oscillation_frequency_hz": res.oscillation_frequency_hz,
        "hopf_frequency_hz": res.hopf_frequency_hz,
        "saddle_node_N_c": res.saddle_node_N_c,
        "parameters": p.to_dict(),
        "dimensionless": {k: v for k, v in vars(p.dimensionless()).items()},
    }


def _fmt(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.6g}"
    return str(x)


def print_table(out: dict, stream=sys.stdout) -> None:
    p = out["parameters"]
    w = stream.write
    w(
        f"mc_stability  N_c = {p['N_c']:g}, v_u = {p['v_u']:.6g} m/s "
        f"(v_u~ = {out['dimensionless']['v_u']:.6g}), N_m = {p['N_m']:g}\n"
    )
    w(f"  phase                     {out['phase']}\n")
    w(f"  fixed point exists        {out['fixed_point_exists']}\n")
    fp = out["fixed_point"]
    if fp:
        w(
            f"  x_c0 [m]                  {fp['x_c']:.6g}\n"
            f"  y0 [m]                    {fp['y']:.6g}\n"
            f"  n_m0                      {fp['n_m']:.6g}\n  n_c0 (stable branch)      "
            f"{fp['n_c']:.6g}\n  n_c0 (unstable branch)    {_fmt(out['unstable_branch_n_c'])}\n"
        )
    c = out["coefficients"]
    w("  A, B, C, D                " + ", ".join(_fmt(c[k]) for k in "ABCD") + "\n")
    for re, im in out["eigenvalues"]:
        w(f"  eigenvalue [1/s]          {re:.6g} {'+' if im >= 0 else '-'} {abs(im):.6g} i\n")
    w(f"  oscillation freq. [Hz]    {_fmt(out['oscillation_frequency_hz'])}\n")
    w(f"  sqrt(C/A) freq. [Hz]      {_fmt(out['hopf_frequency_hz'])}\n")
    w(f"  saddle node N_c*          {_fmt(out['saddle_node_N_c'])}\n")
    if "boundaries" in out:
        b = out["boundaries"]
        w(
            "  Hopf v_u [m/s]            "
            + (", ".join(_fmt(v) for v in b["hopf_v_u"]) or "-")
            + "\n  node/spiral v_u [m/s]     "
            + (", ".join(_fmt(v) for v in b["node_spiral_v_u"]) or "-")
            + "\n"
        )
        lo, hi = b["v_u_searched"]
        w(f"  v_u searched [m/s]        {_fmt(lo)} .. {_fmt(hi)}\n")
    if "trajectory" in out:
        t = out["trajectory"]
        w(
            f"  trajectory                {t['class']}  f = {_fmt(t['frequency_hz'])} Hz, "
            f"amplitude x_c = {_fmt(t['amplitude_x_c'])} m\n"
        )


def _clean(obj):
    """JSON-safe: NaN/inf become null."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


def population_json(p: Params, args) -> dict:
    """``mc_stability --theory population``'s object: :func:`mc_ros.core.population.analyse`
    plus the Hopf points (``--boundaries``) and the classified trajectory (``--integrate``)."""
    from mc_ros.core import population

    out = population.analyse(p)
    if "error" in out:
        print(f"mc_stability: population: no steady state: {out['error']}", file=sys.stderr)
    if args.boundaries and "error" not in out:
        v_hi = args.v_u_max if args.v_u_max is not None else 20 * p.v0
        hv = population.hopf_points_vu(
            p, (min(0.05 * p.v0, 0.5 * v_hi), v_hi), POPULATION_HOPF_POINTS
        )
        hn = population.hopf_points_Nc(p, None, POPULATION_HOPF_POINTS)
        out["hopf_v_u"] = [h["v_u"] for h in hv["hopf"]]
        out["hopf_N_c"] = [h["N_c"] for h in hn["hopf"]]
        out["hopf_frequency_hz"] = {
            "v_u": [h["frequency_hz"] for h in hv["hopf"]],
            "N_c": [h["frequency_hz"] for h in hn["hopf"]],
        }
        out["v_u_searched"], out["N_c_searched"] = hv["searched"], hn["searched"]
    if args.integrate and "error" not in out:
        tr = population.integrate(p, POPULATION_T_END, resolution=POPULATION_RESOLUTION)
        t = tr.to_json()
        t["period_s"] = 1.0 / t["frequency_hz"] if t.get("frequency_hz") else None
        out["trajectory"] = t
    return out


def print_population_table(out: dict, stream=sys.stdout) -> None:
    """The population model's result as a table (``mc_stability --theory population``)."""
    w = stream.write
    w(f"mc_stability --theory population\n  phase                     {out['phase']}\n")
    if "error" in out:
        w(f"  error                     {out['error']}\n")
    for i, s in enumerate(out["steady_states"]):
        w(f"  steady state {i + 1} ({s['phase']})\n")
        for k, unit in (
            ("x_c", "m"),
            ("y", "m"),
            ("n_m", ""),
            ("n_c", ""),
            ("traction", "N"),
            ("filament_velocity", "m/s"),
        ):
            w(f"    {k + (f' [{unit}]' if unit else ''):<24}{_fmt(s[k])}\n")
    for re, im in out["eigenvalues"]:
        w(f"  eigenvalue [1/s]          {re:.6g} {'+' if im >= 0 else '-'} {abs(im):.6g} i\n")
    w(f"  oscillation freq. [Hz]    {_fmt(out['oscillation_frequency_hz'])}\n")
    if "hopf_v_u" in out:
        w(
            "  Hopf v_u [m/s]            "
            + (", ".join(_fmt(v) for v in out["hopf_v_u"]) or "-")
            + f"  (searched {_fmt(out['v_u_searched'][0])} .. {_fmt(out['v_u_searched'][1])})\n"
        )
        w(
            "  Hopf N_c                  "
            + (", ".join(_fmt(v) for v in out["hopf_N_c"]) or "-")
            + f"  (searched {_fmt(out['N_c_searched'][0])} .. {_fmt(out['N_c_searched'][1])})\n"
        )
    if "trajectory" in out:
        t = out["trajectory"]
        w(
            f"  trajectory                {t['class']}  f = {_fmt(t['frequency_hz'])} Hz, "
            f"amplitude x_c = {_fmt(t['amplitude_x_c'])} m, amplitude traction = "
            f"{_fmt(t['amplitude_traction'])} N\n"
        )
    if out.get("note"):
        w(f"  note: {out['note']}\n")


def _emit(out: dict, as_json: bool, table) -> int:
    out = _clean(out)
    if as_json:
        json.dump(out, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        table(out)
    return 0


def main(argv: list[str] | None = None) -> int:
    if hasattr(signal, "SIGPIPE"):  # `mc_stability | head` ends quietly
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        p, _extra = load_params(args.params_file, args.overrides)
    except ParameterError as exc:
        print(f"mc_stability: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if args.v_u_max is not None and not (math.isfinite(args.v_u_max) and args.v_u_max > 0):
        print(f"mc_stability: error: --v-u-max = {args.v_u_max!r} must be > 0 m/s", file=sys.stderr)
        return EXIT_USAGE
    if args.theory == "population":
        return _emit(population_json(p, args), args.json, print_population_table)
    res = model.analyse(p)
    out = result_json(p, res)
    if p.k_off == 0:  # Appendix D: the cubic of the permanently bound case
        d = p.dimensionless()
        cj = model.coefficients_koff0(d)
        cf = model.coefficients_koff0_closed_form(d)
        out["coefficients_cubic"] = {k: float(v) for k, v in zip(("A'", "B'", "C'"), cj)}
        out["coefficients_cubic_closed_form"] = {
            k: float(v) for k, v in zip(("A'", "B'", "C'"), cf)
        }
    if args.boundaries:
        out["boundaries"] = model.boundaries(p, args.v_u_max)
    if args.integrate:
        from mc_ros.core import dynamics

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out["trajectory"] = dynamics.classify(
                p, law=args.force_velocity, method=args.method
            ).to_json()
    out = _clean(out)
    if args.json:
        json.dump(out, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print_table(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
