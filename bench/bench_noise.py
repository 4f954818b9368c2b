"""The linear-noise approximation of the population model against the kernel (not a timed
test), and the speed of one point's noise analysis.

    python bench/bench_noise.py --timing             # one noise analysis at the node default
    python bench/bench_noise.py --kernel             # kernel runs (cached in --cache)
    python bench/bench_noise.py --compare            # LNA vs kernel tables (from the cache)
    python bench/bench_noise.py --convergence        # S(f) in bands at resolution 1, 2, 4

Kernel: ``StochasticSimulator`` with N_m, N_c and Gamma scaled by s, values divided by s
(CVs and spectra of counts and forces scale as 1/s in variance, so the LNA is evaluated at
the scaled parameters), 10 s warm-up, ``--duration`` s recorded at 200 Hz. No kernel setting
is tuned. Prints the load average (the machine is shared: times scale with it).
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from mc_ros.core.params import Params, load_params  # noqa: E402

READOUTS = ("n_m", "n_c", "x_c", "y", "traction")
#: frequency bands [Hz] of the spectral comparison
BANDS = ((0.05, 0.3), (0.3, 1.0), (1.0, 2.0), (2.0, 4.0), (4.0, 8.0), (8.0, 20.0))
WARMUP = 10.0


def points() -> dict[str, Params]:
    p0 = Params()
    slow = p0.replace(omega_a=5.0, omega_d0=5.0)
    return {
        "table1_Nc10_v0": p0.replace(N_c=10.0, v_u=p0.v0),
        "table1_Nc4_2v0": p0.replace(N_c=4.0, v_u=2 * p0.v0),
        "table1_Nc20_v0": p0.replace(N_c=20.0, v_u=p0.v0),
        "slow_Nc10_0.5um": slow.replace(N_c=10.0, v_u=0.5e-6),
        "slow_Nc20_2um": slow.replace(N_c=20.0, v_u=2.0e-6),
        "node_default": load_params("stochastic_cycles")[0],
        "slow_Nc20_2v0": slow.replace(N_c=20.0, v_u=2 * p0.v0),
    }


def scaled(p: Params, s: float) -> Params:
    return p.replace(N_m=round(p.N_m * s), N_c=round(p.N_c * s), Gamma=p.Gamma * s)


def kernel_run(p: Params, s: float, duration: float, seed: int) -> dict[str, np.ndarray]:
    from mc_ros.sim import StochasticSimulator

    sim = StochasticSimulator(scaled(p, s), seed=seed)
    sim.advance(WARMUP)
    smp = sim.advance(duration)
    return {k: np.asarray(getattr(smp, k), float) for k in READOUTS} | {
        "dt": np.array(sim.sample_period)
    }


def run_kernel(cache: Path, sizes: list[float], duration: float, names: list[str]) -> None:
    cache.mkdir(parents=True, exist_ok=True)
    for s in sizes:
        for name in names:
            p = points()[name]
            f = cache / f"{name}_s{s:g}_T{duration:g}.npz"
            if f.exists():
                continue
            t0 = time.perf_counter()
            d: dict[str, Any] = kernel_run(p, s, duration, seed=7)
            np.savez(f, **d)
            print(
                f"  kernel {name:16s} s = {s:<4g} {duration:g} s in "
                f"{time.perf_counter() - t0:.1f} s (load {os.getloadavg()[0]:.1f})",
                flush=True,
            )


def lna_bands(r, fs: float) -> dict[str, np.ndarray]:
    """LNA band means of G(f) aliased by sampling at fs (folds -1, 0, +1), per read-out."""
    out = {}
    fb = np.concatenate([np.linspace(lo, hi, 5) for lo, hi in BANDS])
    G = {k: np.zeros(fb.size) for k in ("traction", "n_m", "n_c")}
    for ff in (fb, fs - fb, fs + fb):
        g = r.psd(ff)
        for k in G:
            G[k] += g[k]
    for k in G:
        out[k] = G[k].reshape(len(BANDS), 5).mean(1)
    return out


def kernel_bands(v: np.ndarray, dt: float) -> tuple[np.ndarray, float | None]:
    from scipy.signal import welch

    f, G = welch(v - v.mean(), fs=1 / dt, nperseg=4096)
    bands = np.array([G[(f >= lo) & (f <= hi)].mean() for lo, hi in BANDS])
    sel = f >= 0.05
    fp = float(f[sel][np.argmax(G[sel])])
    return bands, fp


def compare(cache: Path, sizes: list[float], duration: float, names: list[str]) -> None:
    from mc_ros.core.population.noise import noise_analysis

    rows, band_rows = [], []
    for name in names:
        p = points()[name]
        t0 = time.process_time()
        r = noise_analysis(p)
        cpu = time.process_time() - t0
        if not r.valid:
            print(f"  {name}: LNA not valid: {r.reason}")
            continue
        lb = None
        for s in sizes:
            f = cache / f"{name}_s{s:g}_T{duration:g}.npz"
            if not f.exists():
                continue
            d = np.load(f)
            dt = float(d["dt"])
            if lb is None:
                lb = lna_bands(r, 1 / dt)
            cells = []
            for k in ("traction", "n_m", "n_c"):
                v = d[k] / (1 if k in ("x_c", "y") else s)
                cv_k = v.std() / abs(v.mean())
                cv_r = r.readouts[k].cv
                assert cv_r is not None  # the readouts' means are not 0 here
                cv_l = cv_r * (1 / math.sqrt(s))
                cells.append(f"{cv_k:.3g} / {cv_l:.3g} ({100 * (cv_k / cv_l - 1):+.0f} %)")
                if k == "traction":
                    kb, kp = kernel_bands(v, dt)
                    ratio = kb / (lb[k] / s)
                    band_rows.append(
                        f"| {name} | {s:g} | "
                        + " | ".join(f"{x:.2f}" for x in ratio)
                        + f" | {kp:.2f} | {r.readouts[k].psd_peak_hz or float('nan'):.2f} "
                        f"(Q {r.readouts[k].psd_peak_q or float('nan'):.2f}) |"
                    )
            rows.append(f"| {name} | {s:g} | " + " | ".join(cells) + f" | {cpu:.2f} |")
    print("| point | s | traction CV kernel / LNA | n_m CV | n_c CV | LNA cpu [s] |")
    print("| --- | --- | --- | --- | --- | --- |")
    print("\n".join(rows))
    print()
    hdr = " | ".join(f"{lo:g}-{hi:g} Hz" for lo, hi in BANDS)
    print(f"| point | s | {hdr} | kernel peak [Hz] | LNA peak [Hz] |")
    print("| --- | --- |" + " --- |" * (len(BANDS) + 2))
    print("\n".join(band_rows))


def timing() -> None:
    from mc_ros.core.population.noise import noise_analysis

    p = points()["node_default"]
    noise_analysis(p)
    c0, w0 = time.process_time(), time.perf_counter()
    noise_analysis(p, duration_s=30.0)
    print(
        f"  noise_analysis(node default): cpu {time.process_time() - c0:.2f} s, wall "
        f"{time.perf_counter() - w0:.2f} s (load {os.getloadavg()[0]:.1f})"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kernel", action="store_true")
    ap.add_argument("--compare", action="store_true")
    ap.add_argument("--timing", action="store_true")
    ap.add_argument("--convergence", action="store_true")
    ap.add_argument("--cache", type=Path, default=Path("/tmp/mc_ros_noise_cache"))
    ap.add_argument("--sizes", default="10,30")
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--points", default=",".join(points()))
    a = ap.parse_args()
    sizes = [float(v) for v in a.sizes.split(",")]
    names = a.points.split(",")
    if a.kernel:
        run_kernel(a.cache, sizes, a.duration, names)
    if a.compare:
        compare(a.cache, [1.0, *sizes], a.duration, names)
    if a.timing:
        timing()


if __name__ == "__main__":
    main()
