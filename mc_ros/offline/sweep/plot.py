"""``mc_sweep --plot``: the map of a two-parameter sweep, with the theories' boundaries.

Left: the class the analysis gives most often over the seeds at each point. Right: the mean
over seeds of the slip frequency (when the analysis measures slips) or of the spectral peak
of x_c. Both carry the paper's mean-field phase boundaries (:func:`mc_ros.core.model.
phase_grid` on a fine grid over the same two parameters, with the store's base parameters)
and, when the store holds them, the population model's (its per-point phases). The first
grid parameter is the vertical axis, the second the horizontal one; a log-spaced grid gets a
log axis. With more than two swept parameters, the slice at the first value of the others is
drawn (the title says which).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mc_ros.core.params import PARAM_SPECS, Params
from mc_ros.offline.sweep.run import CLASS_CODES, PHASE_CODES
from mc_ros.util.errors import McRosError

__all__ = ["PlotError", "plot_store", "majority_class", "paper_phases"]

#: fine grid of the paper's boundaries, per axis
BOUNDARY_POINTS = 160
CLASS_COLOURS = {
    "steady": "#4c72b0",
    "noisy_steady": "#8fb0d9",
    "decaying_oscillation": "#55a868",
    "sustained_oscillation": "#c44e52",
    "runaway": "#8172b2",
    "load_and_fail": "#dd8452",
}


class PlotError(McRosError):
    """The store cannot be drawn (one line)."""


def majority_class(codes: np.ndarray) -> np.ndarray:
    """The most frequent class code >= 0 over the last axis (seeds); -1 where none; a tie
    goes to the class listed first in CLASS_CODES."""
    n = len(CLASS_CODES)
    counts = np.stack([(codes == c).sum(axis=-1) for c in range(n)], axis=-1)
    out = np.argmax(counts, axis=-1)
    return np.where(counts.max(axis=-1) > 0, out, -1)


def paper_phases(base: Params, names: tuple[str, str], y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The paper's phase codes (index in PHASE_CODES: S SS US U NFP) on the grid y x x
    (the mean-field theory's :meth:`~mc_ros.core.theory.Theory.phase_grid`)."""
    from mc_ros.core.theory import get_theory

    grid = get_theory("meanfield").phase_grid(base, {names[0]: y, names[1]: x})
    return grid.codes(PHASE_CODES)


def _edges(v: np.ndarray, log: bool) -> np.ndarray:
    """Cell edges around the centres ``v`` (geometric midpoints on a log axis)."""
    v = np.asarray(v, dtype=float)
    if v.size == 1:
        return np.array([v[0] * 0.9, v[0] * 1.1]) if log else np.array([v[0] - 0.5, v[0] + 0.5])
    w = np.log(v) if log else v
    mid = (w[1:] + w[:-1]) / 2
    e = np.concatenate([[w[0] - (mid[0] - w[0])], mid, [w[-1] + (w[-1] - mid[-1])]])
    return np.exp(e) if log else e


def _fine(v: np.ndarray, log: bool) -> np.ndarray:
    lo, hi = float(np.min(v)), float(np.max(v))
    return np.geomspace(lo, hi, BOUNDARY_POINTS) if log else np.linspace(lo, hi, BOUNDARY_POINTS)


def _boundaries(ax, x, y, code, colour, style, label) -> None:
    """Lines where the phase code changes, and each phase's name at its centre."""
    levels = [c + 0.5 for c in range(len(PHASE_CODES) - 1)]
    X, Y = np.meshgrid(x, y)
    if np.unique(code).size > 1:
        ax.contour(X, Y, code, levels=levels, colors=colour, linestyles=style, linewidths=1.4)
    ax.plot([], [], color=colour, linestyle=style, label=label)
    for c in np.unique(code):
        ii, jj = np.nonzero(code == c)
        ax.text(
            np.median(x[jj]),
            np.median(y[ii]),
            PHASE_CODES[int(c)],
            color=colour,
            fontsize=9,
            ha="center",
            va="center",
            fontweight="bold",
        )


