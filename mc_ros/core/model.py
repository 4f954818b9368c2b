"""The mean-field motor-clutch model of Appendix A and its linear stability analysis.

A facade: the model lives in four modules, and this one re-exports their public names
(``mc_ros.core.model.analyse``, ``phase_grid``, ``rhs`` and the rest).

* :mod:`mc_ros.core.equations` -- the right-hand sides (Eqs. 1-5 of Methods in the form of
  Appendix A; Appendix D) and the force-velocity relation (Eq. 2);
* :mod:`mc_ros.core.fixed_points` -- the fixed point, both n_c0 branches, the saddle node N_c*;
* :mod:`mc_ros.core.stability` -- Jacobian, characteristic coefficients, discriminants, Hopf
  function, eigenvalues, phases and :func:`analyse`;
* :mod:`mc_ros.core.parameter_scan` -- :func:`phase_grid` and :func:`boundaries` along v_u.

Everything works on the dimensionless form (tilde quantities of Appendix A, see
:meth:`mc_ros.core.params.Params.dimensionless`) and is vectorised: the fields of a
:class:`~mc_ros.core.params.Dimensionless` may be numpy arrays that broadcast together, which
is how phase diagrams are computed.

State vector order, as stated in Appendix B: ``(x_c, y, n_m, n_c)``.
(The printed Appendix B matrix actually lists its rows and columns in the order
``(n_c, x_c, y, n_m)``; see docs/paper_deviations.md.)

No ROS import here.
"""

from __future__ import annotations

from mc_ros.core import equations, fixed_points, parameter_scan, stability
from mc_ros.core.equations import *  # noqa: F403 - a facade: the names of __all__ below
from mc_ros.core.fixed_points import *  # noqa: F403
from mc_ros.core.parameter_scan import *  # noqa: F403
from mc_ros.core.stability import *  # noqa: F403

__all__ = [*equations.__all__, *fixed_points.__all__, *stability.__all__, *parameter_scan.__all__]
