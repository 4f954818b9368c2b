"""Stability across parameter space: the phase on a grid of parameters (:func:`phase_grid`,
how phase diagrams such as Fig. 3a are computed) and the closed-form phase boundaries crossed
along v_u (:func:`boundaries`; Eqs. perpunspb, pbnosp, pbhopf and Appendix D).

No ROS import here.
"""

from __future__ import annotations

import numpy as np

from mc_ros.core.fixed_points import fixed_point, on_grid, saddle_node_N_c
from mc_ros.core.params import Dimensionless, Params
from mc_ros.core.stability import (
    characteristic_coefficients,
    coefficients,
    coefficients_koff0,
    discriminant,
    discriminant_cubic,
    hopf_function,
    hopf_function_koff0,
    jacobian,
    jacobian_koff0,
    phase_codes,
    phase_codes_koff0,
    quartic_coefficients,
)

__all__ = ["boundaries", "phase_grid"]


def _coeffs_along(d: Dimensionless, v_u):
    """(coefficients, exists) at dimensionless velocities ``v_u`` for the point ``d``."""
    dd = on_grid(d, v_u=np.asarray(v_u, dtype=float))
    if np.all(np.asarray(d.k_off) == 0):
        return coefficients_koff0(dd), np.ones(np.shape(v_u), dtype=bool)
    fp = fixed_point(dd)
    return coefficients(dd, fp), np.broadcast_to(fp.exists, np.shape(v_u))


def _roots_along(func, v: np.ndarray) -> list[float]:
    """Sign changes of ``func`` on the grid ``v``, refined with Brent's method."""
    from scipy.optimize import brentq

    vals = func(v)
    out = []
    for i in np.nonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)[0]:
        out.append(
            float(
                brentq(
                    lambda s: float(func(np.array([s]))[0]),
                    v[i],
                    v[i + 1],
                    xtol=1e-14 * max(1.0, v[i + 1]),
                    rtol=1e-13,
                )
            )
        )
    return out


#: Lower end of the v_u search of :func:`boundaries`, in units of v0: boundaries at a
#: thousandth of v0 exist (the U/US node-spiral line at N_c = 15 lies at 1.4e-3 v0).
V_U_SEARCH_MIN = 1e-4


def v_u_search_axis(v_min: float, v_max: float, n: int) -> np.ndarray:
    """The v_u axis :func:`boundaries` looks for sign changes on: ``n`` log-spaced points from
    ``v_min`` to ``v_max`` merged with ``n`` evenly spaced ones (fine at both ends)."""
    log = np.geomspace(v_min, v_max, n)
    lin = np.linspace(v_max / n, v_max, n)
    return np.unique(np.concatenate([log, lin[lin >= v_min]]))


def boundaries(p: Params, v_u_max: float | None = None, n: int = 4000) -> dict:
    """Phase boundaries crossing the line of fixed N_c (and all other parameters) in v_u.

    Returns ``hopf_v_u`` (ABC = A^2 D + C^2 with C > 0; cubic: A'B' = C') and
    ``node_spiral_v_u`` (discriminant = 0, Eq. pbnosp) as lists of v_u in m/s, searched on
    ``v_u_searched`` = [1e-4 v0, v_u_max] (default v_u_max: 15 v0, the range of Fig. 3a) on a
    log-spaced and an even axis of ``n`` points each (:func:`v_u_search_axis`), and
    ``saddle_node_N_c`` (N_c*).
    """
    d = p.dimensionless()
    vmax = (v_u_max if v_u_max is not None else 15.0 * d.v0) / d.v0
    vmin = min(V_U_SEARCH_MIN, vmax / n)
    v = v_u_search_axis(vmin, vmax, n)
    koff0 = d.k_off == 0

    def hopf(vv):
        c, ok = _coeffs_along(d, vv)
        h = hopf_function_koff0(*c) if koff0 else hopf_function(*c)
        return np.where(ok, h, np.nan)

    def disc(vv):
        c, ok = _coeffs_along(d, vv)
        q = discriminant_cubic(*c) if koff0 else discriminant(*c)
        return np.where(ok, q, np.nan)

    def c_pos(vv):
        c, _ = _coeffs_along(d, vv)
        return (c[1] if koff0 else c[2]) > 0

    hopf_v = [s for s in _roots_along(hopf, v) if c_pos(np.array([s]))[0]]
    ns_v = _roots_along(disc, v)
    return {
        "hopf_v_u": [s * d.v0 for s in hopf_v],
        "node_spiral_v_u": [s * d.v0 for s in ns_v],
        "saddle_node_N_c": float(saddle_node_N_c(d)) if not koff0 else None,
        "v_u_searched": [float(v[0] * d.v0), float(v[-1] * d.v0)],
    }


