"""``mc_phase_diagram``: the paper's phase diagrams and limit-cycle maps, as data and figures.

Figures (numbered in the order they appear in the paper's source):

* ``fig3a``  N_c-v_u plane (N_c in [0.5, 15], v_u in [0, 9.26 um/s]), Table 1 defaults
* ``fig5``   N_c-v_u slices at turnover Omega = 0.1 and 0.2 (v_u in [0, 6 um/s])
* ``fig6``   N_m-N_c plane at v_u~ = 1
* ``fig7a``  v_u-f_d plane for k_off = 0 (preset fig7_koff0, inferred scales)
* ``fig9a``  limit-cycle frequency [Hz] and x_c amplitude [m] over v_u-Omega at N_c = 10
  (integrated cycle by cycle, with a progress bar; the paper does not name the axes, see
  docs/paper_deviations.md)

Any other plane: ``--x NAME LO HI --y NAME LO HI`` with SI values (``Omega`` is accepted as a
pseudo-parameter: omega_a = Omega omega_d0 / (1 - Omega)). Every figure writes
``<name>.npz`` (axes, phase codes, names, linear frequency, parameters) and ``<name>.png``.

``--theory population`` draws the N_c-v_u plane of the population model
(:mod:`mc_ros.core.population`, docs/population.md) instead: its phase regions and Hopf line
(the zero contour of its rightmost eigenvalue's real part, magenta), with the paper's lines
overlaid (black: Hopf, white dashed: node/spiral, dotted: saddle node), on a
``-n`` x ``-n`` grid (default 12: about a minute on two cores, with the progress bar) over
the fig3a ranges or ``--x N_c LO HI --y v_u LO HI``; it writes ``population_<plane>.npz``
and ``.png``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from pathlib import Path

import numpy as np

from mc_ros.core import model
from mc_ros.core.labels import TrajectoryKind
from mc_ros.core.params import PARAM_SPECS, ParameterError, Params, load_params, parse_overrides
from mc_ros.core.theory import DEFAULT_THEORY, Theory, get_theory, theory_names
from mc_ros.offline import plots
from mc_ros.util.cli import console_main
from mc_ros.util.cli_types import OneLineParser, add_parameter_options, parameter_overrides
from mc_ros.util.progress import Progress

EXIT_USAGE = 2
#: ``--theory`` choices: the registered theories (:data:`mc_ros.core.theory.THEORIES`); the
#: grid points per axis default to each theory's ``default_grid_points``
THEORIES = theory_names()
#: the paper's lines under a population diagram: points per axis
PAPER_OVERLAY_POINTS = 200
#: phase codes of a theory's N_c-v_u grid (NFP: not drawn)
POPULATION_CODES = {"S": 0, "SS": 1, "US": 2, "U": 3, "NFP": 4}
PSEUDO = ("Omega",)
UNITS = {
    "v_u": (1e-6, "um/s"),
    "f_d": (1e-12, "pN"),
    "v_b": (1e-6, "um/s"),
    "f_s": (1e-12, "pN"),
    "F_b": (1e-12, "pN"),
}


def _si_axes(p: Params, axes: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Translate pseudo-parameters (Omega) into model parameters."""
    out = {}
    for k, v in axes.items():
        if k == "Omega":
            out["omega_a"] = v * p.omega_d0 / (1.0 - v)
        elif k in PARAM_SPECS:
            out[k] = v
        else:
            raise ParameterError(
                f"unknown axis parameter {k!r}; known: "
                f"{', '.join(list(PARAM_SPECS) + list(PSEUDO))}"
            )
    return out


def compute(p: Params, xname: str, xs: np.ndarray, yname: str, ys: np.ndarray) -> dict:
    """Phase codes on the (x, y) grid; result arrays have shape (len(ys), len(xs))."""
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    axes = _si_axes(p, {yname: ys, xname: xs})  # rows y, columns x
    code, info = model.phase_grid(p, **axes)
    return {
        "x_name": xname,
        "y_name": yname,
        "x": xs,
        "y": ys,
        "phase": code.astype(np.int8),
        "phase_names": np.array(list(model.PHASES)),
        "hopf_function": info["hopf_function"],
        "discriminant": info["discriminant"],
        "linear_frequency_hz": info["hopf_frequency_hz"],
        "fixed_point_exists": np.asarray(info["fixed_point_exists"]),
        "saddle_node_N_c": float(model.saddle_node_N_c(p.dimensionless())),
        "params_json": json.dumps(p.to_dict()),
    }


