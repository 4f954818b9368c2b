"""The one entry wrapper of every mc_ros command-line tool (no ROS import).

``@console_main("mc_tool")`` on ``main(argv=None) -> int`` gives every tool the same contract:

* an :class:`~mc_ros.util.errors.McRosError` (bad input, a file that cannot be read or
  written) -> one line ``mc_tool: error: MESSAGE`` on stderr, exit status 2 (the status of
  argparse's usage errors too);
* Ctrl-C (``KeyboardInterrupt``) -> one line ``mc_tool: interrupted`` (or the tool's own
  sentence), exit status 130;
* the reader of stdout going away (``mc_tool ... | head``) -> quiet, exit status 141 (as a
  shell reports a process ended by SIGPIPE);
* anything else is a bug and keeps its traceback.

The wrapped ``main`` still takes ``argv`` and returns the status (a usage error's too), so tests
call it in-process; ``--help`` ends with ``SystemExit(0)`` as argparse does.
"""

from __future__ import annotations

import contextlib
import functools
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Protocol

from mc_ros.util.errors import McRosError

__all__ = [
    "console_main",
    "run_console",
    "children_ignore_sigint",
    "error_line",
    "EXIT_USAGE",
    "EXIT_INTERRUPTED",
    "EXIT_BROKEN_PIPE",
]

#: Exit status of bad input (argparse's usage errors and every McRosError).
EXIT_USAGE = 2
#: Exit status after Ctrl-C (128 + SIGINT).
EXIT_INTERRUPTED = 130
#: Exit status when stdout's reader went away (128 + SIGPIPE).
EXIT_BROKEN_PIPE = 141


class Main(Protocol):
    """A tool's ``main(argv=None)``: the arguments after the program name (None: sys.argv),
    the exit status (None: 0)."""

    def __call__(self, argv: list[str] | None = None, /) -> int | None: ...


class Entry(Protocol):
    """A wrapped ``main``: the same call, an exit status."""

    def __call__(self, argv: list[str] | None = None, /) -> int: ...


def error_line(prog: str, exc: BaseException) -> str:
    """``prog: error: message`` on one line (a multi-line message is joined with "; ")."""
    text = "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())
    return f"{prog}: error: {text or type(exc).__name__}"


def _quiet_stdout() -> None:
    """After a broken pipe: point stdout at /dev/null so that the interpreter's final flush
    does not raise again (the recipe of Python's signal documentation)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


def run_console(
    main: Main, prog: str, argv: Sequence[str] | None = None, *, interrupted: str = "interrupted"
) -> int:
    """Run ``main(argv)`` under the contract of the module docstring; the exit status."""
    try:
        status = main(None if argv is None else list(argv))
        sys.stdout.flush()
    except McRosError as exc:
        print(error_line(prog, exc), file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{prog}: {interrupted}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        _quiet_stdout()
        return EXIT_BROKEN_PIPE
    except SystemExit as exc:  # argparse's usage error (2, its one line printed) as a status;
        if not exc.code:  # --help ends the process as argparse does
            raise
        if isinstance(exc.code, int):
            return exc.code
        print(f"{prog}: {exc.code}", file=sys.stderr)
        return 1
    return int(status or 0)


def console_main(prog: str, *, interrupted: str = "interrupted") -> Callable[[Main], Entry]:
    """Decorator: ``main(argv=None) -> int`` run by :func:`run_console` as ``prog``;
    ``interrupted`` is the sentence after ``prog:`` on Ctrl-C."""

    def wrap(main: Main) -> Entry:
        @functools.wraps(main)
        def entry(argv: list[str] | None = None) -> int:
            return run_console(main, prog, argv, interrupted=interrupted)

        return entry

    return wrap


@contextlib.contextmanager
def children_ignore_sigint() -> Iterator[None]:
    """SIGINT ignored while worker processes are started in the block (they inherit it; a
    Python child then raises no KeyboardInterrupt), the previous handler restored after.

    Ctrl-C in a terminal reaches the whole process group: so only the tool's own process
    reacts (one line) and ends its workers, which print no tracebacks. A Ctrl-C during the
    block itself (the workers starting, a few seconds for a Dask cluster) is ignored: only
    SIG_IGN survives a child's exec, so it cannot be deferred. Nothing to do outside the main
    thread, where signal handlers cannot be set."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
