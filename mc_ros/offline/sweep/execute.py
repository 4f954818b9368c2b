"""Where the tasks of a sweep run: in this process, on a local Dask cluster, or on an existing
one; results are handed to the client's callback as they complete.

* :func:`run_in_process` -- one after the other, in the client (``--scheduler none``), the
  reference the distributed runs must equal;
* :func:`dask_client` -- a :class:`dask.distributed.LocalCluster` (one single-threaded worker
  process per core, scheduler, workers and dashboard on 127.0.0.1 unless told otherwise), or
  a :class:`dask.distributed.Client` of the scheduler at ``tcp://HOST:PORT`` (a connect
  timeout instead of a hang);
* :func:`run_on_dask` -- submits the tasks and passes each batch of completed results on.
  Workers only compute (:func:`mc_ros.offline.sweep.run.compute`) and return summaries; a
  worker that dies loses its runs in flight, which Dask reschedules on the others.
"""

from __future__ import annotations

import contextlib
import logging
import traceback
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from mc_ros.offline.sweep.run import PointSpec, Result, RunSpec, compute
from mc_ros.util.cli import children_ignore_sigint
from mc_ros.util.errors import McRosError

__all__ = [
    "SchedulerError",
    "Outcome",
    "run_in_process",
    "dask_client",
    "run_on_dask",
    "DEFAULT_DASHBOARD",
]

#: the local cluster's dashboard (bokeh) address: loopback; another free port if it is taken
DEFAULT_DASHBOARD = "127.0.0.1:8787"

Task = RunSpec | PointSpec
OnResults = Callable[[list[Result]], None]


class SchedulerError(McRosError):
    """The scheduler cannot be reached or the cluster cannot start (one line)."""


@dataclass
class Outcome:
    """What happened to the submitted tasks."""

    done: int = 0
    failures: list[str] = field(default_factory=list)  #: one line per failed task


def _failure(task: Task, exc: BaseException) -> str:
    what = (
        f"run {task.index} (seed {task.seed})"
        if isinstance(task, RunSpec)
        else f"predictions at {task.index}"
    )
    return f"{what}: {type(exc).__name__}: {exc}"


def run_in_process(
    tasks: Sequence[Task], on_results: OnResults, progress: Callable[[int], None]
) -> Outcome:
    """Compute the tasks one by one in this process (no Dask)."""
    out = Outcome()
    for task in tasks:
        try:
            result = compute(task)
        except Exception as exc:  # noqa: BLE001 - reported, the others go on
            out.failures.append(_failure(task, exc))
            logging.getLogger("mc_sweep").debug(traceback.format_exc())
            continue
        on_results([result])
        out.done += 1
        progress(out.done)
    return out


@contextlib.contextmanager
def dask_client(
    scheduler: str | None, *, workers: int, dashboard_address: str | None, connect_timeout_s: float
) -> Iterator[Any]:
    """A connected :class:`dask.distributed.Client`: of a new LocalCluster on 127.0.0.1
    (``scheduler`` None) or of the scheduler at ``scheduler``. Closed (the local cluster shut
    down) on exit."""
    from dask.distributed import Client, LocalCluster

    cluster = None
    try:
        if scheduler is None:
            try:
                # Ctrl-C reaches the whole process group: the workers inherit SIGINT ignored,
                # so only this process reacts (one line) and shuts the cluster down.
                with children_ignore_sigint():
                    cluster = LocalCluster(
                        n_workers=workers,
                        threads_per_worker=1,
                        processes=True,
                        host="127.0.0.1",
                        dashboard_address=dashboard_address,
                        silence_logs=logging.ERROR,
                    )
            except Exception as exc:  # noqa: BLE001 - one line, not a traceback
                raise SchedulerError(
                    f"cannot start a local Dask cluster: {type(exc).__name__}: {exc}"
                ) from None
            client = Client(cluster, timeout=connect_timeout_s)
        else:
            try:
                client = Client(scheduler, timeout=connect_timeout_s)
            except (OSError, TimeoutError) as exc:
                raise SchedulerError(
                    f"--scheduler {scheduler}: cannot connect within "
                    f"{connect_timeout_s:g} s ({exc})"
                ) from None
            except ValueError as exc:
                raise SchedulerError(f"--scheduler {scheduler!r}: {exc}") from None
    except BaseException:
        if cluster is not None:
            cluster.close()
        raise
    try:
        yield client
    finally:
        with contextlib.suppress(Exception):
            client.close()
        if cluster is not None:
            with contextlib.suppress(Exception):
                cluster.close()


def _key(task: Task, token: str) -> str:
    kind = "run" if isinstance(task, RunSpec) else "point"
    return f"mc_sweep-{kind}-{'-'.join(map(str, task.index))}-{token}"


def run_on_dask(
    client, tasks: Sequence[Task], on_results: OnResults, progress: Callable[[int], None]
) -> Outcome:
    """Submit ``tasks`` to ``client``'s cluster; hand each batch of completed results to
    ``on_results`` as it arrives (futures are released once handled)."""
    from dask.distributed import as_completed

    out = Outcome()
    if not tasks:
        return out
    token = uuid.uuid4().hex[:8]
    futures = client.map(compute, list(tasks), key=[_key(t, token) for t in tasks], pure=False)
    by_key = {f.key: t for f, t in zip(futures, tasks)}
    pending = as_completed(futures)
    del futures  # as_completed holds them; each is dropped once handled
    for batch in pending.batches():
        results = []
        for fut in batch:
            try:
                results.append(fut.result())
            except Exception as exc:  # noqa: BLE001 - reported, the others go on
                out.failures.append(_failure(by_key[fut.key], exc))
            fut.release()
        if results:
            on_results(results)
            out.done += len(results)
            progress(out.done)
    return out
