"""The sweep's Zarr store: its layout, its creation, the resume check, and the per-run writes.

Layout (Zarr format 3, consolidated metadata; read it with ``xarray.open_zarr(path)``): one
dimension per swept parameter (coordinate: its values, SI) and ``seed`` (the seed index
0..n-1); every array is chunked 1 along every one of these dimensions, so that writing one
run touches one small file per variable.

* per run (dimensions ``(*grid, seed)``): :data:`RUN_VARIABLES` -- the analysis's means and
  CVs, class, frequencies; ``run_seed`` (the seed the run used, written at creation) and
  ``computed_by``, the invocation that computed the run (0: not computed yet), written last;
* per point (dimensions ``grid``): :data:`POINT_VARIABLES` -- the theories' predictions, and
  ``predicted_by`` likewise;
* with ``--keep-series``: ``<signal>_series`` over ``(*grid, seed, time)``, one chunk along
  ``time``.

Attributes: ``sweep`` (the definition a rerun must match: grid, seeds, model, timing, options,
base parameters), ``base_parameters`` (SI), ``mc_ros_version``, ``command_line`` (of the
invocation that created the store), ``invocations`` (one entry per invocation), the code
tables of the class and phase variables.

Only the client process writes (:class:`SweepStore`); it writes each result when it arrives,
its values first and its ``computed_by`` mark last, so a run interrupted mid-write is
recomputed on the next invocation.
"""

from __future__ import annotations

import asyncio
import datetime
import json
import math
import os
import shutil
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mc_ros.offline.sweep.run import (
    CLASS_CODES,
    PHASE_CODES,
    SERIES_ROLES,
    TRAJECTORY_CODES,
    Result,
)
from mc_ros.util.errors import McRosError

__all__ = [
    "SweepStore",
    "SweepStoreError",
    "Variable",
    "RUN_VARIABLES",
    "POINT_VARIABLES",
    "STORE_FORMAT",
    "LOCK_NAME",
]

STORE_FORMAT = "mc_sweep/1"
LOCK_NAME = ".mc_sweep.lock"
#: concurrent chunk reads/writes of the client (zarr's async I/O)
_CONCURRENCY = 64


class SweepStoreError(McRosError):
    """The store cannot be used for this sweep (one line: path and why)."""


@dataclass(frozen=True)
class Variable:
    """One stored variable: dtype, fill value (= not computed), units, meaning, code table."""

    dtype: str
    fill: float | int
    units: str
    description: str
    codes: tuple[str, ...] = ()

    def attributes(self) -> dict:
        out: dict[str, Any] = {"units": self.units, "long_name": self.description}
        if self.codes:
            out["flag_values"] = list(range(len(self.codes)))
            out["flag_meanings"] = " ".join(self.codes)
            out["missing_code"] = -1
        return out


def _f(units: str, description: str) -> Variable:
    return Variable("float64", math.nan, units, description)


RUN_VARIABLES: dict[str, Variable] = {
    "n_m_mean": _f("1", "mean attached motors (analysed stretch)"),
    "n_m_cv": _f("1", "coefficient of variation of n_m (std / |mean|)"),
    "n_c_mean": _f("1", "mean attached clutches"),
    "n_c_cv": _f("1", "coefficient of variation of n_c"),
    "traction_mean": _f("N", "mean traction (negative: retrograde pull)"),
    "traction_cv": _f("1", "coefficient of variation of traction"),
    "x_c_mean": _f("m", "mean clutch extension"),
    "frequency_hz": _f("Hz", "spectral peak of x_c (mc_analyze frequency_hz)"),
    "prominence": _f("1", "power fraction of that peak (mc_analyze prominence)"),
    "slip_frequency_hz": _f(
        "Hz", "slips per second (mc_analyze observed.slips; NaN if not measured)"
    ),
    "observed_class": Variable("int8", -1, "1", "mc_analyze class (-1: unclassified)", CLASS_CODES),
    "transient_s": _f("s", "transient discarded before the analysis"),
    "wall_s": _f("s", "wall time of the run on its worker (simulation + analysis)"),
}
POINT_VARIABLES: dict[str, Variable] = {
    "paper_phase": Variable("int8", -1, "1", "phase of the paper's mean-field theory", PHASE_CODES),
    "paper_frequency_hz": _f("Hz", "linear oscillation frequency of the paper's theory"),
    "paper_limit_cycle_hz": _f("Hz", "frequency of the mean-field ODE's limit cycle"),
    "paper_mean_field_class": Variable(
        "int8", -1, "1", "fate of the mean-field ODE", TRAJECTORY_CODES
    ),
    "population_phase": Variable("int8", -1, "1", "phase of the population model", PHASE_CODES),
    "population_frequency_hz": _f("Hz", "oscillation frequency of the population model"),
}
_SEED = Variable(
    "int64", -1, "1", "seed of the run (derived from --seed, the point, the seed index)"
)
_COMPUTED = Variable("int16", 0, "1", "invocation that computed the run (0: not yet)")
_PREDICTED = Variable("int16", 0, "1", "invocation that computed the predictions (0: not yet)")
_SERIES_UNITS = {"n_m": "1", "n_c": "1", "x_c": "m", "traction": "N"}


