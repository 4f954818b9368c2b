"""The semi-discrete population model as an ODE system on fixed two-sided grids: the state
(motor cell masses, clutch cell masses or (n_c, S_c) for k_off = 0, filament velocity v), its
right side and sparse Jacobian, initial states and observables. :func:`make_system` builds
it; :func:`~mc_ros.core.population.dynamics.integrate` and the streaming
:class:`mc_ros.sim.population.PopulationSimulator` integrate it (Radau: L-stable, BDF's high
orders are unstable on the lightly damped transport modes).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.integrate import solve_ivp

from mc_ros.core.params import Params
from mc_ros.core.population.grid import (
    ATOL_FRACTION,
    DYN_REFINE,
    EPS_V,
    LAYER_FRACTION,
    M_PER_SIGMA,
    V_EPS_FRACTION,
    PopulationError,
    source_vector,
    source_vector_dV,
    stall_extension,
)
from mc_ros.core.population.operators import Operators, dynamic_operators, layer_width
from mc_ros.core.population.stability import pick_stable, stability
from mc_ros.core.population.steady import check_params, steady_states

__all__ = ["System", "make_system", "remap_masses", "default_V_max"]


@dataclass
class System:
    """The ODE dw/dt = f(t, w), w = (z, v), of the semi-discrete model at parameters ``p``."""

    p: Params
    ops: Operators
    resolution: float
    f: Callable
    jac: Callable
    V_of: Callable
    nz: int  #: size of z (w has one more entry, v)
    scale: np.ndarray  #: absolute-tolerance scale per entry of w

    @property
    def koff0(self) -> bool:
        return self.p.k_off == 0.0

    def initial_state(self, initial="free", perturb: float = 0.0) -> np.ndarray:
        """w0 for "free", "bound", "steady" (see :func:`integrate`) or a z / w vector."""
        p, ops = self.p, self.ops
        gm = ops.gm
        nm = gm.n
        z0 = np.zeros(self.nz)
        if not isinstance(initial, str):
            w = np.asarray(initial, float)
            if w.shape == (self.nz + 1,):
                return w.copy()
            if w.shape != (self.nz,):
                raise PopulationError(f"initial state: expected {self.nz} entries, got {w.shape}")
            z0 = w.copy()
        elif initial == "bound":
            if self.koff0:
                z0[nm] = p.N_c
            else:
                src = ops.clutch_grid.src
                z0[nm + src - (1 if src > 0 else 0)] = p.N_c
        elif initial == "steady":
            sss = steady_states(p, self.resolution)
            s = pick_stable([s for s in sss if stability(p, s)] or sss)
            st = s._state
            if "m" in st:  # conservative remap of the steady masses (cumulative mass)
                z0[:nm] = remap_masses(st["ops"].gm.faces, st["m"], gm.faces)
            if self.koff0:
                z0[nm] = p.N_c
                z0[nm + 1] = (1 + perturb) * (-p.kappa_m * (ops.ym @ z0[:nm]) / p.kappa_c)
            elif "c" in st:  # the clutch profile stretched by 1 + perturb (more load)
                z0[nm:] = remap_masses(
                    st["ops"].clutch_grid.faces * (1 + perturb), st["c"], ops.clutch_grid.faces
                )
            else:
                src = ops.clutch_grid.src
                z0[nm + src - (1 if src > 0 else 0)] = s.n_c
        elif initial != "free":
            raise PopulationError(f"initial = {initial!r}: expected 'free', 'bound', 'steady'")
        return np.concatenate([z0, [self.V_of(z0)]])

    def solve(
        self,
        w0: np.ndarray,
        t_end: float,
        t_eval: np.ndarray,
        rtol: float = 1e-4,
        method: str = "Radau",
        first_step: float | None = None,
    ):
        """(t, W) at ``t_eval`` (from 0 to ``t_end``), W one column per time."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sol = solve_ivp(
                self.f,
                (0.0, t_end),
                w0,
                method=method,
                t_eval=t_eval,
                jac=self.jac,
                rtol=rtol,
                atol=ATOL_FRACTION * rtol * self.scale,
                first_step=first_step,
            )
        if sol.status < 0 or not np.all(np.isfinite(sol.y)):
            raise RuntimeError(f"population integration failed: {sol.message}")
        return sol.t, sol.y

    def observe(self, W: np.ndarray) -> dict[str, np.ndarray]:
        """n_m, n_c, x_c [m], y [m], traction [N], V [m/s] of states W (columns)."""
        p, ops = self.p, self.ops
        nm, nz = ops.gm.n, self.nz
        W = np.asarray(W, float).reshape(nz + 1, -1)
        m = W[:nm]
        n_m, ym = m.sum(0), ops.ym @ m
        if self.koff0:
            n_c, Sx = W[nm], W[nm + 1]
        else:
            n_c, Sx = W[nm:nz].sum(0), ops.xm @ W[nm:nz]
        with np.errstate(invalid="ignore", divide="ignore"):
            x_c = np.where(n_c > 0, Sx / np.maximum(n_c, 1e-300), 0.0)
            y = np.where(n_m > 0, ym / np.maximum(n_m, 1e-300), 0.0)
        return {"n_m": n_m, "n_c": n_c, "x_c": x_c, "y": y, "traction": p.kappa_c * Sx, "V": W[nz]}


def default_V_max(p: Params) -> float:
    """Fastest filament speed the dynamic grids hold [m/s]."""
    return max(
        2 * p.v_u, 0.3 * p.kappa_m * (stall_extension(p) + p.sigma) * p.N_m / p.Gamma * p.Omega
    )


