"""The root of mc_ros's errors.

Every error mc_ros raises for bad input or failed I/O derives from :class:`McRosError`, so a
caller (a notebook, a script) can catch them all in one ``except``; each message is one line
that names what is wrong. The concrete errors live with their layer and also derive from the
built-in type they refine (``ParameterError`` is a ``ValueError``):

* :class:`mc_ros.core.params.ParameterError` -- a parameter, file or value is refused;
* :class:`mc_ros.bag.BagError` / :class:`mc_ros.bag.RecordingError` -- a bag cannot be read
  or written;
* :class:`mc_ros.bag.msgdefs.MessageDefinitionNotFound` -- a message type's definition is
  not installed;
* :class:`mc_ros.core.population.grid.PopulationError` -- the population model refuses a
  point;
* :class:`mc_ros.offline.analysis.RecordingInputError` -- a recording cannot be analysed;
* ``SimulateError``, ``SweepError``, ``SweepStoreError``, ``SchedulerError``, ``PlotError``,
  ``ReplayError`` -- input of ``mc_simulate``, ``mc_sweep`` (its store, its Dask scheduler,
  its maps) and ``mc_replay``;
* :class:`mc_ros.ros.parameters.UnknownParameterError` -- a node parameter that does not
  exist; :class:`mc_ros.ros.lifecycle.RosInitError` -- ROS cannot start;
* :class:`mc_ros.sim.deadline.OverBudget` -- an integration ran past its wall-clock budget.

Every command-line tool prints a McRosError as one line ``PROG: error: MESSAGE`` and exits
with status 2 (:func:`mc_ros.util.cli.console_main`). ``test/test_errors.py`` checks that every
exception class of every module derives from McRosError.
"""

from __future__ import annotations

__all__ = ["McRosError"]


class McRosError(Exception):
    """Root of the errors mc_ros raises on bad input or failed I/O (one-line messages)."""
