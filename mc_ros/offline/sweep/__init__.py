"""Parameter sweeps and ensembles on Dask (``mc_sweep``; docs/sweeps.md). No rclpy.

Modules: ``grid`` (the ``--grid`` axes, their points, the derived seeds), ``run`` (what one
task computes: a run -- mc_simulate + the mc_analyze analysis -- or a point's predictions),
``execute`` (in-process, LocalCluster or an existing Dask scheduler), ``store`` (the Zarr
store, written by the client alone, resumable), ``plot`` (the map), ``mc_sweep`` (the
command line). Dask, xarray and zarr are imported only when a sweep runs.

>>> import xarray as xr                                             # doctest: +SKIP
>>> ds = xr.open_zarr("sweep.zarr")
>>> ds.traction_mean.mean("seed")                                   # a map over the grid
"""

from typing import TYPE_CHECKING

from mc_ros.util.lazy import lazy_exports

#: name -> the submodule that defines it, imported on first use (PEP 562): the
#: simulators and the analysis load only when used.
_EXPORTS: dict[str, str] = {
    "Axis": "grid",
    "Grid": "grid",
    "derive_seed": "grid",
    "parse_axis": "grid",
    "PointSpec": "run",
    "Result": "run",
    "RunSpec": "run",
    "compute": "run",
}

if TYPE_CHECKING:
    from mc_ros.offline.sweep.grid import Axis, Grid, derive_seed, parse_axis
    from mc_ros.offline.sweep.run import PointSpec, Result, RunSpec, compute

__all__ = ["Axis", "Grid", "parse_axis", "derive_seed", "RunSpec", "PointSpec", "Result", "compute"]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, __all__)
