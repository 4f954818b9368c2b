#!/usr/bin/env python3
"""Benchmark of the stochastic kernel against a straightforward NumPy implementation, or, with
``--against REF``, against the code of commit REF (a regression guard).

Without ``--against`` it runs in one process, side by side, at the Table-1 defaults with
N_c = 10 and v_u = 1 v0 (v0 = Params().v0), at the default thinning horizon (max_step, see
mc_ros.sim.stochastic):

* the numba kernel (mc_ros.sim.kernel via mc_ros.sim.StochasticSimulator): real-time factor
  (simulated seconds per wall second, numba compile time excluded and reported separately),
  events and stops per second;
* ``NumpyReference`` below: the kernel's former scheme (rates frozen for at most max_step,
  exact Ornstein-Uhlenbeck filament between stops, Gillespie event choice), written per
  molecule with NumPy arrays the straightforward way (state array per molecule, vectorised
  rate evaluation, cumulative sum and searchsorted for the event);
* cost growth of the kernel with N_m and N_c (10x each).

The last line is the verdict: kernel and NumPy real-time factors, their ratio, and whether the
bars (>= 300x real time on one core, >= 50x the NumPy baseline) are met.

With ``--against REF`` (a commit, e.g. ``6c974c2``) it exports REF into a temporary directory
(``git archive``: nothing is added to the repository) and runs REF's code and the working
tree's alternately, each in its own subprocess of this Python with PYTHONPATH pointing at its
tree and its own numba cache (compiled once before the timing), and prints for each measurement
the numbers of both, the ratio of the best runs and the median ratio of the pairs (> 1: the
working tree is faster), with the load average before and after:

* ``kernel``: ``StochasticSimulator(Params(N_c=10, v_u=v0), seed=7).advance(60)`` in-process,
  best of 3 per run, as x real time;
* ``simulate``: the ``mc_simulate`` command at the same point, ``--duration 121`` minus
  ``--duration 1`` (start-up taken out), as x real time;
* ``node``: sim_node's CPU share of one core at publish_rate 1000 Hz with recording on,
  over ``--window`` seconds (loopback DDS, a random domain);
* ``bag``: ``mc_ros.offline.analysis.load_recording`` of a 1-hour 200 Hz bag (built once by
  bench/bench_analyze.py's generator with the working tree; ``--bag DIR`` keeps it).

Usage: python bench/bench_kernel.py [--duration S] [--numpy-duration S]
       python bench/bench_kernel.py --against REF [--pairs N] [--only kernel,simulate,node,bag]
numba compiles into a temporary cache directory here, so the compile time is real.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("NUMBA_CACHE_DIR", tempfile.mkdtemp(prefix="mc_ros_bench_numba_"))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from mc_ros.core.params import Params  # noqa: E402
from mc_ros.sim import DEFAULT_MAX_STEP, StochasticSimulator  # noqa: E402

EVENT_KEYS = (
    "motor_attach",
    "motor_detach",
    "step_forward",
    "step_back",
    "clutch_attach",
    "clutch_detach",
)


class NumpyReference:
    """The kernel's scheme, per molecule, in plain NumPy (for the benchmark only)."""

    def __init__(self, p: Params, seed: int, max_step: float):
        self.p = p
        self.max_step = max_step
        self.rng = np.random.default_rng(seed)
        self.m_att = np.zeros(int(p.N_m), dtype=bool)
        self.m_y = np.zeros(int(p.N_m))
        self.c_att = np.zeros(int(p.N_c), dtype=bool)
        self.c_x = np.zeros(int(p.N_c))
        self.events = 0
        self.stops = 0

    def rates(self):
        p = self.p
        y, x = self.m_y, self.c_x
        f = p.kappa_m * y
        v = np.where(f <= 0, p.v_u, np.where(f <= p.f_s, p.v_u * (1 - f / p.f_s), -p.v_b))
        step = np.where(self.m_att, np.abs(v) / p.sigma, 0.0)
        detach = np.where(
            self.m_att, p.omega_d0 * np.exp(np.minimum(p.kappa_m * np.abs(y) / p.f_d, 50.0)), 0.0
        )
        m_on = np.where(self.m_att, 0.0, p.omega_a)
        c_off = np.where(
            self.c_att, p.k_off * np.exp(np.minimum(p.kappa_c * np.abs(x) / p.F_b, 50.0)), 0.0
        )
        c_on = np.where(self.c_att, 0.0, p.k_on)
        return np.concatenate([m_on, detach, step, c_on, c_off]), np.sign(v)

    def run(self, duration: float) -> None:
        p = self.p
        N_m, N_c = self.m_att.size, self.c_att.size
        remaining = duration
        while remaining > 0:
            self.stops += 1
            r, direction = self.rates()
            total = r.sum()
            tau = self.rng.standard_exponential() / total if total > 0 else math.inf
            dt = min(remaining, self.max_step)
            fire = tau < dt
            if fire:
                dt = tau
            # exact Ornstein-Uhlenbeck move of the filament
            K = p.kappa_m * self.m_att.sum() + p.kappa_c * self.c_att.sum()
            F = -p.kappa_m * self.m_y[self.m_att].sum() - p.kappa_c * self.c_x[self.c_att].sum()
            xi = self.rng.standard_normal()
            if K > 0:
                oma = -math.expm1(-K * dt / p.Gamma)
                du = F / K * oma + math.sqrt(p.kBT / K * oma * (2 - oma)) * xi
            else:
                du = math.sqrt(2 * p.kBT * dt / p.Gamma) * xi
            self.m_y[self.m_att] += du
            self.c_x[self.c_att] += du
            remaining = remaining - dt if (fire or dt < remaining) else 0.0
            if not fire:
                continue
            self.events += 1
            cum = np.cumsum(r)
            e = min(int(np.searchsorted(cum, self.rng.random() * total, side="right")), r.size - 1)
            block, i = (
                divmod(e, N_m) if e < 3 * N_m else (3 + (e - 3 * N_m) // N_c, (e - 3 * N_m) % N_c)
            )
            if block == 0:
                self.m_att[i] = True
                self.m_y[i] = 0.0
            elif block == 1:
                self.m_att[i] = False
            elif block == 2:
                self.m_y[i] += p.sigma * direction[i]
            elif block == 3:
                self.c_att[i] = True
                self.c_x[i] = 0.0
            else:
                self.c_att[i] = False


def time_kernel(p: Params, duration: float, warmup: float = 1.0, seed: int = 1):
    sim = StochasticSimulator(p, seed=seed)
    sim.advance(warmup)
    c0 = sim.counters
    t0 = time.perf_counter()
    sim.advance(duration)
    wall = time.perf_counter() - t0
    c1 = sim.counters
    events = sum(c1[k] - c0[k] for k in EVENT_KEYS)
    stops = c1["stops"] - c0["stops"]
    return duration / wall, events / wall, stops / wall, events / duration, wall / stops


# ---------------------------------------------------------------------------------------------
# --against REF: the working tree against a commit, alternately, each in its own process
# ---------------------------------------------------------------------------------------------

REPO = Path(__file__).resolve().parents[1]

#: run in a child with PYTHONPATH = a tree: the kernel at the benchmark point, best of ``reps``
KERNEL_CHILD = """
import json, sys, time
from mc_ros.core.params import Params
from mc_ros.sim import StochasticSimulator
duration, reps = float(sys.argv[1]), int(sys.argv[2])
base = Params()
p = base.replace(N_c=10.0, v_u=base.v0)
StochasticSimulator(p, seed=7).advance(0.01)  # load the compiled kernel
walls, cpus = [], []
for _ in range(reps):
    sim = StochasticSimulator(p, seed=7)
    t, c = time.perf_counter(), time.process_time()
    sim.advance(duration)
    walls.append(time.perf_counter() - t)
    cpus.append(time.process_time() - c)
print(json.dumps({"wall": min(walls), "cpu": min(cpus)}))
"""

#: run in a child: read a bag as mc_analyze does, best of ``reps`` wall seconds
BAG_CHILD = """
import json, sys, time
from mc_ros.offline.analysis import load_recording
best = float("inf")
for _ in range(int(sys.argv[2])):
    t = time.perf_counter()
    load_recording(sys.argv[1])
    best = min(best, time.perf_counter() - t)
print(json.dumps({"wall": best}))
"""


def loadavg() -> str:
    return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def export_tree(ref: str, dest: Path) -> str:
    """REF's files into ``dest`` (git archive); returns the full commit id."""
    sha = subprocess.run(
        ["git", "-C", str(REPO), "rev-parse", "--verify", f"{ref}^{{commit}}"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    dest.mkdir(parents=True)
    archive = subprocess.Popen(["git", "-C", str(REPO), "archive", sha], stdout=subprocess.PIPE)
    subprocess.run(["tar", "-x", "-C", str(dest)], stdin=archive.stdout, check=True)
    if archive.wait() != 0:
        raise SystemExit(f"bench_kernel: git archive {ref} failed")
    return sha


class Tree:
    """One side of the comparison: a source tree and its own numba cache."""

    def __init__(self, label: str, root: Path, cache: Path):
        self.label, self.root = label, root
        self.env = dict(os.environ)
        self.env["PYTHONPATH"] = os.pathsep.join(
            [str(root)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
        )
        self.env["NUMBA_CACHE_DIR"] = str(cache)
        self.env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

    def python(self, code_or_args: list[str], timeout: float = 1800) -> str:
        r = subprocess.run(
            [sys.executable] + code_or_args,
            cwd=str(self.root),
            env=self.env,
            capture_output=True,
            text=True,
            timeout=timeout,
        )
        if r.returncode != 0:
            raise SystemExit(f"bench_kernel: {self.label}: {r.stderr.strip()[-2000:]}")
        return r.stdout

    def kernel(self, duration: float, reps: int) -> tuple[float, float]:
        """(x real time by wall clock, x real time by the process's CPU time)."""
        out = json.loads(self.python(["-c", KERNEL_CHILD, str(duration), str(reps)]))
        return duration / out["wall"], duration / out["cpu"]

    def simulate_wall(self, duration: float) -> float:
        base = Params()
        args = ["-m", "mc_ros.simulate", "--duration", f"{duration:g}", "--seed", "7"]
        args += ["--progress", "never", "N_c=10", f"v_u={base.v0!r}"]
        t = time.perf_counter()
        self.python(args)
        return time.perf_counter() - t

    def simulate(self, duration: float) -> float:
        """x real time of ``mc_simulate`` with its start-up (a 1 s run; the fastest seen so far
        for this tree, so that one slow start-up on a loaded machine cannot make the difference
        meaningless) taken out."""
        self.startup = min(getattr(self, "startup", math.inf), self.simulate_wall(1.0))
        return (duration - 1.0) / (self.simulate_wall(duration) - self.startup)

    def node_cpu(self, window: float, tmp: Path) -> float:
        """sim_node's CPU share of one core at 1 kHz with recording, over ``window`` s."""
        from bench_node import start, stop, tree_cpu_s

        rec = Path(tempfile.mkdtemp(prefix=f"rec_{self.label}_", dir=tmp))
        env = dict(self.env)
        env.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))
        cwd = os.getcwd()
        os.chdir(self.root)  # bench_node.start runs from REPO; the tree comes from PYTHONPATH
        try:
            node = start(
                [
                    "-m",
                    "mc_ros.ros.node",
                    "--ros-args",
                    "-p",
                    "publish_rate:=1000.0",
                    "-p",
                    "record:=true",
                    "-p",
                    f"record_dir:={rec}",
                ],
                env,
            )
        finally:
            os.chdir(cwd)
        try:
            deadline = time.monotonic() + 120
            while not any(rec.rglob("*.mcap")):  # recording: the node is ticking
                if node.poll() is not None or time.monotonic() > deadline:
                    err = node.stderr.read() if node.stderr else ""
                    raise SystemExit(f"bench_kernel: {self.label} sim_node did not start: {err}")
                time.sleep(0.1)
            c0, t0 = tree_cpu_s(node.pid), time.monotonic()
            time.sleep(window)
            return (tree_cpu_s(node.pid) - c0) / (time.monotonic() - t0)
        finally:
            stop(node)
            shutil.rmtree(rec, ignore_errors=True)

    def bag(self, path: Path, reps: int = 2) -> float:
        return json.loads(self.python(["-c", BAG_CHILD, str(path), str(reps)]))["wall"]


def compare(name: str, unit: str, pairs: int, ref: Tree, work: Tree, measure, higher_is_better):
    """Alternate ``measure(tree)`` over ``pairs`` pairs (order swapped every pair); print both
    sides, best-of ratio and median paired ratio as working-tree speed over REF's. A measure
    may return a pair (wall-clock value, CPU-time value); the CPU-time one is reported beside
    (less sensitive to other jobs on a shared machine)."""
    print(f"{name}: {loadavg()} (before)", flush=True)
    res: dict[str, list[tuple[float, ...]]] = {"ref": [], "work": []}
    for i in range(pairs):
        order = (ref, work) if i % 2 == 0 else (work, ref)
        for tree in order:
            v = measure(tree)
            res[tree.label].append(tuple(v) if isinstance(v, tuple) else (v,))
        a, b = res["ref"][-1], res["work"][-1]
        print(
            f"  pair {i + 1}: REF {' / '.join(f'{x:.4g}' for x in a)} {unit}, working tree "
            f"{' / '.join(f'{x:.4g}' for x in b)} {unit}",
            flush=True,
        )

    def speed(r: float, w: float) -> float:
        return w / r if higher_is_better else r / w

    best = max if higher_is_better else min
    out = []
    for col, what in enumerate(("", " (CPU time)")[: len(res["ref"][0])]):
        r = [v[col] for v in res["ref"]]
        w = [v[col] for v in res["work"]]
        best_ratio = speed(best(r), best(w))
        median_ratio = statistics.median(speed(x, y) for x, y in zip(r, w))
        print(
            f"  {name}{what}: best REF {best(r):.4g} {unit}, best working tree {best(w):.4g} "
            f"{unit}; speed-up best-of {best_ratio:.2f}x, median of pairs {median_ratio:.2f}x",
            flush=True,
        )
        out.append((best(w), best_ratio, median_ratio))
    print(f"  {loadavg()} (after)", flush=True)
    return out


def against(args) -> int:
    sections = [s.strip() for s in args.only.split(",") if s.strip()]
    bad = sorted(set(sections) - {"kernel", "simulate", "node", "bag"})
    if bad:
        raise SystemExit(f"bench_kernel: --only: unknown section(s) {', '.join(bad)}")
    tmp = Path(tempfile.mkdtemp(prefix="mc_ros_bench_against_"))
    try:
        sha = export_tree(args.against, tmp / "ref")
        ref = Tree("ref", tmp / "ref", tmp / "numba_ref")
        work = Tree("work", REPO, tmp / "numba_work")
        print(f"REF {args.against} = {sha[:12]} in {ref.root}; working tree {REPO}; {loadavg()}")
        for tree in (ref, work):  # compile each tree's kernel into its own cache (not timed)
            tree.kernel(0.01, 1)
        summary = []
        if "kernel" in sections:
            (rt, b, m), (rc, bc, mc) = compare(
                f"kernel advance({args.duration:g}) best of 3",
                "x real time",
                args.pairs,
                ref,
                work,
                lambda t: t.kernel(args.duration, 3),
                True,
            )
            summary.append(
                f"kernel {rt:.0f}x real time, {b:.2f}x REF (median {m:.2f}x); by CPU time "
                f"{rc:.0f}x real time, {bc:.2f}x REF (median {mc:.2f}x)"
            )
        if "simulate" in sections:
            ((rt, b, m),) = compare(
                "mc_simulate 121 s minus 1 s",
                "x real time",
                args.pairs,
                ref,
                work,
                lambda t: t.simulate(121.0),
                True,
            )
            summary.append(f"mc_simulate {rt:.0f}x real time, {b:.2f}x REF (median {m:.2f}x)")
        if "node" in sections:
            sys.path.insert(0, str(Path(__file__).resolve().parent))
            ((cpu, b, m),) = compare(
                "sim_node CPU at 1 kHz with recording",
                "of a core",
                args.pairs,
                ref,
                work,
                lambda t: t.node_cpu(args.window, tmp),
                False,
            )
            summary.append(f"sim_node 1 kHz CPU {cpu:.3f} core, {b:.2f}x REF (median {m:.2f}x)")
        if "bag" in sections:
            sys.path.insert(0, str(Path(__file__).resolve().parent))
            from bench_analyze import build

            bag = Path(args.bag) if args.bag else tmp / "bag_1h"
            if not bag.exists():
                build(bag, 3600.0)
            ((wall, b, m),) = compare(
                "load_recording of a 1 h bag",
                "s",
                args.pairs,
                ref,
                work,
                lambda t: t.bag(bag),
                False,
            )
            summary.append(f"1 h bag read {wall:.2f} s, {b:.2f}x REF (median {m:.2f}x)")
        print(f"RESULT against {args.against}: " + "; ".join(summary) + f"; {loadavg()}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--duration",
        type=float,
        default=60.0,
        help="simulated seconds for the kernel at the benchmark point [s]",
    )
    ap.add_argument(
        "--numpy-duration",
        type=float,
        default=2.0,
        help="simulated seconds for the NumPy baseline [s]",
    )
    ap.add_argument(
        "--against",
        metavar="REF",
        help="compare with commit REF (exported to a temporary directory), alternately",
    )
    ap.add_argument("--pairs", type=int, default=3, help="--against: alternated pairs (default 3)")
    ap.add_argument(
        "--only",
        default="kernel,simulate,node,bag",
        help="--against: comma-separated sections (default kernel,simulate,node,bag)",
    )
    ap.add_argument(
        "--window", type=float, default=10.0, help="--against node: CPU window [s] (default 10)"
    )
    ap.add_argument(
        "--bag", metavar="DIR", help="--against bag: build the 1 h bag here once and reuse it"
    )
    args = ap.parse_args(argv)
    if args.against:
        return against(args)

    base = Params()
    p = base.replace(N_c=10.0, v_u=base.v0)
    print(
        f"benchmark point: Table-1 defaults with N_c = 10, v_u = v0 = {base.v0:.6g} m/s; "
        f"max_step = {DEFAULT_MAX_STEP:g} s; numba cache dir {os.environ['NUMBA_CACHE_DIR']}"
    )

    t0 = time.perf_counter()
    StochasticSimulator(p, seed=0).advance(0.001)
    compile_s = time.perf_counter() - t0
    print(f"numba compile (first call, fresh cache): {compile_s:.2f} s (excluded below)")

    rtf, eps, sps, ev_per_sim_s, wall_per_stop = time_kernel(p, args.duration)
    print(
        f"kernel: {rtf:.0f}x real time, {eps:.3g} events/s, {sps:.3g} stops/s "
        f"({ev_per_sim_s:.0f} events per simulated s, {wall_per_stop * 1e9:.0f} ns per stop)"
    )

    ref = NumpyReference(p, seed=1, max_step=DEFAULT_MAX_STEP)
    ref.run(0.2)  # warm-up
    e0, s0 = ref.events, ref.stops
    t0 = time.perf_counter()
    ref.run(args.numpy_duration)
    wall = time.perf_counter() - t0
    rtf_np = args.numpy_duration / wall
    print(
        f"numpy reference: {rtf_np:.2f}x real time, {(ref.events - e0) / wall:.3g} events/s, "
        f"{(ref.stops - s0) / wall:.3g} stops/s "
        f"({wall / (ref.stops - s0) * 1e6:.1f} us per stop)"
    )

    print("cost growth of the kernel (same point, counts scaled):")
    for label, q in (
        ("N_m x10", p.replace(N_m=10 * p.N_m)),
        ("N_c x10", p.replace(N_c=10 * p.N_c)),
        ("N_m x10, N_c x10", p.replace(N_m=10 * p.N_m, N_c=10 * p.N_c)),
    ):
        dur = max(args.duration / 20, 1.0)
        r, e, s, ev, wps = time_kernel(q, dur)
        print(
            f"  {label:17s}: {r:8.1f}x real time ({rtf / r:5.1f}x the cost), "
            f"{ev:8.0f} events per simulated s, {wps * 1e9:6.0f} ns per stop"
        )

    ratio = rtf / rtf_np
    ok = rtf >= 300 and ratio >= 50
    print(
        f"RESULT kernel {rtf:.0f}x real time, numpy {rtf_np:.2f}x real time, ratio {ratio:.0f}x; "
        f"bars (>= 300x real time, >= 50x numpy): {'MET' if ok else 'NOT MET'}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
