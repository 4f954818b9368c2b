"""A watchdog for sim_node's callbacks: what has not returned, and for how long.

Each callback of the simulation (the tick, ~/reset, ~/pause, the diagnostics timer) runs
inside :meth:`Watchdog.busy`. A daemon thread looks every :data:`CHECK_PERIOD` seconds; a
callback busy for longer than :data:`STUCK_AFTER` seconds is *stuck*: the thread calls
``report(text)`` (sim_node publishes an ERROR /diagnostics status from it, ``stuck: the tick
has not returned for 5.2 s``), once per check while it lasts, since the node's own
diagnostics timer waits behind the stuck callback. When the callback returns, :meth:`stalls`
keeps what happened (``the tick took 7.9 s``) for the next regular diagnostics period. The
parameter services run in another callback group of the executor, so they keep answering
meanwhile. No ROS import: ``report`` does the publishing.
"""

from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

__all__ = ["Watchdog", "guarded", "STUCK_AFTER", "CHECK_PERIOD"]

#: a callback busy for longer than this [s] is reported as stuck
STUCK_AFTER = 3.0
#: how often the watchdog thread looks [s]
CHECK_PERIOD = 1.0


class Watchdog:
    """Callbacks in progress (:meth:`busy`), reported through ``report`` when stuck."""

    def __init__(
        self,
        report: Callable[[str], None],
        stuck_after: float = STUCK_AFTER,
        period: float = CHECK_PERIOD,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.report = report
        self.stuck_after = float(stuck_after)
        self.period = float(period)
        self._clock = clock
        self._lock = threading.Lock()
        self._busy: dict[int, tuple[str, float]] = {}
        self._ids = itertools.count()
        self._stalls: list[str] = []  # finished callbacks that were stuck, since last read
        self.reports = 0  #: stuck reports made
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @contextmanager
    def busy(self, what: str) -> Iterator[None]:
        """Mark ``what`` (e.g. "the tick") as running while the block runs."""
        token = next(self._ids)
        t0 = self._clock()
        with self._lock:
            self._busy[token] = (what, t0)
        try:
            yield
        finally:
            took = self._clock() - t0
            with self._lock:
                del self._busy[token]
                if took > self.stuck_after and len(self._stalls) < 10:
                    self._stalls.append(f"{what} took {took:.1f} s")

    def stuck(self) -> str:
        """What is stuck now ("" when nothing): ``the tick has not returned for 5.2 s``."""
        now = self._clock()
        with self._lock:
            items = list(self._busy.values())
        return ", ".join(
            f"{what} has not returned for {now - t0:.1f} s"
            for what, t0 in items
            if now - t0 > self.stuck_after
        )

    def stalls(self) -> str:
        """The callbacks that were stuck and have returned since the last call ("" if none)."""
        with self._lock:
            out, self._stalls = self._stalls, []
        return ", ".join(out)

    def check(self) -> str:
        """One look: report what is stuck (if anything); what was reported."""
        text = self.stuck()
        if text:
            self.reports += 1
            try:
                self.report(text)
            except Exception:  # noqa: BLE001 - the watchdog must outlive a failed report
                pass
        return text

    def start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="watchdog", daemon=True)
            self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            self.check()

    def stop(self, timeout_s: float = 2.0) -> None:
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(timeout_s)


def guarded(watchdog: Watchdog, what: str, callback: Callable) -> Callable:
    """``callback`` run inside ``watchdog.busy(what)`` (same arguments, same result)."""

    def run(*args, **kwargs):
        with watchdog.busy(what):
            return callback(*args, **kwargs)

    run.__name__ = getattr(callback, "__name__", "callback")
    return run
