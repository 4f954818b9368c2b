#!/usr/bin/env python3
"""Soak of sim_node: 10 minutes at 200 Hz while recording; RSS growth and missing samples.

Not a test: it runs for minutes. It starts sim_node (stochastic default,
publish_rate 200 Hz, ``record:=true`` into a temporary directory), subscribes to its traction
stream from this process (reliable, keep_last 1000, raw: counting stamps only), and samples the
node's resident set size (VmRSS from /proc) every ``--every`` seconds. After ``--minutes`` it
stops the node with SIGINT (which finishes the bag) and reads the bag back. It prints:

* RSS at the end of the warm-up (``--warmup`` s: numba cache, DDS discovery, the first chunks)
  and at the end, the growth in between and the largest sample;
* the samples in the bag and the missing ones (gaps in the sample index: stamps are exactly
  evenly spaced, so ``(last - first) / period + 1 - count``), and whether the bag is complete;
* the samples the subscriber received and the gaps among them;
* the node's overruns and budget counts from its last /diagnostics;
* with ``--contention N``: N busy processes at normal priority run meanwhile (the machine's
  own load counts too: the load average at the start and at the end is printed), and the
  largest RSS of the node's own child processes (the population analysis worker).

The reference (a 2-core shared machine): 10 minutes, RSS +2.9 MB, 0 of 120,132 samples
missing. The last line is the summary.

    python bench/bench_soak.py [--minutes 10] [--warmup 30] [--every 10] [--contention 2]
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ros_bench_env import REPO, BenchClient, adopt, loopback_env

RATE = 200.0
PERIOD_NS = round(1e9 / RATE)


def rss_mb(pid: int) -> float | None:
    """Resident set size [MB] of ``pid`` (None when it is gone)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def loadavg() -> str:
    try:
        with open("/proc/loadavg") as f:
            return " ".join(f.read().split()[:3])
    except OSError:
        return "?"


def children_rss_mb(pid: int) -> float:
    """Largest RSS [MB] among the processes whose parent is ``pid`` (0 when none)."""
    out = 0.0
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        if ppid == pid:
            out = max(out, rss_mb(int(d)) or 0.0)
    return out


