"""Start and stop of the mc_ros ROS processes (sim_node, mc_replay): one shutdown sequence.

Both processes handle SIGINT and SIGTERM themselves (rclpy's handlers are off): a signal only
records a stop request (:class:`StopRequest`), the main loop finishes what it is doing and
leaves, and then :func:`shutdown` runs with the context still valid -- the node is finished
(sim_node closes its recording), destroyed, and only then the context is shut down. While that
runs, further SIGINT/SIGTERM are ignored; afterwards the handlers that were there before are
back. :func:`ros_process` puts it together::

    stop = StopRequest()
    with ros_process(argv, stop) as proc:
        proc.node = node = SimNode()
        proc.finish = node.shutdown
        while not proc.stop and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    return exit_status(stop)

The exit status after that clean stop (:func:`exit_status`) is the command-line contract's:
130 after Ctrl-C (SIGINT), as for every mc_ros console script; 0 after SIGTERM (a supervisor's
ordinary stop) or when the work is done.

rclpy is imported only when :func:`ros_process` is entered, so that importing this module (as
mc_replay does before its arguments and bag are checked) does not load ROS.

ROS arguments that cannot be used end in a one-line :class:`RosInitError` rather than rcl's
traceback: a ``--params-file`` that is not a readable file is refused before ``rclpy.init``
(:func:`check_ros_arguments`), and an ``RCLError`` of ``rclpy.init`` itself (a ``-p`` rule rcl
cannot parse) is turned into one.
"""

from __future__ import annotations

import os
import re
import signal
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from mc_ros.util.cli import EXIT_INTERRUPTED
from mc_ros.util.errors import McRosError

__all__ = [
    "STOP_SIGNALS",
    "StopRequest",
    "RosProcess",
    "RosInitError",
    "check_ros_arguments",
    "exit_status",
    "ros_process",
    "shutdown",
]

#: The signals that stop a process cleanly (Ctrl-C, ``kill``, ``ros2 launch`` shutdown).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class RosInitError(McRosError):
    """ROS cannot start with these arguments (one line: what is wrong, without rcl's trace)."""


def _ros_arguments(argv: Sequence[str]) -> list[str]:
    """The tokens of the ``--ros-args ... [--]`` sections of ``argv``."""
    out, inside = [], False
    for tok in argv:
        if tok == "--ros-args":
            inside = True
        elif tok == "--":
            inside = False
        elif inside:
            out.append(tok)
    return out


def check_ros_arguments(argv: Sequence[str]) -> None:
    """Raise :class:`RosInitError` for a ``--params-file`` that is not a readable file."""
    args = _ros_arguments(argv)
    for opt, path in zip(args, args[1:] + [None]):
        if opt != "--params-file":
            continue
        if path is None:
            raise RosInitError("--params-file: a file name is missing")
        if not os.path.exists(path):
            raise RosInitError(f"--params-file {path}: no such file")
        if not os.path.isfile(path) or not os.access(path, os.R_OK):
            raise RosInitError(f"--params-file {path}: not a readable file")


def _rcl_message(exc: Exception) -> str:
    """rcl's error message in one line, without its source locations (``, at file.c:123``)."""
    text = " ".join(str(exc).split())
    return re.sub(r", at \S+:\d+", "", text)


class StopRequest:
    """Set by SIGINT/SIGTERM: the main loop polls :attr:`requested` and leaves when it is set.

    ``abort_on_second``: a second signal raises :class:`KeyboardInterrupt` at once (mc_replay:
    a second Ctrl-C gives up a blocked publish); otherwise every signal is only recorded.
    """

    def __init__(self, abort_on_second: bool = False):
        self.abort_on_second = abort_on_second
        self.requested = False  #: a plain attribute: cheap to poll once per message
        self.signals: list[str] = []  #: names of the signals received, in order

    def __bool__(self) -> bool:
        return self.requested

    @property
    def signal_name(self) -> str | None:
        """The first signal received (``SIGINT``, ``SIGTERM``), None before any."""
        return self.signals[0] if self.signals else None

    def handle(self, signum: int, frame: Any) -> None:
        """The signal handler: record the request (the callback in progress finishes)."""
        if self.requested and self.abort_on_second:
            raise KeyboardInterrupt
        self.signals.append(signal.Signals(signum).name)
        self.requested = True


def exit_status(stop: StopRequest) -> int:
    """The exit status after the clean stop: 130 (:data:`~mc_ros.util.cli.EXIT_INTERRUPTED`)
    when the first stop signal was SIGINT (Ctrl-C), else 0 (SIGTERM, or no signal)."""
    return EXIT_INTERRUPTED if stop.signal_name == "SIGINT" else 0


@dataclass
class RosProcess:
    """What :func:`ros_process` shuts down at the end: set :attr:`node` once it exists."""

    stop: StopRequest
    node: Any = None  #: an rclpy Node: destroyed at the end
    finish: Callable[[], None] | None = None  #: run before the node is destroyed


def shutdown(node: Any, finish: Callable[[], None] | None = None) -> None:
    """``finish()`` (sim_node: close the recording), destroy ``node``, shut the rclpy context
    down -- in that order, each one even if the one before it failed."""
    import rclpy

    try:
        if node is not None:
            try:
                if finish is not None:
                    finish()
            finally:
                node.destroy_node()
    finally:
        rclpy.try_shutdown()


@contextmanager
def ros_process(argv: list[str], stop: StopRequest | None = None) -> Iterator[RosProcess]:
    """``rclpy.init(argv)`` (:class:`RosInitError` when the arguments cannot be used) without
    rclpy's signal handlers, SIGINT/SIGTERM recorded in
    ``stop`` (a fresh :class:`StopRequest` by default) while the block runs, then
    :func:`shutdown` of the process's node with those signals ignored, then the previous
    handlers restored -- also when the block raises or returns."""
    import rclpy
    from rclpy._rclpy_pybind11 import RCLError
    from rclpy.signals import SignalHandlerOptions

    check_ros_arguments(argv)
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as exc:
        raise RosInitError(f"cannot start ROS: {_rcl_message(exc)}") from None
    proc = RosProcess(stop if stop is not None else StopRequest())
    previous = {sig: signal.signal(sig, proc.stop.handle) for sig in STOP_SIGNALS}
    try:
        yield proc
    finally:
        for sig in previous:  # a second Ctrl-C must not interrupt the shutdown
            signal.signal(sig, signal.SIG_IGN)
        try:
            shutdown(proc.node, proc.finish)
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
