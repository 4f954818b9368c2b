"""mc_replay's player: publishes a :class:`~mc_ros.ros.replay.plan.Plan` on ROS 2 topics.

Every message is published with its recorded type and its original CDR bytes (never decoded),
message i at ``start + (log_time_i - log_time_first) / rate`` on the steady clock. A publish
that blocks (a lagging reliable subscriber on a ``keep_all`` topic) is reported and retried,
never dropped. rclpy is imported only when :meth:`Player.run` starts, so that argument and bag
errors are reported without ROS. See docs/replay.md.
"""

from __future__ import annotations

import argparse
import gc
import math
import sys
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from mc_ros.ros.lifecycle import RosProcess, StopRequest, exit_status, ros_process
from mc_ros.ros.replay.failures import BLOCK_THRESHOLD_S, PROG, FailedPublishes, say
from mc_ros.ros.replay.plan import CLOCK_TOPIC, Plan, qos_text
from mc_ros.util.progress import StatusLine

if TYPE_CHECKING:
    from mc_ros.ros.replay.controls import Controls

__all__ = ["Player", "rclpy_qos", "say", "PROG", "NODE_NAME"]

NODE_NAME = "mc_replay"
#: Seconds granted at the end for reliable subscribers to acknowledge everything.
FINAL_ACK_TIMEOUT_S = 10.0


def rclpy_qos(q: dict[str, Any]):
    """The rclpy ``QoSProfile`` of a QoS dict of :func:`~mc_ros.ros.replay.plan.resolve_qos`."""
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    kw: dict[str, Any] = dict(
        history=HistoryPolicy.KEEP_ALL if q["history"] == "keep_all" else HistoryPolicy.KEEP_LAST,
        depth=int(q["depth"]),
        reliability=(
            ReliabilityPolicy.BEST_EFFORT
            if q["reliability"] == "best_effort"
            else ReliabilityPolicy.RELIABLE
        ),
        durability=(
            DurabilityPolicy.TRANSIENT_LOCAL
            if q["durability"] == "transient_local"
            else DurabilityPolicy.VOLATILE
        ),
    )
    if q.get("deadline_ns"):
        kw["deadline"] = Duration(nanoseconds=int(q["deadline_ns"]))
    if q.get("lifespan_ns"):
        kw["lifespan"] = Duration(nanoseconds=int(q["lifespan_ns"]))
    return QoSProfile(**kw)


def _fmt_s(ns: float) -> str:
    return f"{ns / 1e9:.3f}"


