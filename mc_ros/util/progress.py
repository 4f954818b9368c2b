"""Progress output on stderr for the long-running commands (no ROS, no numba).

* :class:`StatusLine`: one status line, rewritten in place on a terminal, else printed as a
  line per update (mc_replay's ``[playing] ...`` line);
* :class:`Progress`: a progress bar with elapsed time and ETA on a :class:`StatusLine`
  (mc_simulate, mc_phase_diagram).
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress", "StatusLine", "ERASE_TO_END"]

#: ANSI "erase to the end of the line": a shorter text leaves nothing of the previous one.
ERASE_TO_END = "\x1b[K"


class StatusLine:
    """One status line on ``stream`` (default stderr).

    ``in_place`` (default: when the stream is a terminal): each :meth:`show` returns to the
    start of the line (``\\r``) and writes the text, then ``erase``; the final one ends the
    line. Otherwise each :meth:`show` is a line of its own, after ``prefix``. Other output
    meanwhile calls :meth:`end` first, so that it starts on a line of its own.
    """

    def __init__(
        self,
        stream: TextIO | None = None,
        *,
        in_place: bool | None = None,
        prefix: str = "",
        erase: str = ERASE_TO_END,
    ):
        self.stream = stream or sys.stderr
        self.in_place = self.stream.isatty() if in_place is None else in_place
        self.prefix, self.erase = prefix, erase
        self.open = False  #: an in-place line is showing, not yet ended by a newline

    def show(self, text: str, final: bool = False) -> None:
        if self.in_place:
            self.stream.write("\r" + text + self.erase + ("\n" if final else ""))
            self.open = not final
        else:
            self.stream.write(self.prefix + text + "\n")
        self.stream.flush()

    def end(self) -> None:
        """End the in-place line (a newline) if one is showing."""
        if self.open:
            self.stream.write("\n")
            self.stream.flush()
            self.open = False


class Progress:
    """A one-line progress bar on stderr (shown after ``delay`` seconds of wall time).

    ``mode``: ``auto`` (only when the stream is a terminal), ``always`` or ``never``.
    ``unit`` and ``digits`` say how ``done/total`` reads, e.g. ``12.0/60 s simulated``.
    """

    def __init__(
        self,
        total: float,
        mode: str = "auto",
        delay: float = 1.0,
        stream=None,
        unit: str = "s simulated",
        digits: int = 1,
    ):
        self.total, self.stream = total, stream or sys.stderr
        self.unit, self.digits = unit, digits
        self.enabled = mode == "always" or (mode == "auto" and self.stream.isatty())
        self.delay = 0.0 if mode == "always" else delay
        self.t0 = time.monotonic()
        self.line = StatusLine(self.stream, in_place=True, erase="")
        self.last = 0.0

    @property
    def shown(self) -> bool:
        """The bar is on screen (:meth:`close` ends its line)."""
        return self.line.open

    def update(self, done: float) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self.t0 < self.delay or (now - self.last < 0.2 and done < self.total):
            return
        self.last = now
        frac = min(done / self.total, 1.0) if self.total > 0 else 1.0
        el = now - self.t0
        eta = el * (1 - frac) / frac if frac > 0 else float("inf")
        bar = "#" * int(30 * frac)
        self.line.show(
            f"[{bar:<30s}] {100 * frac:5.1f}% {done:.{self.digits}f}/"
            f"{self.total:g} {self.unit}, {el:.0f} s elapsed, ETA {eta:.0f} s "
        )

    def close(self) -> None:
        self.line.end()
