"""Stiffness sensing: the Chan & Odde (2008) motor-clutch set on a compliant substrate, swept
over k_s (docs/substrate.md, "The stiffness sweep").

For each k_s (log-spaced, >= 4 decades) the stochastic kernel runs ``--seeds`` seeds of
``--duration`` s after ``--warmup`` s; reported per point (means over seeds, +- the spread of
the seed means / sqrt(seeds)):

* mean traction |T| [pN] and mean retrograde flow -<V> [nm/s] (filament displacement over time);
* slip frequency [1/s]: a *slip* is a failure of the adhesion, |T| falling to half of its
  maximum over the preceding 1 s, from a maximum of at least 10 % of the motors' stall force
  N_m f_s; the detector re-arms once |T| has risen back to twice its minimum since the slip,
  above that 10 % and above half its maximum over the preceding 1 s. A *load-and-fail slip*
  is one from a maximum of at least 50 % of
  N_m f_s: the motors loaded the adhesion to half their stall force before it failed;
* the regime: ``load_and_fail`` with at least 3 load-and-fail slips per run; otherwise
  ``frictional_slippage`` when the flow is fast, -<V> > 0.5 v_u, else ``stalled`` (slow flow
  without failures).

Soft substrates load slowly (t_load = N_m f_s / (k_s v_u), 125 s at 0.01 pN/nm), so each point
runs for at least ``--loads`` (4) t_load after a warm-up of at least t_load.

The optimum is the maximum of a parabola through the three points around the largest mean
|T| in log k_s; printed beside Bangasser's criterion k_opt = n_c F_b k_on / (v_u H(n_c)).

    python bench/bench_stiffness.py                      # 13 points, 2 seeds (~10 CPU min)
    python bench/bench_stiffness.py --points 9 --seeds 1 --duration 60 --loads 3  # the figure
    python bench/bench_stiffness.py --points 5 --duration 30 --seeds 1   # quick look
    python bench/bench_stiffness.py --figure docs/figures/stiffness_sweep.png --json out.json
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.ndimage import maximum_filter1d

from mc_ros.core.params import Params, load_params
from mc_ros.core.stability import analyse
from mc_ros.sim import StochasticSimulator

SAMPLE_PERIOD = 0.01  # [s]
MAX_STEP = 5e-6  # [s] << Gamma / K = 25-80 us for this set (config/chan_odde_2008.yaml)
SLIP_WINDOW = 1.0  # [s]
SLIP_MIN_SHARE = 0.1  # of N_m f_s
LOAD_AND_FAIL_SHARE = 0.5  # of N_m f_s
LOAD_AND_FAIL_SLIPS = 3  # per run


def slips(traction: np.ndarray, stall: float, dt: float = SAMPLE_PERIOD) -> tuple[int, int]:
    """(slips, load-and-fail slips) of |traction| (see the module docstring)."""
    L = np.abs(traction)
    w = max(2, int(round(SLIP_WINDOW / dt)))
    # maximum over the preceding window (inclusive of the present sample)
    peak = maximum_filter1d(L, size=w, origin=(w - 1) // 2)
    floor = SLIP_MIN_SHARE * stall
    armed, n, big, low = True, 0, 0, 0.0
    for x, m in zip(L, peak):
        if armed and m >= floor and x <= 0.5 * m:
            n += 1
            big += m >= LOAD_AND_FAIL_SHARE * stall
            armed, low = False, x
        elif not armed:
            low = min(low, x)
            armed = x >= max(floor, 2.0 * low) and x > 0.5 * m
    return n, big


def run_point(p: Params, seed: int, warmup: float, duration: float, loads: float = 4.0) -> dict:
    t_load = p.N_m * p.f_s / (p.k_s * p.v_u)
    sim = StochasticSimulator(p, seed=seed, sample_period=SAMPLE_PERIOD, max_step=MAX_STEP)
    sim.advance(max(warmup, t_load))
    s = sim.advance(max(duration, loads * t_load))
    span = float(s.t[-1] - s.t[0])
    flow = -(s.filament_position[-1] - s.filament_position[0]) / span
    n_slips, n_big = slips(s.traction, p.N_m * p.f_s)
    return {
        "traction_pN": float(-np.mean(s.traction) * 1e12),
        "flow_nm_s": flow * 1e9,
        "slip_hz": n_slips / span,
        "load_and_fail_hz": n_big / span,
        "load_and_fail_slips": float(n_big),
        "duration_s": span,
        "n_c": float(np.mean(s.n_c)),
        "peak_traction_pN": float(np.percentile(-s.traction, 99) * 1e12),
        "substrate_nm": float(-np.mean(s.substrate_displacement) * 1e9),
    }


def regime(point: dict, v_u: float) -> str:
    if point["load_and_fail_slips"] >= LOAD_AND_FAIL_SLIPS:
        return "load_and_fail"
    if point["flow_nm_s"] > 0.5 * v_u * 1e9:
        return "frictional_slippage"
    return "stalled"


def harmonic(n: int) -> float:
    return float(np.sum(1.0 / np.arange(1, n + 1)))


def optimum(k_s: np.ndarray, traction: np.ndarray) -> float:
    """k_s [N/m] at the maximum of a parabola in log k_s through the top point and its
    neighbours (the top point itself at an end of the sweep)."""
    i = int(np.argmax(traction))
    if i == 0 or i == len(k_s) - 1:
        return float(k_s[i])
    x = np.log10(k_s[i - 1 : i + 2])
    a, b, _ = np.polyfit(x, traction[i - 1 : i + 2], 2)
    return float(10 ** (-b / (2 * a))) if a < 0 else float(k_s[i])


def sweep(
    base: Params, k_values, seeds: int, warmup: float, duration: float, loads: float = 4.0
) -> list[dict]:
    rows = []
    for k_s in k_values:
        p = base.replace(k_s=float(k_s), compliant_substrate=True)
        t0 = time.perf_counter()
        runs = [run_point(p, seed, warmup, duration, loads) for seed in range(1, seeds + 1)]
        row: dict[str, Any] = {"k_s": float(k_s)}
        for key in runs[0]:
            vals = np.array([r[key] for r in runs])
            row[key] = float(vals.mean())
            row[key + "_se"] = float(vals.std(ddof=1) / math.sqrt(seeds)) if seeds > 1 else None
        row["regime"] = regime(row, base.v_u)
        row["meanfield_phase"] = str(analyse(p).phase)
        row["wall_s"] = time.perf_counter() - t0
        rows.append(row)
        print(
            f"k_s = {k_s * 1e3:9.4g} pN/nm: |T| = {row['traction_pN']:7.1f} pN, flow = "
            f"{row['flow_nm_s']:6.1f} nm/s, slips {row['slip_hz']:.3f} /s, n_c = "
            f"{row['n_c']:5.1f}, {row['regime']}, mean field {row['meanfield_phase']} "
            f"({row['wall_s']:.0f} s)",
            flush=True,
        )
    return rows


def figure(rows: list[dict], base: Params, k_opt: float, k_bangasser: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = np.array([r["k_s"] for r in rows]) * 1e3  # pN/nm
    fig, axes = plt.subplots(3, 1, figsize=(6.4, 8.0), sharex=True)
    for ax, key, label in zip(
        axes,
        ("traction_pN", "flow_nm_s", "slip_hz"),
        ("mean traction |T| [pN]", "retrograde flow [nm/s]", "slip frequency [1/s]"),
    ):
        y = np.array([r[key] for r in rows])
        se = np.array([r[key + "_se"] or 0.0 for r in rows])
        ax.errorbar(
            k,
            y,
            yerr=se,
            marker="o",
            ms=4,
            capsize=2,
            label="all slips" if key == "slip_hz" else None,
        )
        ax.set_ylabel(label)
        ax.axvline(k_opt * 1e3, color="C3", ls="-", lw=1, label=f"optimum {k_opt * 1e3:.2g}")
        ax.axvline(
            k_bangasser * 1e3, color="C2", ls="--", lw=1, label=f"Bangasser {k_bangasser * 1e3:.2g}"
        )
    axes[1].axhline(0.5 * base.v_u * 1e9, color="grey", ls=":", lw=1, label="0.5 v_u")
    axes[2].plot(
        k,
        [r["load_and_fail_hz"] for r in rows],
        marker="s",
        ms=4,
        color="C1",
        label="load-and-fail slips (peak >= 0.5 N_m f_s)",
    )
    axes[2].set_yscale("symlog", linthresh=0.01)
    axes[2].legend(fontsize=7, loc="upper left")
    for r, kk in zip(rows, k):
        axes[2].annotate(
            {"load_and_fail": "L", "frictional_slippage": "F", "stalled": "S"}[r["regime"]],
            (kk, r["slip_hz"]),
            textcoords="offset points",
            xytext=(0, 6),
            ha="center",
            fontsize=8,
        )
    axes[0].legend(fontsize=8, title="k_s [pN/nm]", title_fontsize=8)
    axes[1].legend(fontsize=8)
    axes[2].set_xscale("log")
    axes[2].set_xlabel("substrate stiffness k_s [pN/nm]")
    fig.suptitle(
        "Chan & Odde 2008 set, stochastic kernel (L load-and-fail, F frictional slippage)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"figure: {path}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--k-min", type=float, default=1e-5, help="[N/m] (default 0.01 pN/nm)")
    ap.add_argument("--k-max", type=float, default=1e-1, help="[N/m] (default 100 pN/nm)")
    ap.add_argument("--points", type=int, default=13)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--warmup", type=float, default=10.0, help="[s]")
    ap.add_argument("--duration", type=float, default=100.0, help="[s] per seed")
    ap.add_argument(
        "--loads",
        type=float,
        default=4.0,
        help="run at least this many loading times N_m f_s / (k_s v_u)",
    )
    ap.add_argument("--figure", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    base = load_params("chan_odde_2008")[0]
    k_values = np.logspace(math.log10(a.k_min), math.log10(a.k_max), a.points)
    rows = sweep(base, k_values, a.seeds, a.warmup, a.duration, a.loads)
    k = np.array([r["k_s"] for r in rows])
    k_opt = optimum(k, np.array([r["traction_pN"] for r in rows]))
    n_c = int(base.N_c)
    k_b = n_c * base.F_b * base.k_on / (base.v_u * harmonic(n_c))
    print(
        f"RESULT optimum k_s = {k_opt * 1e3:.3g} pN/nm (sweep), Bangasser's criterion "
        f"n_c F_b k_on / (v_u H(n_c)) = {k_b * 1e3:.3g} pN/nm, ratio {k_opt / k_b:.2f}"
    )
    if a.json:
        a.json.write_text(
            json.dumps(
                {
                    "rows": rows,
                    "k_opt": k_opt,
                    "k_bangasser": k_b,
                    "args": {k: str(v) for k, v in vars(a).items()},
                },
                indent=1,
            )
        )
    if a.figure:
        figure(rows, base, k_opt, k_b, a.figure)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