def phase_grid(p: Params, **axes) -> tuple[np.ndarray, dict]:
    """Phase codes (0 S, 1 SS, 2 US, 3 U) on a grid of any two (or more) parameters.

    ``axes`` maps parameter names to 1-D arrays of SI values (e.g. ``N_c=..., v_u=...``);
    the result has shape ``(len(axis1), len(axis2), ...)`` in keyword order. Vectorised:
    one fixed-point solve, one coefficient evaluation, eigenvalues only for unstable points.
    Also returns the coefficients, the linear oscillation frequency [Hz] (NaN if none), the
    Hopf function (NaN where C <= 0 for the quartic), the discriminant and whether a fixed
    point exists, on the same grid.
    """
    names = list(axes)
    grids = np.meshgrid(*[np.asarray(axes[k], dtype=float) for k in names], indexing="ij")
    d = _dimensionless_grid(p, dict(zip(names, grids)))
    if np.all(np.asarray(d.k_off) == 0):
        J = jacobian_koff0(d)
        A, B, C = characteristic_coefficients(J)
        code = phase_codes_koff0(A, B, C, J)
        coeffs = {"A": A, "B": B, "C": C}
        exists = np.ones(code.shape, dtype=bool)
        hopf = hopf_function_koff0(A, B, C)
        disc = discriminant_cubic(A, B, C)
        freq = np.sqrt(np.maximum(B, 0))
    else:
        fp = fixed_point(d)
        J = jacobian(d, fp)
        A, B, C, D = quartic_coefficients(J)
        code = phase_codes(A, B, C, D, fp.exists, J)
        coeffs = {"A": A, "B": B, "C": C, "D": D}
        exists = np.broadcast_to(fp.exists, code.shape)
        hopf = np.where(C > 0, hopf_function(A, B, C, D), np.nan)
        disc = discriminant(A, B, C, D)
        with np.errstate(invalid="ignore"):
            freq = np.sqrt(C / A)
    omega_d0 = np.broadcast_to(d.tau, code.shape) ** -1
    with np.errstate(invalid="ignore"):
        freq_hz = np.where(np.isin(code, (1, 2)), freq * omega_d0 / (2 * np.pi), np.nan)
    return code, {
        "coefficients": coeffs,
        "hopf_frequency_hz": freq_hz,
        "axes": names,
        "hopf_function": hopf,
        "discriminant": disc,
        "fixed_point_exists": exists,
    }


def _dimensionless_grid(p: Params, values: dict) -> Dimensionless:
    """Dimensionless parameters with some SI parameters replaced by arrays."""
    from mc_ros.core.params import PARAM_SPECS

    for k in values:
        if k not in PARAM_SPECS:
            raise ValueError(f"unknown parameter {k!r}")
    si = p.to_dict()
    si.update(values)
    kBT, om, G = si["kBT"], si["omega_d0"], si["Gamma"]
    l0 = np.sqrt(kBT / (om * G))
    tau = 1.0 / om
    f = kBT / l0
    v0 = l0 / tau
    return Dimensionless(
        N_m=si["N_m"],
        N_c=si["N_c"],
        omega=si["omega_a"] * tau,
        v_u=si["v_u"] / v0,
        v_b=si["v_b"] / v0,
        k_on=si["k_on"] * tau,
        k_off=si["k_off"] * tau,
        f_s=si["f_s"] / f,
        f_d=si["f_d"] / f,
        F_b=si["F_b"] / f,
        kappa_m=si["kappa_m"] * l0 / f,
        kappa_c=si["kappa_c"] * l0 / f,
        sigma=si["sigma"] / l0,
        l0=l0,
        tau=tau,
        v0=v0,
        f=f,
        k_s=si["k_s"] * l0 / f,
        compliant_substrate=bool(si["compliant_substrate"]),
    )
