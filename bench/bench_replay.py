#!/usr/bin/env python3
"""Speed of mc_replay beside a bare rclpy publisher loop of the same messages.

Not a test. It builds a 200 Hz recording of all topics -- the committed sim_node session
(test/data/sim_node_session: n_m, n_c, x_c, y, substrate_displacement, traction at 200 Hz,
/diagnostics at 1 Hz, /parameter_events) tiled in time to ``--seconds`` of recorded time -- and
measures, each time with a fresh reliable subscriber process (raw, every topic; it checks that
every message arrived, byte-identical and in order):

* ``mc_replay --rate R`` for R = 5, 10, 20, 50, ... (2, 1 if 5 misses), then bisected: a rate
  *holds* when every message arrives and the playback keeps the requested pace (played within
  5 % + 20 ms of duration / R); a miss is tried once more (the machine is shared). The highest
  rate that holds is the result;
* ``mc_replay --rate 1e6`` (flat out): the real-time factor it reaches (best of 3);
* the ceiling: a bare rclpy loop publishing the same bytes on the same publishers and QoS
  (``for pub, data in messages: pub.publish(data)``), no timing at all (best of 3, alternating
  with the flat-out runs).

The last line is the summary (target: >= 5 x real time).

    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST python bench/bench_replay.py [--seconds 20]
"""

from __future__ import annotations

import argparse
import json
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from ros_bench_env import REPO, loopback_env

FIXTURE = REPO / "test" / "data" / "sim_node_session"


def on_wire(data: bytes) -> bytes:
    """DDS pads a serialized payload with zeros to a multiple of 4 bytes."""
    return data + b"\0" * (-len(data) % 4)


