"""The linear-noise approximation (system-size / van Kampen expansion) of the population model
about its stable steady state (docs/noise.md, equations N1-N6).

The kernel is a jump process of independent molecules coupled to an over-damped filament.
Written on the population model's grid (cell masses z = (m, c), docs/population.md section 3)
and expanded to first order about the steady state z0, its fluctuations obey

    d dz = A dz dt + (noise of covariance B dt),          A = the Jacobian (P8)          (N1)
    B = sum over channels r_k nu_k nu_k^T + (2 kBT / Gamma) u u^T                        (N2)

(channels: motor binding, detachment per cell, forward and back steps; clutch binding and
detachment per cell; r_k the channel's rate, nu_k its jump; u = (D_m m0, D_c c0) the change
of every attached molecule's extension by one filament displacement, the thermal force's
direction). The stationary covariance C solves A C + C A^T + B = 0 (N3) and a read-out
c . dz has the two-sided spectral density S(w) = c^T (A - i w)^-1 B (A^T + i w)^-1 c (N4).
The LNA is evaluated at the parameters as given (N_m, N_c as counts): variances of counts
and forces are those of a system of that size.

Conventions (written once): ``psd`` is one-sided in unit^2/Hz, G(f) = 2 S(2 pi f), so that
int_0^inf G df = variance; the correlation time is tau = int_0^inf R(t) dt / R(0) =
G(0) / (4 var); the variance of a T-second mean is 2/T c^T (-A^-1) C c - 2/T^2 c^T A^-2 C c
(exact up to terms ~ e^(-|lambda_1| T), lambda_1 the slowest rate; the first term is
G(0) / (2 T)) (N5); short means use the exponential form with the same tau.

Public API: :func:`noise_analysis` ``(p, *, duration_s=None, resolution=None) ->``
:class:`NoiseResult` (``valid``, ``reason``, ``readouts`` of :class:`ReadoutNoise`,
``psd(f_hz)``, ``to_json()``). numpy/scipy only.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.optimize import brentq
from scipy.sparse.linalg import splu

from mc_ros.core.labels import Phase
from mc_ros.core.params import Params
from mc_ros.core.population.grid import (
    PopulationError,
    cell_average,
    motor_rates,
    source_vector,
    stall_extension,
)
from mc_ros.core.population.operators import Operators, steady_operators
from mc_ros.core.population.stability import pick_stable, stability
from mc_ros.core.population.steady import SteadyState, force_balance, steady_states

__all__ = [
    "noise_analysis",
    "NoiseResult",
    "ReadoutNoise",
    "READOUTS",
    "DEFAULT_RESOLUTION",
    "PEAK_MIN_HZ",
    "NoiseSystem",
    "noise_system",
]

#: read-outs and their units
READOUTS: dict[str, str] = {
    "n_m": "",
    "n_c": "",
    "x_c": "m",
    "y": "m",
    "traction": "N",
    "substrate_displacement": "m",
}
#: grid resolution of the noise analysis (docs/noise.md: S(f) converged to < 1e-3 there)
DEFAULT_RESOLUTION = 1.0
#: spectral peaks are searched above this frequency [Hz]
PEAK_MIN_HZ = 0.05
#: and below this one [Hz] (the node samples at 200 Hz)
PEAK_MAX_HZ = 100.0
#: points of the log-spaced frequency survey of the peak search
PEAK_SURVEY = 64
#: points of the local refinement around a peak
PEAK_LOCAL = 20
_REPORTED = (PopulationError, np.linalg.LinAlgError, ValueError, ArithmeticError, RuntimeError)


@dataclass
class ReadoutNoise:
    """Stationary fluctuations of one read-out (SI units: counts, m, N)."""

    name: str
    unit: str
    mean: float
    std: float
    cv: float | None  #: std / |mean| (None for a zero mean)
    correlation_time_s: float  #: int_0^inf R(t) dt / R(0) (N5)
    psd_peak_hz: float | None  #: the largest local maximum of G(f) above 0.05 Hz, or None
    psd_peak_q: float | None  #: its quality factor f_peak / full width at half maximum
    psd_zero: float  #: G(0), one-sided [unit^2/Hz]
    mean_var_1: float = field(repr=False, default=0.0)  #: c^T (-A^-1) C c [unit^2 s]
    mean_var_2: float = field(repr=False, default=0.0)  #: c^T A^-2 C c [unit^2 s^2]
    se_mean_s: float | None = None  #: se_of_mean(duration_s) if a duration was given

    def se_of_mean(self, duration_s: float) -> float:
        """Standard error of the mean over ``duration_s`` seconds of the stationary process:
        N5, 2/T a1 - 2/T^2 a2 (about sqrt(G(0) / (2 T))), for T >= 10 sqrt(a2 / var);
        for shorter T the exponential-correlation value with the same correlation time tau,
        var 2 tau/T [1 - tau/T (1 - e^(-T/tau))] (-> std as T -> 0)."""
        T = float(duration_s)
        if not (math.isfinite(T) and T > 0):
            raise ValueError(f"duration_s = {duration_s!r} must be > 0 s")
        var = self.std**2
        if var <= 0:
            return 0.0
        if T >= 10.0 * math.sqrt(max(self.mean_var_2, 0.0) / var):
            v = 2.0 / T * self.mean_var_1 - 2.0 / T**2 * self.mean_var_2
        else:
            u = self.correlation_time_s / T
            v = var * 2.0 * u * (1.0 - u * (-math.expm1(-1.0 / u))) if u > 0 else 0.0
        return math.sqrt(min(max(v, 0.0), var))

    def to_json(self) -> dict[str, Any]:
        return {
            "mean": self.mean,
            "std": self.std,
            "cv": self.cv,
            "correlation_time_s": self.correlation_time_s,
            "psd_peak_hz": self.psd_peak_hz,
            "psd_peak_q": self.psd_peak_q,
            "psd_zero": self.psd_zero,
            "se_mean_s": self.se_mean_s,
        }


@dataclass
class NoiseSystem:
    """The linearised system (N1, N2) on one grid: A = S + U W^T (S sparse, U, W of rank 3),
    B = Bs + theta u u^T (Bs sparse), read-out vectors (rows of ``Cr``) and the means."""

    p: Params
    ops: Operators
    V: float
    S: sp.csc_matrix
    U: np.ndarray
    W: np.ndarray
    Bs: sp.csr_matrix
    theta: float  #: 2 kBT / Gamma [m^2/s]
    u: np.ndarray
    names: tuple[str, ...]
    Cr: np.ndarray  #: read-out vectors, one row each
    means: np.ndarray

    @property
    def n(self) -> int:
        return int(self.S.shape[0])

    def dense(self) -> tuple[np.ndarray, np.ndarray]:
        A = self.S.toarray() + self.U @ self.W.T
        B = self.Bs.toarray() + self.theta * np.outer(self.u, self.u)
        return A, B

    def covariance(self) -> np.ndarray:
        """C of A C + C A^T + B = 0 (N3; Bartels-Stewart, dense)."""
        A, B = self.dense()
        return sla.solve_continuous_lyapunov(A, -B)

    def psd(self, f_hz: np.ndarray) -> np.ndarray:
        """One-sided G(f) [unit^2/Hz] of every read-out (columns) at ``f_hz`` (rows), by one
        sparse LU of S^T + i w per frequency and a rank-3 Woodbury correction (N4)."""
        f = np.atleast_1d(np.asarray(f_hz, float))
        n = self.n
        ST = self.S.T.tocsc().astype(complex)
        eye = sp.identity(n, format="csc", dtype=complex)
        Wc, Uc = self.W.astype(complex), self.U.astype(complex)
        Cm = self.Cr.T.astype(complex)
        out = np.zeros((f.size, Cm.shape[1]))
        for k, fk in enumerate(f):
            lu = splu((ST + (2j * math.pi * fk) * eye).tocsc())
            AiW = lu.solve(Wc)
            cap = np.eye(Uc.shape[1]) + Uc.T @ AiW
            y = lu.solve(Cm)
            r = y - AiW @ np.linalg.solve(cap, Uc.T @ y)
            quad = np.real(np.sum(r.conj() * (self.Bs @ r), axis=0))
            out[k] = 2.0 * (quad + self.theta * np.abs(self.u @ r) ** 2)
        return out

    def solve_A(self, b: np.ndarray) -> np.ndarray:
        """A^-1 b (sparse LU of S + Woodbury)."""
        lu = splu(self.S.tocsc())
        AiU = lu.solve(self.U)
        cap = np.eye(self.U.shape[1]) + self.W.T @ AiU
        y = lu.solve(b)
        return y - AiU @ np.linalg.solve(cap, self.W.T @ y)


def _rates(p: Params, ops: Operators):
    return cell_average(lambda y: motor_rates(p, y), ops.gm.faces, [0.0, stall_extension(p)])


def noise_system(p: Params, V: float, m: np.ndarray, c: np.ndarray, ops: Operators) -> NoiseSystem:
    """A, B (N1, N2) and the read-outs at the steady state (V, motor masses m, clutch masses
    c) on the grid of ``ops`` (k_off > 0, V < 0)."""
    gm, gc = ops.gm, ops.gc
    assert gc is not None and ops.kc is not None
    nm, nc = gm.n, gc.n
    n = nm + nc
    Dm, Dc = ops.D("m", -1), ops.D("c", -1)
    S = sp.bmat([[V * Dm + ops.Rm, None], [None, V * Dc - sp.diags(ops.kc)]]).tocsc()
    em, ec = source_vector(gm, V), source_vector(gc, V)
    U = np.zeros((n, 3))
    W = np.zeros((n, 3))
    U[:nm, 0] = -p.omega_a * em
    W[:nm, 0] = 1.0
    U[nm:, 1] = -p.k_on * ec
    W[nm:, 1] = 1.0
    u = np.concatenate([Dm @ m, Dc @ c])
    U[:, 2] = u
    W[:, 2] = np.concatenate([-p.kappa_m * ops.ym, -p.kappa_c * ops.xm]) / p.Gamma
    # channels (N2): jump nu, rate r; B += r nu nu^T
    fwd, back, det = _rates(p, ops)
    M = int(np.nonzero(gm.jump)[0][1])
    rows: list[np.ndarray] = []
    cols: list[np.ndarray] = []
    vals: list[np.ndarray] = []

    def add(i, j, v):
        rows.append(np.asarray(i))
        cols.append(np.asarray(j))
        vals.append(np.asarray(v, float))

    j = np.arange(nm)
    add(j, j, det * m)  # motor detachment: nu = -e_j
    for rate, off in ((fwd, M), (back, -M)):  # steps: nu = e_(j+-M) - e_j (or -e_j off grid)
        r = rate * m
        t = j + off
        ok = (t >= 0) & (t < nm)
        add(j, j, r)
        add(t[ok], t[ok], r[ok])
        add(j[ok], t[ok], -r[ok])
        add(t[ok], j[ok], -r[ok])
    jc = np.arange(nc)
    add(nm + jc, nm + jc, ops.kc * c)  # clutch detachment
    n_m0, n_c0 = float(m.sum()), float(c.sum())
    for e, rate, off in (
        (em, p.omega_a * (p.N_m - n_m0), 0),
        (ec, p.k_on * (p.N_c - n_c0), nm),
    ):  # binding: nu = e (the cell downstream of the binding face)
        for a in np.nonzero(e)[0]:
            for b in np.nonzero(e)[0]:
                add([off + a], [off + b], [rate * e[a] * e[b]])
    Bs = sp.csr_matrix(
        (
            np.concatenate([v.ravel() for v in vals]),
            (np.concatenate([r.ravel() for r in rows]), np.concatenate([q.ravel() for q in cols])),
        ),
        shape=(n, n),
    )
    # read-outs, linearised about the steady state (x_c, y are ratios)
    Sx, Ym = float(ops.xm @ c), float(ops.ym @ m)
    zm, zc = np.zeros(nm), np.zeros(nc)
    trac = np.concatenate([zm, p.kappa_c * ops.xm])
    vecs = {
        "n_m": np.concatenate([np.ones(nm), zc]),
        "n_c": np.concatenate([zm, np.ones(nc)]),
        "x_c": np.concatenate([zm, (ops.xm - Sx / n_c0) / n_c0]),
        "y": np.concatenate([(ops.ym - Ym / n_m0) / n_m0, zc]),
        "traction": trac,
        "substrate_displacement": trac / p.k_s,
    }
    means = {
        "n_m": n_m0,
        "n_c": n_c0,
        "x_c": Sx / n_c0,
        "y": Ym / n_m0,
        "traction": p.kappa_c * Sx,
        "substrate_displacement": p.kappa_c * Sx / p.k_s,
    }
    names = tuple(READOUTS)
    return NoiseSystem(
        p,
        ops,
        V,
        S,
        U,
        W,
        Bs,
        2.0 * p.kBT / p.Gamma,
        u,
        names,
        np.array([vecs[k] for k in names]),
        np.array([means[k] for k in names]),
    )


def system_at(p: Params, ss: SteadyState, resolution: float) -> NoiseSystem:
    """The linearised system about ``ss`` on the steady-state grid of ``resolution``: the
    steady state's own grid if it has that resolution, else a grid fitted to its V with the
    root of the force balance (P6) solved again on it."""
    st = ss._state
    V = float(st["V"])
    if abs(st.get("res", 1.0) - resolution) < 1e-12:
        return noise_system(p, V, st["m"], st["c"], st["ops"])
    ops = steady_operators(p, 1.05 * 1.2 * V, resolution)

    def G(v: float) -> float:
        return float(force_balance(p, ops, v))

    lo, hi = 1.2 * V, V / 1.2
    if np.sign(G(lo)) != np.sign(G(hi)):
        V = brentq(G, lo, hi, xtol=1e-10 * abs(V), rtol=1e-12)
    _, m, c = force_balance(p, ops, V, full=True)
    return noise_system(p, V, m, c, ops)


def _peaks(sysn: NoiseSystem, f: np.ndarray, G: np.ndarray) -> list[tuple]:
    """(f_peak, Q) per read-out: the largest local maximum of G above PEAK_MIN_HZ on the
    survey grid f, refined on a fine local grid (parabola in log f); Q = f_peak / FWHM with
    the half-maximum points interpolated in log f (a side that does not fall to half counts
    twice the other side's half width; neither: Q None)."""
    ks: list[int | None] = []
    for i in range(G.shape[1]):
        g = G[:, i]
        inner = np.nonzero((g[1:-1] > g[:-2]) & (g[1:-1] >= g[2:]))[0] + 1
        ks.append(int(inner[np.argmax(g[inner])]) if inner.size else None)
    extra_f = [
        np.geomspace(f[max(k - 2, 0)], f[min(k + 2, len(f) - 1)], PEAK_LOCAL)
        for k in sorted({k for k in ks if k is not None})
    ]
    if extra_f:
        fe = np.concatenate(extra_f)
        Ge = sysn.psd(fe)
        order = np.argsort(np.concatenate([f, fe]))
        fa, Ga = np.concatenate([f, fe])[order], np.concatenate([G, Ge])[order]
    else:
        fa, Ga = f, G
    out: list[tuple] = []
    for i, k0 in enumerate(ks):
        if k0 is None:
            out.append((None, None))
            continue
        g = Ga[:, i]
        lf = np.log(fa)
        near = np.abs(lf - math.log(f[k0])) <= (math.log(f[1]) - math.log(f[0])) * 2.01
        cand = np.nonzero(near)[0]
        k = int(cand[np.argmax(g[cand])])
        fp, gp = float(fa[k]), float(g[k])
        if 0 < k < len(fa) - 1:
            x0, x1, x2 = lf[k - 1 : k + 2]
            y0, y1, y2 = g[k - 1 : k + 2]
            den = (x0 - x1) * (x0 - x2) * (x1 - x2)
            a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / den
            b = (x2**2 * (y0 - y1) + x1**2 * (y2 - y0) + x0**2 * (y1 - y2)) / den
            if a < 0:
                xv = -b / (2 * a)
                if x0 < xv < x2:
                    fp = math.exp(xv)
        half = 0.5 * gp

        def edge(idx, g=g, k=k, lf=lf, half=half):
            prev = k
            for j in idx:
                if g[j] < half:
                    t = (half - g[j]) / (g[prev] - g[j])
                    return math.exp(lf[j] + t * (lf[prev] - lf[j]))
                prev = j
            return None

        f_lo = edge(range(k - 1, -1, -1))
        f_hi = edge(range(k + 1, len(fa)))
        if f_lo is None and f_hi is None:
            out.append((fp, None))
            continue
        width = (
            2 * (f_hi - fp) if f_lo is None else 2 * (fp - f_lo) if f_hi is None else f_hi - f_lo
        )
        out.append((fp, fp / width if width > 0 else None))
    return out


@dataclass
class NoiseResult:
    """The linear-noise approximation at one parameter point (docs/noise.md).

    ``valid`` False (unstable steady state, V = 0, no steady state, ...) comes with
    ``reason`` and no read-outs. ``readouts`` maps n_m, n_c, x_c [m], y [m], traction [N],
    substrate_displacement [m] (traction / k_s, as the kernel reports it) to
    :class:`ReadoutNoise`. ``psd(f_hz)``: one-sided G(f) [unit^2/Hz] of every read-out."""

    valid: bool
    reason: str | None = None
    readouts: dict[str, ReadoutNoise] = field(default_factory=dict)
    duration_s: float | None = None
    resolution: float = DEFAULT_RESOLUTION
    phase: str | None = None
    note: str | None = None
    lyapunov_residual: float | None = None  #: ||A C + C A^T + B|| / ||B|| (Frobenius)
    system: NoiseSystem | None = field(default=None, repr=False)

    def psd(self, f_hz: np.ndarray) -> dict[str, np.ndarray]:
        """One-sided power spectral density [unit^2/Hz] of every read-out at ``f_hz`` [Hz]."""
        if not self.valid or self.system is None:
            raise PopulationError(f"no noise analysis: {self.reason}")
        G = self.system.psd(np.asarray(f_hz, float))
        return {k: G[:, i] for i, k in enumerate(self.system.names)}

    def to_json(self) -> dict[str, Any] | None:
        """{read-out: {mean, std, cv, correlation_time_s, psd_peak_hz, psd_peak_q, psd_zero,
        se_mean_s}} (SI units), or None when not valid."""
        if not self.valid:
            return None
        return {k: r.to_json() for k, r in self.readouts.items()}


def _invalid(reason: str, phase: str | None = None) -> NoiseResult:
    return NoiseResult(valid=False, reason=reason, phase=phase)


def noise_analysis(
    p: Params, *, duration_s: float | None = None, resolution: float | None = None
) -> NoiseResult:
    """The LNA about the stable steady state of ``p`` (N_m, N_c as counts). Never raises for
    model input: an unstable point, V = 0 (k_off = 0 or no motors) or no steady state gives
    ``valid=False`` with ``reason``. ``duration_s``: fill ``se_mean_s`` (N5)."""
    res = DEFAULT_RESOLUTION if resolution is None else float(resolution)
    if not (math.isfinite(res) and res > 0):
        raise PopulationError(f"resolution = {resolution!r} must be > 0")
    if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0):
        raise PopulationError(f"duration_s = {duration_s!r} must be > 0 s")
    if p.N_m == 0:
        return _invalid(
            "N_m = 0: no motors, the filament rests (V = 0), where the rates are not differentiable"
        )
    if p.k_off == 0:
        return _invalid(
            "k_off = 0: the steady state sits at V = 0, where the rates are not "
            "differentiable; it is unstable and the kernel cycles (no stationary noise)"
        )
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sss = steady_states(p)
            for s in sss:
                stability(p, s)
            if not sss:
                return _invalid("no root of the force balance (P6): no steady state")
            ss = pick_stable(sss)
            phase = str(ss.phase)
            if ss.phase not in (Phase.S, Phase.SS):
                return _invalid(
                    f"no stable steady state (phase {phase}): the fluctuations grow into a "
                    "limit cycle, which the linear-noise approximation does not describe",
                    phase,
                )
            if not ss.filament_velocity < 0 or "c" not in ss._state:
                return _invalid("V = 0: the rates are not differentiable there", phase)
            sysn = system_at(p, ss, res)
            out = _analyse_system(sysn, duration_s)
    except _REPORTED as exc:
        return _invalid(str(exc))
    out.phase = phase
    out.resolution = res
    if p.compliant_substrate:
        out.note = (
            "compliant_substrate = true: the population model is for a rigid substrate; "
            "substrate_displacement is traction / k_s"
        )
    return out