def _consolidate(path: Path) -> None:
    import zarr

    with warnings.catch_warnings():  # consolidated metadata is a zarr-python v3 extension
        warnings.simplefilter("ignore")
        zarr.consolidate_metadata(str(path))


def _canonical(o: Any) -> Any:
    """``o`` as it reads back from the store's JSON attributes."""
    return json.loads(json.dumps(o))


def _grid_text(grid: Sequence[dict]) -> str:
    return " ".join(f"{a['name']}={a['spec']}" for a in grid) or "(none)"


def describe_difference(old: dict, new: dict) -> str | None:
    """What differs between two sweep definitions (None: the same sweep)."""
    if old == new:
        return None
    if old.get("grid") != new.get("grid"):
        return f"grid {_grid_text(old.get('grid', []))} there, {_grid_text(new['grid'])} here"
    ob, nb = old.get("base_parameters", {}), new.get("base_parameters", {})
    for k in nb:
        if ob.get(k) != nb[k]:
            return f"base parameter {k} = {ob.get(k)!r} there, {nb[k]!r} here"
    for k in new:
        if old.get(k) != new[k]:
            return f"{k} {old.get(k)!r} there, {new[k]!r} here"
    return "its definition differs"


class _Lock:
    """One client per store: a lock file holding the writer's pid (a dead writer's is taken
    over, e.g. after a kill)."""

    def __init__(self, path: Path):
        self.path = path / LOCK_NAME
        self.held = False

    def acquire(self) -> None:
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                pid = self._owner()
                if pid and pid != os.getpid() and _alive(pid):
                    raise SweepStoreError(
                        f"{self.path.parent}: in use by process {pid} (lock {LOCK_NAME})"
                    ) from None
                self.path.unlink(missing_ok=True)
                continue
            with os.fdopen(fd, "w") as f:
                f.write(str(os.getpid()))
            self.held = True
            return
        raise SweepStoreError(f"{self.path.parent}: cannot take the lock {LOCK_NAME}")

    def _owner(self) -> int | None:
        try:
            return int(self.path.read_text().strip() or 0)
        except (OSError, ValueError):
            return None

    def release(self) -> None:
        if self.held:
            self.path.unlink(missing_ok=True)
            self.held = False


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class SweepStore:
    """The store of one sweep, opened by the client for one invocation.

    ``SweepStore.open(path, definition, ...)`` creates the store, or checks that the one at
    ``path`` holds the same sweep (:class:`SweepStoreError` otherwise), and records the
    invocation. Then :meth:`missing_runs` / :meth:`missing_points`, :meth:`write` per
    result, :meth:`close`.
    """

    def __init__(self, path: Path, invocation: int, grid_names: tuple[str, ...], lock: _Lock):
        import zarr

        self.path, self.invocation, self.grid_names = path, invocation, grid_names
        self._lock = lock
        self._root = zarr.open_group(str(path), mode="r+", use_consolidated=True)
        self._loop = asyncio.new_event_loop()
        self._arrays: dict[str, Any] = {}

    # -- opening ----------------------------------------------------------------------------
    @staticmethod
    def check(path: str | Path, definition: dict) -> None:
        """Refuse (:class:`SweepStoreError`) a ``path`` that cannot take this sweep -- a
        foreign file or directory, another sweep, a store in use -- without writing."""
        import zarr

        path = Path(path)
        if not path.parent.is_dir():
            raise SweepStoreError(f"{path}: directory {str(path.parent)!r} does not exist")
        if not path.exists() or (path.is_dir() and not any(path.iterdir())):
            return
        if not (path / "zarr.json").is_file():
            raise SweepStoreError(f"{path}: exists and is not a sweep store")
        try:
            old = dict(zarr.open_group(str(path), mode="r").attrs).get("sweep")
        except Exception as exc:  # noqa: BLE001 - unreadable metadata: one line
            raise SweepStoreError(
                f"{path}: unreadable store ({type(exc).__name__}: {exc})"
            ) from None
        if not isinstance(old, dict) or old.get("format") != STORE_FORMAT:
            raise SweepStoreError(f"{path}: not a sweep store (no 'sweep' attribute)")
        diff = describe_difference(old, _canonical(definition))
        if diff:
            raise SweepStoreError(
                f"{path} holds another sweep ({diff}); rerun the command "
                "that made it to resume, or choose another --out"
            )
        pid = _Lock(path)._owner()
        if pid and pid != os.getpid() and _alive(pid):
            raise SweepStoreError(f"{path}: in use by process {pid} (lock {LOCK_NAME})")

    @classmethod
    def open(
        cls,
        path: str | Path,
        definition: dict,
        *,
        coords: dict[str, Sequence[float]],
        seeds: np.ndarray,
        n_time: int,
        attrs: dict,
        command_line: str,
        scheduler: str,
    ) -> SweepStore:
        """Create or reopen the store at ``path`` for the sweep ``definition``."""
        import zarr

        path = Path(path)
        definition = _canonical(definition)
        cls.check(path, definition)
        if not (path / "zarr.json").is_file():
            # built beside it and renamed into place: a store is never half made
            tmp = path.parent / f".{path.name}.{os.getpid()}.creating"
            shutil.rmtree(tmp, ignore_errors=True)
            _create(tmp, definition, coords, seeds, n_time, attrs, command_line)
            if path.is_dir():
                path.rmdir()  # empty (checked)
            os.rename(tmp, path)
        lock = _Lock(path)
        lock.acquire()
        try:
            root = zarr.open_group(str(path), mode="r+", use_consolidated=True)
            stored = dict(root.attrs).get("sweep")
            if describe_difference(stored if isinstance(stored, dict) else {}, definition):
                raise SweepStoreError(f"{path}: changed by another process meanwhile")
            listed = dict(root.attrs).get("invocations")
            invocations: list[Any] = list(listed) if isinstance(listed, list) else []
            invocation = len(invocations) + 1
            entry: dict[str, Any] = {
                "invocation": invocation,
                "command_line": command_line,
                "started": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
                "scheduler": scheduler,
            }
            root.attrs["invocations"] = invocations + [entry]
            _consolidate(path)
        except BaseException:
            lock.release()
            raise
        return cls(path, invocation, tuple(coords), lock)

    # -- what is left to do -----------------------------------------------------------------
    def _marks(self, name: str) -> np.ndarray:
        import zarr

        arr = self._root[name]
        if not isinstance(arr, zarr.Array):
            raise SweepStoreError(f"{self.path}: {name!r} is a group, not an array")
        try:
            return np.asarray(arr[...])
        except Exception:  # noqa: BLE001 - a chunk torn by a kill: read chunk by chunk
            out = np.zeros(arr.shape, dtype=arr.dtype)
            for idx in np.ndindex(*arr.shape):
                try:
                    out[idx] = arr[idx]
                except Exception:  # noqa: BLE001 - unreadable: not computed
                    out[idx] = 0
            return out

    def missing_runs(self) -> list[tuple[int, ...]]:
        """Indices ``(*grid, seed)`` of the runs not computed yet."""
        return [tuple(int(i) for i in ix) for ix in np.argwhere(self._marks("computed_by") == 0)]

    def missing_points(self) -> list[tuple[int, ...]]:
        """Grid indices of the points whose predictions are not computed yet."""
        return [tuple(int(i) for i in ix) for ix in np.argwhere(self._marks("predicted_by") == 0)]

    def computed_by(self) -> np.ndarray:
        return self._marks("computed_by")

    # -- writing ----------------------------------------------------------------------------
    async def _array(self, name: str):
        import zarr.api.asynchronous as za

        if name not in self._arrays:
            self._arrays[name] = await za.open_array(store=str(self.path), path=name, mode="r+")
        return self._arrays[name]

    async def _write(self, results: Iterable[Result]) -> None:
        values: list[tuple[str, tuple[Any, ...], Any]] = []
        marks: list[tuple[str, tuple[Any, ...], Any]] = []
        for r in results:
            mark = "computed_by" if r.kind == "run" else "predicted_by"
            wall = "wall_s" if r.kind == "run" else None
            items = dict(r.values)
            if wall:
                items[wall] = r.wall_s
            for name, v in items.items():
                values.append((name, r.index, v))
            for role, series in (r.series or {}).items():
                values.append((f"{role}_series", (*r.index, slice(None)), series))
            marks.append((mark, r.index, self.invocation))
        await self._set_all(values)
        await self._set_all(marks)  # the marks last: a run is done once its values are in

    async def _set_all(self, items: list[tuple[str, tuple, Any]]) -> None:
        sem = asyncio.Semaphore(_CONCURRENCY)

        async def one(name, idx, v):
            arr = await self._array(name)
            async with sem:
                await arr.setitem(idx, v)

        await asyncio.gather(*(one(*it) for it in items))

    def write(self, results: Sequence[Result]) -> None:
        """Write results (their values, then their marks) into the store."""
        if results:
            self._loop.run_until_complete(self._write(results))

    def close(self) -> None:
        self._loop.close()
        self._lock.release()


