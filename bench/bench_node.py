#!/usr/bin/env python3
"""Speed of sim_node beside a bare rclpy publisher of the same messages.

Not a test. In one run, for publish_rate 200 and 1000 Hz at real_time_factor 1 with recording
on, it starts sim_node (namespace /bench_node) and, side by side, a bare rclpy publisher of the
same six messages at the same rate (namespace /bench_bare, a 100 Hz steady timer publishing the
due message objects: the floor), subscribes to the traction topic of both from this process
(reliable, raw, counting only), and measures over a window:

* CPU share of one core of each process (utime+stime from /proc, children included),
* achieved publish rate (traction messages received per second),
* sim_node's tick jitter p50/p99 (|tick interval - period|, from /diagnostics),
* whether the recording is complete (every topic, stamps exactly evenly spaced, nothing missing).

Then it steps real_time_factor up on a 200 Hz node with recording on and no subscriber, and
reports the highest factor it sustains (achieved >= 97 % of requested, no new overrun).
The last line is the summary; the bar: at 1000 Hz with recording, real time held, no sample
missing, CPU <= 1.3 x the bare publisher's.

With ``--foxglove`` a third process runs beside them: sim_node with ``-p foxglove:=true``
(namespace /bench_fox, recording on) and one Foxglove client subscribed to every channel,
reading everything (a minimal client of the protocol on a socket, in a thread of this
process); the line then gives its CPU and the extra CPU over the plain sim_node.

    python bench/bench_node.py [--window 10] [--rates 200 1000] [--no-sweep] [--foxglove]
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from ros_bench_env import REPO, adopt, loopback_env

TOPICS = ("n_m", "n_c", "x_c", "y", "substrate_displacement", "traction")
CLK = os.sysconf("SC_CLK_TCK")


# ---------------------------------------------------------------------------------------------
# the bare publisher (child process)
# ---------------------------------------------------------------------------------------------


def bare_main(rate: float) -> int:
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.clock import Clock, ClockType
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    rclpy.init()
    node = rclpy.create_node("bare_publisher")
    depth = int(max(10, rate))
    qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
    pubs = [node.create_publisher(Float64, name, qos) for name in TOPICS[:-1]]
    traction = node.create_publisher(WrenchStamped, "traction", qos)
    period_ns = round(1e9 / rate)
    t0 = node.get_clock().now().nanoseconds
    start = time.monotonic()
    state = {"k": 0}

    def tick():
        due = int((time.monotonic() - start) * rate) - state["k"]
        for _ in range(max(0, due)):
            state["k"] += 1
            stamp = t0 + state["k"] * period_ns
            v = float(state["k"])
            for p in pubs:
                p.publish(Float64(data=v))
            m = WrenchStamped()
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp, 10**9)
            m.header.frame_id = "substrate"
            m.wrench.force.x = -v * 1e-15
            traction.publish(m)

    node.create_timer(1.0 / min(100.0, rate), tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
    print("READY", flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


# ---------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------


def tree_cpu_s(pid: int) -> float:
    """utime + stime [s] of ``pid`` and its descendants."""
    parents: dict[int, int] = {}
    times: dict[int, float] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parents[int(entry)] = int(fields[1])
        times[int(entry)] = (int(fields[11]) + int(fields[12])) / CLK
    total, todo = 0.0, [pid]
    while todo:
        p = todo.pop()
        total += times.get(p, 0.0)
        todo.extend(c for c, pp in parents.items() if pp == p)
    return total


class Monitor:
    """rclpy in this process: raw counting subscriptions, diagnostics, parameter client."""

    def __init__(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("bench_monitor", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.counts: dict[str, int] = {}
        self.diag: dict[str, dict[str, str]] = {}
        self.diag_n = 0
        self._subs = []

    def count(self, topic: str) -> int:
        return self.counts.get(topic, 0)

    def subscribe_streams(self, ns: str, rate: float) -> None:
        from geometry_msgs.msg import WrenchStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64

        qos = QoSProfile(depth=int(max(10, rate)), reliability=ReliabilityPolicy.RELIABLE)
        for name in ("traction",):  # one topic each: a Python subscriber of 12 streams at
            topic = f"{ns}/{name}"  # 1000 Hz would be the bottleneck, not the publishers
            self.counts[topic] = 0

            def cb(_raw, topic=topic):
                self.counts[topic] += 1

            t = WrenchStamped if name == "traction" else Float64
            self._subs.append(self.node.create_subscription(t, topic, cb, qos, raw=True))

    def unsubscribe_streams(self) -> None:
        for s in self._subs:
            self.node.destroy_subscription(s)
        self._subs = []

    def subscribe_diagnostics(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        def cb(msg):
            for st in msg.status:
                self.diag[st.hardware_id] = {kv.key: kv.value for kv in st.values}
            self.diag_n += 1

        self.node.create_subscription(DiagnosticArray, "/diagnostics", cb, 10)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.02)

    def spin_until(self, cond, timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > end:
                raise RuntimeError(f"timed out waiting for {what}")
            self.ex.spin_once(timeout_sec=0.05)

    def next_diag(self, node: str, timeout: float = 5.0) -> dict[str, str]:
        n = self.diag_n
        self.spin_until(lambda: self.diag_n > n and node in self.diag, timeout, "diagnostics")
        return self.diag[node]

    def set_param(self, node: str, name: str, value) -> None:
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        cli = self.node.create_client(SetParameters, f"{node}/set_parameters")
        self.spin_until(cli.service_is_ready, 20, "parameter service")
        fut = cli.call_async(
            SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        )
        self.spin_until(fut.done, 20, "set_parameters")
        self.node.destroy_client(cli)
        res = fut.result().results[0]
        if not res.successful:
            raise RuntimeError(res.reason)

    def close(self) -> None:
        self.ex.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class FoxgloveReader(threading.Thread):
    """A Foxglove client subscribed to channels 1..n that reads (and discards) everything."""

    def __init__(self, port: int, n_channels: int = 7, timeout: float = 60.0):
        super().__init__(daemon=True)
        deadline = time.monotonic() + timeout
        while True:
            try:
                self.sock = socket.create_connection(("127.0.0.1", port), timeout=5)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(
            (
                f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                "Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
            ).encode()
        )
        head = b""
        while b"\r\n\r\n" not in head:
            head += self.sock.recv(4096)
        data = json.dumps(
            {
                "op": "subscribe",
                "subscriptions": [{"id": i, "channelId": i} for i in range(1, n_channels + 1)],
            }
        ).encode()
        mask = os.urandom(4)
        frame = bytes([0x81, 0x80 | 126]) + struct.pack(">H", len(data)) + mask
        self.sock.sendall(frame + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))
        self.bytes = 0

    def run(self) -> None:
        while True:
            try:
                chunk = self.sock.recv(1 << 16)
            except OSError:
                return
            if not chunk:
                return
            self.bytes += len(chunk)


def recording_node_args(ns: str, rate: float, rec_dir: Path, *extra: str) -> list[str]:
    """sim_node's arguments: namespace ``ns``, ``rate`` [Hz], recording into ``rec_dir``,
    then ``extra`` ROS arguments."""
    return [
        "-m",
        "mc_ros.ros.node",
        "--ros-args",
        "-r",
        f"__ns:={ns}",
        "-p",
        f"publish_rate:={rate}",
        "-p",
        "record:=true",
        "-p",
        f"record_dir:={rec_dir}",
        *extra,
    ]


def start(args: list[str], env: dict) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable] + args,
        env=env,
        cwd=str(REPO),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


def stop(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            return proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
    return proc.wait()


def check_recording(bag_dir: Path, rate: float) -> tuple[bool, str]:
    import numpy as np

    from mc_ros.bag import read_bag

    bags = [p for p in bag_dir.iterdir() if (p / "metadata.yaml").exists()]
    if len(bags) != 1:
        return False, f"{len(bags)} bags"
    b = read_bag(bags[0])
    period = round(1e9 / rate)
    n = {name: len(b[name]) for name in TOPICS}
    even = np.all(np.diff(b["traction"].log_time_ns) == period)
    ok = b.recovery.complete and even and len(set(n.values())) == 1
    return bool(ok), (
        f"{n['traction']} samples x 6 topics, "
        f"{'evenly spaced' if even else 'GAPS'}, "
        f"{'complete' if b.recovery.complete else 'TRUNCATED'}"
    )


# ---------------------------------------------------------------------------------------------


def run_pair(
    mon: Monitor, env: dict, rate: float, window: float, tmp: Path, foxglove: bool = False
) -> dict:
    rec_dir = tmp / f"rec_{int(rate)}"
    rec_dir.mkdir()
    fox = reader = None
    if foxglove:
        port = free_port()
        fox_dir = tmp / f"rec_fox_{int(rate)}"
        fox_dir.mkdir()
        fox = start(
            recording_node_args(
                "/bench_fox", rate, fox_dir, "-p", "foxglove:=true", "-p", f"foxglove_port:={port}"
            ),
            env,
        )
    node = start(recording_node_args("/bench_node", rate, rec_dir), env)
    bare = start(
        [
            str(Path(__file__).resolve()),
            "--bare",
            str(rate),
            "--ros-args",
            "-r",
            "__ns:=/bench_bare",
        ],
        env,
    )
    try:
        names = ["bench_node", "bench_bare"] + (["bench_fox"] if fox is not None else [])
        for ns in names:
            mon.subscribe_streams(f"/{ns}", rate)
        mon.spin_until(
            lambda: all(mon.count(f"/{ns}/traction") > rate for ns in names), 60, "the streams"
        )
        if fox is not None:
            reader = FoxgloveReader(port)
            reader.start()
        mon.spin_for(2.0)  # settle (discovery bursts, first chunk)
        procs = {"node": node, "bare": bare} | ({"fox": fox} if fox is not None else {})
        c0 = {k: mon.count(f"/{k}/traction") for k in names}
        cpu0 = {k: tree_cpu_s(p.pid) for k, p in procs.items()}
        b0 = reader.bytes if reader is not None else 0
        t0 = time.monotonic()
        mon.spin_for(window)
        dt = time.monotonic() - t0
        cpu = {k: (tree_cpu_s(p.pid) - cpu0[k]) / dt for k, p in procs.items()}
        rates = {k: (mon.count(f"/{k}/traction") - c0[k]) / dt for k in c0}
        d = mon.next_diag("/bench_node/sim_node")
        extra = {}
        if fox is not None and reader is not None:  # (the reader exists with the node)
            df = mon.next_diag("/bench_fox/sim_node")
            extra = {
                "cpu_fox": cpu["fox"],
                "rate_fox": rates["bench_fox"],
                "fox_kb_s": (reader.bytes - b0) / dt / 1e3,
                "fox_jitter_p99": float(df["tick_jitter_p99_s"]),
                "fox_overruns": int(df["overruns"]),
                "fox_clients": df.get("foxglove_clients", "?"),
            }
    finally:
        mon.unsubscribe_streams()
        rc_node, rc_bare = stop(node), stop(bare)
        if fox is not None:
            stop(fox)
    ok_rec, rec_text = check_recording(rec_dir, rate)
    if fox is not None:
        extra["fox_recording_ok"], extra["fox_recording"] = check_recording(fox_dir, rate)
    return extra | {
        "rate": rate,
        "cpu_node": cpu["node"],
        "cpu_bare": cpu["bare"],
        "rate_node": rates["bench_node"],
        "rate_bare": rates["bench_bare"],
        "jitter_p50": float(d["tick_jitter_p50_s"]),
        "jitter_p99": float(d["tick_jitter_p99_s"]),
        "overruns": int(d["overruns"]),
        "achieved": d["achieved_real_time_factor"],
        "recording_ok": ok_rec,
        "recording": rec_text,
        "rc": (rc_node, rc_bare),
    }


def sweep(mon: Monitor, env: dict, tmp: Path, factors, rate: float = 200.0) -> float:
    rec_dir = tmp / "rec_sweep"
    rec_dir.mkdir()
    node = start(recording_node_args("/bench_sweep", rate, rec_dir), env)
    name = "/bench_sweep/sim_node"
    best = 0.0
    try:
        mon.next_diag(name, timeout=60)
        for f in factors:
            mon.set_param(name, "real_time_factor", float(f))
            mon.next_diag(name)
            mon.next_diag(name)  # the achieved factor is averaged over 2 s
            before = int(mon.next_diag(name)["overruns"])
            vals = [mon.next_diag(name) for _ in range(3)]
            achieved = min(float(v["achieved_real_time_factor"] or 0) for v in vals)
            overruns = int(vals[-1]["overruns"]) - before
            ok = achieved >= 0.97 * f and overruns == 0
            print(
                f"  real_time_factor {f:g}: achieved {achieved:.4g}, {overruns} overruns "
                f"-> {'sustained' if ok else 'NOT sustained'}",
                flush=True,
            )
            if not ok:
                break
            best = float(f)
    finally:
        stop(node)
    return best


def main(argv=None) -> int:
    if argv is None:
        argv = sys.argv[1:]
    if argv and argv[0] == "--bare":
        return bare_main(float(argv[1]))
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--window", type=float, default=10.0, help="measurement window [s]")
    ap.add_argument("--rates", type=float, nargs="+", default=[200.0, 1000.0])
    ap.add_argument("--no-sweep", action="store_true", help="skip the real_time_factor sweep")
    ap.add_argument(
        "--foxglove",
        action="store_true",
        help="also run sim_node with Foxglove on and one client subscribed to everything",
    )
    ap.add_argument(
        "--factors", type=float, nargs="+", default=[1, 2, 5, 10, 20, 50, 100, 200, 500, 1000]
    )
    a = ap.parse_args(argv)

    env = loopback_env()
    adopt(env)

    mon = Monitor()
    mon.subscribe_diagnostics()
    results = []
    best = None
    with tempfile.TemporaryDirectory(prefix="mc_ros_bench_") as tmp:
        try:
            for rate in a.rates:
                r = run_pair(mon, env, rate, a.window, Path(tmp), foxglove=a.foxglove)
                results.append(r)
                print(
                    f"{rate:g} Hz, recording on: sim_node {100 * r['cpu_node']:.1f} % of a core, "
                    f"{r['rate_node']:.1f} msg/s; bare publisher {100 * r['cpu_bare']:.1f} %, "
                    f"{r['rate_bare']:.1f} msg/s; ratio {r['cpu_node'] / r['cpu_bare']:.2f}; "
                    f"tick jitter p50 {1e3 * r['jitter_p50']:.2f} ms, p99 "
                    f"{1e3 * r['jitter_p99']:.2f} ms; overruns {r['overruns']}; achieved "
                    f"real_time_factor {r['achieved']}; recording: {r['recording']}",
                    flush=True,
                )
                if "cpu_fox" in r:
                    print(
                        f"{rate:g} Hz, recording on, Foxglove on with one client subscribed to "
                        f"everything ({r['fox_kb_s']:.0f} kB/s to it): sim_node "
                        f"{100 * r['cpu_fox']:.1f} % of a core (extra "
                        f"{100 * (r['cpu_fox'] - r['cpu_node']):+.1f} points, "
                        f"x{r['cpu_fox'] / r['cpu_node']:.2f} of the plain node), "
                        f"{r['rate_fox']:.1f} msg/s, tick jitter p99 "
                        f"{1e3 * r['fox_jitter_p99']:.2f} ms, overruns {r['fox_overruns']}, "
                        f"clients {r['fox_clients']}; recording: {r['fox_recording']}",
                        flush=True,
                    )
            if not a.no_sweep:
                print("real_time_factor sweep (200 Hz, recording on, no subscriber):", flush=True)
                best = sweep(mon, env, Path(tmp), a.factors)
        finally:
            mon.close()
    parts = []
    verdict = "no 1000 Hz run"
    for r in results:
        ratio = r["cpu_node"] / r["cpu_bare"] if r["cpu_bare"] > 0 else float("inf")
        held = abs(r["rate_node"] - r["rate"]) <= 0.02 * r["rate"]
        parts.append(
            f"{r['rate']:g} Hz: node {100 * r['cpu_node']:.1f}% vs bare "
            f"{100 * r['cpu_bare']:.1f}% cpu (x{ratio:.2f}), {r['rate_node']:.0f} Hz "
            f"achieved, jitter p50/p99 {1e3 * r['jitter_p50']:.2f}/"
            f"{1e3 * r['jitter_p99']:.2f} ms, recording "
            f"{'complete' if r['recording_ok'] else 'INCOMPLETE'}"
        )
        if r["rate"] == 1000.0:
            ok = held and r["recording_ok"] and ratio <= 1.3
            verdict = (
                f"bar (1000 Hz: real time, complete recording, cpu <= 1.3 x bare) "
                f"{'MET' if ok else 'NOT MET'}"
            )
    if best is not None:
        parts.append(f"max sustained real_time_factor {best:g} (200 Hz, recording)")
    print("bench_node: " + "; ".join(parts) + "; " + verdict, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
