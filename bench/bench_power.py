#!/usr/bin/env python3
"""The power of mc_analyze's verdicts: false alarms on the truth, detections of wrong claims.

Not a test (a statistical measurement; the table goes into docs/analysis.md, "Power"). For
each point -- the node's default (config/stochastic_cycles.yaml: N_c = 4, v_u = 0.5 um/s) and
Table 1 at N_c = 10, v_u = v0 -- it records ``--recordings`` independent sessions of the
stochastic kernel (30 s each, ``--seconds``) at the true parameters and at mismatched truths
(N_c + 1, 1.5 x v_u, 1.5 x k_on, N_c + 2), and analyses every one of them as mc_analyze
does, with the *claimed* parameters (the point's own):

* each recording is the kernel's arrays (:class:`mc_ros.sim.StochasticSimulator` from
  sim_node's free start, 200 Hz; sim_node's data is the simulator's), analysed through
  ``recording_from_arrays`` + ``analyze`` -- the path of a bag read back by
  ``load_recording``, without writing the bag;
* ``agrees_population`` is the verdict of ``analyze`` itself without the ensemble (the
  finite-size bias allowed for), and again with the ensemble below (the bias measured by its
  runs);
* ``agrees_stochastic`` is ``agreement_stochastic`` of that segment against an ensemble of
  ``--runs`` kernel runs at the claimed parameters, drawn from the true row's recordings
  (without the recording itself): those are exactly the runs the ensemble would make (the
  kernel at the claimed parameters, observed by the same code with the same transient), so the
  ensemble costs no extra kernel time here.

Output: per row, how often each verdict said "disagrees" -- the false-alarm rate on the true
row, the detection rate on the others -- with its 95 % Clopper-Pearson interval. The
recordings are cached (``--cache``), so a re-run with another rule only re-analyses.

    python bench/bench_power.py [--recordings 20] [--seconds 30] [--runs 8] [--points default]
"""

from __future__ import annotations

import argparse
import sys
import time
import zlib
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from mc_ros.core.params import Params, load_params  # noqa: E402

DT = 0.005  #: [s] sim_node's sample period (200 Hz)
ROLES = ("n_m", "n_c", "x_c", "y", "traction")


def points() -> dict[str, Params]:
    """The claimed parameter points, by name."""
    return {
        "default": load_params("stochastic_cycles")[0],
        "table1_Nc10": Params(N_c=10, v_u=Params().v0),
    }


def truths(p: Params) -> list[tuple[str, Params]]:
    """(row label, true parameters): the claim itself, then the mismatched truths."""
    return [
        ("true", p),
        ("N_c + 1", p.replace(N_c=p.N_c + 1)),
        ("1.5 x v_u", p.replace(v_u=1.5 * p.v_u)),
        ("1.5 x k_on", p.replace(k_on=1.5 * p.k_on)),
        ("N_c + 2", p.replace(N_c=p.N_c + 2)),
    ]


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Two-sided Clopper-Pearson interval of a binomial rate k / n."""
    from scipy.stats import beta

    a = 1 - level
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def seed_of(point: str, row: str, k: int) -> int:
    """A seed per recording, distinct across points and rows."""
    return (zlib.crc32(f"{point}/{row}".encode()) + 104729 * k) % (2**31 - 1)


def recording(p: Params, seed: int, seconds: float, cache: Path | None) -> dict[str, np.ndarray]:
    """The kernel's arrays (t and the roles) of one session, cached as .npz."""
    path = None
    if cache is not None:
        key = zlib.crc32(repr((sorted(p.to_dict().items()), seed, seconds, DT)).encode())
        path = cache / f"rec_{key:08x}.npz"
        if path.is_file():
            with np.load(path) as z:
                return {k: z[k] for k in z.files}
    from mc_ros.sim import StochasticSimulator

    s = StochasticSimulator(p, seed=seed, sample_period=DT).advance(seconds)
    out: dict[str, Any] = {"t": np.asarray(s.t)} | {r: np.asarray(getattr(s, r)) for r in ROLES}
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, **out)
    return out


def analyse(arrays: dict[str, np.ndarray], claimed: Params, seed: int):
    """The recording's one segment as mc_analyze sees it, with the claimed parameters."""
    from mc_ros.offline.analysis import analyze, recording_from_arrays

    rec = recording_from_arrays(
        arrays["t"], {r: arrays[r] for r in ROLES}, params=claimed, model="stochastic"
    )
    rec.seed = seed
    return analyze(rec, ensemble=False, keep_data=True).segments[0]


