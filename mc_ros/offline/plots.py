"""Figures shared by the offline tools: the phase diagram as ``mc_phase_diagram`` and the
``mc_analyze --report`` draw it (matplotlib, Agg backend, imported only when called).

Phase codes are those of :func:`mc_ros.core.model.phase_grid` (0 S, 1 SS, 2 US, 3 U), drawn
in the colours of :data:`mc_ros.core.model.PHASES`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mc_ros.core import model

__all__ = [
    "pyplot",
    "save",
    "draw_phases",
    "draw_hopf_line",
    "draw_phase_boundaries",
    "draw_population_boundaries",
]


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (files only, no display needed)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def save(fig, path: Path, dpi: int) -> Path:
    """Lay out ``fig``, write it to ``path`` (PNG at ``dpi``), close it; returns ``path``."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def draw_phases(
    ax, x: np.ndarray, y: np.ndarray, phase: np.ndarray, legend_title: str | None = None
) -> None:
    """The phase codes ``phase`` (rows along ``y``, columns along ``x``) in the phase colours,
    with their legend in the upper right corner."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    cmap = ListedColormap(list(model.PHASES.values()))
    ax.pcolormesh(x, y, phase, cmap=cmap, vmin=-0.5, vmax=3.5, shading="nearest")
    ax.legend(
        handles=[Patch(color=c, label=k) for k, c in model.PHASES.items()],
        loc="upper right",
        fontsize=7,
        framealpha=0.8,
        title=legend_title,
        title_fontsize=7,
    )


def draw_hopf_line(ax, x: np.ndarray, y: np.ndarray, hopf_function: np.ndarray) -> None:
    """The Hopf line: the zero contour of the Hopf function (black)."""
    with np.errstate(invalid="ignore"):
        ax.contour(x, y, hopf_function, levels=[0], colors="k", linewidths=1)


def draw_phase_boundaries(ax, x: np.ndarray, y: np.ndarray, data: dict) -> None:
    """The Hopf line (black), the node/spiral boundary (white, dashed) and the saddle node
    (black, dotted) of ``data`` (``hopf_function``, ``phase``, ``fixed_point_exists`` on the
    grid, as :func:`mc_ros.offline.mc_phase_diagram.compute` returns them)."""
    draw_hopf_line(ax, x, y, data["hopf_function"])
    with np.errstate(invalid="ignore"):
        # node/spiral boundary (Eq. pbnosp) drawn where the phase changes between node and
        # spiral; the raw discriminant loses all digits where exp(f_s/f_d) is huge
        spiral = np.isin(data["phase"], (1, 2)).astype(float)
        ax.contour(x, y, spiral, levels=[0.5], colors="w", linewidths=0.8, linestyles="--")
        # saddle node: below it no fixed point exists (the paper's dashed line inside U)
        ax.contour(
            x,
            y,
            data["fixed_point_exists"].astype(float),
            levels=[0.5],
            colors="k",
            linewidths=1,
            linestyles=":",
        )


def draw_population_boundaries(ax, x: np.ndarray, y: np.ndarray, codes: np.ndarray) -> None:
    """The population theory's phase boundaries (codes 0 S, 1 SS, 2 US, 3 U, 4 NFP; rows
    along ``y``) as dashed magenta lines over a phase diagram: stable / unstable (its Hopf
    line), node / spiral and where its steady state ceases to exist."""
    from matplotlib.lines import Line2D

    c = np.asarray(codes, dtype=float)
    with np.errstate(invalid="ignore"):
        for field, style in (
            ((c >= 2) & (c <= 3), "--"),
            (np.isin(c, (1, 2)), ":"),
            (c >= 4, "-."),
        ):
            f = field.astype(float)
            if 0 < f.mean() < 1:
                ax.contour(x, y, f, levels=[0.5], colors="m", linewidths=1.2, linestyles=style)
    leg = ax.get_legend()
    if leg is not None:
        ax.add_artist(leg)  # keep the phase legend beside the new one
    ax.legend(
        handles=[
            Line2D([], [], color="m", ls="--", label="population: unstable"),
            Line2D([], [], color="m", ls=":", label="population: spiral"),
            Line2D([], [], color="m", ls="-.", label="population: no steady state"),
        ],
        loc="lower right",
        fontsize=6,
        framealpha=0.8,
    )