def _auto_refine(p: Params, resolution: float) -> float | None:
    """Slow retrograde flow (k_off > 0): the motors sit in layers of width |V|/rate next to
    the lattice points; refine towards the lattice faces when a layer is thinner than a cell."""
    if p.k_off == 0 or p.N_m == 0:
        return None
    try:
        V_ss = abs(steady_states(p, 0.5)[0].filament_velocity)
    except (PopulationError, IndexError):
        return DYN_REFINE
    M = max(2, int(round(M_PER_SIGMA * resolution)))
    w = 0.5 * layer_width(p, V_ss, M, 1.0) / LAYER_FRACTION * LAYER_FRACTION
    return max(DYN_REFINE, w) if w < 1.0 / M else None


def make_system(
    p: Params,
    resolution: float = 1.0,
    V_max: float | None = None,
    refine: float | None | str = "auto",
) -> System:
    """The semi-discrete model on grids wide enough for |V| <= ``V_max`` [m/s]."""
    check_params(p)
    if V_max is None:
        V_max = default_V_max(p)
    fine = _auto_refine(p, resolution) if refine == "auto" else refine
    if isinstance(fine, str):
        raise PopulationError(f"refine = {fine!r}: expected a number, None or 'auto'")
    ops = dynamic_operators(p, V_max, resolution, fine)
    v_eps = V_EPS_FRACTION * max(p.v_u, 1e-9)
    f, jac, V_of, nz = _rhs_factory(p, ops, v_eps, EPS_V)
    scale = np.concatenate([np.full(nz, max(p.N_m, p.N_c)), [max(p.v_u, 1e-9)]])
    if p.k_off == 0.0:
        scale[ops.gm.n + 1] = p.N_c * p.f_s / p.kappa_c
    return System(p, ops, resolution, f, jac, V_of, nz, scale)


def _rhs_factory(p: Params, ops: Operators, v_eps: float, eps_v: float):
    """Right side and sparse Jacobian of the semi-discrete model, state (m, clutches, v).

    v is the filament velocity carried as a state variable: dv/dt = g . dz/dt + (g.z - v)/eps_v
    with g.z = (-kappa_m int y rho - kappa_c int x q)/Gamma, so v stays on the force balance
    (Gamma v = F) while the Jacobian stays sparse (one dense row and column)."""
    gm = ops.gm
    nm = gm.n
    ym = ops.ym
    R = ops.Rm.tocsr()
    Dm = {s: ops.D("m", s) for s in (-1, 1)}
    koff0 = p.k_off == 0.0
    if koff0:
        nz = nm + 2
        g = np.concatenate([-p.kappa_m * ym, [0.0, -p.kappa_c]]) / p.Gamma
    else:
        Dc = {s: ops.D("c", s) for s in (-1, 1)}
        kc = ops.kc
        gc = ops.clutch_grid
        nz = nm + gc.n
        g = np.concatenate([-p.kappa_m * ym, -p.kappa_c * ops.xm]) / p.Gamma
        Kc = sp.diags(kc)

    def V_of(z):
        return float(g @ z[:nz])

    def zdot(z, v):
        m = z[:nm]
        s = -1 if v < 0 else 1
        dm = v * (Dm[s] @ m) + R @ m + p.omega_a * (p.N_m - m.sum()) * source_vector(gm, v, v_eps)
        if koff0:
            n_c = z[nm]
            return np.concatenate([dm, [p.k_on * (p.N_c - n_c), n_c * v]])
        c = z[nm:nz]
        dc = v * (Dc[s] @ c) - kc * c + p.k_on * (p.N_c - c.sum()) * source_vector(gc, v, v_eps)
        return np.concatenate([dm, dc])

    def f(_t, w):
        z, v = w[:nz], w[nz]
        dz = zdot(z, v)
        return np.concatenate([dz, [g @ dz + (g @ z - v) / eps_v]])

    def jac(_t, w):
        z, v = w[:nz], w[nz]
        m = z[:nm]
        s = -1 if v < 0 else 1
        em = source_vector(gm, v, v_eps)
        Sm = p.omega_a * (p.N_m - m.sum())
        Jmm = v * Dm[s] + R - p.omega_a * sp.csr_matrix(np.outer(em, np.ones(nm)))
        col_m = Dm[s] @ m + Sm * source_vector_dV(gm, v, v_eps)
        if koff0:
            Jz = sp.bmat(
                [[Jmm, None], [None, sp.csr_matrix(([-p.k_on], ([0], [0])), shape=(2, 2))]]
            )
            col = np.concatenate([col_m, [0.0, z[nm]]])
        else:
            c = z[nm:nz]
            ec = source_vector(gc, v, v_eps)
            Sc = p.k_on * (p.N_c - c.sum())
            Jcc = v * Dc[s] - Kc - p.k_on * sp.csr_matrix(np.outer(ec, np.ones(gc.n)))
            Jz = sp.bmat([[Jmm, None], [None, Jcc]])
            col = np.concatenate([col_m, Dc[s] @ c + Sc * source_vector_dV(gc, v, v_eps)])
        Jz = Jz.tocsr()
        row = Jz.T @ g + g / eps_v
        corner = g @ col - 1.0 / eps_v
        J = sp.bmat(
            [
                [Jz, sp.csr_matrix(col[:, None])],
                [sp.csr_matrix(row[None, :]), sp.csr_matrix([[corner]])],
            ]
        )
        return J.tocsc()

    return f, jac, V_of, nz


def remap_masses(f_old, m_old, f_new):
    """Masses on the cells of f_new from masses on the cells of f_old (cumulative mass,
    linear within old cells; mass outside the new grid is dropped)."""
    C = np.concatenate([[0.0], np.cumsum(m_old)])
    Cn = np.interp(f_new, f_old, C, left=0.0, right=C[-1])
    return np.diff(Cn)