class Player(FailedPublishes):
    """Publishes a :class:`Plan` on its schedule (see the module docstring)."""

    def __init__(
        self,
        plan: Plan,
        args: argparse.Namespace,
        ros_argv: list[str],
        controls: Controls | None = None,
    ):
        self.plan = plan
        #: keyboard / Foxglove / --start-paused (mc_ros.ros.replay.controls.Controls) or None
        self.controls = controls
        self.args = args
        self.ros_argv = ros_argv
        #: SIGINT/SIGTERM while playing; a second one gives up at once (a blocked publish)
        self.stop = StopRequest(abort_on_second=True)
        self.rate = float(args.rate)
        self.blocked_count = 0
        self._warned_long = 0
        self.blocked_s = 0.0
        self.blocked_topics: set[str] = set()
        self.published = 0
        self.late: list[float] = []
        #: the progress line: in place on a terminal, else a ``mc_replay: ...`` line each time
        self.status = StatusLine(sys.stderr, prefix=f"{PROG}: ")
        period = args.progress_period
        if period is None:
            period = 0.25 if self.status.in_place else 5.0
        self.progress_period = float(period)
        self.published_in_loop = 0
        self.given_up: set[int] = set()  #: tracks whose messages the middleware refuses
        self._last_error = ""
        self.loop_index = 0
        self.loop_start = time.monotonic()

    # -- setup --------------------------------------------------------------------------------
    def _setup(self, proc: RosProcess) -> None:
        """The node (destroyed by ``proc`` at the end) and one publisher per track."""
        from rclpy.node import Node

        from mc_ros.bag.msgdefs import type_description_hash

        proc.node = self.node = Node(NODE_NAME, start_parameter_services=False, enable_rosout=False)
        self._drop_own_parameter_events()

        self.pubs = []
        for tr in self.plan.tracks:
            installed = type_description_hash(tr.msgtype)
            if tr.recorded_hash and installed and installed != tr.recorded_hash:
                say(
                    f"warning: {tr.name}: recorded type hash {tr.recorded_hash} differs from "
                    f"the installed {tr.msgtype} ({installed}); subscribers may fail to "
                    "decode it"
                )
            pub = self.node.create_publisher(tr.msg_class, tr.out_name, rclpy_qos(tr.qos))
            self.pubs.append(pub)
        self.clock_pub = None
        if self.args.clock:
            from rclpy.qos import QoSProfile, ReliabilityPolicy
            from rosgraph_msgs.msg import Clock

            # rclcpp::ClockQoS, as ros2 bag play --clock
            self.clock_pub = self.node.create_publisher(
                Clock, CLOCK_TOPIC, QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
            )
            from mc_ros.bag import cdr

            self._clock_bytes = cdr.clock

    def _drop_own_parameter_events(self) -> None:
        """The node's own ``/parameter_events`` writer (rclpy's, which announces the
        parameters the node declares at construction, ``use_sim_time`` ...) destroyed at once,
        before a subscriber can match it: a played ``/parameter_events`` carries the recorded
        events only. (The player declares no parameter afterwards.)"""
        from mc_ros.ros.rclpy_private import drop_parameter_events

        drop_parameter_events(self.node)

    def _describe(self):
        p = self.plan
        dur = p.duration_ns
        say(
            f"{p.path}: {len(p)} messages on {len(p.tracks)} topics, {_fmt_s(dur)} s of "
            f"recorded time"
            + (f" from offset {self.args.start_offset:g} s" if self.args.start_offset else "")
            + f"; rate {self.rate:g} ({dur / 1e9 / self.rate:.3f} s)"
            + (", looping" if self.args.loop else "")
        )
        if not self.args.quiet:
            width = max(len(t.out_name) for t in p.tracks)
            tw = max(len(t.msgtype) for t in p.tracks)
            cw = max(len(str(t.count)) for t in p.tracks)
            for t in p.tracks:
                arrow = f" (recorded as {t.name})" if t.out_name != t.name else ""
                say(
                    f"  {t.out_name:<{width}}  {t.msgtype:<{tw}}  {t.count:>{cw}} msgs  "
                    f"{qos_text(t.qos)}{arrow}"
                )
        for s in p.skipped:
            say(f"  not played: {s}")
        if self.clock_pub is not None:
            say(f"  {CLOCK_TOPIC}  publishing the recorded time at {self.args.clock:g} Hz")

    # -- waiting ------------------------------------------------------------------------------
    def _wait_for_subscribers(self, n: int) -> None:
        if n <= 0:
            return
        me = (self.node.get_namespace(), self.node.get_name())
        say(f"waiting for {n} subscriber node(s) on the played topics ...")
        t0 = last_report = time.monotonic()
        topics = sorted({t.out_name for t in self.plan.tracks})
        while not self.stop.requested:
            nodes: set = set()
            unmatched = []
            pairs = [(pub, tr.out_name) for pub, tr in zip(self.pubs, self.plan.tracks)]
            if self.clock_pub is not None:
                pairs.append((self.clock_pub, CLOCK_TOPIC))
            for pub, topic in pairs:
                infos = self.node.get_subscriptions_info_by_topic(topic)
                infos = [i for i in infos if (i.node_namespace, i.node_name) != me]
                for i in infos:
                    name = i.node_name
                    if name and name != "_NODE_NAME_UNKNOWN_":
                        nodes.add((i.node_namespace, name))
                    else:
                        nodes.add(bytes(i.endpoint_gid[:12]))
                matched = pub.get_subscription_count()
                if matched < len(infos):
                    unmatched.append(f"{topic} ({matched} of {len(infos)} matched)")
            if len(nodes) >= n and not unmatched:
                say(f"{len(nodes)} subscriber node(s) matched after {time.monotonic() - t0:.2f} s")
                return
            now = time.monotonic()
            if now - last_report >= 5.0:
                last_report = now
                say(
                    f"still waiting: {len(nodes)} of {n} subscriber node(s) on "
                    f"{', '.join(topics)}"
                    + (
                        f"; not yet matched (QoS incompatible?): {', '.join(unmatched)}"
                        if unmatched
                        else ""
                    )
                )
            time.sleep(0.02)

    # -- housekeeping -------------------------------------------------------------------------
    def _clock_tick(self, now: float) -> None:
        """Publish /clock = recorded time at wall time ``now`` (clamped to the loop's span)."""
        rec = self.plan.t_start_ns + (now - self.loop_start) * self.rate * 1e9
        rec = int(min(max(rec, self.plan.t_start_ns), self.plan.t_end_ns))
        pub = self.clock_pub
        assert pub is not None  # ticks only with --clock
        pub.publish(self._clock_bytes(rec))

    def _progress(self, now: float, i: int, final: bool = False) -> None:
        p = self.plan
        total = p.duration_ns / 1e9
        # where playback is: the recorded time of the last message published
        elapsed = (int(p.log_times[i - 1]) - p.t_start_ns) / 1e9 if i > 0 else 0.0
        pct = 100.0 * elapsed / total if total > 0 else 100.0
        loop = f"  loop {self.loop_index + 1}" if self.args.loop else ""
        blocked = (
            f"  blocked {self.blocked_count}x {self.blocked_s:.2f} s" if self.blocked_count else ""
        )
        state = ("stopped" if self.stop.requested else "done") if final else "playing"
        if self.controls is not None and not final:
            state = self.controls.state()
        self.status.show(
            f"[{state}] {elapsed:8.3f} / {total:.3f} s ({pct:5.1f} %)  "
            f"{self.published} msgs  rate {self.rate:g}{loop}{blocked}",
            final,
        )

    # -- the loop -----------------------------------------------------------------------------
    def _play_once(self, start: float) -> bool:
        """Publish every message once, message i at start + offset_i. False if stopped."""
        from rclpy._rclpy_pybind11 import RCLError

        p = self.plan
        rate = self.rate
        offs = ((p.log_times - p.t_start_ns) / (1e9 * rate)).tolist()
        n = len(offs)
        raw = [
            None if k in self.given_up else pub.handle.publish_raw
            for k, pub in enumerate(self.pubs)
        ]
        fns = [raw[k] for k in p.track_of.tolist()]
        tracks = p.tracks
        datas = p.datas
        mono = time.monotonic
        late_append = self.late.append
        self.loop_start = start
        clock_period = 1.0 / self.args.clock if self.clock_pub is not None else math.inf
        next_clock = start if self.clock_pub is not None else math.inf
        next_progress = mono() + self.progress_period if self.progress_period > 0 else math.inf
        next_hk = min(next_clock, next_progress)
        stop = self.stop
        i = 0
        published = self.published
        now = mono()
        try:
            while i < n:
                if stop.requested:
                    return False
                if now >= next_hk:
                    if now >= next_clock:
                        self._clock_tick(now)
                        next_clock += clock_period
                        if next_clock < now:
                            next_clock = now + clock_period
                    if now >= next_progress:
                        self.published = published
                        self._progress(now, i)
                        next_progress = now + self.progress_period
                    next_hk = min(next_clock, next_progress)
                    now = mono()
                if fns[i] is None:  # a track given up
                    i += 1
                    continue
                due = start + offs[i]
                if now < due:
                    wait = min(due, next_hk) - now
                    if wait > 0:
                        time.sleep(min(wait, 0.05))
                    now = mono()
                    continue
                try:
                    fns[i](datas[i])
                except RCLError as exc:
                    self._last_error = str(exc).split(",")[0]
                    k = int(p.track_of[i])
                    if not self._publish_blocking(k, datas[i], now, mono() - now):
                        self._give_up(k, i, fns)
                        now = mono()
                        continue
                    if stop.requested:
                        return False
                    after = mono()
                else:
                    # one clock read per message: after this publish = before the next one
                    after = mono()
                    if after - now > BLOCK_THRESHOLD_S:
                        self._report_block(tracks[int(p.track_of[i])], after - now, False)
                late_append(now - due)
                published += 1
                i += 1
                now = after
        finally:
            self.published = published
            self.published_in_loop = i
        self.published_in_loop = n
        if self.clock_pub is not None:
            self._clock_tick(mono())
        return True

    def run(self) -> int:
        """Play the plan: set up, wait, play (looping), report. The exit status: 0 when done
        or stopped by SIGTERM, 130 when stopped by Ctrl-C (after the same clean stop)."""
        with ros_process(self.ros_argv, self.stop) as proc:
            self._setup(proc)
            self._describe()
            if self.controls is not None:
                proc.finish = self.controls.close  # the terminal back, Foxglove stopped
                self.controls.start(self)
            self._wait_for_subscribers(int(self.args.wait_for_subscribers or 0))
            self._delay()
            t_play, t_end = self._play()
            if self.progress_period > 0 or self.status.in_place:
                self._progress(t_end, self.published_in_loop, final=True)
            self._summary(t_play, t_end)
            # what was published before Ctrl-C still reaches reliable subscribers (briefly)
            stopped = self.stop.requested
            self._final_ack(1.0 if stopped else FINAL_ACK_TIMEOUT_S, quiet=stopped)
        return exit_status(self.stop)

    def _delay(self) -> None:
        """``--delay``: wait (publishing /clock at the first recorded time) before playing."""
        args = self.args
        if not args.delay or self.stop.requested:
            return
        say(f"delay {args.delay:g} s")
        t_delay = time.monotonic()
        self.loop_start = t_delay + args.delay
        self.loop_index = 0
        next_clock = t_delay
        while not self.stop.requested:
            now = time.monotonic()
            if now >= self.loop_start:
                break
            if self.clock_pub is not None and now >= next_clock:
                self._clock_tick(now)
                next_clock += 1.0 / args.clock
            time.sleep(min(0.01, self.loop_start - now))

    def _play(self) -> tuple[float, float]:
        """Every loop (one without ``--loop``) until done or stopped: (start, end) monotonic [s]."""
        gc.collect()
        gc.freeze()
        t_play = time.monotonic()
        start = t_play
        self.loop_index = 0
        loop_span = (self.plan.duration_ns + self.plan.loop_gap_ns) / 1e9 / self.rate
        if loop_span <= 0:  # a single instant recorded: repeat it once a recorded second
            loop_span = 1.0 / self.rate
        while not self.stop.requested:
            # system time of the schedule's origin, for tools that compare arrival times
            sys_start = time.time_ns() + int((start - time.monotonic()) * 1e9)
            say(
                f"loop {self.loop_index + 1} start_ns={sys_start} "
                f"(system time of recorded {self.plan.t_start_ns} ns)"
            )
            if self.controls is not None:
                self.rate = self.controls.transport.rate
                done = self.controls.play_once(self, start)
                self.rate = self.controls.transport.rate
            else:
                done = self._play_once(start)
            if not done or not self.args.loop:
                break
            self.loop_index += 1
            if len(self.late) > 2_000_000:  # bounded memory when looping for long
                del self.late[:-1_000_000]
            start = start + loop_span
        return t_play, time.monotonic()

    def _summary(self, t_play: float, t_end: float) -> None:
        wall = t_end - t_play
        late = np.asarray(self.late) * 1e3
        lat = ""
        if len(late):
            lat = (
                f"; behind schedule median {np.median(late):.2f} ms, "
                f"p99 {np.percentile(late, 99):.2f} ms, max {late.max():.2f} ms"
            )
        what = "interrupted" if self.stop.requested else "finished"
        blocked = ""
        if self.blocked_count:
            on = ", ".join(sorted(self.blocked_topics))
            blocked = (
                f"; blocked by lagging reliable subscribers {self.blocked_count} times, "
                f"{self.blocked_s:.2f} s in all (on {on})"
            )
        refused = ""
        if self.given_up:
            names = ", ".join(sorted(self.plan.tracks[k].out_name for k in self.given_up))
            refused = f"; not played (the middleware refuses the messages): {names}"
        say(
            f"{what}: published {self.published} messages in {wall:.3f} s"
            + (f" ({self.loop_index + 1} loops)" if self.args.loop else "")
            + lat
            + blocked
            + refused
        )

    def _final_ack(self, timeout: float = FINAL_ACK_TIMEOUT_S, quiet: bool = False) -> None:
        from rclpy.duration import Duration

        deadline = time.monotonic() + timeout
        pending = []
        for pub, tr in zip(self.pubs, self.plan.tracks):
            if tr.qos["reliability"] != "reliable":
                continue
            left = max(0.0, deadline - time.monotonic())
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                pending.append(tr.out_name)
        if pending and not quiet:
            say(
                f"warning: not every reliable subscriber acknowledged everything within "
                f"{timeout:g} s on {', '.join(pending)}"
            )
