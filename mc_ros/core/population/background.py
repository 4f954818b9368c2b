"""A theory's prediction computed off the caller's process -- by default the population
model's, for sim_node's /diagnostics (``predicted_phase_population``,
``predicted_traction_population``): the stream never waits for the theory's
:meth:`~mc_ros.core.theory.Theory.analyse` (0.1-0.5 s for the population model at usual
parameters, far longer at extreme ones); until it has finished for the current parameters both
read ``pending``.

Everything about it is bounded: one analysis at a time, in one worker process
(:mod:`mc_ros.core.population.worker`, started on first use and reused) with a memory budget
(its address space, :data:`MEMORY_BUDGET`) and a time budget (:data:`TIME_BUDGET`): an analysis
that exceeds either is stopped (the worker is killed and started again for the next one) and
the values report why. Parameters submitted meanwhile replace each other; only the latest is
computed next, and an analysis whose parameters were superseded is stopped after
:data:`SUPERSEDED_GRACE` seconds. The worker runs at a low priority (nice
:data:`WORKER_NICE`) with one BLAS thread, so on a busy machine it takes the cores last.
"""

from __future__ import annotations

import os
import select
import subprocess
import sys
import threading
import time
from pathlib import Path

from mc_ros.core.params import Params
from mc_ros.core.population.worker import WORKER_ENV, read_frame, write_frame
from mc_ros.core.theory import Theory, get_theory

__all__ = [
    "BackgroundAnalysis",
    "PENDING",
    "TIME_BUDGET",
    "MEMORY_BUDGET",
    "SUPERSEDED_GRACE",
    "WORKER_NICE",
]

#: what the values read while the analysis of the current parameters runs
PENDING = "pending"
#: wall-clock budget [s] of one analysis (a few seconds at usual parameters on a busy machine)
TIME_BUDGET = 60.0
#: address-space budget [bytes] of the worker process (numpy and scipy loaded take ~0.3 GB)
MEMORY_BUDGET = 1 << 30
#: an analysis whose parameters were superseded goes on for at most this long [s]
SUPERSEDED_GRACE = 2.0
#: niceness of the worker process
WORKER_NICE = 10
_POLL = 0.1  # [s]


def _error(text: str) -> dict:
    return {"phase": "NFP", "fixed_point": None, "error": text}


