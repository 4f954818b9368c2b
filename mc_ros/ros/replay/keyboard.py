"""mc_replay's keyboard controls on a terminal, as ``ros2 bag play`` has them.

* space: pause / resume;
* right arrow: publish the next message (while paused);
* up / down arrow: rate + / - :data:`~mc_ros.ros.replay.transport.RATE_STEP` (not below
  :data:`~mc_ros.ros.replay.transport.MIN_RATE`).

Only when stdin is a terminal (and not ``--disable-keyboard-controls``): the terminal is put in
non-canonical mode without echo while playing (Ctrl-C still signals) and restored at the end,
also after an error. A thread reads the keys (``select`` with a timeout, so it ends promptly).
"""

from __future__ import annotations

import os
import select
import sys
import threading
from typing import Any

from mc_ros.ros.replay.transport import RATE_STEP, Transport

__all__ = ["KeyboardControls", "KEYS", "decode_keys"]

#: Byte sequences of the keys (xterm / VT100: CSI and SS3 forms of the arrows).
KEYS = {
    b" ": "pause",
    b"\x1b[C": "step",
    b"\x1bOC": "step",
    b"\x1b[A": "faster",
    b"\x1bOA": "faster",
    b"\x1b[B": "slower",
    b"\x1bOB": "slower",
}


def decode_keys(buf: bytes) -> tuple[list[str], bytes]:
    """The actions in ``buf`` and the bytes left over (an incomplete escape sequence)."""
    actions = []
    while buf:
        for seq, action in KEYS.items():
            if buf.startswith(seq):
                actions.append(action)
                buf = buf[len(seq) :]
                break
        else:
            if buf[:1] == b"\x1b" and len(buf) < 3:
                return actions, buf  # wait for the rest of the sequence
            buf = buf[1:]  # any other key: ignored
    return actions, b""


class KeyboardControls:
    """Reads the keys of the terminal on stdin and applies them to a :class:`Transport`."""

    def __init__(self, transport: Transport, stream: Any = None):
        self.transport = transport
        self.stream = stream if stream is not None else sys.stdin
        self._fd: int | None = None
        self._saved: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    def start(self) -> bool:
        """Take the terminal (False, doing nothing, when stdin is not one)."""
        try:
            fd = self.stream.fileno()
        except (AttributeError, OSError, ValueError):
            return False
        if not os.isatty(fd):
            return False
        import termios

        self._fd = fd
        self._saved = termios.tcgetattr(fd)
        mode = termios.tcgetattr(fd)
        mode[3] &= ~(termios.ICANON | termios.ECHO)  # lflag: keys one by one, not shown
        mode[6][termios.VMIN] = 1
        mode[6][termios.VTIME] = 0
        termios.tcsetattr(fd, termios.TCSANOW, mode)
        self._thread = threading.Thread(target=self._read, name="mc_replay-keys", daemon=True)
        self._thread.start()
        return True

    def _read(self) -> None:
        assert self._fd is not None
        pending = b""
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._fd], [], [], 0.1)
                if not ready:
                    continue
                chunk = os.read(self._fd, 64)
            except (OSError, ValueError):
                return
            if not chunk:
                return
            actions, pending = decode_keys(pending + chunk)
            for action in actions:
                self.apply(action)

    def apply(self, action: str) -> None:
        tr = self.transport
        if action == "pause":
            tr.toggle_pause()
        elif action == "step":
            tr.step()
        elif action == "faster":
            tr.change_rate(RATE_STEP)
        elif action == "slower":
            tr.change_rate(-RATE_STEP)

    def stop(self) -> None:
        """Give the terminal back as it was (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        if self._fd is not None and self._saved is not None:
            import termios

            try:
                termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)
            except (OSError, termios.error):
                pass
            self._saved = None
