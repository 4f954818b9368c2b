"""Fixed points of the mean-field model (Results: y0, n_m0, x_c0 and the transcendental n_c0
equation, Eq. trans_nc0) and the saddle-node bifurcation N_c*.

Dimensionless (Appendix A) and vectorised like :mod:`mc_ros.core.equations`. No ROS import here.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from mc_ros.core.limits import capped_exp as _exp
from mc_ros.core.params import Dimensionless

__all__ = [
    "FixedPoint",
    "fixed_point",
    "saddle_node_N_c",
    "n_c0_stable",
    "n_c0_branches",
    "n_m0",
    "on_grid",
]


def on_grid(d: Dimensionless, **arrays: np.ndarray) -> Dimensionless:
    """``d`` with some fields replaced by numpy arrays that broadcast together: the form the
    vectorised functions of the model take (:class:`Dimensionless` annotates its fields for
    one point)."""
    values: dict[str, Any] = dict(arrays)
    return dataclasses.replace(d, **values)


def n_m0(d: Dimensionless):
    """Attached motors at the fixed point, n_m0 = omega N_m / (omega + e^(f_s/f_d))."""
    return d.omega * d.N_m / (d.omega + _exp(d.f_s / d.f_d))


def _a(d: Dimensionless):
    """a = n_m0 f_s / F_b, the exponent scale of the n_c0 equation."""
    return n_m0(d) * d.f_s / d.F_b


def _n_c_max(d: Dimensionless):
    """Maximiser of g(n) = k_on (N_c - n) - k_off n exp(a/n), independent of N_c.

    g'(n) = 0  <=>  (u - 1) e^(u - 1) = k_on / (e k_off) with u = a/n.
    """
    from scipy.special import lambertw  # here: scipy.special loads on first use, not on import

    z = np.asarray(d.k_on / (np.e * d.k_off), dtype=float)
    return _a(d) / (1.0 + lambertw(z).real)


def saddle_node_N_c(d: Dimensionless):
    """N_c* of the saddle-node bifurcation: N_c* = a / W(k_on / (e k_off)), a = n_m0 f_s / F_b.

    Obtained from Eq. (trans_nc0) together with its n_c0-derivative (Results); below N_c* no
    fixed point exists. Independent of v_u. Infinite-free: 0 when k_off = 0.
    """
    from scipy.special import lambertw

    koff = np.asarray(d.k_off, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = d.k_on / (np.e * np.where(koff > 0, koff, 1.0))
        out = _a(d) / lambertw(z).real
    return np.where(koff > 0, out, 0.0)


def _g(n, d: Dimensionless, a):
    return d.k_on * (d.N_c - n) - d.k_off * n * _exp(a / n)


def _branch_setup(d: Dimensionless):
    N_c = np.asarray(d.N_c, dtype=float)
    a = np.asarray(_a(d), dtype=float)
    koff = np.asarray(d.k_off, dtype=float)
    shape = np.broadcast_shapes(N_c.shape, a.shape, koff.shape, np.shape(d.k_on))
    N_c, a, koff = (np.broadcast_to(v, shape).astype(float) for v in (N_c, a, koff))
    zero = koff <= 0
    dd = on_grid(d, k_off=np.where(zero, 1.0, koff), N_c=N_c)
    n_max = np.broadcast_to(_n_c_max(dd), shape)
    with np.errstate(all="ignore"):
        g_max = _g(np.minimum(n_max, N_c), dd, a)
    exists = ((g_max >= 0) & (n_max < N_c)) | zero
    return dd, N_c, a, zero, n_max, exists


def n_c0_stable(d: Dimensionless, max_iter: int = 100):
    """Stable (larger) root of Eq. (trans_nc0) and whether it exists, vectorised.

    g(n) = k_on (N_c - n) - k_off n exp(a/n) is concave, so Newton's method started at
    n = N_c (right of the root, where g < 0 and g' < 0) decreases monotonically to the root.
    For k_off = 0 the root is n_c0 = N_c.
    """
    dd, N_c, a, zero, n_max, exists = _branch_setup(d)
    n = N_c.copy()
    with np.errstate(all="ignore"):
        for _ in range(max_iter):
            e = _exp(a / n)
            g = dd.k_on * (N_c - n) - dd.k_off * n * e
            dg = -dd.k_on - dd.k_off * e * (1.0 - a / n)
            step = np.where(exists & ~zero, g / dg, 0.0)
            n = np.maximum(n - step, n_max)
            if np.all(np.abs(step) <= 1e-14 * N_c):
                break
    return np.where(zero, N_c, np.where(exists, n, np.nan)), exists


def n_c0_branches(d: Dimensionless, iterations: int = 64):
    """Both roots of Eq. (trans_nc0): ``(stable, unstable, exists)``.

    The stable branch is the larger root (D > 0), the unstable one the smaller (D < 0),
    found by bisection below the maximum of g. Where no root exists both are NaN and
    ``exists`` is False. For k_off = 0 the stable branch is n_c0 = N_c and there is no
    unstable branch.
    """
    stable, exists = n_c0_stable(d)
    dd, N_c, a, zero, n_max, _ = _branch_setup(d)
    lo = np.full(N_c.shape, 1e-300)
    hi = np.minimum(n_max, N_c)
    with np.errstate(all="ignore"):
        for _ in range(iterations):
            mid = 0.5 * (lo + hi)
            pos = _g(mid, dd, a) > 0
            lo, hi = np.where(pos, lo, mid), np.where(pos, mid, hi)
    unstable = np.where(exists & ~zero, 0.5 * (lo + hi), np.nan)
    return stable, unstable, exists


@dataclass(frozen=True)
class FixedPoint:
    """A fixed point in dimensionless units (tilde x_c, tilde y; n_m, n_c counts)."""

    x_c: np.ndarray
    y: np.ndarray
    n_m: np.ndarray
    n_c: np.ndarray
    exists: np.ndarray

    def as_array(self) -> np.ndarray:
        return np.array([self.x_c, self.y, self.n_m, self.n_c])


def fixed_point(d: Dimensionless, branch: Literal["stable", "unstable"] = "stable") -> FixedPoint:
    """Fixed point of Appendix A: y0 = f_s/kappa_m, n_m0 = omega N_m/(omega + e^(f_s/f_d)),
    x_c0 = -n_m0 f_s / (n_c0 kappa_c), n_c0 from Eq. (trans_nc0) on the chosen branch."""
    if branch == "stable":
        n_c0, exists = n_c0_stable(d)
    else:
        _, n_c0, exists = n_c0_branches(d)
    n_m = n_m0(d) + 0 * n_c0
    y0 = d.f_s / d.kappa_m + 0 * n_c0
    with np.errstate(all="ignore"):
        x_c0 = -n_m * d.f_s / (n_c0 * d.kappa_c)
    ok = exists & np.isfinite(n_c0)
    return FixedPoint(x_c=x_c0, y=y0, n_m=n_m, n_c=n_c0, exists=ok)
