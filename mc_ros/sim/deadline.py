"""Budgeted integration for the simulators that integrate an ODE (mean-field, population).

An ODE solver cannot stop mid-sample and resume bit for bit as the kernel does, so a sample
whose integration passes the wall-clock deadline is discarded (the state stays at the last
finished sample) and redone on the next call, in smaller chunks. :class:`DeadlineChunks`
holds that rule once; :func:`with_deadline` makes a right-hand side raise :class:`OverBudget`
when the deadline has passed.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from mc_ros.sim.base import Samples, check_budget, check_sample_count
from mc_ros.util.errors import McRosError

__all__ = ["OverBudget", "with_deadline", "DeadlineChunks", "CHUNK_MAX"]

#: From this many samples per integration on, a chunk that finished lifts the limit.
CHUNK_MAX = 1 << 12


class OverBudget(McRosError):
    """An integration ran past its wall-clock deadline (raised from inside the right-hand side)."""


def with_deadline(fun: Callable[..., Any], deadline: float) -> Callable[..., Any]:
    """``fun(t, state)`` raising :class:`OverBudget` once ``time.perf_counter()`` passes
    ``deadline``."""
    clock = time.perf_counter

    def bounded(t, s):
        if clock() > deadline:
            raise OverBudget
        return fun(t, s)

    return bounded


class DeadlineChunks:
    """``advance_samples`` under a deadline for ODE simulators (a mixin).

    The simulator provides ``_run_samples(m, deadline)`` (raising :class:`OverBudget`) and the
    counters ``_chunk`` (samples per integration; None: no limit) and ``_budget_exceeded``.
    """

    _chunk: int | None
    _budget_exceeded: int

    def _run_samples(self, n: int, deadline: float | None = None) -> Samples:
        raise NotImplementedError

    def advance_samples(self, n: int, budget_s: float | None = None) -> Samples:
        """Exactly ``n`` more grid samples; with ``budget_s`` [s] of wall time, those finished
        by then (a sample cut by the deadline is redone next call)."""
        n = check_sample_count(n)
        budget = check_budget(budget_s)
        if n == 0:
            return Samples.empty()
        if budget is None:
            return self._run_samples(n)
        return self._run_budgeted(n, time.perf_counter() + budget)

    def _run_budgeted(self, n: int, deadline: float) -> Samples:
        """``n`` samples in integrations of at most ``_chunk`` samples until ``deadline``
        (perf_counter) passes. An integration cut by the deadline is discarded and halves
        ``_chunk``; a call that finishes doubles it (no limit again from :data:`CHUNK_MAX`)."""
        parts: list[Samples] = []
        left, chunk = n, self._chunk
        while left > 0:
            m = left if chunk is None else min(left, chunk)
            try:
                parts.append(self._run_samples(m, deadline))
            except OverBudget:
                self._chunk = max(1, m // 2)
                break
            left -= m
            if left and time.perf_counter() >= deadline:
                break
        if left:
            self._budget_exceeded += 1
        elif chunk is not None:
            self._chunk = None if 2 * chunk >= CHUNK_MAX else 2 * chunk
        return Samples.concatenate(parts)
