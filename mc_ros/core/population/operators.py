"""Operators of the population model on V-adapted grids: the steady-state grid for one
filament velocity V (:func:`steady_operators`) and the two-sided grids of the time
integration (:func:`dynamic_operators`). Lattice-aligned motor grids are built from one block
and tiled; clutch grids are scaled from one unit grid (both cached).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from mc_ros.core.params import Params
from mc_ros.core.population.grid import (
    CLUTCH_CUT,
    CLUTCH_GRADE,
    HAZARD_CUT,
    LAYER_FLOOR,
    LAYER_FRACTION,
    LAYER_RATIO,
    M_PER_SIGMA,
    MAX_DYNAMIC_BLOCKS,
    N_CLUTCH,
    Grid,
    PopulationError,
    _stencils,
    cell_average,
    clutch_grid,
    clutch_rate,
    face_weights,
    lattice_steps,
    moment_vector,
    motor_grid,
    motor_rates,
    stall_extension,
    transport_matrix,
)

__all__ = [
    "Operators",
    "build_operators",
    "steady_operators",
    "dynamic_operators",
    "block_transport",
    "block_moment",
    "scaled_clutch",
    "motor_range",
    "clutch_range",
    "layer_width",
]

#: operators shared by grids of the same layout (block transport, block moments, unit clutch);
#: the block layout follows the boundary layer of each velocity V, so the keys are many: the
#: least recently used entries beyond :data:`CACHE_SIZE` are dropped
_CACHE: OrderedDict = OrderedDict()
CACHE_SIZE = 256


def _cached(key, make):
    """``_CACHE[key]``, made by ``make()`` when missing (LRU, at most CACHE_SIZE entries)."""
    try:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    except KeyError:
        value = _CACHE[key] = make()
        while len(_CACHE) > CACHE_SIZE:
            _CACHE.popitem(last=False)
        return value


def block_transport(gm: Grid, Mb: int, sign: int):
    """Transport matrix of a lattice-aligned motor grid from a single block: every face value
    uses cells of one block only (stencils stop at the lattice faces), so the matrix is the
    block's one tiled (the shared face carries the upstream block's value)."""
    K = gm.n // Mb
    fb = gm.faces[: Mb + 1] - gm.faces[0]
    key = ("mt", fb.tobytes(), sign)

    def make():
        g1 = Grid(fb, np.r_[True, np.zeros(Mb - 1, bool), True], 0)
        i, first, ncell = _stencils(g1, sign)
        rows, cols, vals = [], [], []
        for k in (1, 2, 3):
            sel = np.nonzero(ncell == k)[0]
            if sel.size == 0:
                continue
            F = g1.faces[first[sel][:, None] + np.arange(k + 1)[None, :]]
            Wt = face_weights(F, g1.faces[i[sel]])
            rows.append(np.repeat(i[sel], k))
            cols.append((first[sel][:, None] + np.arange(k)[None, :]).ravel())
            vals.append(Wt.ravel())
        return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)

    r, c, v = _cached(key, make)
    off = (np.arange(K) * Mb)[:, None]
    R = (r[None, :] + off).ravel()
    C = (c[None, :] + off).ravel()
    phi = sp.csr_matrix((np.tile(v, K), (R, C)), shape=(gm.n + 1, gm.n))
    return (phi[:-1] - phi[1:]).tocsr()


def block_moment(gm: Grid, Mb: int) -> np.ndarray:
    K = gm.n // Mb
    fb = gm.faces[: Mb + 1] - gm.faces[0]
    key = ("mm", fb.tobytes())
    w1 = _cached(key, lambda: moment_vector(Grid(fb, np.r_[True, np.zeros(Mb - 1, bool), True], 0)))
    offs = gm.faces[0] + np.arange(K) * (fb[-1])
    return (w1[None, :] + offs[:, None]).ravel()


def scaled_clutch(n: int, grade: float, X: float, sign: int):
    """Clutch transport / moment on [-X, 0]: the grid is X times a fixed one, so D = D_1 / X
    and the moment vector is X times that of the unit grid."""
    key = ("c", n, grade, sign)

    def make():
        g1 = clutch_grid(1.0, 0.0, n, grade=grade)
        return transport_matrix(g1, sign), moment_vector(g1)

    D1, w1 = _cached(key, make)
    return D1 / X, w1 * X


def _unset() -> np.ndarray:
    """An operator vector not built (yet): empty, so any use of it fails on its shape."""
    return np.empty(0)


@dataclass
class Operators:
    p: Params
    gm: Grid
    gc: Grid | None  #: the clutch grid; None for k_off = 0 (see :attr:`clutch_grid`)
    #: the motor operator without transport (binding, unbinding, block steps), scipy.sparse CSR
    Rm: sp.csr_matrix
    Dm: dict = field(default_factory=dict)
    Dc: dict = field(default_factory=dict)
    kc: np.ndarray = field(default_factory=_unset)  #: clutch unbinding rate per cell
    ym: np.ndarray = field(default_factory=_unset)  #: int y rho dy = ym . m
    xm: np.ndarray = field(default_factory=_unset)  #: int x q dx = xm . c

    @property
    def clutch_grid(self) -> Grid:
        """The clutch grid; :class:`PopulationError` for k_off = 0, which has none (the
        attached clutches are carried as their count and summed extension)."""
        if self.gc is None:
            raise PopulationError("k_off = 0: the clutches have no extension grid")
        return self.gc

    def D(self, which, sign):
        store, g = (self.Dm, self.gm) if which == "m" else (self.Dc, self.clutch_grid)
        if sign not in store:
            store[sign] = transport_matrix(g, sign)
        return store[sign]


def build_operators(p: Params, gm: Grid, gc: Grid | None, moments: bool = True) -> Operators:
    y0 = stall_extension(p)
    fwd, back, det = cell_average(lambda y: motor_rates(p, y), gm.faces, [0.0, y0])
    n, M = gm.n, int(np.nonzero(gm.jump)[0][1])  # cells per block
    j = np.arange(n)
    up, dn = j + M < n, j - M >= 0
    R = sp.csr_matrix(
        (
            np.concatenate([-(fwd + back + det), fwd[up], back[dn]]),
            (np.concatenate([j, j[up] + M, j[dn] - M]), np.concatenate([j, j[up], j[dn]])),
        ),
        shape=(n, n),
    )
    ops = Operators(p, gm, gc, Rm=R)
    if moments:
        ops.ym = moment_vector(gm)
    if gc is not None:
        ops.kc = cell_average(lambda x: clutch_rate(p, x), gc.faces, [0.0])
        if moments:
            ops.xm = moment_vector(gc)
    return ops


def motor_range(p: Params, V: float) -> tuple[int, int]:
    """Lattice blocks below 0 (drift at |V| from 0 survives with < e^-HAZARD_CUT) and above."""
    c = p.kappa_m / p.f_d
    if V < 0:
        Y = math.log1p(HAZARD_CUT * c * abs(V) / p.omega_d0) / c
    else:
        Y = 0.0
    k_lo = max(1, lattice_steps("v_u/omega_d0", Y, p.sigma))
    k_hi = lattice_steps("f_s/kappa_m (stall)", stall_extension(p), p.sigma) + 1
    return k_lo, k_hi


def clutch_range(p: Params, V: float, cut: float = HAZARD_CUT) -> float:
    c = p.kappa_c / p.F_b
    return math.log1p(cut * c * abs(V) / p.k_off) / c


def layer_width(p: Params, V: float, M: int, res: float = 1.0) -> float:
    """First cell of a block as a fraction of sigma: a quarter of the boundary layer width
    |V| / (largest rate on the grid), at most uniform."""
    y = np.linspace(-p.sigma, stall_extension(p) + p.sigma, 64)
    fw, bk, de = motor_rates(p, y)
    ell = abs(V) / float(np.max(fw + bk + de))
    return min(1.0 / M, max(LAYER_FRACTION * ell / p.sigma / res, LAYER_FLOOR / res))


def steady_operators(p: Params, V: float, res: float) -> Operators:
    M = max(2, int(round(M_PER_SIGMA * res)))
    k_lo, k_hi = motor_range(p, V)
    gm = motor_grid(p, k_lo, k_hi, M, layer_width(p, V, M, res), LAYER_RATIO ** (1.0 / res))
    X = clutch_range(p, V, CLUTCH_CUT)
    nc = max(8, int(round(N_CLUTCH * res)))
    gc = clutch_grid(X, 0.0, nc, grade=CLUTCH_GRADE)
    Mb = int(np.nonzero(gm.jump)[0][1])
    ops = build_operators(p, gm, gc, moments=False)
    ops.ym = block_moment(gm, Mb)
    for sgn in (-1, 1):
        ops.Dm[sgn] = block_transport(gm, Mb, sgn)
    ops.Dc[-1], ops.xm = scaled_clutch(nc, CLUTCH_GRADE, X, -1)
    return ops


def dynamic_operators(
    p: Params, V_max: float, resolution: float = 1.0, refine: float | None = None
):
    """Two-sided grids wide enough for |V| <= V_max (motors) and clutch slips.

    ``refine`` (a fraction of sigma): refine every lattice block geometrically towards both of
    its faces down to that cell size, for slow flows whose motors sit in thin layers next to
    the lattice points (Table 1 rates); None: uniform motor cells."""
    M = max(2, int(round(M_PER_SIGMA * resolution)))
    c = p.kappa_m / p.f_d
    Y = math.log1p(HAZARD_CUT * c * V_max / p.omega_d0) / c
    k_lo = max(2, lattice_steps("v_u/omega_d0", Y, p.sigma, MAX_DYNAMIC_BLOCKS))
    k_hi = (
        lattice_steps("f_s/kappa_m (stall)", stall_extension(p) + Y, p.sigma, MAX_DYNAMIC_BLOCKS)
        + 1
    )
    if refine:
        h, r = 1.0 / M, LAYER_RATIO ** (1 / resolution)
        geo: list[float] = []
        w = min(refine / resolution, h)
        while w < h and sum(geo) + w < 0.25:
            geo.append(w)
            w *= r
        rest = 0.5 - sum(geo)
        n_u = max(1, int(math.ceil(rest / h - 1e-9)))
        half = np.concatenate([geo, np.full(n_u, rest / n_u)])
        d = np.concatenate([half, half[::-1]])  # fine at both lattice faces
        inner = np.concatenate([[0.0], np.cumsum(d)[:-1]])
        faces = (
            np.concatenate([(k + inner) for k in range(-k_lo, k_hi)] + [[float(k_hi)]]) * p.sigma
        )
        Mb = len(d)
        jump = np.zeros(len(faces), bool)
        jump[::Mb] = True
        gm = Grid(faces, jump, k_lo * Mb)
    else:
        gm = motor_grid(p, k_lo, k_hi, M)
    gc = None
    if p.k_off > 0:
        X = clutch_range(p, V_max)
        n = max(20, int(round(100 * resolution)))
        gc = clutch_grid(X, 0.25 * X, n, n // 2, ratio=1.04 ** (1 / resolution))
    ops = build_operators(p, gm, gc, moments=False)
    Mb = int(np.nonzero(gm.jump)[0][1])
    ops.ym = block_moment(gm, Mb)
    for sgn in (-1, 1):
        ops.Dm[sgn] = block_transport(gm, Mb, sgn)
    if gc is not None:
        ops.xm = moment_vector(gc)
    return ops