def busy_processes(n: int) -> list[subprocess.Popen]:
    """``n`` processes spinning at normal priority (CPU contention)."""
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def ros_env() -> dict[str, str]:
    """The benches' loopback environment, with this venv on AMENT_PREFIX_PATH (share lookups)."""
    env = loopback_env()
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(
        [sys.prefix] + [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    )
    return env


class Monitor:
    """rclpy in this process: the traction stamps (raw, decoded here) and /diagnostics."""

    def __init__(self):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import WrenchStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        self.client = BenchClient("mc_ros_bench_soak")
        self.node, self.ex = self.client.node, self.client.ex
        self.stamps: list[int] = []
        self.diag: dict[str, str] = {}
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(WrenchStamped, "/traction", self._on_traction, qos, raw=True)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 10)

    def _on_traction(self, raw: bytes) -> None:
        # CDR: 4-byte encapsulation header, then header.stamp (int32 sec, uint32 nanosec)
        sec = int.from_bytes(raw[4:8], "little", signed=True)
        nsec = int.from_bytes(raw[8:12], "little")
        self.stamps.append(sec * 1_000_000_000 + nsec)

    def _on_diag(self, msg) -> None:
        if msg.status and msg.status[0].hardware_id == "/sim_node":
            self.diag = {kv.key: kv.value for kv in msg.status[0].values}

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def spin_until(self, cond, timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > end:
                raise SystemExit(f"bench_soak: timed out after {timeout:g} s waiting for {what}")
            self.ex.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self.client.close()


def gaps(stamps: list[int]) -> tuple[int, int]:
    """(samples, missing) of a list of stamps that should be ``PERIOD_NS`` apart."""
    if not stamps:
        return 0, 0
    s = sorted(set(stamps))
    span = (s[-1] - s[0]) // PERIOD_NS + 1
    return len(s), span - len(s)


def read_recording(directory: Path) -> str:
    """One line on the bag: samples, missing, complete."""
    from mc_ros.bag import read_bag

    bags = [p for p in directory.iterdir() if (p / "metadata.yaml").exists()]
    if len(bags) != 1:
        return f"{len(bags)} bags in {directory}"
    bag = read_bag(bags[0])
    n, missing = gaps(bag["traction"].log_time_ns.tolist())
    counts = {len(bag[t]) for t in ("n_m", "n_c", "x_c", "y", "substrate_displacement", "traction")}
    return (
        f"bag: {missing} of {n + missing} samples missing, "
        f"{'six topics of equal length' if len(counts) == 1 else f'topic lengths {counts}'}, "
        f"{'complete' if bag.recovery.complete else 'TRUNCATED'}"
    )


def soak(
    minutes: float, warmup: float, every: float, tmp: Path, env: dict, contention: int = 0
) -> str:
    mon = Monitor()
    bags = tmp / "bags"
    bags.mkdir()
    argv = [
        sys.executable,
        "-m",
        "mc_ros.ros.node",
        "--ros-args",
        "-p",
        "record:=true",
        "-p",
        f"record_dir:={bags}",
    ]
    log = open(tmp / "sim_node.log", "w")  # noqa: SIM115 - closed below
    proc = subprocess.Popen(argv, env=env, cwd=str(REPO), stdout=log, stderr=subprocess.STDOUT)
    rss0: float | None = None
    rss: list[float | None] = [None]
    rc = None
    busy = busy_processes(contention)
    load0, kids = loadavg(), 0.0
    try:
        mon.spin_until(lambda: len(mon.stamps) > 0, 120, "the first traction sample")
        mon.spin_for(warmup)
        rss0 = rss_mb(proc.pid)
        rss = [rss0]
        t0, n0 = time.monotonic(), len(mon.stamps)
        end = t0 + 60.0 * minutes
        next_line = t0 + 60.0
        while time.monotonic() < end and proc.poll() is None:
            mon.spin_for(min(every, max(0.0, end - time.monotonic())))
            rss.append(rss_mb(proc.pid))
            kids = max(kids, children_rss_mb(proc.pid))
            if time.monotonic() >= next_line:
                next_line += 60.0
                print(
                    f"  {(time.monotonic() - t0) / 60:4.1f} min: RSS {rss[-1]:.1f} MB, "
                    f"{len(mon.stamps) - n0} samples received",
                    flush=True,
                )
        diag = dict(mon.diag)
        load1 = loadavg()
    finally:
        for b in busy:
            b.kill()
            b.wait()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            rc = proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            rc = proc.wait()
        mon.close()
        log.close()
        if rc not in (0, 130) or not mon.stamps:  # 130: the clean stop after SIGINT
            tail = (tmp / "sim_node.log").read_text().strip().splitlines()[-3:]
            print(f"soak: sim_node (exit status {rc}) said: " + " | ".join(tail), flush=True)
    if rss0 is None or rss[-1] is None:
        return f"sim_node exited early (status {rc})"
    received, lost = gaps(mon.stamps)
    sizes = [r for r in rss if r is not None]
    return (
        f"{minutes:g} min at {RATE:g} Hz recording: RSS {rss0:.1f} -> {sizes[-1]:.1f} MB "
        f"({sizes[-1] - rss0:+.1f} MB after a {warmup:g} s warm-up, max {max(sizes):.1f}); "
        f"{read_recording(bags)}; subscriber: {lost} of {received + lost} missing; "
        f"overruns {diag.get('overruns', '?')}, budget_exceeded "
        f"{diag.get('budget_exceeded', '?')}, output_capped {diag.get('output_capped', '?')}"
        f"; contention {contention}, load {load0} -> {load1}, child processes' RSS max "
        f"{kids:.0f} MB; exit status {rc}"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="soak length [min]")
    ap.add_argument(
        "--warmup", type=float, default=30.0, help="seconds before the RSS baseline is taken"
    )
    ap.add_argument("--every", type=float, default=10.0, help="RSS sampling period [s]")
    ap.add_argument("--contention", type=int, default=0, help="busy processes meanwhile")
    a = ap.parse_args(argv)
    env = ros_env()
    adopt(env)
    with tempfile.TemporaryDirectory(prefix="mc_ros_soak_") as tmp:
        print(
            f"soak: {a.minutes:g} min of sim_node at {RATE:g} Hz recording into {tmp} "
            f"(ROS_DOMAIN_ID {env['ROS_DOMAIN_ID']})",
            flush=True,
        )
        print(
            "soak: " + soak(a.minutes, a.warmup, a.every, Path(tmp), env, a.contention), flush=True
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
