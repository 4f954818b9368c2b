"""Grids, kernel rates and finite-volume operators of the population model (docs/population.md,
section 3).

The motor grid has a face on every lattice point k sigma (a step maps a cell exactly onto the
cell one block further); the clutch grid has a face at x = 0. Face values for the transport
are the kappa = 1/3 (third-order) reconstruction from cell averages where the stencil holds no
jump face, else two-cell linear, first order only where neither exists. Rates are exact cell
averages (Gauss-Legendre on pieces split at y = 0 and at stall). Only numpy/scipy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mc_ros.core.limits import KERNEL_EXP_CAP
from mc_ros.core.params import Params
from mc_ros.util.errors import McRosError

__all__ = [
    "PopulationError",
    "Grid",
    "motor_grid",
    "clutch_grid",
    "motor_rates",
    "clutch_rate",
    "cell_average",
    "transport_matrix",
    "moment_vector",
    "source_vector",
    "source_vector_dV",
    "stall_extension",
    "face_weights",
    "HAZARD_CUT",
    "M_PER_SIGMA",
    "LAYER_FRACTION",
    "LAYER_FLOOR",
    "LAYER_RATIO",
    "CLUTCH_CUT",
    "CLUTCH_GRADE",
    "SCAN_RESOLUTION",
    "V_EPS_FRACTION",
    "EPS_V",
    "ATOL_FRACTION",
    "REFINE_COARSE",
    "DYN_REFINE",
    "N_CLUTCH",
    "MAX_BLOCKS",
    "MAX_DYNAMIC_BLOCKS",
    "MAX_DENSE_CELLS",
    "lattice_steps",
    "check_dense_size",
]

HAZARD_CUT = 40.0  #: the domain ends where the cumulative rupture hazard reaches this
M_PER_SIGMA = 24  #: motor cells per step at resolution 1
LAYER_FRACTION = 0.5  #: first motor cell / boundary-layer width
LAYER_FLOOR = 2e-5  #: smallest motor cell / sigma (layers thinner than this sit in it)
LAYER_RATIO = 1.12  #: growth of the refined cells below each lattice face
CLUTCH_CUT = 32.0  #: hazard cut of the steady clutch grid (survival e^-32)
CLUTCH_GRADE = 2.0  #: clutch faces at -X (i/n)^grade: fine near x = 0
SCAN_RESOLUTION = 0.25  #: resolution of the bracketing scan
V_EPS_FRACTION = 0.02  #: binding split over |V| < this x v_u (smooth at V = 0)
EPS_V = 1e-3  #: relaxation time [s] of v onto the force balance
ATOL_FRACTION = 1e-2
REFINE_COARSE = 0.5  #: grid of the dense eigenvalue survey (fraction of the resolution)
DYN_REFINE = 1e-4  #: smallest motor cell / sigma of the dynamic grid (k_off > 0)
N_CLUTCH = 240  #: clutch cells at resolution 1 (steady-state grid)
#: Most lattice steps sigma a motor grid spans on either side of y = 0: the grid has one block
#: of ~M_PER_SIGMA cells per step, so an extension range of 1e20 steps (f_s = 1e12 N, or
#: sigma = 1e-300 m) would otherwise be a grid of 1e21 cells, allocated until memory runs out.
MAX_BLOCKS = 400
#: The same for the two-sided grids of the time integration (sparse: ~60 cells per step)
MAX_DYNAMIC_BLOCKS = 2000
#: Most cells of a Jacobian that is built dense (the eigenvalue survey): its memory grows with
#: the square (2000 cells: 32 MB) and the time of the eigenvalue solve with the cube (~20 s at
#: 1800 cells on a busy 2-core machine).
MAX_DENSE_CELLS = 2000
_GL_X, _GL_W = np.polynomial.legendre.leggauss(6)  #: cell-average quadrature


class PopulationError(McRosError, ValueError):
    """Bad input for the population model; the message names the parameter."""


def motor_rates(p: Params, y):
    """Kernel rates at extension y: forward step, back step, detachment [1/s]."""
    y = np.asarray(y, float)
    f = p.kappa_m * y
    fwd = np.where(f > p.f_s, 0.0, p.v_u / p.sigma - p.v_u / (p.sigma * p.f_s) * np.maximum(f, 0.0))
    back = np.where(f > p.f_s, p.v_b / p.sigma, 0.0)
    det = p.omega_d0 * np.exp(np.minimum(p.kappa_m * np.abs(y) / p.f_d, KERNEL_EXP_CAP))
    return fwd, back, det


def clutch_rate(p: Params, x):
    x = np.asarray(x, float)
    return p.k_off * np.exp(np.minimum(p.kappa_c * np.abs(x) / p.F_b, KERNEL_EXP_CAP))


def cell_average(func, faces, breaks):
    """Exact-to-quadrature cell averages of a piecewise smooth func (pieces split at breaks)."""
    lo, hi = faces[0], faces[-1]
    br = np.asarray([b for b in breaks if lo < b < hi])
    pts = np.unique(np.concatenate([faces, br]))
    a, b = pts[:-1], pts[1:]
    mid = 0.5 * (a + b)
    half = 0.5 * (b - a)
    xq = mid[:, None] + half[:, None] * _GL_X[None, :]
    vals = func(xq.ravel())
    if isinstance(vals, tuple):
        out = []
        for v in vals:
            s = (v.reshape(xq.shape) * _GL_W[None, :]).sum(1) * half
            cell = np.searchsorted(faces, mid) - 1
            acc = np.zeros(len(faces) - 1)
            np.add.at(acc, cell, s)
            out.append(acc / np.diff(faces))
        return tuple(out)
    s = (vals.reshape(xq.shape) * _GL_W[None, :]).sum(1) * half
    cell = np.searchsorted(faces, mid) - 1
    acc = np.zeros(len(faces) - 1)
    np.add.at(acc, cell, s)
    return acc / np.diff(faces)


def stall_extension(p):
    return p.f_s / p.kappa_m


def lattice_steps(what: str, extension: float, sigma: float, limit: int = MAX_BLOCKS) -> int:
    """ceil(extension / sigma): the lattice steps a motor grid needs to span ``extension`` [m];
    a :class:`PopulationError` naming ``what`` when that exceeds ``limit`` steps (or is not a
    number: an extension or a step size that over- or underflows)."""
    steps = extension / sigma
    if not 0 <= steps <= limit:
        raise PopulationError(f"{what}: motor extension range {extension:.3g} m exceeds the grid")
    return int(math.ceil(steps))


def check_dense_size(n: int) -> None:
    """A :class:`PopulationError` when a dense n x n Jacobian exceeds :data:`MAX_DENSE_CELLS`."""
    if n > MAX_DENSE_CELLS:
        raise PopulationError(
            f"grid of {n} cells exceeds the grid budget of the eigenvalue survey (at most "
            f"{MAX_DENSE_CELLS} cells; the extension ranges are too wide for the step size)"
        )


@dataclass
class Grid:
    faces: np.ndarray
    jump: np.ndarray  # bool per face: the density may jump here (no stencil across)
    src: int  # index of the binding face (y = 0 or x = 0)

    @property
    def n(self):
        return len(self.faces) - 1

    @property
    def centres(self):
        return 0.5 * (self.faces[1:] + self.faces[:-1])

    @property
    def widths(self):
        return np.diff(self.faces)


def face_weights(F: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Weights on the masses of the cells between the faces F[n, 0] < ... < F[n, k] giving the
    value at f[n] of the degree k - 1 polynomial with those cell averages (the derivative at f
    of the Lagrange interpolant of the cumulative mass); F (N, k+1), f (N,)."""
    N, kp1 = F.shape
    dL = np.zeros((N, kp1))
    for q in range(kp1):
        others = [r for r in range(kp1) if r != q]
        den = np.ones(N)
        for r in others:
            den = den * (F[:, q] - F[:, r])
        tot = np.zeros(N)
        for t in others:
            prod = np.ones(N)
            for r in others:
                if r != t:
                    prod = prod * (f - F[:, r])
            tot += prod
        dL[:, q] = tot / den
    return np.cumsum(dL[:, ::-1], axis=1)[:, ::-1][:, 1:]


