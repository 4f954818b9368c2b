"""Steady states of the population model: every root V of the force balance (P6), the exact
clutch solution (P5), and the k_off = 0 spring state (P7) (docs/population.md, section 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import partial

import numpy as np
import scipy.sparse as sp
from scipy.optimize import brentq
from scipy.sparse.linalg import spsolve as _sparse_solve

from mc_ros.core.params import Params
from mc_ros.core.population.grid import (
    M_PER_SIGMA,
    SCAN_RESOLUTION,
    PopulationError,
    lattice_steps,
    motor_grid,
    motor_rates,
    source_vector,
    stall_extension,
)
from mc_ros.core.population.operators import (
    Operators,
    build_operators,
    clutch_range,
    steady_operators,
)

__all__ = [
    "SteadyState",
    "steady_states",
    "clutch_steady_exact",
    "check_params",
    "force_balance",
    "force_balance_adaptive",
    "motor_unit",
    "clutch_unit",
    "motor_lattice",
    "spsolve",
]


@dataclass
class SteadyState:
    """A steady state in SI units (population totals: divide kernel values by s to compare)."""

    x_c: float  #: mean extension of the attached clutches [m]
    y: float  #: mean extension of the attached motors [m]
    n_m: float
    n_c: float
    traction: float  #: kappa_c int x q dx [N]
    filament_velocity: float  #: V [m/s]
    phase: str | None = None
    eigenvalues: np.ndarray | None = None
    oscillation_frequency_hz: float | None = None
    nonsmooth: bool = False  #: V = 0 (k_off = 0): the rates are not differentiable there
    _state: dict = field(default_factory=dict, repr=False)

    def as_dict(self) -> dict:
        return {
            "x_c": float(self.x_c),
            "y": float(self.y),
            "n_m": float(self.n_m),
            "n_c": float(self.n_c),
            "traction": float(self.traction),
            "filament_velocity": float(self.filament_velocity),
            "phase": self.phase,
        }


def check_params(p: Params):
    if not isinstance(p, Params):
        raise PopulationError(f"expected mc_ros.Params, got {type(p).__name__}")


def motor_unit(ops: Operators, V: float):
    """Steady motor masses per unit binding flux at constant V (solve (V D + R) u = -e)."""
    g = ops.gm
    A = ops.Rm + V * ops.D("m", -1 if V < 0 else 1) if V != 0 else ops.Rm
    return spsolve(A, -source_vector(g, V))


def clutch_unit(ops: Operators, V: float):
    A = V * ops.D("c", -1) - sp.diags(ops.kc)
    return spsolve(A, -source_vector(ops.clutch_grid, V))


def spsolve(A, b):
    return _sparse_solve(A.tocsc(), b)


def force_balance(p: Params, ops: Operators, V: float, full: bool = False):
    um = motor_unit(ops, V)
    Lm, Y1 = um.sum(), ops.ym @ um
    n_m = p.omega_a * p.N_m * Lm / (1 + p.omega_a * Lm)
    Sm = p.omega_a * (p.N_m - n_m)
    uc = clutch_unit(ops, V)
    Lc, X1 = uc.sum(), ops.xm @ uc
    n_c = p.k_on * p.N_c * Lc / (1 + p.k_on * Lc)
    Sc = p.k_on * (p.N_c - n_c)
    G = -p.kappa_m * Sm * Y1 - p.kappa_c * Sc * X1 - p.Gamma * V
    if not full:
        return G
    return G, Sm * um, Sc * uc


def force_balance_adaptive(p, V, res):
    return force_balance(p, steady_operators(p, V, res), V)


def _make_ss(p: Params, ops: Operators, V: float, m, c) -> SteadyState:
    n_m, n_c = float(m.sum()), float(c.sum())
    ym = float(ops.ym @ m)
    xc = float(ops.xm @ c)
    return SteadyState(
        x_c=xc / n_c if n_c > 0 else 0.0,
        y=ym / n_m if n_m > 0 else 0.0,
        n_m=n_m,
        n_c=n_c,
        traction=p.kappa_c * xc,
        filament_velocity=float(V),
        _state={"ops": ops, "m": m, "c": c, "V": V},
    )


def motor_lattice(p: Params, k_max: int = 60):
    """Exact V = 0 motor chain on y = k sigma (k >= 0): occupation times per unit flux."""
    k = np.arange(k_max + 1)
    fwd, back, det = motor_rates(p, k * p.sigma)
    A = np.diag(fwd + back + det)
    A[np.arange(k_max), np.arange(1, k_max + 1)] -= fwd[:-1]
    A[np.arange(1, k_max + 1), np.arange(k_max)] -= back[1:]
    e0 = np.zeros(k_max + 1)
    e0[0] = 1
    T = np.linalg.solve(A.T, e0)
    return T, k * p.sigma


def _steady_koff0(p: Params, res: float) -> list[SteadyState]:
    """k_off = 0: clutches never break, all N_c end up bound and form one spring of stiffness
    N_c kappa_c; the steady state has V = 0 and the motors on the exact lattice chain."""
    T, y = motor_lattice(p)
    Lm, Y1 = T.sum(), y @ T
    n_m = p.omega_a * p.N_m * Lm / (1 + p.omega_a * Lm)
    Sm = p.omega_a * (p.N_m - n_m)
    Fm = -p.kappa_m * Sm * Y1
    S_c = Fm / p.kappa_c  # force balance 0 = F_m - kappa_c S_c
    ss = SteadyState(
        x_c=S_c / p.N_c,
        y=Y1 / Lm,
        n_m=n_m,
        n_c=p.N_c,
        traction=Fm,
        filament_velocity=0.0,
        nonsmooth=True,
    )
    # grid state for the (non-smooth) linearisation: V = 0 on the motor grid
    M = max(2, int(round(M_PER_SIGMA * res)))
    k_hi = lattice_steps("f_s/kappa_m (stall)", stall_extension(p), p.sigma) + 1
    ops = build_operators(p, motor_grid(p, 2, k_hi, M), None)
    u = spsolve(ops.Rm, -source_vector(ops.gm, 0.0))
    Lg = u.sum()
    nmg = p.omega_a * p.N_m * Lg / (1 + p.omega_a * Lg)
    m = p.omega_a * (p.N_m - nmg) * u
    ss._state = {
        "ops": ops,
        "m": m,
        "n_c": p.N_c,
        "S_c": -p.kappa_m * (ops.ym @ m) / p.kappa_c,
        "V": 0.0,
    }
    return [ss]


def _steady_clutch_only(p: Params) -> SteadyState:
    """N_m = 0: nothing loads the clutches; they bind and unbind at rest (x = 0, V = 0),
    n_c = N_c k_on / (k_on + k_off). Its modes are exact (``_state["eigenvalues"]``):
    n_c relaxes at -(k_on + k_off), the clutch load S_c = int x q at
    -(k_off + n_c kappa_c / Gamma) (the filament's friction), higher moments at -k_off."""
    n_c = p.N_c * p.k_on / (p.k_on + p.k_off)
    ev = np.array([-(p.k_off + n_c * p.kappa_c / p.Gamma), -(p.k_on + p.k_off), -p.k_off], complex)
    return SteadyState(
        x_c=0.0,
        y=0.0,
        n_m=0.0,
        n_c=n_c,
        traction=0.0,
        filament_velocity=0.0,
        _state={"eigenvalues": ev[np.argsort(-ev.real)]},
    )


def steady_states(p: Params, resolution: float = 1.0, n_scan: int = 28) -> list[SteadyState]:
    """Every steady state: roots V < 0 of G(V) = F_m(V) + F_c(V) - Gamma V (k_off > 0), or the
    V = 0 spring state (k_off = 0). Ordered by |V| (slowest flow first)."""
    check_params(p)
    if p.N_m == 0.0:
        return [_steady_clutch_only(p)]
    if p.k_off == 0.0:
        return _steady_koff0(p, resolution)
    res = resolution
    Fm0 = force_balance(p, steady_operators(p, -1e-30, res), -1e-30)
    if not Fm0 < 0:
        raise PopulationError(
            f"v_u = {p.v_u:g} m/s (with f_d, kappa_m): no retrograde motor force at "
            f"V = 0 (F_m = {Fm0:.3g} N); only the trivial V = 0 state exists"
        )
    V_hi = 1.1 * p.kappa_m * (stall_extension(p) + p.sigma) * p.N_m / p.Gamma
    V_lo = 1e-3 * abs(Fm0) * p.k_off / (p.kappa_c * p.N_c + p.Gamma * p.k_off)
    for _ in range(6):
        if force_balance_adaptive(p, -V_lo, res) < 0:
            break
        V_lo *= 1e-3
    else:
        raise PopulationError("k_off: no sign change of the force balance near V = 0")
    Vs = -np.logspace(math.log10(V_hi), math.log10(V_lo), n_scan)
    rs = SCAN_RESOLUTION * res  # bracketing on a coarse grid, the root on the full one
    Gs = np.array([force_balance_adaptive(p, V, rs) for V in Vs])
    n_br = int(np.count_nonzero(np.sign(Gs[:-1]) != np.sign(Gs[1:])))
    if n_br % 2 == 0:  # G(-V_hi) > 0 > G(-V_lo): an odd number of roots must exist
        rs = res
        Gs = np.array([force_balance_adaptive(p, V, rs) for V in Vs])
    out = []
    for i in range(len(Vs) - 1):
        if Gs[i] == 0 or np.sign(Gs[i]) != np.sign(Gs[i + 1]):
            a, b = Vs[i], Vs[i + 1]
            # coarse root on the adaptive grid, then the final root on a grid fitted to it
            try:
                V1 = brentq(
                    lambda V: force_balance_adaptive(p, V, rs), a, b, xtol=1e-3 * abs(b), rtol=1e-4
                )
            except ValueError:
                V1 = 0.5 * (a + b)
            ops = None
            for widen in (1.2, 1.5, 2.5, 5.0):
                lo, hi = widen * V1, V1 / widen
                ops_try = steady_operators(p, 1.05 * lo, res)
                flo, fhi = force_balance(p, ops_try, lo), force_balance(p, ops_try, hi)
                if np.sign(flo) != np.sign(fhi):
                    ops = ops_try
                    break
            if ops is None:
                # last resort: the full-resolution adaptive balance over the scan bracket
                fa, fb = force_balance_adaptive(p, a, res), force_balance_adaptive(p, b, res)
                if np.sign(fa) == np.sign(fb):
                    continue  # a grazing pair of roots that the fine grid does not see
                V1 = brentq(lambda V: force_balance_adaptive(p, V, res), a, b, rtol=1e-6)
                ops = steady_operators(p, 1.05 * V1, res)
                lo, hi = 1.02 * V1, V1 / 1.02
                flo, fhi = force_balance(p, ops, lo), force_balance(p, ops, hi)
                if np.sign(flo) == np.sign(fhi):
                    continue
            V = _secant_root(partial(force_balance, p, ops), lo, hi, flo, fhi, 1e-9 * abs(V1))
            _, m, c = force_balance(p, ops, V, full=True)
            ss = _make_ss(p, ops, V, m, c)
            ss._state["res"] = res
            out.append(ss)
    out.sort(key=lambda s: abs(s.filament_velocity))
    return out


def _secant_root(f, a, b, fa, fb, xtol, maxit=60):
    """Bracketed root by Illinois regula falsi (few evaluations for smooth f)."""
    side = 0
    for _ in range(maxit):
        c = (a * fb - b * fa) / (fb - fa)
        fc = f(c)
        if fc == 0 or abs(b - a) < xtol:
            return c
        if np.sign(fc) == np.sign(fb):
            b, fb = c, fc
            if side == -1:
                fa *= 0.5
            side = -1
        else:
            a, fa = c, fc
            if side == 1:
                fb *= 0.5
            side = 1
        if abs(b - a) < xtol:
            break
    return c


def clutch_steady_exact(p: Params, V: float, x) -> tuple[np.ndarray, float]:
    """Exact clutch density q(x) at constant V < 0 (and n_c), from
    q = k_on (N_c - n_c)/|V| exp(-int_0^|x| k_off e^(kappa_c u / F_b) du / |V|)."""
    if not V < 0:
        raise PopulationError("V: the exact clutch formula needs V < 0")
    c = p.kappa_c / p.F_b

    def Lam(a):  # below the cap
        return p.k_off * np.expm1(c * np.abs(a)) / c / abs(V)

    # L = int_0^inf exp(-Lam(x)) dx / |V| (mean lifetime), by quadrature in x
    X = clutch_range(p, V) * 1.2
    xs = np.linspace(0, X, 20001)
    L = np.trapezoid(np.exp(-Lam(xs)), xs) / abs(V)
    n_c = p.k_on * p.N_c * L / (1 + p.k_on * L)
    x = np.asarray(x, float)
    q = np.where(x <= 0, p.k_on * (p.N_c - n_c) / abs(V) * np.exp(-Lam(x)), 0.0)
    return q, float(n_c)