def _analyse_system(sysn: NoiseSystem, duration_s: float | None) -> NoiseResult:
    A, B = sysn.dense()
    C = sla.solve_continuous_lyapunov(A, -B)
    resid = float(np.linalg.norm(A @ C + C @ A.T + B) / np.linalg.norm(B))
    Cc = C @ sysn.Cr.T  # columns C c
    var = np.einsum("ij,ji->i", sysn.Cr, Cc)
    a1 = -np.einsum("ij,ji->i", sysn.Cr, sysn.solve_A(Cc))
    a2 = np.einsum("ij,ji->i", sysn.Cr, sysn.solve_A(sysn.solve_A(Cc)))
    f = np.geomspace(PEAK_MIN_HZ, PEAK_MAX_HZ, PEAK_SURVEY)
    G = sysn.psd(f)
    peaks = _peaks(sysn, f, G)
    readouts: dict[str, ReadoutNoise] = {}
    for i, name in enumerate(sysn.names):
        mean, v = float(sysn.means[i]), max(float(var[i]), 0.0)
        std = math.sqrt(v)
        g0 = 4.0 * float(a1[i])  # G(0) = 2 S(0) = 4 c^T (-A^-1) C c
        fp, q = peaks[i]
        r = ReadoutNoise(
            name=name,
            unit=READOUTS[name],
            mean=mean,
            std=std,
            cv=std / abs(mean) if mean != 0 else None,
            correlation_time_s=float(a1[i]) / v if v > 0 else 0.0,
            psd_peak_hz=fp,
            psd_peak_q=q,
            psd_zero=g0,
            mean_var_1=float(a1[i]),
            mean_var_2=float(a2[i]),
        )
        if duration_s is not None:
            r.se_mean_s = r.se_of_mean(duration_s)
        readouts[name] = r
    return NoiseResult(
        valid=True, readouts=readouts, duration_s=duration_s, lyapunov_residual=resid, system=sysn
    )
