"""The process that runs a registry theory's :meth:`~mc_ros.core.theory.Theory.analyse` for
:class:`~mc_ros.core.population.background.BackgroundAnalysis` (``python -m
mc_ros.core.population.worker MEMORY_BYTES NICE``).

It reads pickled ``(theory name, Params)`` pairs from stdin and answers each with the pickled
JSON document of the theory's analysis (:meth:`~mc_ros.core.theory.TheoryResult.to_json`),
both framed by :func:`write_frame`. Its address space is capped at ``MEMORY_BYTES``
(``RLIMIT_AS``; 0: no cap), so a grid that outgrows the budget ends in a ``MemoryError``
reported in the document, never in the caller's memory; it runs at ``nice`` ``NICE`` with one
BLAS thread, so it never competes with a real-time stream for the cores.
Only the protocol uses the process's stdout (anything printed goes to stderr).
"""

from __future__ import annotations

import errno
import os
import pickle
import signal
import struct
import sys
from typing import IO, Any

__all__ = ["read_frame", "write_frame", "main", "WORKER_ENV"]

_HEADER = struct.Struct("<Q")
#: environment of the worker: one BLAS/OpenMP thread
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def write_frame(stream: IO[bytes], obj: Any) -> None:
    """``obj`` pickled, after its length (8 bytes, little endian)."""
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_HEADER.pack(len(data)) + data)
    stream.flush()


def _read_exactly(stream: IO[bytes], n: int) -> bytes | None:
    chunks, left = [], n
    while left:
        chunk = stream.read(left)
        if not chunk:
            return None
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def read_frame(stream: IO[bytes]) -> Any:
    """The next object written by :func:`write_frame`; EOFError at the end of the stream."""
    head = _read_exactly(stream, _HEADER.size)
    if head is None:
        raise EOFError("end of stream")
    data = _read_exactly(stream, _HEADER.unpack(head)[0])
    if data is None:
        raise EOFError("end of stream inside a frame")
    return pickle.loads(data)


def _limit_memory(limit: int) -> None:
    if limit > 0:
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def main(argv: list[str] | None = None) -> int:
    # Ctrl-C in a terminal reaches the whole process group: the worker leaves its ending to
    # its parent (stdin closes, or it is killed) and prints no traceback of its own
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    args = sys.argv[1:] if argv is None else argv
    limit = int(args[0]) if args else 0
    nice = int(args[1]) if len(args) > 1 else 0
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # prints of the libraries go to stderr, the protocol keeps stdout
    if nice:
        try:
            os.nice(nice)
        except OSError:
            pass
    from mc_ros.core.theory import get_theory

    _limit_memory(limit)
    inp = sys.stdin.buffer
    while True:
        try:
            name, p = read_frame(inp)
        except EOFError:
            return 0
        try:
            res = get_theory(name).analyse(p).to_json()
        except Exception as exc:  # noqa: BLE001 - reported in the document, never raised
            res = _failure(exc, limit)
        try:
            write_frame(out, res)
        except BrokenPipeError:  # the parent has gone (it ended, or dropped this worker):
            os._exit(0)  # no flush at exit into the closed pipe, no message


def _out_of_memory(exc: BaseException) -> bool:
    """Whether ``exc`` is the address-space limit biting: a MemoryError, or a library that
    could not be mapped or allocated (ENOMEM), which the lazy imports of the analysis meet."""
    if isinstance(exc, MemoryError):
        return True
    if isinstance(exc, OSError) and exc.errno == errno.ENOMEM:
        return True
    text = str(exc)
    return "failed to map segment" in text or "Cannot allocate memory" in text


def _failure(exc: Exception, limit: int) -> dict[str, Any]:
    """The document of an analysis that raised ``exc`` under the memory ``limit`` [bytes]."""
    if limit > 0 and _out_of_memory(exc):
        return {
            "phase": "NFP",
            "fixed_point": None,
            "error": f"the analysis exceeds its memory budget ({limit / 2**20:.0f} MB)",
        }
    return {"phase": "NFP", "fixed_point": None, "error": str(exc)}


if __name__ == "__main__":
    sys.exit(main())