def limit_cycle_map(
    p: Params, xname: str, xs, yname: str, ys, progress: bool = True, rtol: float = 1e-8
) -> dict:
    """Frequency [Hz] and x_c amplitude [m] (half peak-to-peak) of the limit cycle at every
    US point of the grid (NaN elsewhere), by integration (:func:`mc_ros.core.dynamics.classify`)."""
    from mc_ros.core import dynamics

    base = compute(p, xname, xs, yname, ys)
    code = base["phase"]
    todo = np.argwhere(code == 2)
    freq = np.full(code.shape, np.nan)
    amp = np.full(code.shape, np.nan)
    bar = Progress(len(todo), "auto" if progress else "never", unit="limit cycles", digits=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prev: tuple | None = None  # continuation along each row: start on the last cycle
        for n_done, (i, j) in enumerate(todo, 1):
            vals = _si_axes(p, {xname: np.array(base["x"][j]), yname: np.array(base["y"][i])})
            q = p.replace(**{k: float(v) for k, v in vals.items()})
            start = prev[1] if prev is not None and prev[0] == (i, j - 1) else None
            tc = dynamics.classify(q, rtol=rtol, cycle_tol=1e-3, max_periods=600, state0=start)
            if tc.cls == TrajectoryKind.LIMIT_CYCLE and tc.frequency_hz:
                freq[i, j], amp[i, j] = tc.frequency_hz, tc.amplitude_x_c
                prev = ((i, j), tc.final_state)
            else:
                prev = None
            bar.update(n_done)
    bar.close()
    base.update(limit_cycle_frequency_hz=freq, limit_cycle_amplitude_x_c=amp)
    return base


def _axis(name: str, v: np.ndarray) -> tuple[np.ndarray, str]:
    scale, unit = UNITS.get(name, (1.0, PARAM_SPECS[name].unit if name in PARAM_SPECS else "1"))
    return v / scale, f"{name} [{unit}]"


def plot_phases(data: dict, path: Path, title: str) -> None:
    """The phase diagram of ``data`` (:func:`compute`) with its boundaries, as a PNG."""
    plt = plots.pyplot()
    x, xl = _axis(data["x_name"], data["x"])
    y, yl = _axis(data["y_name"], data["y"])
    fig, ax = plt.subplots(figsize=(6, 4.5))
    plots.draw_phases(ax, x, y, data["phase"])
    plots.draw_phase_boundaries(ax, x, y, data)
    ax.set_xlabel(xl)
    ax.set_ylabel(yl)
    ax.set_title(title, fontsize=9)
    plots.save(fig, path, dpi=120)


def plot_cycle_maps(data: dict, path: Path, title: str) -> None:
    """Limit-cycle frequency and x_c amplitude of ``data`` (:func:`limit_cycle_map`), as a
    PNG of two maps with the Hopf line."""
    plt = plots.pyplot()
    x, xl = _axis(data["x_name"], data["x"])
    y, yl = _axis(data["y_name"], data["y"])
    fig, axs = plt.subplots(1, 2, figsize=(10, 4))
    for ax, key, lab, sc in (
        (axs[0], "limit_cycle_frequency_hz", "frequency [Hz]", 1.0),
        (axs[1], "limit_cycle_amplitude_x_c", "x_c amplitude [nm]", 1e9),
    ):
        m = ax.pcolormesh(x, y, data[key] * sc, shading="nearest", cmap="viridis")
        fig.colorbar(m, ax=ax, label=lab)
        plots.draw_hopf_line(ax, x, y, data["hopf_function"])
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
    fig.suptitle(title, fontsize=9)
    plots.save(fig, path, dpi=120)


def figure_specs(n: int) -> dict:
    """The paper's planes: name -> (params, x axis, y axis, title)."""
    P = Params()
    p7, _ = load_params("fig7_koff0")
    lin = np.linspace
    om_n = max(n // 20, 12)
    return {
        "fig3a": (
            P,
            ("N_c", lin(0.5, 15, n)),
            ("v_u", lin(0, 9.26e-6, n)),
            "Fig. 3a: N_c-v_u plane, Table 1",
        ),
        "fig5_omega0.1": (
            P.replace(omega_a=350 * 0.1 / 0.9),
            ("N_c", lin(0.5, 15, n)),
            ("v_u", lin(0, 6e-6, n)),
            "Fig. 5: Omega = 0.1",
        ),
        "fig5_omega0.2": (
            P.replace(omega_a=350 * 0.2 / 0.8),
            ("N_c", lin(0.5, 15, n)),
            ("v_u", lin(0, 6e-6, n)),
            "Fig. 5: Omega = 0.2",
        ),
        "fig6": (
            P.replace(v_u=P.v0),
            ("N_c", lin(0.5, 20, n)),
            ("N_m", lin(1, 200, n)),
            "Fig. 6: N_m-N_c plane at v_u~ = 1",
        ),
        "fig7a": (
            p7,
            ("v_u", lin(0, 2.75e-6, n)),
            ("f_d", lin(0.05e-12, 3.75e-12, n)),
            "Fig. 7a: k_off = 0, v_u-f_d plane (inferred scales)",
        ),
        "fig9a": (
            P.replace(N_c=10.0),
            ("v_u", lin(0.1e-6, 2.0e-6, om_n)),
            ("Omega", lin(0.05, 0.3, om_n)),
            "Fig. 9a: limit cycles at N_c = 10 (axes v_u, Omega: inferred)",
        ),
    }


def build_parser() -> argparse.ArgumentParser:
    ap = OneLineParser(
        prog="mc_phase_diagram",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="\n\n".join(__doc__.split("\n\n")[1:]),
    )
    add_parameter_options(ap, "parameters", positional=True)
    ap.add_argument(
        "--figure",
        action="append",
        default=None,
        help="fig3a, fig5, fig6, fig7a, fig9a or all (repeatable; default fig3a)",
    )
    ap.add_argument("--x", nargs=3, metavar=("NAME", "LO", "HI"), help="custom x axis (SI)")
    ap.add_argument("--y", nargs=3, metavar=("NAME", "LO", "HI"), help="custom y axis (SI)")
    ap.add_argument(
        "-n",
        "--points",
        type=int,
        default=None,
        help="grid points per axis (default 400; 12 with --theory population)",
    )
    ap.add_argument(
        "--theory",
        choices=THEORIES,
        default=DEFAULT_THEORY,
        help="meanfield: the paper's ODE; population: the population model's N_c-v_u "
        "plane with the paper's lines overlaid; default %(default)s",
    )
    ap.add_argument(
        "--workers",
        "--processes",
        dest="workers",
        type=int,
        default=2,
        metavar="N",
        help="worker processes of --theory population (default 2), as mc_sweep's --workers; "
        "--processes is the older, deprecated spelling",
    )
    ap.add_argument("--out", default="phase_diagrams", help="output directory")
    ap.add_argument("--no-plot", action="store_true", help="write data only")
    return ap


@console_main("mc_phase_diagram")
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    theory = get_theory(args.theory)
    if args.points is None:
        args.points = theory.default_grid_points
    if theory.grid_parameters is not None:  # a theory of the N_c-v_u plane only
        return population_main(args, theory)
    if args.points < 2 or args.points > 4000:
        raise ParameterError(f"--points = {args.points} out of range [2, 4000]")
    jobs = _jobs(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for name, (p, (xn, xs), (yn, ys), title) in jobs.items():
        cycles = name.startswith("fig9a")
        data = limit_cycle_map(p, xn, xs, yn, ys) if cycles else compute(p, xn, xs, yn, ys)
        np.savez_compressed(out / f"{name}.npz", **data)
        if not args.no_plot:
            (plot_cycle_maps if cycles else plot_phases)(data, out / f"{name}.png", title)
        print(f"{name}: {out / name}.npz" + ("" if args.no_plot else f", {out / name}.png"))
    return 0


def population_compute(
    p: Params,
    N_c: np.ndarray,
    v_u: np.ndarray,
    processes: int = 2,
    progress: bool = True,
    theory: Theory | None = None,
) -> dict:
    """A theory's (default: the population model's) phase codes (0 S, 1 SS, 2 US, 3 U, 4 NFP),
    frequency [Hz] and rightmost real part [1/s] on the N_c x v_u grid
    (:meth:`~mc_ros.core.theory.Theory.phase_grid`); arrays of shape (len(v_u), len(N_c)),
    rows along v_u as :func:`compute` has them (``leading_real`` NaN where the theory has
    none)."""
    theory = theory if theory is not None else get_theory("population")
    bar = Progress(len(N_c) * len(v_u), "auto" if progress else "never", unit="points", digits=0)
    try:
        grid = theory.phase_grid(
            p, {"N_c": N_c, "v_u": v_u}, processes=processes, progress=bar.update
        )
    finally:
        bar.close()
    codes = grid.codes(tuple(POPULATION_CODES)).astype(float)
    lead = grid.leading_real if grid.leading_real is not None else np.full(codes.shape, np.nan)
    d = {"frequency_hz": grid.frequency_hz, "leading_real": lead}
    return {
        "x_name": "N_c",
        "y_name": "v_u",
        "x": np.asarray(N_c, float),
        "y": np.asarray(v_u, float),
        "phase": codes.T,
        "phase_names": list(POPULATION_CODES),
        "frequency_hz": d["frequency_hz"].T,
        "leading_real": d["leading_real"].T,
        "parameters": json.dumps(p.to_dict()),
    }


def plot_population(data: dict, paper: dict, path: Path, title: str) -> None:
    """Population phases and Hopf line (magenta) with the paper's lines (``paper``: a
    :func:`compute` result over the same plane), as a PNG."""
    from matplotlib.lines import Line2D

    plt = plots.pyplot()
    x, xl = _axis("N_c", data["x"])
    y, yl = _axis("v_u", data["y"])
    fig, ax = plt.subplots(figsize=(6, 4.5))
    shown = np.where(data["phase"] >= 4, np.nan, data["phase"])
    plots.draw_phases(ax, x, y, shown, legend_title="population")
    lead = data["leading_real"]
    if np.nanmin(lead) < 0 < np.nanmax(lead):
        with np.errstate(invalid="ignore"):
            ax.contour(x, y, lead, levels=[0], colors="m", linewidths=1.5)
    px, _ = _axis("N_c", paper["x"])
    py, _ = _axis("v_u", paper["y"])
    plots.draw_phase_boundaries(ax, px, py, paper)
    ax.add_artist(ax.get_legend())
    ax.legend(
        handles=[
            Line2D([], [], color="m", label="population: Hopf"),
            Line2D([], [], color="k", label="paper: Hopf"),
            Line2D([], [], color="k", ls=":", label="paper: saddle node"),
        ],
        loc="lower right",
        fontsize=6,
        framealpha=0.8,
    )
    ax.set_xlim(x[0], x[-1])
    ax.set_ylim(min(py[0], y[0]), y[-1])
    ax.set_xlabel(xl)
    ax.set_ylabel(yl)
    ax.set_title(title, fontsize=9)
    plots.save(fig, path, dpi=120)


def _population_plane(args) -> tuple[Params, np.ndarray, np.ndarray, str]:
    """(params, N_c axis, v_u axis [m/s], plane name) of ``--theory population``."""
    if args.figure and set(args.figure) - {"fig3a"}:
        raise ParameterError(
            "--theory population draws the N_c-v_u plane only (fig3a or "
            "--x N_c LO HI --y v_u LO HI)"
        )
    if args.points < 2 or args.points > 400:
        raise ParameterError(
            f"--points = {args.points} out of range [2, 400] for the "
            "population model (~0.2 s per point)"
        )
    if args.workers < 1:
        raise ParameterError(f"--workers = {args.workers} must be >= 1")
    p, _ = load_params(args.params_file, parameter_overrides(args))
    n = args.points
    if not (args.x or args.y):
        return p, np.linspace(0.5, 15.0, n), np.linspace(0.1e-6, 9.26e-6, n), "fig3a"
    if not (args.x and args.y) or args.x[0] != "N_c" or args.y[0] != "v_u":
        raise ParameterError("--theory population: give --x N_c LO HI --y v_u LO HI")
    (_, x0, x1), (_, y0, y1) = args.x, args.y
    lo_x, hi_x = _bound("--x", x0), _bound("--x", x1)
    lo_y, hi_y = _bound("--y", y0), _bound("--y", y1)
    if not (0 < lo_x < hi_x and 0 < lo_y < hi_y and math.isfinite(hi_x * hi_y)):
        raise ParameterError("--theory population: need 0 < LO < HI on both axes")
    return p, np.linspace(lo_x, hi_x, n), np.linspace(lo_y, hi_y, n), "N_c_v_u"


def population_main(args: argparse.Namespace, theory: Theory | None = None) -> int:
    """``mc_phase_diagram --theory NAME`` for a theory of the N_c-v_u plane (default: the
    population model): its diagram with the paper's lines overlaid."""
    theory = theory if theory is not None else get_theory("population")
    p, N_c, v_u, plane = _population_plane(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    data = population_compute(p, N_c, v_u, args.workers, theory=theory)
    name = f"{theory.name}_{plane}"
    np.savez_compressed(out / f"{name}.npz", **data)
    if not args.no_plot:
        m = PAPER_OVERLAY_POINTS
        paper = compute(
            p, "N_c", np.linspace(N_c[0], N_c[-1], m), "v_u", np.linspace(0.0, v_u[-1], m)
        )
        plot_population(
            data,
            paper,
            out / f"{name}.png",
            "population model (colours, magenta Hopf line) and the paper's lines",
        )
    counts = {k: int(np.sum(data["phase"] == c)) for k, c in POPULATION_CODES.items()}
    print(
        f"{name}: {out / name}.npz"
        + ("" if args.no_plot else f", {out / name}.png")
        + "; phases "
        + ", ".join(f"{k} {v}" for k, v in counts.items() if v)
    )
    return 0


def _bound(option: str, text: str) -> float:
    """An axis end of ``--x``/``--y`` as a number (ParameterError naming it otherwise)."""
    try:
        return float(text)
    except ValueError:
        raise ParameterError(f"{option}: {text!r} is not a number") from None


def _jobs(args) -> dict:
    if args.x or args.y:
        if not (args.x and args.y):
            raise ParameterError("--x and --y go together")
        p, _ = load_params(args.params_file, parameter_overrides(args))
        axes = []
        for name, lo, hi in (args.x, args.y):
            lo_f, hi_f = _bound(f"axis {name}", lo), _bound(f"axis {name}", hi)
            if not (math.isfinite(lo_f) and math.isfinite(hi_f) and lo_f < hi_f):
                raise ParameterError(f"axis {name}: need finite LO < HI, got {lo} {hi}")
            _si_axes(p, {name: np.array([lo_f])})
            axes.append((name, np.linspace(lo_f, hi_f, args.points)))
        return {f"{axes[0][0]}_{axes[1][0]}": (p, axes[0], axes[1], "custom plane")}
    specs = figure_specs(args.points)
    wanted = args.figure or ["fig3a"]
    if "all" in wanted:
        wanted = ["fig3a", "fig5", "fig6", "fig7a", "fig9a"]
    jobs = {}
    for w in wanted:
        keys = [k for k in specs if k == w or k.startswith(w + "_")]
        if not keys:
            raise ParameterError(
                f"unknown figure {w!r}; known: fig3a, fig5, fig6, fig7a, fig9a, all"
            )
        for k in keys:
            p, xa, ya, title = specs[k]
            if args.params_file:
                p = load_params(args.params_file)[0]
            p = p.replace(**parse_overrides(parameter_overrides(args)))
            jobs[k] = (p, xa, ya, title)
    return jobs


if __name__ == "__main__":
    sys.exit(main())
