#!/usr/bin/env python3
"""The overload corpus: hundreds of live parameter changes against ONE sim_node.

Not a test (the short version, ``--short``, runs in test/test_overload.py). It starts one
sim_node (defaults, recording off) and, for each case of the corpus, sets the case's values
through SetParameters, watches the node for ``--watch`` seconds (stream rate, get_parameters
latency) and, when the change was accepted, sets the original values back and watches
``--settle`` seconds more (the stream's rate after the revert). The corpus: for each of v_u,
v_b, omega_a, omega_d0, k_on, k_off, f_s, f_d, F_b, kappa_m, kappa_c, Gamma, kBT, sigma, k_s,
then N_m, N_c and the node's settings, the values 'abc', true, int 1, [1.0], not set, nan,
+inf, -inf, -1.0, 0.0, 1e12, 1e-300, 5e-324; then a few combinations.

Safety: the node runs in its own session with ``RLIMIT_DATA`` = ``--data-limit`` (a hard cap
on its heap and anonymous mappings: numba/LLVM and DDS need virtual address space, so the
address space itself is not capped) and a watchdog in this process samples the resident set
size of the node and of every process below it once per second; above ``--rss-limit`` it kills
them all and the bench fails loudly (never a machine-wide OOM). ``--contention N`` runs N busy
processes at normal priority meanwhile (the machine's own load counts too: the load average is
printed).

It checks what must hold: no process above 1 GiB RSS, every service call answered within 1 s,
the stream at >= 90 % of its rate after each revert, no traceback in the node's output. Exit
status 0 when all hold, 1 otherwise; the last line is the summary.

    python bench/bench_corpus.py [--short] [--repeat 2] [--contention 2] [--watch 3]
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from ros_bench_env import REPO, BenchClient, adopt, loopback_env

RATE = 200.0  #: the node's default publish_rate [Hz] (real_time_factor 1)
MODEL_PARAMS = (
    "v_u v_b omega_a omega_d0 k_on k_off f_s f_d F_b kappa_m kappa_c Gamma kBT sigma k_s".split()
)
COUNTS = ("N_m", "N_c")
SETTINGS = ("seed", "real_time_factor", "frame_id", "record", "record_dir", "publish_rate")
NOT_SET = object()
VALUES: tuple = (
    "abc",
    True,
    1,
    [1.0],
    NOT_SET,
    math.nan,
    math.inf,
    -math.inf,
    -1.0,
    0.0,
    1e12,
    1e-300,
    5e-324,
)
COMBINATIONS: tuple = (
    (("N_m", 100000), ("N_c", 100000)),
    (("v_u", 1.0), ("sigma", 1e-300)),
    (("f_d", 5e-324), ("F_b", 5e-324)),
    (("kBT", 1e12), ("Gamma", 5e-324)),
    (("real_time_factor", 1000.0), ("N_m", 1), ("N_c", 1)),
    (("f_s", 1e12), ("kappa_m", 1e-300)),
)
#: the short version: the values and parameters that were expensive, or that refused slowly
SHORT_PARAMS = ("f_s", "f_d", "Gamma", "kBT", "sigma", "N_m")
SHORT_VALUES = ("abc", math.nan, -1.0, 1e12, 1e-300, 5e-324)
SHORT_COMBINATIONS = COMBINATIONS[:2]
LIMIT_S = 1.0  #: every service call answered within this [s]
RATE_FRACTION = 0.9  #: the stream after a revert at >= this share of its rate
CEILING_MB = 1024.0  #: no process above this RSS


def describe(value) -> str:
    if value is NOT_SET:
        return "not set"
    if isinstance(value, str):
        return repr(value)
    return str(value)


def corpus(short: bool) -> list[tuple[tuple[str, object], ...]]:
    """The cases, each a tuple of (name, value) set together."""
    params = SHORT_PARAMS if short else (*MODEL_PARAMS, *COUNTS, *SETTINGS)
    values = SHORT_VALUES if short else VALUES
    cases = [((name, v),) for name in params for v in values]
    return cases + list(SHORT_COMBINATIONS if short else COMBINATIONS)


# -- processes ----------------------------------------------------------------------------
def _children() -> dict[int, list[int]]:
    out: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            out.setdefault(ppid, []).append(int(d))
    return out


def tree(pid: int) -> list[int]:
    """``pid`` and every process below it."""
    kids, out, todo = _children(), [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo += kids.get(p, [])
    return out


def rss_mb(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return 0.0


class RssWatch(threading.Thread):
    """Samples the RSS of ``pid`` and its descendants every ``every`` s; above ``limit_mb``
    it kills the whole session (``pid`` is a session leader) and records why."""

    def __init__(self, pid: int, limit_mb: float, every: float = 1.0):
        super().__init__(daemon=True, name="rss-watch")
        self.pid, self.limit_mb, self.every = pid, limit_mb, every
        self.samples: list[tuple[float, float, float]] = []  # (t, node MB, max other MB)
        self.peak: dict[int, float] = {}
        self.killed = ""
        self._stop = threading.Event()

    def run(self) -> None:
        t0 = time.monotonic()
        while not self._stop.wait(self.every):
            pids = tree(self.pid)
            sizes = {p: rss_mb(p) for p in pids}
            for p, s in sizes.items():
                self.peak[p] = max(self.peak.get(p, 0.0), s)
            node = sizes.get(self.pid, 0.0)
            other = max([s for p, s in sizes.items() if p != self.pid], default=0.0)
            self.samples.append((time.monotonic() - t0, node, other))
            big = {p: s for p, s in sizes.items() if s > self.limit_mb}
            if big:
                self.killed = ", ".join(f"pid {p} at {s:.0f} MB" for p, s in big.items())
                try:
                    os.killpg(self.pid, signal.SIGKILL)
                except OSError:
                    pass
                return

    def stop(self) -> None:
        self._stop.set()


def busy_processes(n: int) -> list[subprocess.Popen]:
    """``n`` processes spinning at normal priority (CPU contention)."""
    return [
        subprocess.Popen([sys.executable, "-c", "while True: pass"], start_new_session=True)
        for _ in range(n)
    ]


def loadavg() -> str:
    try:
        return " ".join(open("/proc/loadavg").read().split()[:3])
    except OSError:
        return "?"


def _limit_data(limit_bytes: int):
    def preexec() -> None:
        if limit_bytes > 0:
            resource.setrlimit(resource.RLIMIT_DATA, (limit_bytes, limit_bytes))

    return preexec


# -- the monitor --------------------------------------------------------------------------
class Monitor:
    """rclpy in this process: traction arrival times, /diagnostics, the parameter services.

    The stream is received by a node of its own context, spun by its own thread, so that the
    service calls never wait behind a flood of samples (real_time_factor 1000) in one executor
    (docs/node.md: call services from an executor that does not drink from the streams)."""

    def __init__(self, node_name: str = "/sim_node"):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import WrenchStamped
        from rcl_interfaces.srv import GetParameters, SetParameters
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        self.client = BenchClient("mc_ros_bench_corpus")
        self.node, self.ex = self.client.node, self.client.ex
        self.arrivals: list[float] = []
        self.diag: dict[str, str] = {}
        self.diag_levels: list[tuple[float, int, str]] = []
        self.node_name = node_name
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        # the stream in a context and thread of its own: calls never wait behind its samples
        self.stream = BenchClient("mc_ros_bench_corpus_stream")
        self.stream_ex = self.stream.ex
        self.stream.node.create_subscription(
            WrenchStamped,
            "/traction",
            lambda _m: self.arrivals.append(time.monotonic()),
            qos,
            raw=True,
        )
        self._streaming = threading.Event()
        self._streaming.set()
        self._stream_thread = threading.Thread(target=self._spin_stream, daemon=True)
        self._stream_thread.start()
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 10)
        self.set_client = self.node.create_client(SetParameters, f"{node_name}/set_parameters")
        self.get_client = self.node.create_client(GetParameters, f"{node_name}/get_parameters")
        self.SetParameters, self.GetParameters = SetParameters, GetParameters
        self.gone = lambda: False  #: true once the node has ended (no call waits for it)

    def _spin_stream(self) -> None:
        while self._streaming.is_set():
            self.stream_ex.spin_once(timeout_sec=0.05)

    def _on_diag(self, msg) -> None:
        if msg.status and msg.status[0].hardware_id == self.node_name:
            st = msg.status[0]
            self.diag = {kv.key: kv.value for kv in st.values}
            self.diag_levels.append(
                (time.monotonic(), int.from_bytes(st.level, "little"), st.message)
            )

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=min(0.02, max(0.0, end - time.monotonic())))

    def spin_until(self, cond, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > end or self.gone():
                return False
            self.ex.spin_once(timeout_sec=0.02)
        return True

    def rate(self, since: float) -> float:
        now = time.monotonic()
        n = sum(1 for t in self.arrivals[-20000:] if t >= since)
        return n / max(now - since, 1e-9)

    def _call(self, client, request, timeout: float):
        t0 = time.monotonic()
        fut = client.call_async(request)
        ok = self.spin_until(fut.done, timeout)
        return (fut.result() if ok else None), time.monotonic() - t0

    def set(self, pairs, timeout: float = 120.0):
        """SetParameters with ``pairs``: ([(successful, reason)] or None, latency [s])."""
        from rcl_interfaces.msg import Parameter as ParameterMsg
        from rcl_interfaces.msg import ParameterType, ParameterValue
        from rclpy.parameter import Parameter

        msgs = []
        for name, value in pairs:
            if value is NOT_SET:
                msgs.append(
                    ParameterMsg(
                        name=name, value=ParameterValue(type=ParameterType.PARAMETER_NOT_SET)
                    )
                )
            else:
                msgs.append(Parameter(name, value=value).to_parameter_msg())
        res, dt = self._call(self.set_client, self.SetParameters.Request(parameters=msgs), timeout)
        if res is None:
            return None, dt
        return [(r.successful, r.reason) for r in res.results], dt

    def get(self, names, timeout: float = 120.0):
        from rclpy.parameter import parameter_value_to_python

        res, dt = self._call(self.get_client, self.GetParameters.Request(names=names), timeout)
        if res is None:
            return None, dt
        return [parameter_value_to_python(v) for v in res.values], dt

    def close(self) -> None:
        self._streaming.clear()
        self._stream_thread.join(5)
        self.stream.close()
        self.client.close()


@dataclass
class Result:
    cases: int = 0
    accepted: int = 0
    max_latency: float = 0.0
    slow_calls: list[str] = field(default_factory=list)
    low_rates: list[str] = field(default_factory=list)
    revert_rates: list[float] = field(default_factory=list)
    lines: list[str] = field(default_factory=list)
    call_limit: float = LIMIT_S
    rate_fraction: float = RATE_FRACTION
    achieved: list[float] = field(default_factory=list)  #: the node's own factor after reverts


def watch(mon: Monitor, seconds: float, res: Result, what: str) -> float:
    """Spin ``seconds``, calling get_parameters every 0.5 s; the stream rate [Hz]."""
    t0 = time.monotonic()
    end = t0 + seconds
    while time.monotonic() < end:
        _, dt = mon.get(["v_u"], timeout=max(5.0, seconds * 4))
        note(res, dt, f"get_parameters during {what}")
        mon.spin_for(min(0.5, max(0.0, end - time.monotonic())))
    return mon.rate(t0)


def note(res: Result, dt: float, what: str) -> None:
    res.max_latency = max(res.max_latency, dt)
    if dt > res.call_limit:
        res.slow_calls.append(f"{what}: {dt:.2f} s")


def run_case(mon: Monitor, case, original: dict, res: Result, a) -> None:
    what = ", ".join(f"{n} = {describe(v)}" for n, v in case)
    out, dt = mon.set(list(case))
    note(res, dt, f"set {what}")
    res.cases += 1
    if out is None:
        res.lines.append(f"  {what}: NO ANSWER after {dt:.1f} s")
        return
    if mon.gone():
        res.lines.append(f"  {what}: sim_node ended")
        return
    ok = all(s for s, _ in out)
    reason = "; ".join(r for s, r in out if not s)[:110]
    rate = watch(mon, a.watch, res, what)
    line = f"  {what}: {'accepted' if ok else 'refused'} in {dt * 1e3:.0f} ms, {rate:.0f} msg/s"
    if ok:
        res.accepted += 1
        back = [(n, original[n]) for n, _ in case]
        out2, dt2 = mon.set(back)
        note(res, dt2, f"revert of {what}")
        mon.spin_for(a.settle_delay)
        rate2 = watch(mon, a.settle, res, f"the revert of {what}")
        res.revert_rates.append(rate2)
        achieved = mon.diag.get("achieved_real_time_factor", "")
        line += f"; reverted in {dt2 * 1e3:.0f} ms, then {rate2:.0f} msg/s"
        if achieved:
            line += f" (node: achieved factor {achieved})"
            res.achieved.append(float(achieved))
        if out2 is None or not all(s for s, _ in out2):
            line += " (REVERT REFUSED)"
            res.low_rates.append(f"{what}: revert refused")
        elif rate2 < res.rate_fraction * RATE:
            res.low_rates.append(f"after the revert of {what}: {rate2:.0f} msg/s")
        if mon.diag.get("predicted_phase_population") is not None:
            line += f" [population {mon.diag.get('predicted_phase_population')}]"
    else:
        line += f" ({reason})"
    res.lines.append(line)
    if a.verbose:
        print(line, flush=True)


def run(a, tmp: Path, env: dict) -> tuple[bool, str]:
    cases = corpus(a.short) * a.repeat
    busy = busy_processes(a.contention)
    log_path = tmp / "sim_node.log"
    log = open(log_path, "w")  # noqa: SIM115 - closed below
    argv = [sys.executable, "-m", "mc_ros.ros.node", "--ros-args", "-p", f"record_dir:={tmp}"]
    env = dict(env, PYTHONUNBUFFERED="1")
    if a.node_path:  # another checkout's sim_node (a baseline side by side)
        env["PYTHONPATH"] = os.pathsep.join([a.node_path, env.get("PYTHONPATH", "")])
    proc = subprocess.Popen(
        argv,
        env=env,
        cwd=str(tmp),
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
        preexec_fn=_limit_data(int(a.data_limit * 2**20)),
    )
    rss = RssWatch(proc.pid, a.rss_limit)
    rss.start()
    mon = Monitor()
    mon.gone = lambda: proc.poll() is not None
    res = Result(call_limit=a.call_limit, rate_fraction=a.rate_fraction)
    loads = [loadavg()]
    t_start = time.monotonic()
    try:
        if not mon.spin_until(lambda: len(mon.arrivals) > 50, 120):
            raise SystemExit("bench_corpus: no traction stream from sim_node within 120 s")
        if not mon.spin_until(mon.set_client.service_is_ready, 30):
            raise SystemExit("bench_corpus: no set_parameters service")
        names = sorted({n for case in cases for n, _ in case})
        values, _ = mon.get(names)
        original = dict(zip(names, values))
        mon.spin_for(2.0)
        base_rate = mon.rate(time.monotonic() - 2.0)
        print(
            f"corpus: {len(cases)} cases ({'short' if a.short else 'full'} x{a.repeat}), "
            f"contention {a.contention}, stream {base_rate:.0f} msg/s before, load {loads[0]}",
            flush=True,
        )
        for i, case in enumerate(cases):
            if proc.poll() is not None:
                res.lines.append(f"  sim_node ended (status {proc.returncode}) before case {i}")
                break
            run_case(mon, case, original, res, a)
            if i % 25 == 24:
                loads.append(loadavg())
                node_mb = rss.samples[-1][1] if rss.samples else 0.0
                print(
                    f"  [{i + 1}/{len(cases)}] {time.monotonic() - t_start:.0f} s, node RSS "
                    f"{node_mb:.0f} MB, load {loads[-1]}",
                    flush=True,
                )
        mon.spin_for(1.0)
        alive = proc.poll() is None
    finally:
        rss.stop()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            rc = proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            rc = proc.wait()
        for b in busy:
            b.kill()
            b.wait()
        mon.close()
        log.close()
    text = log_path.read_text(errors="replace")
    tracebacks = text.count("Traceback")
    peak_node = max((s[1] for s in rss.samples), default=0.0)
    peak_other = max((s[2] for s in rss.samples), default=0.0)
    node_first = rss.samples[min(5, len(rss.samples) - 1)][1] if rss.samples else 0.0
    elapsed = time.monotonic() - t_start
    if a.verbose < 1:
        pass
    for line in res.lines if a.list else []:
        print(line)
    for s in res.slow_calls[:20]:
        print(f"  SLOW: {s}")
    for s in res.low_rates[:20]:
        print(f"  LOW RATE: {s}")
    if rss.killed:
        print(f"  KILLED by the RSS watchdog: {rss.killed}")
    if tracebacks:
        i = text.index("Traceback")
        print("  first traceback:\n" + text[i : i + 2000])
    ok = (
        alive
        and not rss.killed
        and not res.slow_calls
        and not res.low_rates
        and tracebacks == 0
        and max(peak_node, peak_other) < CEILING_MB
        and res.cases == len(cases)
    )
    summary = (
        f"corpus {'PASS' if ok else 'FAIL'}: {res.cases}/{len(cases)} cases "
        f"({res.accepted} accepted) in {elapsed:.0f} s, contention {a.contention}, load "
        f"{' -> '.join(loads[:: max(1, len(loads) // 4)] + [loadavg()])}; node RSS "
        f"{node_first:.0f} -> {rss.samples[-1][1] if rss.samples else 0:.0f} MB (peak "
        f"{peak_node:.0f}), other processes peak {peak_other:.0f} MB; slowest call "
        f"{res.max_latency:.2f} s ({len(res.slow_calls)} over {res.call_limit:g} s); rate after "
        f"revert min {min(res.revert_rates, default=float('nan')):.0f} msg/s "
        f"({len(res.low_rates)} below {res.rate_fraction * RATE:.0f}; the node's achieved factor "
        f"min {min(res.achieved, default=float('nan')):.3g}); tracebacks {tracebacks}; "
        f"exit status {rc}"
    )
    return ok, summary


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--short", action="store_true", help="the short corpus (a few minutes)")
    ap.add_argument("--repeat", type=int, default=1, help="run the corpus this many times")
    ap.add_argument("--contention", type=int, default=0, help="busy processes meanwhile")
    ap.add_argument("--watch", type=float, default=3.0, help="seconds watched after a change")
    ap.add_argument("--settle", type=float, default=1.5, help="seconds watched after a revert")
    ap.add_argument(
        "--settle-delay", type=float, default=0.5, help="seconds before the revert is watched"
    )
    ap.add_argument("--rss-limit", type=float, default=1200.0, help="watchdog ceiling [MB]")
    ap.add_argument("--data-limit", type=float, default=4096.0, help="RLIMIT_DATA [MB]")
    ap.add_argument("--list", action="store_true", help="print every case at the end")
    ap.add_argument(
        "--call-limit", type=float, default=LIMIT_S, help="every call answered within [s]"
    )
    ap.add_argument(
        "--rate-fraction",
        type=float,
        default=RATE_FRACTION,
        help="the stream after each revert at >= this share of its rate",
    )
    ap.add_argument(
        "--node-path", default="", help="run the sim_node of this checkout (a baseline)"
    )
    ap.add_argument("-v", "--verbose", action="count", default=0, help="print cases as run")
    a = ap.parse_args(argv)
    env = loopback_env()
    adopt(env)
    with tempfile.TemporaryDirectory(prefix="mc_ros_corpus_") as tmp:
        ok, summary = run(a, Path(tmp), env)
    print(summary, flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.path.insert(0, str(REPO))
    sys.exit(main())