class BackgroundAnalysis:
    """``theory``'s analysis (default: the registry's ``population``) of the latest
    :meth:`submit`\\ ted parameters, as its JSON document
    (:meth:`~mc_ros.core.theory.TheoryResult.to_json`), computed in a worker process
    supervised by a daemon thread (see the module docstring for the budgets). The worker looks
    the theory up in the registry by its name."""

    def __init__(
        self,
        theory: Theory | None = None,
        time_budget_s: float = TIME_BUDGET,
        memory_budget_bytes: int = MEMORY_BUDGET,
        superseded_grace_s: float = SUPERSEDED_GRACE,
    ) -> None:
        self.theory = theory if theory is not None else get_theory("population")
        self.time_budget_s = float(time_budget_s)
        self.memory_budget_bytes = int(memory_budget_bytes)
        self.superseded_grace_s = float(superseded_grace_s)
        self._lock = threading.Lock()
        self._want: Params | None = None  # latest submitted
        self._done: tuple[Params, dict] | None = None
        self._thread: threading.Thread | None = None
        self._worker: subprocess.Popen[bytes] | None = None
        self._closed = False
        self.stopped = 0  #: analyses stopped (time budget, superseded, worker lost)
        self.started_workers = 0  #: worker processes started

    def submit(self, p: Params) -> None:
        """Analyse ``p`` (in the background); the values read ``pending`` until done."""
        with self._lock:
            self._want = p
            if self._closed:
                return
            if self._thread is None or not self._thread.is_alive():
                self._thread = threading.Thread(
                    target=self._work, name=f"{self.theory.name}-analysis", daemon=True
                )
                self._thread.start()

    # -- the supervising thread -----------------------------------------------------------
    def _work(self) -> None:
        while True:
            with self._lock:
                p = self._want
                if p is None or self._closed or (self._done is not None and self._done[0] is p):
                    self._thread = None
                    return
            res = self._analyse(p)
            with self._lock:
                if res is not None and not self._closed:
                    self._done = (p, res)

    def _start_worker(self) -> subprocess.Popen[bytes]:
        import mc_ros

        root = str(Path(mc_ros.__file__).resolve().parents[1])
        env = dict(os.environ, **WORKER_ENV)
        env["PYTHONPATH"] = os.pathsep.join([root] + [x for x in [env.get("PYTHONPATH")] if x])
        self.started_workers += 1
        return subprocess.Popen(
            [
                sys.executable,
                "-m",
                "mc_ros.core.population.worker",
                str(self.memory_budget_bytes),
                str(WORKER_NICE),
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=env,
            close_fds=True,
        )

    def _kill_worker(self) -> None:
        w, self._worker = self._worker, None
        if w is None:
            return
        try:
            w.kill()
        except OSError:
            pass
        for f in (w.stdin, w.stdout):
            try:
                if f is not None:
                    f.close()
            except OSError:
                pass
        try:
            w.wait(5.0)
        except subprocess.TimeoutExpired:
            pass

    def _analyse(self, p: Params) -> dict | None:
        """The document for ``p``, an error document when a budget ran out, None when ``p``
        was superseded or the analysis closed."""
        if self._worker is None or self._worker.poll() is not None:
            self._kill_worker()
            self._worker = self._start_worker()
        w = self._worker
        stdin, stdout = w.stdin, w.stdout
        assert stdin is not None and stdout is not None  # both are pipes
        t0 = time.monotonic()
        try:
            write_frame(stdin, (self.theory.name, p))
        except OSError as exc:
            self._kill_worker()
            return _error(f"the analysis process cannot be reached ({exc})")
        fd = stdout.fileno()
        while True:
            ready, _, _ = select.select([fd], [], [], _POLL)
            if ready:
                try:
                    return read_frame(stdout)
                except (EOFError, OSError, ValueError) as exc:
                    code = w.wait(5.0) if w.poll() is None else w.returncode
                    self._kill_worker()
                    self.stopped += 1
                    return _error(f"the analysis process ended (exit status {code}: {exc})")
            elapsed = time.monotonic() - t0
            with self._lock:
                closed, superseded = self._closed, self._want is not p
            if closed or (superseded and elapsed > self.superseded_grace_s):
                self._kill_worker()
                self.stopped += 1
                return None
            if elapsed > self.time_budget_s:
                self._kill_worker()
                self.stopped += 1
                return _error(
                    f"the analysis exceeds its time budget ({self.time_budget_s:g} s; stopped)"
                )

    # -- reading, closing -----------------------------------------------------------------
    def close(self, timeout_s: float = 10.0) -> bool:
        """No more analyses: the running one is stopped and the worker ends; wait up to
        ``timeout_s`` [s] for the supervising thread. True if everything ended."""
        with self._lock:
            self._closed = True
            thread = self._thread
        if thread is not None:
            thread.join(timeout_s)
        if thread is None or not thread.is_alive():
            w = self._worker
            if w is not None:  # idle worker: end of input ends it
                try:
                    if w.stdin is not None:
                        w.stdin.close()
                    w.wait(min(timeout_s, 2.0))
                except (OSError, subprocess.TimeoutExpired):
                    pass
                self._kill_worker()
            return True
        return False

    def worker_pid(self) -> int | None:
        """The process id of the running worker (None when there is none)."""
        w = self._worker
        return w.pid if w is not None and w.poll() is None else None

    def result(self) -> dict | None:
        """The theory's document for the latest submitted parameters, or None while pending."""
        with self._lock:
            if self._done is None or self._done[0] is not self._want:
                return None
            return self._done[1]

    def values(self) -> dict[str, str]:
        """``predicted_phase_population`` and ``predicted_traction_population`` [N] as
        strings (``pending`` while computing; the traction ``none`` without a steady state)."""
        res = self.result()
        if res is None:
            return {"predicted_phase_population": PENDING, "predicted_traction_population": PENDING}
        fp = res.get("fixed_point")
        return {
            "predicted_phase_population": str(res.get("phase")),
            "predicted_traction_population": "none" if not fp else f"{fp['traction']:.6g}",
        }