def _stencils(g: Grid, sign: int):
    """Per cell j: (face index, first cell, number of cells) of its upstream face value."""
    n = g.n
    j = np.arange(n)
    jump = g.jump
    if sign < 0:
        i, u, d = j, j + 1, j - 1
        jump_u, jump_d = jump[j + 1], jump[j]
    else:
        i, u, d = j + 1, j - 1, j + 1
        jump_u, jump_d = jump[j], jump[np.minimum(j + 1, n)]
    ok_u = (u >= 0) & (u < n) & ~jump_u
    ok_d = (d >= 0) & (d < n) & ~jump_d
    three = ok_u & ok_d
    two_u = ok_u & ~three
    two_d = ~ok_u & ok_d
    first = np.where(
        three, j - 1, np.where(two_u, np.minimum(j, u), np.where(two_d, np.minimum(j, d), j))
    )
    ncell = np.where(three, 3, np.where(two_u | two_d, 2, 1))
    return i, first, ncell


def transport_matrix(g: Grid, sign: int):
    """Sparse matrix D (cells x cells, acting on cell masses): transport term of dm/dt is V D m.

    Face values from the upstream side: third order (quadratic through the upstream cell and
    its two neighbours, the kappa = 1/3 scheme) where no jump face lies inside the stencil;
    otherwise second order (two upstream cells, or the upstream cell and its downstream
    neighbour next to a jump face); first order only where neither exists. Inflow faces at
    the domain ends carry nothing in."""
    n = g.n
    i, first, ncell = _stencils(g, sign)
    rows, cols, vals = [], [], []
    for k in (1, 2, 3):
        sel = np.nonzero(ncell == k)[0]
        if sel.size == 0:
            continue
        F = g.faces[first[sel][:, None] + np.arange(k + 1)[None, :]]
        W = face_weights(F, g.faces[i[sel]])
        rows.append(np.repeat(i[sel], k))
        cols.append((first[sel][:, None] + np.arange(k)[None, :]).ravel())
        vals.append(W.ravel())
    phi = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n + 1, n)
    )
    return (phi[:-1] - phi[1:]).tocsr()