def _create(
    path: Path,
    definition: dict,
    coords: dict[str, Sequence[float]],
    seeds: np.ndarray,
    n_time: int,
    attrs: dict,
    command_line: str,
) -> None:
    """A new store: coordinates, every variable at its fill value, the seeds, attributes."""
    import zarr

    grid = list(coords)
    shape = tuple(len(v) for v in coords.values())
    n_seeds = seeds.shape[-1]
    root = zarr.open_group(
        str(path),
        mode="w",
        zarr_format=3,
        attributes={**attrs, "sweep": definition, "command_line": command_line, "invocations": []},
    )

    def array(name, var: Variable, dims, chunks=None):
        shp = tuple(
            len(coords[d]) if d in coords else {"seed": n_seeds, "time": n_time}[d] for d in dims
        )
        # one value per chunk: raw, 2x faster
        extra: dict[str, Any] = {} if chunks else {"compressors": None}
        return root.create_array(
            name,
            shape=shp,
            chunks=chunks or (1,) * len(dims),
            dtype=var.dtype,
            fill_value=var.fill,
            dimension_names=dims,
            attributes=var.attributes(),
            **extra,
        )

    for name, values in coords.items():
        a = array(name, _f("", f"swept parameter {name} (SI)"), [name])
        a[...] = np.asarray(values, dtype=float)
    array("seed", Variable("int64", 0, "1", "seed index"), ["seed"])[...] = np.arange(n_seeds)
    run_dims, point_dims = grid + ["seed"], grid
    for name, var in RUN_VARIABLES.items():
        array(name, var, run_dims)
    for name, var in POINT_VARIABLES.items():
        array(name, var, point_dims)
    array("computed_by", _COMPUTED, run_dims)
    array("predicted_by", _PREDICTED, point_dims)
    array("run_seed", _SEED, run_dims)[...] = seeds.reshape(shape + (n_seeds,))
    if n_time:
        sp = definition["sample_period_s"]
        t = array("time", _f("s", "sample time"), ["time"], chunks=(n_time,))
        t[...] = sp * np.arange(1, n_time + 1)
        for role in SERIES_ROLES:
            array(
                f"{role}_series",
                _f(_SERIES_UNITS[role], f"{role} samples"),
                run_dims + ["time"],
                chunks=(1,) * len(run_dims) + (n_time,),
            )
    _consolidate(path)
