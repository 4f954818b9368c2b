"""The mean-field equations of motion: Eqs. (1)-(5) of Methods in the dimensionless form of
Appendix A (Eq. dim_less_eqn), and the k_off = 0 system of Appendix D.

State vector order, as stated in Appendix B: ``(x_c, y, n_m, n_c)`` (tilde quantities; see
:meth:`mc_ros.core.params.Params.dimensionless`).

The equations are written once, in :func:`_field`, and evaluated two ways:

* on numpy arrays (:func:`rhs`, :func:`motor_velocity`): vectorised, the fields of a
  :class:`~mc_ros.core.params.Dimensionless` and the state may be arrays that broadcast;
* on plain floats (:func:`ode_rhs`): the parameters bound once, several times faster than
  numpy on one 4-vector, for the ODE integrators.

The same operations in the same order, so both give the same numbers, except that numpy's
``exp`` can differ from ``math.exp`` in the last bit (numpy has its own SIMD exp): callers
that must reproduce earlier output bit for bit choose the exponential (``ode_rhs(exp=...)``).

The variants are parameters: the force-velocity law (``"linear"`` as Appendix A, or Eq. 2's
``"piecewise"`` law, optionally with its jump at stall smoothed over ``stall_ramp`` f_s), and
the cap on the detachment exponents (``exp_cap``; the values and why they differ are in
:mod:`mc_ros.core.limits`).

No ROS import here.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from mc_ros.core.limits import MODEL_EXP_CAP
from mc_ros.core.params import Dimensionless

__all__ = ["LAWS", "motor_velocity", "rhs", "rhs_koff0", "ode_rhs"]

#: The force-velocity laws: Appendix A's linear one, and Eq. 2 (``v_u`` below zero load,
#: linear up to stall, ``-v_b`` beyond).
LAWS = ("linear", "piecewise")


class _Ops(NamedTuple):
    """The elementary operations the equations use, for arrays or for floats."""

    exp: Callable[[Any], Any]
    abs: Callable[[Any], Any]
    min: Callable[[Any, Any], Any]
    max: Callable[[Any, Any], Any]
    where: Callable[[Any, Any, Any], Any]  #: where(condition, if_true, if_false)


def _pick(condition, if_true, if_false):
    return if_true if condition else if_false


_ARRAYS = _Ops(np.exp, np.abs, np.minimum, np.maximum, np.where)
_FLOATS = _Ops(math.exp, abs, min, max, _pick)


def _check_law(law: str) -> None:
    if law not in LAWS:
        raise ValueError(f"force_velocity law must be 'linear' or 'piecewise', got {law!r}")


def _motor_law(d, law: str, stall_ramp: float, ops: _Ops) -> Callable[[Any], Any]:
    """v_m(kappa_m y) of Eq. 2 as a function of y (see :func:`motor_velocity`)."""
    _check_law(law)
    v_u, v_b, f_s, kappa_m = d.v_u, d.v_b, d.f_s, d.kappa_m
    where, fmin = ops.where, ops.min

    def linear(y):
        return v_u * (1.0 - kappa_m * y / f_s)

    if law == "linear":
        return linear
    width = stall_ramp * f_s

    def piecewise(y):
        f_l = kappa_m * y
        back = -v_b if stall_ramp <= 0 else -v_b * fmin(1.0, (f_l - f_s) / width)
        return where(f_l <= 0.0, v_u, where(f_l <= f_s, v_u * (1.0 - f_l / f_s), back))

    return piecewise


def _cap(exp_cap: float, scale, kappa):
    """The extension at which kappa |x| / scale reaches ``exp_cap`` (inf where kappa = 0)."""
    with np.errstate(divide="ignore"):
        cap = np.divide(exp_cap * scale, kappa)
    return float(cap) if np.ndim(cap) == 0 else cap


def _field(d, law: str, exp_cap: float, stall_ramp: float, ops: _Ops):
    """d/dtau of ``(x_c, y, n_m, n_c)``, Appendix A: a function of the four state variables.

    dx_c = -n_c kappa_c x_c - n_m kappa_m y                     Eq. (3)
    dy   = v_m(kappa_m y) + dx_c                                 Eqs. (4), (2)
    dn_m = omega (N_m - n_m) - n_m exp(|kappa_m y| / f_d)        Eq. (1)
    dn_c = k_on (N_c - n_c) - k_off n_c exp(|kappa_c x_c| / F_b) Eq. (5)

    With ``d.compliant_substrate`` the clutches load a substrate spring k_s in series
    (docs/substrate.md): the filament velocity is V = -n_c kappa_c x_c - n_m kappa_m y, the
    motors' extension follows it (dy = v_m + V), the substrate is at x_s = n_c kappa_c x_c / k_s,
    and dx_c + dx_s = V gives

    dx_c = (k_s V - kappa_c x_c dn_c) / (k_s + n_c kappa_c)

    (the rigid field, bit for bit, when the switch is off).

    Loads enter the detachment rates as magnitudes, as in Eqs. (1) and (5) of Methods
    (Appendix A writes the signed forms, equal at the fixed point where y > 0 and x_c < 0).
    The exponents are capped at ``exp_cap`` by capping the extensions that enter them, at
    ``exp_cap F_b / kappa_c`` and ``exp_cap f_d / kappa_m``; the elastic terms use the true
    state, written as their value at the capped state plus the remainder (exactly the true
    value below the cap, and the arithmetic the mean-field simulator has always used).
    """
    v_m = _motor_law(d, law, stall_ramp, ops)
    kappa_c, kappa_m, N_m, N_c = d.kappa_c, d.kappa_m, d.N_m, d.N_c
    omega, k_on, k_off, f_d, F_b = d.omega, d.k_on, d.k_off, d.f_d, d.F_b
    x_cap, y_cap = _cap(exp_cap, F_b, kappa_c), _cap(exp_cap, f_d, kappa_m)
    exp, fabs, fmin, fmax = ops.exp, ops.abs, ops.min, ops.max

    def field(x_c, y, n_m, n_c):
        x_k = fmin(fmax(x_c, -x_cap), x_cap)
        y_k = fmin(fmax(y, -y_cap), y_cap)
        dx = -n_c * kappa_c * x_k - n_m * kappa_m * y_k
        dx = dx + (-n_c * kappa_c * (x_c - x_k) - n_m * kappa_m * (y - y_k))
        dn_m = omega * (N_m - n_m) - n_m * exp(fabs(kappa_m * y_k) / f_d)
        dn_c = k_on * (N_c - n_c) - k_off * n_c * exp(fabs(kappa_c * x_k) / F_b)
        return dx, v_m(y) + dx, dn_m, dn_c

    if not bool(d.compliant_substrate):
        return field
    k_s = d.k_s

    def compliant(x_c, y, n_m, n_c):
        # the substrate spring in series (docs/substrate.md): the filament velocity V = dx is
        # shared between the clutches and the substrate, x_s = n_c kappa_c x_c / k_s
        V, dy, dn_m, dn_c = field(x_c, y, n_m, n_c)
        return (k_s * V - kappa_c * x_c * dn_c) / (k_s + n_c * kappa_c), dy, dn_m, dn_c

    return compliant


def _as_floats(d: Dimensionless) -> Dimensionless:
    """``d`` with every field a plain float (scalar parameters only)."""
    # vars(), not dataclasses.fields(): fields() leaves cyclic garbage on each call, which the
    # streaming simulator's memory test would count until the collector runs
    plain: dict[str, Any] = {k: v if isinstance(v, bool) else float(v) for k, v in vars(d).items()}
    return dataclasses.replace(d, **plain)


# ---------------------------------------------------------------------------------------------
# Public forms
# ---------------------------------------------------------------------------------------------


def motor_velocity(y, d: Dimensionless, law: str = "linear", stall_ramp: float = 0.0):
    """Motor velocity v_m(kappa_m y) of Eq. 2 (dimensionless), vectorised.

    ``law="linear"``: v_u (1 - kappa_m y / f_s) on both sides of stall, as Appendix A and the
    Jacobian of Appendix B use. ``law="piecewise"``: Eq. 2 with v_u for y <= 0, the linear
    branch up to stall, and ``-v_b`` beyond stall (v_b is a magnitude; the motor moves back);
    with ``stall_ramp`` > 0 the jump to ``-v_b`` is a linear ramp over ``stall_ramp`` f_s.
    """
    return _motor_law(d, law, stall_ramp, _ARRAYS)(y)


def rhs(
    state,
    d: Dimensionless,
    law: str = "linear",
    *,
    exp_cap: float = MODEL_EXP_CAP,
    stall_ramp: float = 0.0,
):
    """d/dtau of ``(x_c, y, n_m, n_c)``: Appendix A, Eqs. (1), (3), (4), (5), vectorised.

    See :func:`_field` for the equations and the exponent cap.
    """
    return np.array(_field(d, law, exp_cap, stall_ramp, _ARRAYS)(*state))


def rhs_koff0(state, d: Dimensionless, law: str = "linear"):
    """Appendix D: clutches permanently bound (k_off = 0, n_c = N_c); state ``(x_c, y, n_m)``."""
    x_c, y, n_m = state
    dx, dy, dn_m, _ = _field(d, law, MODEL_EXP_CAP, 0.0, _ARRAYS)(x_c, y, n_m, d.N_c)
    return np.array([dx, dy, dn_m])


def ode_rhs(
    d: Dimensionless,
    law: str = "linear",
    *,
    exp_cap: float = MODEL_EXP_CAP,
    stall_ramp: float = 0.0,
    exp: Callable[[float], float] = math.exp,
) -> Callable[[float, Sequence[float]], list[float]]:
    """The right-hand side :func:`rhs` as ``f(tau, state) -> list`` for scipy's ODE solvers:
    the parameters of ``d`` (scalars) bound once and the state evaluated as plain floats,
    several times faster than numpy on one 4-vector.

    ``exp`` is the exponential used (``math.exp``, or ``numpy.exp``, as :func:`rhs`): the two
    can differ in the last bit (numpy has its own SIMD exp), and each caller keeps the one its
    earlier output was computed with (:mod:`mc_ros.core.dynamics`: ``math.exp``; the
    mean-field simulator: ``numpy.exp``).
    """
    if exp is math.exp:
        ops = _FLOATS
    else:

        def exp_float(z, _exp=exp):
            return float(_exp(z))

        ops = _FLOATS._replace(exp=exp_float)
    field = _field(_as_floats(d), law, exp_cap, stall_ramp, ops)
    ndarray = np.ndarray

    def f(_tau, s):
        x_c, y, n_m, n_c = s.tolist() if type(s) is ndarray else map(float, s)
        return list(field(x_c, y, n_m, n_c))

    return f
