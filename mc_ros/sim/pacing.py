"""Steady-clock pacing of a sample stream (no ROS import; used by sim_node).

The pacer answers, at each tick, how many samples of simulated time are due so that simulated
time follows wall time (a steady clock) multiplied by ``real_time_factor``::

    due(now) = k_anchor + floor((now - wall_anchor) * factor * rate) - k_done

It never lets the stream drift silently: a tick that cannot produce everything that is due
(more than ``max_catch_up`` wall seconds of samples at once) counts as an *overrun*; when the
backlog exceeds ``max_lag`` wall seconds the pacer re-anchors (the stream then runs behind the
requested factor; ``resyncs`` counts that and ``lost_s`` how many wall seconds were given up).
``achieved_factor()`` measures simulated seconds per wall second over a sliding window.
"""

from __future__ import annotations

import math
from collections import deque

__all__ = ["Pacer"]


class Pacer:
    """Samples due per tick for a stream at ``rate`` Hz of simulated time.

    ``factor``: simulated seconds per wall second (real_time_factor, > 0).
    ``max_catch_up``: most wall seconds of backlog produced in one tick.
    ``max_lag``: backlog [wall s] beyond which the pacer gives up and re-anchors.
    ``window``: [s] wall window of :meth:`achieved_factor`.
    """

    def __init__(
        self,
        rate: float,
        factor: float = 1.0,
        *,
        max_catch_up: float = 0.1,
        max_lag: float = 1.0,
        window: float = 2.0,
    ):
        if not (rate > 0 and math.isfinite(rate)):
            raise ValueError(f"rate = {rate!r}: must be > 0 Hz")
        if not (factor > 0 and math.isfinite(factor)):
            raise ValueError(f"real_time_factor = {factor!r}: must be > 0")
        self.rate = float(rate)
        self.factor = float(factor)
        self.max_catch_up = float(max_catch_up)
        self.max_lag = float(max_lag)
        self.window = float(window)
        self.k_done = 0
        self.overruns = 0
        self.resyncs = 0
        self.lost_s = 0.0
        self.paused = False
        self._wall_anchor: float | None = None
        self._k_anchor = 0
        self._history: deque[tuple[float, int]] = deque()
        self.last_overrun = False

    # -- anchoring ---------------------------------------------------------------------------
    def start(self, now: float) -> None:
        self._anchor(now)
        self._history.clear()
        self._history.append((now, self.k_done))

    def _anchor(self, now: float) -> None:
        self._wall_anchor = now
        self._k_anchor = self.k_done

    def set_factor(self, factor: float, now: float) -> None:
        if not (factor > 0 and math.isfinite(factor)):
            raise ValueError(f"real_time_factor = {factor!r}: must be > 0")
        self.factor = float(factor)
        self._anchor(now)

    def pause(self, now: float) -> None:
        self.paused = True

    def resume(self, now: float) -> None:
        """Continue from the current sample; the paused wall time is not made up for."""
        self.paused = False
        self._anchor(now)
        self._history.clear()
        self._history.append((now, self.k_done))

    # -- per tick ----------------------------------------------------------------------------
    def target(self, now: float) -> int:
        """Sample index that wall time says should have been produced by ``now``."""
        anchor = self._wall_anchor
        if anchor is None:
            self.start(now)
            anchor = now
        elapsed = max(0.0, now - anchor)
        return self._k_anchor + math.floor(elapsed * self.factor * self.rate + 1e-9)

    def due(self, now: float) -> int:
        """Samples to produce in this tick (0 when paused); capped at ``max_catch_up``."""
        if self.paused:
            return 0
        backlog = self.target(now) - self.k_done
        cap = max(1, math.ceil(self.max_catch_up * self.factor * self.rate))
        self.last_overrun = backlog > cap
        if self.last_overrun:
            self.overruns += 1
        return max(0, min(backlog, cap))

    def produced(self, n: int, now: float) -> None:
        """Record ``n`` samples produced; re-anchor when the backlog exceeds ``max_lag``."""
        self.k_done += int(n)
        self._history.append((now, self.k_done))
        while len(self._history) > 2 and now - self._history[1][0] >= self.window:
            self._history.popleft()
        if self.paused:
            return
        lag = self.lag_s(now)
        if lag > self.max_lag:
            self.resyncs += 1
            self.lost_s += lag
            self._anchor(now)

    def lag_s(self, now: float) -> float:
        """Backlog in wall seconds (0 when on time)."""
        if self.paused or self._wall_anchor is None:
            return 0.0
        return max(0, self.target(now) - self.k_done) / (self.factor * self.rate)

    def achieved_factor(self, now: float) -> float | None:
        """Simulated seconds per wall second over the recent window (None before data)."""
        if len(self._history) < 2:
            return None
        t0, k0 = self._history[0]
        t1, k1 = self._history[-1]
        if t1 - t0 <= 0:
            return None
        return (k1 - k0) / self.rate / (t1 - t0)