# ---------------------------------------------------------------------------------------------
# child processes
# ---------------------------------------------------------------------------------------------
def subscriber_main(bag_path: str) -> int:
    """Subscribe to every topic of the bag; on SIGINT print a JSON verdict and exit."""
    import importlib

    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions

    sys.path.insert(0, str(REPO))
    from mc_ros.bag import read_bag

    bag = read_bag(bag_path, keep_raw=True)
    stop = []
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(
        "bench_replay_subscriber", enable_rosout=False, start_parameter_services=False
    )
    subs: list[tuple[str, Any, Any, list]] = []
    qos = QoSProfile(depth=100000, reliability=ReliabilityPolicy.RELIABLE)
    for name, td in bag.topics.items():
        pkg, sub, cls_name = td.msgtype.split("/")
        cls = getattr(importlib.import_module(f"{pkg}.{sub}"), cls_name)
        s = node.create_subscription(cls, name, lambda m: None, qos, raw=True)
        subs.append((name, cls, s.handle.take_message, []))
    print("READY", flush=True)
    first = last = None
    while not stop:
        n = 0
        for name, cls, take, lst in subs:
            while True:
                r = take(cls, True)
                if r is None:
                    break
                lst.append(r[0])
                t = r[1]["received_timestamp"]
                if first is None:
                    first = t
                last = t
                n += 1
        if n == 0:
            time.sleep(0.0005)
    ok = True
    received = expected = 0
    problems = []
    for name, cls, take, lst in subs:
        raw = bag.topics[name].raw
        assert raw is not None  # keep_raw=True
        want = [on_wire(d) for d in raw]
        received += len(lst)
        expected += len(want)
        if [bytes(d) for d in lst] != want:
            ok = False
            problems.append(f"{name}: {len(lst)} of {len(want)}")
    print(
        json.dumps(
            {
                "ok": ok,
                "received": received,
                "expected": expected,
                "first_ns": first,
                "last_ns": last,
                "problems": problems,
            }
        ),
        flush=True,
    )
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def bare_main(bag_path: str) -> int:
    """The ceiling: publish every message of the bag in order, as fast as rclpy allows."""
    import rclpy
    from rclpy.duration import Duration

    sys.path.insert(0, str(REPO))
    from mc_ros.ros.replay import build_plan
    from mc_ros.ros.replay.player import rclpy_qos

    plan = build_plan(bag_path)
    rclpy.init()
    node = rclpy.create_node(
        "bench_replay_bare", enable_rosout=False, start_parameter_services=False
    )
    pubs = [node.create_publisher(t.msg_class, t.out_name, rclpy_qos(t.qos)) for t in plan.tracks]
    while any(p.get_subscription_count() < 1 for p in pubs):
        time.sleep(0.01)
    msgs = [(pubs[k].publish, d) for k, d in zip(plan.track_of.tolist(), plan.datas)]
    from rclpy._rclpy_pybind11 import RCLError

    start = time.time_ns()
    t0 = time.perf_counter()
    for publish, data in msgs:
        while True:
            try:
                publish(data)
                break
            except RCLError:  # keep_all history full: DDS write timed out, try again
                pass
    wall = time.perf_counter() - t0
    for p in pubs:
        p.wait_for_all_acked(Duration(seconds=30))
    print(f"BARE start_ns={start} wall={wall:.6f} n={len(msgs)}", flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


# ---------------------------------------------------------------------------------------------
# orchestration
# ---------------------------------------------------------------------------------------------
class Child:
    def __init__(self, argv, env):
        self.proc = subprocess.Popen(
            [sys.executable] + argv,
            env=env,
            cwd=str(REPO),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        self.lines: list[str] = []
        self.cond = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            with self.cond:
                self.lines.append(line.rstrip("\n"))
                self.cond.notify_all()

    def wait_for(self, pattern, timeout=60.0):
        rx = re.compile(pattern)
        end = time.monotonic() + timeout
        with self.cond:
            while True:
                for line in self.lines:
                    m = rx.search(line)
                    if m:
                        return m
                if time.monotonic() > end or self.proc.poll() is not None:
                    raise RuntimeError(f"no {pattern!r}:\n" + "\n".join(self.lines[-30:]))
                self.cond.wait(0.2)

    def stop(self, timeout=30.0):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.terminate()
            self.proc.wait(timeout=10)


def make_recording(out: Path, seconds: float) -> tuple[int, float]:
    """The fixture's messages tiled in time to ``seconds`` (200 Hz streams stay 200 Hz)."""
    from mc_ros.bag import BagWriter, read_bag

    src = read_bag(FIXTURE, keep_raw=True)
    period = 5_000_000
    t_first = min(int(t.log_time_ns[0]) for t in src.topics.values() if len(t))
    t_last = max(int(t.log_time_ns[-1]) for t in src.topics.values() if len(t))
    span = t_last - t_first + period
    reps = max(1, int(round(seconds * 1e9 / span)))
    n = 0
    with BagWriter(out, metadata={"bench": "tiled from test/data/sim_node_session"}) as w:
        for name, td in src.topics.items():
            if not len(td):
                continue
            import yaml

            qos = yaml.safe_load(td.offered_qos_profiles) if td.offered_qos_profiles else None
            w.add_topic(name, td.msgtype, qos)
        for r in range(reps):
            for name, td in src.topics.items():
                if not len(td):
                    continue
                stamps = [int(t) + r * span for t in td.log_time_ns]
                assert td.raw is not None  # keep_raw=True
                w.write_many(name, td.raw, stamps)
                n += len(stamps)
    return n, reps * span / 1e9


def trial_player(env, bag: Path, rate: float, duration: float) -> dict:
    sub = Child([__file__, "--subscriber", str(bag)], env)
    sub.wait_for(r"^READY")
    player = Child(
        [
            "-m",
            "mc_ros.ros.replay",
            str(bag),
            "--rate",
            repr(rate),
            "--quiet",
            "--progress-period",
            "0",
            "--wait-for-subscribers",
            "1",
        ],
        env,
    )
    player.proc.wait(timeout=600)
    time.sleep(0.05)
    start = int(player.wait_for(r"start_ns=(\d+)", 5).group(1))
    m = player.wait_for(r"finished: published (\d+) messages in ([0-9.]+) s", 5)
    sub.stop()
    verdict = json.loads(sub.wait_for(r"^\{.*\}$", 30).group(0))
    wall = float(m.group(2))
    last = (verdict["last_ns"] - start) / 1e9 if verdict["last_ns"] else float("inf")
    target = duration / rate
    holds = verdict["ok"] and wall <= 1.05 * target + 0.02
    return dict(
        rate=rate,
        ok=verdict["ok"],
        holds=holds,
        wall=wall,
        last=last,
        achieved=duration / wall if wall > 0 else float("inf"),
        verdict=verdict,
    )


def trial_bare(env, bag: Path, duration: float) -> dict:
    sub = Child([__file__, "--subscriber", str(bag)], env)
    sub.wait_for(r"^READY")
    bare = Child([__file__, "--bare", str(bag)], env)
    bare.proc.wait(timeout=600)
    time.sleep(0.05)
    m = bare.wait_for(r"BARE start_ns=(\d+) wall=([0-9.]+) n=(\d+)", 5)
    sub.stop()
    verdict = json.loads(sub.wait_for(r"^\{.*\}$", 30).group(0))
    wall = float(m.group(2))
    return dict(
        ok=verdict["ok"], wall=wall, achieved=duration / wall, n=int(m.group(3)), verdict=verdict
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--seconds",
        type=float,
        default=20.0,
        help="recorded time of the bench recording [s] (default 20)",
    )
    ap.add_argument("--max-rate", type=float, default=200.0)
    ap.add_argument("--subscriber", metavar="BAG", help=argparse.SUPPRESS)
    ap.add_argument("--bare", metavar="BAG", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.subscriber:
        return subscriber_main(a.subscriber)
    if a.bare:
        return bare_main(a.bare)

    env = loopback_env()
    env["PYTHONUNBUFFERED"] = "1"
    profile = REPO / "test" / "fastdds_fast_discovery.xml"
    if profile.is_file():
        env.setdefault("FASTDDS_DEFAULT_PROFILES_FILE", str(profile))
    sys.path.insert(0, str(REPO))
    with tempfile.TemporaryDirectory(prefix="bench_replay_") as tmp:
        bag = Path(tmp) / "all_topics_200hz"
        n, duration = make_recording(bag, a.seconds)
        rec_rate = n / duration
        print(
            f"recording: {n} messages, {duration:.3f} s at 200 Hz on all topics "
            f"({rec_rate:.0f} msg/s); ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}",
            flush=True,
        )

        def show(r):
            print(
                f"  mc_replay --rate {r['rate']:<8g} {'holds' if r['holds'] else 'misses'}: "
                f"{'all' if r['ok'] else 'NOT all'} {r['verdict']['received']}/"
                f"{r['verdict']['expected']} delivered in order, played in {r['wall']:.3f} s "
                f"(target {duration / r['rate']:.3f} s, {r['achieved']:.1f} x real time)",
                flush=True,
            )

        def attempt(rate):
            """A rate holds if it holds once in two tries (other load on a shared machine)."""
            for _ in range(2):
                r = trial_player(env, bag, float(rate), duration)
                show(r)
                if r["holds"] or not r["ok"]:
                    return r["holds"]
            return False

        best = None
        fail = None
        ladder = [5, 10, 20, 50, 100, 200, 500, 1000]
        for rate in [x for x in ladder if x <= a.max_rate]:
            if attempt(rate):
                best = float(rate)
            else:
                fail = float(rate)
                break
        if best is None:  # below the target: find what does hold
            for rate in (2, 1):
                if attempt(rate):
                    best = float(rate)
                    break
                fail = float(rate)
        if best is not None and fail is not None:
            for _ in range(3):  # bisect geometrically between the last hold and the miss
                mid = round((best * fail) ** 0.5, 1)
                if mid <= best or mid >= fail:
                    break
                if attempt(mid):
                    best = mid
                else:
                    fail = mid
        flats, bares = [], []
        for _ in range(3):  # alternate, keep the best of each (least disturbed)
            flats.append(trial_player(env, bag, 1e6, duration))
            bares.append(trial_bare(env, bag, duration))
        flat = min(flats, key=lambda r: r["wall"])
        bare = min(bares, key=lambda r: r["wall"])
        for r in flats:
            print(
                f"  mc_replay --rate 1e6 (flat out): {'all' if r['ok'] else 'NOT all'} "
                f"delivered, {r['wall']:.3f} s, {r['achieved']:.1f} x real time "
                f"({n / r['wall']:.0f} msg/s)",
                flush=True,
            )
        for r in bares:
            print(
                f"  bare rclpy publisher loop: {'all' if r['ok'] else 'NOT all'} delivered, "
                f"{r['wall']:.3f} s, {r['achieved']:.1f} x real time "
                f"({n / r['wall']:.0f} msg/s)",
                flush=True,
            )
        all_ok = all(r["ok"] for r in flats + bares)
    best_txt = f"{best:g} x" if best is not None else "none"
    verdict = "MET" if best is not None and best >= 5 else "NOT MET"
    print(
        f"bench_replay: highest replay rate delivering every message of a 200 Hz all-topics "
        f"recording ({n} msgs, {duration:.0f} s) to a reliable subscriber: {best_txt} real time "
        f"(flat out {flat['achieved']:.1f} x, {n / flat['wall']:.0f} msg/s); bare rclpy "
        f"publisher loop ceiling {bare['achieved']:.1f} x ({n / bare['wall']:.0f} msg/s); "
        f"(best of 3 each); target >= 5 x {verdict}"
        + ("" if all_ok else "; WARNING: a flat-out run lost messages"),
        flush=True,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
