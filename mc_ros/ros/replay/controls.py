"""mc_replay's playback controls: pause, step, rate and seek, from the keyboard or Foxglove.

:class:`~mc_ros.ros.replay.transport.Transport` is the shared, thread-safe state the controls
change (paused, rate, steps asked for, a seek); :class:`Controls` is what
:class:`~mc_ros.ros.replay.player.Player` calls when any control is on (a terminal's keyboard,
``--start-paused``, ``--foxglove``): it starts the Foxglove server
(:mod:`~mc_ros.ros.replay.foxglove_player`) and the keyboard reader
(:mod:`~mc_ros.ros.replay.keyboard`), and plays each loop with :meth:`Controls.play_once`,
a schedule that can be paused, stepped, re-timed and moved:

* message i goes out at ``anchor_wall + (log_time_i - anchor_rec) / rate``; pausing, a new
  rate and a seek re-anchor the schedule at the current position, so playback goes on from
  where it was (nothing is caught up after a pause);
* a step while paused publishes the next message at once;
* with Foxglove the player does not exit at the end of the bag: it waits there (the timeline
  can seek back) until Ctrl-C.

The plain player (no control on) keeps its own loop, untouched.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any

import numpy as np

from mc_ros.ros.replay.failures import BLOCK_THRESHOLD_S, say
from mc_ros.ros.replay.transport import MIN_RATE, RATE_STEP, Transport

__all__ = ["Transport", "Controls", "make_controls", "RATE_STEP", "MIN_RATE", "POLL_S"]

#: Longest sleep of the controlled loop [s]: how fast a key or a Foxglove request takes effect.
POLL_S = 0.01


class Controls:
    """The Player's hooks when a control is on (see the module docstring)."""

    def __init__(self, transport: Transport, keyboard: bool, foxglove_port: int | None):
        self.transport = transport
        self.keyboard_wanted = keyboard
        self.foxglove_port = foxglove_port
        self.keyboard: Any = None
        self.foxglove: Any = None
        self.position_ns = 0  #: recorded time of the playback position
        self.ended = False
        self._served = False

    # -- hooks --------------------------------------------------------------------------------
    def serve(self, plan: Any) -> None:
        """With ``--foxglove``: the Foxglove server of ``plan``, before ROS starts (a port that
        cannot be served is a :class:`~mc_ros.bag.foxglove.FoxgloveError`: one line, exit
        status 2, nothing started). Requests that arrive before playing starts are kept."""
        if self._served:
            return
        self._served = True
        self.position_ns = plan.t_start_ns
        if self.foxglove_port is not None:
            from mc_ros.ros.replay.foxglove_player import FoxglovePlayback

            self.foxglove = FoxglovePlayback(plan, self, self.foxglove_port)
            say(f"serving Foxglove on {self.foxglove.url} (Foxglove app: Open connection)")

    def start(self, player: Any) -> None:
        """After the player's publishers exist: the Foxglove server (unless :meth:`serve`
        started it) and the keyboard reader."""
        self.serve(player.plan)
        if self.keyboard_wanted:
            from mc_ros.ros.replay.keyboard import KeyboardControls

            self.keyboard = KeyboardControls(self.transport)
            if self.keyboard.start():
                say("keys: space pause/resume, right arrow next message (paused), up/down rate")
        if self.transport.paused:
            if self.keyboard is None and self.foxglove is None:
                say(
                    "paused, with no control to resume it (stdin is not a terminal, no "
                    "--foxglove); Ctrl-C stops"
                )
            else:
                say("paused (space or Foxglove's play button to start)")

    def close(self) -> None:
        """The terminal back, the Foxglove server stopped (idempotent)."""
        if self.keyboard is not None:
            self.keyboard.stop()
        if self.foxglove is not None:
            self.foxglove.close()

    def state(self) -> str:
        """The progress line's state word."""
        if self.ended:
            return "ended"
        return "paused" if self.transport.paused else "playing"

    # -- the loop -----------------------------------------------------------------------------
    def play_once(self, player: Any, start: float) -> bool:
        """Play the plan once under the controls; False when stopped."""
        from rclpy._rclpy_pybind11 import RCLError

        p = player.plan
        times = p.log_times
        n = len(times)
        raw = [
            None if k in player.given_up else pub.handle.publish_raw
            for k, pub in enumerate(player.pubs)
        ]
        fns = [raw[k] for k in p.track_of.tolist()]
        datas, tracks = p.datas, p.tracks
        fox = self.foxglove
        mono = time.monotonic
        stop = player.stop
        tr = self.transport
        # read, not taken: a seek or steps asked for before the loop runs are applied below
        paused, rate = tr.paused, tr.rate
        anchor_wall, anchor_rec = start, p.t_start_ns
        version = -1
        i = 0
        next_progress = mono() + player.progress_period if player.progress_period > 0 else math.inf
        next_time = 0.0
        self.ended = False
        player.loop_start = start
        while True:
            if stop.requested:
                player.published_in_loop = i
                return False
            now = mono()
            if tr.version != version:
                version = tr.version
                new_paused, new_rate, steps, seek = tr.take()
                pos = self._position(paused, rate, anchor_wall, anchor_rec, now)
                if new_paused and not paused:  # paused at the last message published
                    pos = int(self.position_ns)
                if seek is not None:
                    pos = int(min(max(seek, p.t_start_ns), p.t_end_ns))
                    i = int(np.searchsorted(times, pos, side="left"))
                    self.ended = False
                paused, rate = new_paused, new_rate
                player.rate = rate
                anchor_wall, anchor_rec = now, pos
                self.position_ns = pos
                for _ in range(steps):
                    if i >= n:
                        break
                    self._publish(player, fns, datas, tracks, i, RCLError)
                    anchor_rec = self.position_ns = int(times[i])
                    i += 1
                if fox is not None:
                    fox.state_changed(seek is not None)
            if now >= next_progress:
                player._progress(now, i)
                next_progress = now + player.progress_period
            if fox is not None and now >= next_time:
                fox.broadcast_time(self._position(paused, rate, anchor_wall, anchor_rec, now))
                next_time = now + 0.05
            if i >= n:
                if not self.ended:
                    self.ended = True
                    self.position_ns = p.t_end_ns
                    if fox is not None:
                        fox.state_changed(False)
                if fox is None or player.args.loop:
                    player.published_in_loop = n
                    return True
                time.sleep(POLL_S)  # at the end, Foxglove may seek back
                continue
            if paused:
                time.sleep(POLL_S)
                continue
            due = anchor_wall + (int(times[i]) - anchor_rec) / (1e9 * rate)
            if now < due:
                time.sleep(min(due - now, POLL_S))
                continue
            if fns[i] is not None:
                self._publish(player, fns, datas, tracks, i, RCLError)
                player.late.append(now - due)
            self.position_ns = int(times[i])
            i += 1

    def _position(
        self, paused: bool, rate: float, anchor_wall: float, anchor_rec: int, now: float
    ) -> int:
        """Recorded time [ns] of the playback position at wall time ``now``."""
        if paused or self.ended:
            return int(self.position_ns)
        return int(anchor_rec + (now - anchor_wall) * rate * 1e9)

    def _publish(self, player: Any, fns: list, datas: Any, tracks: Any, i: int, err: Any) -> None:
        fn = fns[i]
        if fn is None:
            return
        data = datas[i]
        t0 = time.monotonic()
        try:
            fn(data)
        except err as exc:
            player._last_error = str(exc).split(",")[0]
            k = int(player.plan.track_of[i])
            if not player._publish_blocking(k, data, t0, time.monotonic() - t0):
                player._give_up(k, i, fns)
                return
        else:
            took = time.monotonic() - t0
            if took > BLOCK_THRESHOLD_S:
                player._report_block(tracks[int(player.plan.track_of[i])], took, False)
        player.published += 1
        if self.foxglove is not None:
            self.foxglove.log(i, data)


def make_controls(args: argparse.Namespace) -> Controls | None:
    """The controls the arguments and the terminal ask for; None when none is on (the plain
    player's own loop then plays)."""
    keyboard = not args.disable_keyboard_controls and sys.stdin is not None and sys.stdin.isatty()
    port = args.foxglove
    if not keyboard and port is None and not args.start_paused:
        return None
    return Controls(Transport(args.rate, paused=args.start_paused), keyboard, port)
