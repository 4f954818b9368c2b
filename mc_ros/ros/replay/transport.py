"""The playback state mc_replay's controls change: :class:`Transport` (paused, rate, steps asked
for, a seek), thread-safe, written by the keyboard reader and the Foxglove server and read by
the controlled loop of :mod:`mc_ros.ros.replay.controls`."""

from __future__ import annotations

import math
import threading

__all__ = ["Transport", "RATE_STEP", "MIN_RATE"]

#: Rate change of one up/down key press.
RATE_STEP = 0.1
#: The lowest rate the keys go down to.
MIN_RATE = 0.1


class Transport:
    """Playback state changed from other threads (keyboard, Foxglove); read by the loop."""

    def __init__(self, rate: float, paused: bool = False):
        self._lock = threading.Lock()
        self.rate = float(rate)
        self.paused = bool(paused)
        self.steps = 0  #: messages to publish at once while paused
        self.seek_ns: int | None = None
        self.version = 0  #: bumped on every change (the loop re-reads)

    def _changed(self) -> None:
        self.version += 1

    def toggle_pause(self) -> None:
        with self._lock:
            self.paused = not self.paused
            self._changed()

    def set_paused(self, paused: bool) -> None:
        with self._lock:
            if self.paused != bool(paused):
                self.paused = bool(paused)
                self._changed()

    def step(self) -> None:
        """Publish the next message (only while paused; ignored while playing)."""
        with self._lock:
            if self.paused:
                self.steps += 1
                self._changed()

    def change_rate(self, delta: float) -> None:
        with self._lock:
            self.rate = max(MIN_RATE, round(self.rate + delta, 6))
            self._changed()

    def set_rate(self, rate: float) -> None:
        if not (rate > 0 and math.isfinite(rate)):
            return
        with self._lock:
            self.rate = float(rate)
            self._changed()

    def seek(self, recorded_ns: int) -> None:
        with self._lock:
            self.seek_ns = int(recorded_ns)
            self._changed()

    def take(self) -> tuple[bool, float, int, int | None]:
        """(paused, rate, steps, seek) -- steps and seek are consumed."""
        with self._lock:
            steps, seek = self.steps, self.seek_ns
            self.steps, self.seek_ns = 0, None
            return self.paused, self.rate, steps, seek