def moment_vector(g: Grid) -> np.ndarray:
    """Vector w with int y rho dy = w . m: first moment of the piecewise quadratic
    reconstruction (cell averages exact; stencils do not cross jump faces)."""
    n = g.n
    j = np.arange(n)
    lo = (j - 1 >= 0) & ~g.jump[j]
    hi = (j + 1 < n) & ~g.jump[np.minimum(j + 1, n)]
    first = np.where(lo, j - 1, j)
    ncell = 1 + lo.astype(int) + hi.astype(int)
    xg, wg = np.polynomial.legendre.leggauss(4)
    w = np.zeros(n)
    a, b = g.faces[:-1], g.faces[1:]
    for k in (1, 2, 3):
        sel = np.nonzero(ncell == k)[0]
        if sel.size == 0:
            continue
        F = g.faces[first[sel][:, None] + np.arange(k + 1)[None, :]]
        acc = np.zeros((sel.size, k))
        for x, wq in zip(xg, wg):
            y = 0.5 * (a[sel] + b[sel]) + 0.5 * (b[sel] - a[sel]) * x
            acc += (wq * 0.5 * (b[sel] - a[sel]) * y)[:, None] * face_weights(F, y)
        np.add.at(w, (first[sel][:, None] + np.arange(k)[None, :]).ravel(), acc.ravel())
    return w


def source_vector(g: Grid, V: float, v_eps: float = 0.0) -> np.ndarray:
    """Where binding enters: the cell downstream of the binding face."""
    e = np.zeros(g.n)
    wm = (
        0.5 * (1.0 - math.tanh(V / v_eps))
        if v_eps > 0
        else (1.0 if V < 0 else 0.0 if V > 0 else 0.5)
    )
    lo, hi = g.src - 1, g.src
    if lo < 0:
        wm = 0.0
    if hi >= g.n:
        wm = 1.0
    if lo >= 0:
        e[lo] += wm
    if hi < g.n:
        e[hi] += 1.0 - wm
    return e


def source_vector_dV(g: Grid, V: float, v_eps: float) -> np.ndarray:
    e = np.zeros(g.n)
    if v_eps <= 0 or g.src - 1 < 0 or g.src >= g.n:
        return e
    u = V / v_eps
    if abs(u) > 40:
        return e
    d = -0.5 / v_eps / math.cosh(u) ** 2
    e[g.src - 1] += d
    e[g.src] -= d
    return e


def _block_widths(M: int, w0: float, ratio: float = LAYER_RATIO) -> np.ndarray:
    """Cell widths of one block (fractions of sigma, from the top face downwards): geometric
    from w0 with ``ratio`` up to 1/M, then uniform cells of at most 1/M filling the block."""
    h = 1.0 / M
    geo: list[float] = []
    w = w0
    while w < h and sum(geo) + w < 0.5:
        geo.append(w)
        w *= ratio
    G = sum(geo)
    n_u = max(1, int(math.ceil((1.0 - G) / h - 1e-9)))
    return np.concatenate([geo, np.full(n_u, (1.0 - G) / n_u)])


def motor_grid(
    p: Params, k_lo: int, k_hi: int, M: int, w0: float = 1.0, ratio: float = LAYER_RATIO
) -> Grid:
    """Grid from -k_lo sigma to k_hi sigma with faces on every lattice point k sigma. Each
    block [(k-1) sigma, k sigma] has the same layout (so a step maps cell j exactly onto cell
    j +- cells per block): uniform cells sigma/M, refined geometrically towards the top face
    down to w0 sigma, where the density's boundary layer of width |V| / rate sits at small
    retrograde V."""
    d = _block_widths(M, min(w0, 1.0 / M), ratio)
    inner = np.concatenate([[0.0], 1.0 - np.cumsum(d)[::-1][1:]])  # ascending offsets
    faces = np.concatenate([(k + inner) for k in range(-k_lo, k_hi)] + [[float(k_hi)]]) * p.sigma
    Mb = len(d)
    n = (k_lo + k_hi) * Mb
    jump = np.zeros(n + 1, bool)
    jump[::Mb] = True
    return Grid(faces, jump, k_lo * Mb)


def clutch_grid(
    x_neg: float, x_pos: float, n_neg: int, n_pos: int = 0, ratio: float = 1.0, grade: float = 1.0
) -> Grid:
    """Grid from -x_neg to x_pos with a face at 0; cells grow away from 0, geometrically
    (``ratio``) or as faces L (i/n)^grade."""

    def side(L, n):
        if n <= 0:
            return np.zeros(0)
        if ratio == 1.0:
            return L * (np.arange(1, n + 1) / n) ** grade
        d = L * (ratio - 1) / (ratio**n - 1)
        return np.cumsum(d * ratio ** np.arange(n))

    neg = -side(x_neg, n_neg)[::-1]
    pos = side(x_pos, n_pos)
    faces = np.concatenate([neg, [0.0], pos])
    jump = np.zeros(len(faces), bool)
    src = len(neg)
    jump[src] = True
    return Grid(faces, jump, src)
