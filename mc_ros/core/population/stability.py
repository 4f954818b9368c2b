"""Linear stability of the population model's steady states (P8): eigenvalues of the
discretised Jacobian, the phase by the rightmost ones, the oscillation frequency
(docs/population.md, section 1).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from mc_ros.core.labels import Phase
from mc_ros.core.params import Params
from mc_ros.core.population.grid import (
    REFINE_COARSE,
    PopulationError,
    check_dense_size,
    source_vector,
)
from mc_ros.core.population.operators import steady_operators
from mc_ros.core.population.steady import SteadyState, force_balance

__all__ = ["stability", "classify_phase", "jacobian", "pick_stable"]


def jacobian(p: Params, ss: SteadyState) -> np.ndarray:
    st = ss._state
    ops, V = st["ops"], st["V"]
    gm = ops.gm
    m = st["m"]
    sgn = -1 if V < 0 else 1
    Dm = (ops.D("m", sgn) if V != 0 else 0.5 * (ops.D("m", -1) + ops.D("m", 1))).toarray()
    Rm = ops.Rm.toarray()
    em = source_vector(gm, V)
    ym = ops.ym
    nm = gm.n
    check_dense_size(nm + (ops.gc.n if p.k_off != 0.0 else 2))
    if p.k_off == 0.0:
        n_c = st["n_c"]
        # state (m, n_c, S_c); V = (-kappa_m y.m - kappa_c S_c)/Gamma
        gV = np.concatenate([-p.kappa_m * ym, [0.0, -p.kappa_c]]) / p.Gamma
        J = np.zeros((nm + 2, nm + 2))
        J[:nm, :nm] = V * Dm + Rm - p.omega_a * np.outer(em, np.ones(nm))
        J[:nm] += np.outer(Dm @ m, gV)
        J[nm, nm] = -p.k_on
        J[nm + 1, nm] = V
        J[nm + 1] += n_c * gV
        return J
    c = st["c"]
    gc = ops.gc
    Dc = ops.D("c", sgn).toarray()
    ec = source_vector(gc, V)
    nc = gc.n
    gV = np.concatenate([-p.kappa_m * ym, -p.kappa_c * ops.xm]) / p.Gamma
    J = np.zeros((nm + nc, nm + nc))
    J[:nm, :nm] = V * Dm + Rm - p.omega_a * np.outer(em, np.ones(nm))
    J[nm:, nm:] = V * Dc - np.diag(ops.kc) - p.k_on * np.outer(ec, np.ones(nc))
    J[:nm] += np.outer(Dm @ m, gV)
    J[nm:] += np.outer(Dc @ c, gV)
    return J


def classify_phase(ev: np.ndarray, tol: float = 1e-9) -> Phase:
    """S (rightmost real < 0), SS (rightmost a complex pair, Re < 0), US (unstable, only complex
    roots with Re > 0), U (a real root > 0)."""
    ev = np.asarray(ev)
    scale = max(1.0, float(np.max(np.abs(ev.real[:8]))) if ev.size else 1.0)
    lead = ev[np.argmax(ev.real)]
    unstable = ev[ev.real > tol * scale]
    if unstable.size:
        if np.any(np.abs(unstable.imag) <= tol * scale * 10):
            return Phase.U
        return Phase.US
    return Phase.SS if abs(lead.imag) > 1e-12 * scale else Phase.S


def _lowrank_parts(p: Params, ss: SteadyState):
    """J = S + U W^T at a k_off > 0 steady state: S sparse (transport, steps, decay), U, W of
    rank 3 (motor binding, clutch binding, the filament velocity)."""
    st = ss._state
    ops, V, m, c = st["ops"], st["V"], st["m"], st["c"]
    gm, gc = ops.gm, ops.gc
    nm, nc = gm.n, gc.n
    Dm, Dc = ops.D("m", -1), ops.D("c", -1)
    S = sp.bmat([[V * Dm + ops.Rm, None], [None, V * Dc - sp.diags(ops.kc)]]).tocsc()
    em, ec = source_vector(gm, V), source_vector(gc, V)
    U = np.zeros((nm + nc, 3))
    W = np.zeros((nm + nc, 3))
    U[:nm, 0] = -p.omega_a * em
    W[:nm, 0] = 1.0
    U[nm:, 1] = -p.k_on * ec
    W[nm:, 1] = 1.0
    U[:nm, 2] = Dm @ m
    U[nm:, 2] = Dc @ c
    W[:, 2] = np.concatenate([-p.kappa_m * ops.ym, -p.kappa_c * ops.xm]) / p.Gamma
    return S, U, W


def _refine(S, U, W, lam0, iters=12, tol=1e-12):
    """Eigenvalue of S + U W^T nearest lam0 by shifted inverse iteration (Woodbury solves)."""
    n = S.shape[0]
    sig = complex(lam0) + 1e-9 * max(1.0, abs(lam0)) * (1 + 1j)
    lu = splu((S - sig * sp.identity(n, format="csc")).astype(complex).tocsc())
    AiU = lu.solve(U.astype(complex))
    cap = np.eye(U.shape[1]) + W.T @ AiU

    def solve(b):
        y = lu.solve(b)
        return y - AiU @ np.linalg.solve(cap, W.T @ y)

    rng = np.random.default_rng(0)
    x = rng.standard_normal(n) + 1j * rng.standard_normal(n)
    x /= np.linalg.norm(x)
    mu_old = None
    for _ in range(iters):
        y = solve(x)
        mu = np.vdot(x, y)
        x = y / np.linalg.norm(y)
        if mu_old is not None and abs(mu - mu_old) <= tol * abs(mu):
            break
        mu_old = mu
    return sig + 1.0 / mu


def _eigs_refined(p: Params, ss: SteadyState, k: int = 8) -> np.ndarray:
    """Rightmost eigenvalues: all eigenvalues of the Jacobian on a grid with half the cells
    (dense, to find where the rightmost ones are, whatever their size), then each of the k
    rightmost refined on the full grid by shifted inverse iteration."""
    st = ss._state
    V, res = st["V"], st.get("res", 1.0)
    ops_c = steady_operators(p, 1.25 * V, REFINE_COARSE * res)
    _, m, c = force_balance(p, ops_c, V, full=True)
    coarse = SteadyState(0, 0, 0, 0, 0, V, _state={"ops": ops_c, "m": m, "c": c, "V": V})
    ev = sla.eigvals(jacobian(p, coarse), check_finite=False, overwrite_a=True)
    ev = ev[np.argsort(-ev.real)]
    S, U, W = _lowrank_parts(p, ss)
    out: list[complex] = []
    for lam in ev[: k + 4]:
        if lam.imag < -1e-12 * max(1, abs(lam)):
            continue  # conjugates are added below
        r = _refine(S, U, W, lam)
        if abs(r.imag) <= 1e-9 * max(1.0, abs(r)):
            out.append(complex(r.real, 0.0))
        else:
            out += [complex(r.real, abs(r.imag)), complex(r.real, -abs(r.imag))]
        if len(out) >= k:
            break
    found = np.array(out)
    return found[np.argsort(-found.real, kind="stable")]


def stability(p: Params, ss: SteadyState, method: str = "refined") -> dict:
    """Rightmost eigenvalues of the discretised Jacobian at ``ss`` (rightmost first), phase and
    frequency. ``method="dense"``: every eigenvalue of the full Jacobian (slow, reference);
    ``"refined"`` (default for k_off > 0): dense on half the cells, then the 8 rightmost
    refined on the full grid (isolated eigenvalues agree with "dense" to < 1e-8; points of the
    continuous band of the clutch operator, see population.md, may map onto other band points)."""
    if "eigenvalues" in ss._state:  # exact modes (N_m = 0)
        ev = ss._state["eigenvalues"]
    elif method == "refined" and p.k_off > 0 and "c" in ss._state:
        ev = _eigs_refined(p, ss)
    else:
        J = jacobian(p, ss)
        ev = sla.eigvals(J, check_finite=False, overwrite_a=True)
        ev = ev[np.argsort(-ev.real)]
    phase = classify_phase(ev)
    lead = ev[0]
    freq = (
        abs(lead.imag) / (2 * math.pi) if abs(lead.imag) > 1e-12 * max(1, abs(lead.real)) else None
    )
    ss.phase, ss.eigenvalues, ss.oscillation_frequency_hz = phase, ev, freq
    return {"eigenvalues": ev, "phase": phase, "oscillation_frequency_hz": freq}


def pick_stable(sss: list[SteadyState]) -> SteadyState:
    """The first stable steady state (S or SS) of ``sss``, else the first one."""
    if not sss:
        raise PopulationError("no steady state to pick from (no root of the force balance)")
    for s in sss:
        if s.phase in (Phase.S, Phase.SS):
            return s
    return sss[0]