def plot_store(store: str | Path, figure: str | Path | None = None) -> Path:
    """Draw the map of the sweep in ``store`` into ``figure`` (default: ``store`` with
    ``.png``); returns the figure's path."""
    import xarray as xr

    store = Path(store)
    if not (store / "zarr.json").is_file():
        raise PlotError(f"--plot {str(store)!r}: not a sweep store")
    try:
        ds = xr.open_zarr(store)
    except Exception as exc:  # noqa: BLE001 - one line
        raise PlotError(f"--plot {str(store)!r}: {type(exc).__name__}: {exc}") from None
    sweep = ds.attrs.get("sweep") or {}
    axes = sweep.get("grid") or []
    if len(axes) < 2:
        raise PlotError(
            f"--plot {str(store)!r}: a map needs two swept parameters, the store has {len(axes)}"
        )
    names = (axes[0]["name"], axes[1]["name"])
    logs = (bool(axes[0].get("log")), bool(axes[1].get("log")))
    fixed = {a["name"]: 0 for a in axes[2:]}
    sel = ds.isel(fixed) if fixed else ds
    base = Params.from_mapping(ds.attrs.get("base_parameters") or {}, ignore=())
    out = Path(figure) if figure else store.with_suffix(".png")
    _draw(sel, base, names, logs, out, _title(ds, axes, fixed))
    return out


def _title(ds, axes, fixed) -> str:
    sweep = ds.attrs.get("sweep") or {}
    done = int((ds["computed_by"].values > 0).sum())
    total = int(ds["computed_by"].size)
    t = (
        f"{sweep.get('model', '?')} model, {sweep.get('seeds', '?')} seeds x "
        f"{sweep.get('duration_s', 0):g} s per point; {done}/{total} runs"
    )
    if fixed:
        t += "; at " + ", ".join(f"{a['name']} = {a['values'][0]:g}" for a in axes[2:])
    return t


def _label(name: str) -> str:
    unit = PARAM_SPECS[name].unit
    return name if unit == "1" else f"{name} [{unit}]"


def _draw(ds, base: Params, names, logs, out: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    y, x = ds[names[0]].values, ds[names[1]].values
    cls = majority_class(ds["observed_class"].values)
    slips = ds["slip_frequency_hz"].values
    use_slips = bool(np.isfinite(slips).any())
    freq = (
        np.nanmean(slips if use_slips else ds["frequency_hz"].values, axis=-1)
        if np.isfinite(slips if use_slips else ds["frequency_hz"].values).any()
        else np.full(cls.shape, np.nan)
    )
    yf, xf = _fine(y, logs[0]), _fine(x, logs[1])
    paper = paper_phases(base, names, yf, xf)
    pop = ds["population_phase"].values
    fig, axs = plt.subplots(1, 2, figsize=(12.5, 5.2), constrained_layout=True)
    colours = ["#dddddd"] + [CLASS_COLOURS.get(c, "#999999") for c in CLASS_CODES]
    cmap = ListedColormap(colours)
    norm = BoundaryNorm(np.arange(-1.5, len(CLASS_CODES) + 0.5), cmap.N)
    xe, ye = _edges(x, logs[1]), _edges(y, logs[0])
    axs[0].pcolormesh(xe, ye, cls, cmap=cmap, norm=norm)
    present = sorted(set(int(c) for c in np.unique(cls)))
    handles = [
        Patch(color=colours[c + 1], label="unclassified" if c < 0 else CLASS_CODES[c])
        for c in present
    ]
    with np.errstate(all="ignore"):
        pm = axs[1].pcolormesh(xe, ye, np.ma.masked_invalid(freq), cmap="viridis")
    fig.colorbar(
        pm,
        ax=axs[1],
        label=("slip frequency" if use_slips else "spectral peak of x_c")
        + " [Hz], mean over seeds",
    )
    for ax in axs:
        _boundaries(ax, xf, yf, paper, "black", "-", "paper (mean-field) phase boundaries")
        if (pop >= 0).any():
            _boundaries(
                ax,
                x,
                y,
                np.where(pop >= 0, pop, PHASE_CODES.index("NFP")),
                "#d62728",
                "--",
                "population model boundaries",
            )
        ax.set_xscale("log" if logs[1] else "linear")
        ax.set_yscale("log" if logs[0] else "linear")
        ax.set_xlabel(_label(names[1]))
        ax.set_ylabel(_label(names[0]))
    axs[0].legend(
        handles=handles + axs[0].get_legend_handles_labels()[0],
        fontsize=8,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.13),
        ncol=3,
        frameon=False,
    )
    axs[0].set_title("observed class (most frequent over seeds)")
    axs[1].set_title("frequency")
    fig.suptitle(title, fontsize=10)
    fig.savefig(out, dpi=110)
    plt.close(fig)