def ensemble_verdicts(
    seg, pool: list, skip: int | None, runs: int, rng
) -> tuple[bool | None, bool | None]:
    """(agrees_stochastic, agrees_population with the ensemble) of ``seg`` against ``runs``
    members of ``pool`` (observed kernel runs at the claimed parameters), drawn without
    ``pool[skip]``: the ensemble's verdict, and the population verdict with the finite-size
    bias measured by those runs."""
    from mc_ros.offline.analysis.ensemble import agreement_stochastic, run_of, summarise_runs
    from mc_ros.offline.analysis.population import agreement_population

    idx = [i for i in range(len(pool)) if i != skip]
    pick = rng.choice(idx, size=min(runs, len(idx)), replace=False)
    dur = float(seg.end - seg.start)
    pred = summarise_runs([run_of(pool[i], 0) for i in pick])
    pred.update(
        runs=len(pick),
        runs_finished=len(pick),
        complete=True,
        duration_s=dur,
        transient_s=seg.transient_s,
    )
    pop = agreement_population(seg, seg.predicted_population, None, pred)[0]
    return agreement_stochastic(seg, pred)[0], pop


def row_line(label: str, verdicts: dict[str, list[bool | None]]) -> str:
    cells = []
    for v in verdicts.values():
        n = sum(x is not None for x in v)
        k = sum(x is False for x in v)
        lo, hi = clopper_pearson(k, n) if n else (float("nan"), float("nan"))
        cells.append(
            f"{k:>3d}/{n:<3d} {100 * k / max(n, 1):5.1f} % [{100 * lo:4.1f}, {100 * hi:5.1f}]"
        )
    return f"  {label:<12s} " + "  ".join(cells)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--recordings", type=int, default=20, help="recordings per row (>= 20)")
    ap.add_argument(
        "--true-recordings",
        type=int,
        default=None,
        help="recordings of the true row (default --recordings; more narrow the false-alarm "
        "rate's interval and enlarge the ensembles' pool)",
    )
    ap.add_argument("--seconds", type=float, default=30.0, help="length of each recording [s]")
    ap.add_argument("--runs", type=int, default=8, help="ensemble runs per verdict")
    ap.add_argument("--points", nargs="+", default=list(points()), choices=list(points()))
    ap.add_argument("--cache", default="/tmp/mc_ros_power", help="recordings cache directory")
    ap.add_argument("--generate-only", action="store_true", help="only record (fill the cache)")
    a = ap.parse_args(argv)
    cache = Path(a.cache) if a.cache else None
    rng = np.random.default_rng(12345)
    t_start = time.perf_counter()
    for name in a.points:
        claimed = points()[name]
        rows = truths(claimed)
        print(
            f"{name}: claimed N_c = {claimed.N_c:g}, v_u = {claimed.v_u:.4g} m/s, "
            f"k_on = {claimed.k_on:g} /s; {a.recordings} x {a.seconds:g} s per row"
        )
        segs: dict[str, list] = {}
        for label, truth in rows:
            t0 = time.perf_counter()
            out = []
            count = (a.true_recordings or a.recordings) if label == "true" else a.recordings
            for k in range(count):
                seed = seed_of(name, label, k)
                arr = recording(truth, seed, a.seconds, cache)
                if not a.generate_only:
                    out.append(analyse(arr, claimed, seed))
            segs[label] = out
            print(f"  ({label}: {time.perf_counter() - t0:.1f} s)", flush=True)
        if a.generate_only:
            continue
        pool = segs["true"]
        print(
            "  disagreement rate (true row: false alarms; others: detections), 95 % Clopper-Pearson"
        )
        print(
            f"  {'row':<12s} {'population, --no-ensemble':<30s}  "
            f"{'population, ensemble bias':<30s}  {'ensemble':<30s}"
        )
        for label, _ in rows:
            pop = [s.agrees_population for s in segs[label]]
            both = [
                ensemble_verdicts(s, pool, i if label == "true" else None, a.runs, rng)
                for i, s in enumerate(segs[label])
            ]
            print(
                row_line(
                    label,
                    {
                        "population": pop,
                        "population_ens": [b[1] for b in both],
                        "ensemble": [b[0] for b in both],
                    },
                ),
                flush=True,
            )
    print(f"[{time.perf_counter() - t_start:.0f} s]")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
