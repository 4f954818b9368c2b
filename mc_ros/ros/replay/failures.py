"""Publishes that fail, for mc_replay's :class:`~mc_ros.ros.replay.player.Player`.

A publish on a reliable ``keep_all`` topic fails (``RCLError``) after the DDS blocking time
(~100 ms) when a lagging subscriber does not take its messages: it is then retried, sleeping
between tries (never a busy wait), until it goes through -- nothing is dropped -- and the user
is told once per topic. A publish that fails at once with no subscriber to wait for (or
:data:`REFUSED_TRIES` times in a row) is refused by the middleware itself, e.g. payloads that
do not fit the type: that topic is given up, with a line saying so, and the others play on.
"""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np

from mc_ros.ros.lifecycle import StopRequest
from mc_ros.ros.replay.plan import Plan, Track
from mc_ros.util.progress import StatusLine

__all__ = ["FailedPublishes", "say", "PROG", "BLOCK_THRESHOLD_S", "RETRY_PAUSE_S", "REFUSED_TRIES"]

PROG = "mc_replay"
#: A publish call longer than this [s] counts as blocked by a lagging reliable subscriber.
BLOCK_THRESHOLD_S = 0.010
#: First pause [s] between the tries of a failed publish (doubled up to 50 ms).
RETRY_PAUSE_S = 0.001
#: Publishes failing at once, in a row, after which a track is given up although a subscriber
#: is matched (a blocked write fails only after the DDS blocking time, ~100 ms).
REFUSED_TRIES = 20


def say(text: str) -> None:
    """One line ``mc_replay: text`` on stderr."""
    print(f"{PROG}: {text}", file=sys.stderr, flush=True)


class FailedPublishes:
    """The Player's handling of failed publishes (a mixin: it uses the Player's ``plan``,
    ``pubs``, ``stop``, ``status`` and counters ``blocked_count``, ``blocked_s``,
    ``blocked_topics``, ``given_up``, ``_last_error``)."""

    # provided by the Player
    plan: Plan
    pubs: list[Any]
    stop: StopRequest
    status: StatusLine
    blocked_count: int
    blocked_s: float
    blocked_topics: set[str]
    given_up: set[int]
    _last_error: str
    _warned_long: int

    def _report_block(self, track: Track, seconds: float, failed: bool) -> None:
        self.blocked_count += 1
        self.blocked_s += seconds
        if track.out_name not in self.blocked_topics:
            self.blocked_topics.add(track.out_name)
            self.status.end()
            say(
                f"{track.out_name}: a reliable subscriber is lagging; publishing blocks until "
                f"it catches up ({seconds * 1e3:.0f} ms"
                + (", DDS write timed out, retrying" if failed else "")
                + "); nothing is dropped (keep_all)"
            )

    def _publish_blocking(self, k: int, data, t_begin: float, first_s: float) -> bool:
        """The publish of ``data`` on track ``k`` failed after ``first_s`` seconds: retry,
        sleeping between tries (never a busy wait), while it looks like a DDS write timing out
        on a full keep_all history (a lagging reliable subscriber): True once published (or
        stopped). False when the middleware refuses the message itself -- it fails at once
        with no subscriber to wait for, or :data:`REFUSED_TRIES` times in a row: the track is
        then given up (:meth:`_give_up`)."""
        from rclpy._rclpy_pybind11 import RCLError

        track, pub = self.plan.tracks[k], self.pubs[k]
        fn = pub.handle.publish_raw
        pause, refused, took = RETRY_PAUSE_S, 0, first_s
        while not self.stop.requested:
            if took < BLOCK_THRESHOLD_S:  # failed at once: not blocked by a subscriber
                refused += 1
                if refused >= REFUSED_TRIES or pub.get_subscription_count() == 0:
                    return False
            elif time.monotonic() - t_begin > 2.0 and not self._warned_long:
                self._warned_long = 1
                say(
                    f"{track.out_name}: blocked for more than 2 s; a reliable subscriber "
                    "is not taking messages (Ctrl-C to stop)"
                )
            time.sleep(pause)
            pause = min(2 * pause, 0.05)
            t_try = time.monotonic()
            try:
                fn(data)
                break
            except RCLError as exc:
                self._last_error = str(exc).split(",")[0]
                took = time.monotonic() - t_try
        self._report_block(track, time.monotonic() - t_begin, True)
        return True

    def _give_up(self, k: int, i: int, fns: list) -> None:
        """Track ``k`` cannot be published (the middleware refuses its messages): its messages
        from ``i`` on are skipped, in this loop and the next ones, and the user is told."""
        self.given_up.add(k)
        skipped = (np.flatnonzero(self.plan.track_of[i:] == k) + i).tolist()
        for j in skipped:
            fns[j] = None
        left = len(skipped)
        self.status.end()
        tr = self.plan.tracks[k]
        say(
            f"{tr.out_name}: not played from here on: the middleware refuses its messages "
            f"({self._last_error}) and no subscriber is blocking it; {left} messages skipped"
        )
