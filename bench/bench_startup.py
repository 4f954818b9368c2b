#!/usr/bin/env python3
"""Start-up of the command-line tools: ``--help`` and the import of each tool's module, side by
side against a baseline commit.

For every console script of setup.py, in fresh interpreters of the same Python (this one),
alternating the working tree and the baseline, best of ``--repeat``:

* ``--help``: wall time and CPU time (user + sys of the child) of ``python -c 'main()'
  --help``, the script's entry point;
* import: the cumulative import time of the tool's module (``python -X importtime``), i.e.
  the time before ``main`` starts its first work.

The baseline (``--against REF``, a commit) is checked out with ``git worktree add`` into a
temporary directory and run with ``PYTHONPATH`` pointing at it (the working tree likewise), and
removed afterwards. Ratios are baseline / working tree (> 1: faster now). The load average is
printed before and after: on a loaded machine CPU time is the steadier figure.

Usage: python bench/bench_startup.py [--against REF] [--repeat N] [--only NAME ...]
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

#: console script -> (its module, its entry function), as setup.py's entry_points
SCRIPTS: dict[str, tuple[str, str]] = {
    "mc_stability": ("mc_ros.offline.mc_stability", "main"),
    "mc_phase_diagram": ("mc_ros.offline.mc_phase_diagram", "main"),
    "mc_simulate": ("mc_ros.offline.mc_simulate", "main"),
    "mc_analyze": ("mc_ros.offline.mc_analyze", "main"),
    "mc_sweep": ("mc_ros.offline.sweep.mc_sweep", "main"),
    "mc_repair": ("mc_ros.offline.mc_repair", "main"),
    "mc_replay": ("mc_ros.ros.replay.mc_replay", "main"),
    "sim_node": ("mc_ros.ros.node", "main"),
}


def entry_points(setup_py: Path) -> dict[str, tuple[str, str]]:
    """The console scripts of a setup.py (``name = module:function``)."""
    found = re.findall(r'"(\w+) = ([\w.]+):(\w+)"', setup_py.read_text())
    return {name: (module, func) for name, module, func in found}


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.1f} {five:.1f} {fifteen:.1f} on {os.cpu_count()} cores"


def child_env(tree: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(tree)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return env


def run_timed(argv: list[str], env: dict[str, str], cwd: Path) -> tuple[float, float, str]:
    """(wall [s], CPU user + sys [s], stderr) of one child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run(argv, env=env, cwd=cwd, capture_output=True, text=True, timeout=300)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if out.returncode != 0:
        raise SystemExit(f"bench_startup: {' '.join(argv[:3])} ... failed:\n{out.stderr[-2000:]}")
    return wall, cpu, out.stderr


def help_time(tree: Path, module: str, func: str) -> tuple[float, float]:
    code = f"import sys; from {module} import {func}; sys.exit({func}())"
    wall, cpu, _ = run_timed([sys.executable, "-c", code, "--help"], child_env(tree), tree)
    return wall, cpu


def import_time(tree: Path, module: str) -> tuple[float, float]:
    """The cumulative import time of ``module`` [s] (``-X importtime``) and the CPU time of
    that interpreter (user + sys [s], its start-up included)."""
    argv = [sys.executable, "-X", "importtime", "-c", f"import {module}"]
    _, cpu, err = run_timed(argv, child_env(tree), tree)
    for line in err.splitlines():
        parts = line.split("|")
        if len(parts) == 3 and parts[2].strip() == module:
            return int(parts[1]) * 1e-6, cpu
    raise SystemExit(f"bench_startup: no import time for {module} in {tree}")


def which_tree(tree: Path, module: str) -> str:
    """The file the children import ``module`` from (checks that PYTHONPATH wins)."""
    code = f"import importlib.util as u; print(u.find_spec({module!r}).origin)"
    out = subprocess.run(
        [sys.executable, "-c", code], env=child_env(tree), cwd=tree, capture_output=True, text=True
    )
    return out.stdout.strip()


def measure(trees: dict[str, Path], scripts: dict[str, tuple[str, str]], repeat: int) -> dict:
    best: dict = {}
    for name, (module, func) in scripts.items():
        for _ in range(repeat):
            for label, tree in trees.items():  # alternate: the load hits both alike
                wall, cpu = help_time(tree, module, func)
                imp, imp_cpu = import_time(tree, module)
                b = best.setdefault((name, label), [float("inf")] * 4)
                for i, v in enumerate((wall, cpu, imp, imp_cpu)):
                    b[i] = min(b[i], v)
        print(f"  measured {name}", file=sys.stderr, flush=True)
    return best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--against", metavar="REF", help="baseline commit (e.g. a34f51e)")
    ap.add_argument("--repeat", type=int, default=5, help="runs per script and tree (best of)")
    ap.add_argument("--only", nargs="*", metavar="NAME", help="these console scripts only")
    args = ap.parse_args()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # a kill still removes the worktree
    scripts = {k: v for k, v in SCRIPTS.items() if not args.only or k in args.only}
    unknown = set(args.only or ()) - set(SCRIPTS)
    if unknown:
        raise SystemExit(
            f"bench_startup: --only {sorted(unknown)}: expected some of {list(SCRIPTS)}"
        )
    trees = {"now": REPO}
    tmp = None
    if args.against:
        tmp = Path(tempfile.mkdtemp(prefix="mc_ros_bench_startup_"))
        base = tmp / "base"
        subprocess.run(
            ["git", "-C", str(REPO), "worktree", "add", "--detach", str(base), args.against],
            check=True,
            capture_output=True,
        )
        trees = {"base": base, "now": REPO}
        scripts = {k: v for k, v in scripts.items() if k in entry_points(base / "setup.py")}
    try:
        for label, tree in trees.items():
            origin = which_tree(tree, "mc_ros")
            if not origin.startswith(str(tree)):
                raise SystemExit(f"bench_startup: {label} imports mc_ros from {origin}")
        print(f"python {sys.version.split()[0]}; before: {load()}")
        best = measure(trees, scripts, args.repeat)
        print(f"after: {load()}")
        print(
            f"best of {args.repeat}; --help: wall and CPU (user+sys) [s]; imp: -X importtime"
            " [s]; impcpu: the CPU of that interpreter (its start-up included) [s]"
        )
        head = f"{'script':<17}"
        for label in trees:
            head += f"{label + ' wall':>10}{label + ' cpu':>9}{label + ' imp':>9}"
            head += f"{label + ' impcpu':>11}"
        if len(trees) == 2:
            head += f"{'cpu x':>7}{'imp x':>7}{'impcpu x':>9}"
        print(head)
        for name in scripts:
            row = f"{name:<17}"
            for label in trees:
                wall, cpu, imp, imp_cpu = best[(name, label)]
                row += f"{wall:>10.3f}{cpu:>9.3f}{imp:>9.3f}{imp_cpu:>11.3f}"
            if len(trees) == 2:
                b, n = best[(name, "base")], best[(name, "now")]
                row += f"{b[1] / n[1]:>7.2f}{b[2] / n[2]:>7.2f}{b[3] / n[3]:>9.2f}"
            print(row)
    finally:
        if tmp is not None:
            subprocess.run(
                ["git", "-C", str(REPO), "worktree", "remove", "--force", str(tmp / "base")],
                capture_output=True,
            )
            shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
