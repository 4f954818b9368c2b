"""Where mc_analyze keeps what it computed between runs (population phase grids, the
linear-noise approximation of a parameter set)."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["cache_dir"]


def cache_dir() -> Path:
    """The cache directory: ``$MC_ROS_CACHE``, else ``$XDG_CACHE_HOME/mc_ros``
    (``~/.cache/mc_ros``)."""
    root = os.environ.get("MC_ROS_CACHE")
    if root:
        return Path(root)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "mc_ros"
