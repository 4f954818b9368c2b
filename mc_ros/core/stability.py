"""Linear stability of a fixed point: the Jacobian (Appendix B; Appendix D for k_off = 0), the
characteristic polynomial's coefficients, its discriminant and Hopf function, eigenvalues and
the phase (S, SS, US, U) of one parameter point (:func:`analyse`).

Dimensionless (Appendix A) and vectorised like :mod:`mc_ros.core.equations`. Phase codes are
0 S, 1 SS, 2 US, 3 U, the order of :data:`PHASES`. No ROS import here.

Length: a little over the house limit of ~400 lines since the formatting pass (the Jacobian,
its characteristic polynomial and the phase are one derivation; the parameter scans are
already in :mod:`mc_ros.core.parameter_scan`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mc_ros.core.fixed_points import FixedPoint, fixed_point, n_c0_branches, n_m0, saddle_node_N_c
from mc_ros.core.labels import Phase
from mc_ros.core.limits import capped_exp as _exp
from mc_ros.core.params import Dimensionless, Params

__all__ = [
    "Phase",
    "PHASES",
    "PHASE_NAMES",
    "jacobian",
    "jacobian_koff0",
    "coefficients",
    "coefficients_closed_form",
    "coefficients_koff0",
    "coefficients_koff0_closed_form",
    "discriminant",
    "discriminant_cubic",
    "hopf_function",
    "hopf_function_koff0",
    "hopf_frequency",
    "eigenvalues",
    "classify_eigenvalues",
    "routh_unstable_count",
    "phase_codes",
    "phase_codes_koff0",
    "StabilityResult",
    "analyse",
    "quartic_coefficients",
    "characteristic_coefficients",
]

#: Phases in the order of the paper's colour bar (the phase codes 0..3), with its colours.
PHASES: dict[str, str] = {
    Phase.S: "#440154",
    Phase.SS: "#33638D",
    Phase.US: "#29AF7F",
    Phase.U: "#FDE725",
}
#: Phase names indexed by phase code (a numpy array of plain strings).
PHASE_NAMES = np.array([str(p) for p in PHASES])


def jacobian(d: Dimensionless, fp: FixedPoint | None = None) -> np.ndarray:
    """Analytic Jacobian of :func:`mc_ros.core.equations.rhs` (linear force-velocity law) at a
    fixed point.

    Order ``(x_c, y, n_m, n_c)``; shape ``(..., 4, 4)``. The fixed point satisfies
    kappa_m y0 = f_s and -kappa_c x_c0 = n_m0 f_s / n_c0, which the entries use.
    """
    fp = fp if fp is not None else fixed_point(d)
    n, m = fp.n_c, fp.n_m
    E1 = _exp(d.f_s / d.f_d)
    with np.errstate(all="ignore"):
        E2 = _exp(m * d.f_s / (n * d.F_b))
        J13 = m * d.f_s / n  # d(dx/dt)/dn_c = -kappa_c x_c0
    shape = np.broadcast_shapes(np.shape(n), np.shape(d.v_u), np.shape(d.N_c))
    J = np.zeros(shape + (4, 4))
    J[..., 0, 0] = -n * d.kappa_c
    J[..., 0, 1] = -m * d.kappa_m
    J[..., 0, 2] = -d.f_s
    J[..., 0, 3] = J13
    J[..., 1, 0] = -n * d.kappa_c
    J[..., 1, 1] = -m * d.kappa_m - d.v_u * d.kappa_m / d.f_s
    J[..., 1, 2] = -d.f_s
    J[..., 1, 3] = J13
    J[..., 2, 1] = -m * d.kappa_m / d.f_d * E1
    J[..., 2, 2] = -d.omega - E1
    J[..., 3, 0] = d.k_off * n * d.kappa_c / d.F_b * E2
    J[..., 3, 3] = -d.k_on - d.k_off * E2
    if d.compliant_substrate:
        _in_series(J, d, n, fp.x_c)
    return J


def _in_series(J: np.ndarray, d: Dimensionless, n, x_c) -> None:
    """The compliant substrate's row of dx_c, in place (docs/substrate.md): at the fixed point
    V = 0 and dn_c = 0, so d(dx_c) = rho dV - kappa_c x_c0 / (k_s + n_c0 kappa_c) d(dn_c) with
    rho = k_s / (k_s + n_c0 kappa_c); the row of dy (v_m + V) and the rates are unchanged."""
    with np.errstate(all="ignore"):
        denom = d.k_s + n * d.kappa_c
        rho = d.k_s / denom
        c = d.kappa_c * x_c / denom
    J[..., 0, :] = (
        np.asarray(rho)[..., None] * J[..., 0, :] - np.asarray(c)[..., None] * J[..., 3, :]
    )


def jacobian_koff0(d: Dimensionless) -> np.ndarray:
    """Jacobian of the k_off = 0 system (Appendix D, epsilon = 1), order ``(x_c, y, n_m)``."""
    m = n_m0(d)
    E1 = _exp(d.f_s / d.f_d)
    shape = np.broadcast_shapes(np.shape(m), np.shape(d.v_u), np.shape(d.N_c))
    J = np.zeros(shape + (3, 3))
    J[..., 0, 0] = -d.N_c * d.kappa_c
    J[..., 0, 1] = -m * d.kappa_m
    J[..., 0, 2] = -d.f_s
    J[..., 1, 0] = -d.N_c * d.kappa_c
    J[..., 1, 1] = -m * d.kappa_m - d.v_u * d.kappa_m / d.f_s
    J[..., 1, 2] = -d.f_s
    J[..., 2, 1] = -m * d.kappa_m / d.f_d * E1
    J[..., 2, 2] = -d.omega - E1
    if d.compliant_substrate:  # n_c = N_c fixed: d(dx_c) = rho dV
        with np.errstate(all="ignore"):
            rho = d.k_s / (d.k_s + d.N_c * d.kappa_c)
        J[..., 0, :] = np.asarray(rho)[..., None] * J[..., 0, :]
    return J


def _det3(J, i, j, k):
    """Principal 3x3 minor of J on rows/columns (i, j, k)."""
    a = lambda r, c: J[..., r, c]  # noqa: E731
    return (
        a(i, i) * (a(j, j) * a(k, k) - a(j, k) * a(k, j))
        - a(i, j) * (a(j, i) * a(k, k) - a(j, k) * a(k, i))
        + a(i, k) * (a(j, i) * a(k, j) - a(j, j) * a(k, i))
    )


def quartic_coefficients(J: np.ndarray) -> tuple[np.ndarray, ...]:
    """(A, B, C, D) of det(lambda I - J) for 4x4 J by principal minors (fast, vectorised).

    A = -tr J, B = sum of 2x2 principal minors, C = -sum of 3x3 principal minors, D = det J.
    """
    a = lambda r, c: J[..., r, c]  # noqa: E731
    A = -(a(0, 0) + a(1, 1) + a(2, 2) + a(3, 3))
    B = sum(a(i, i) * a(j, j) - a(i, j) * a(j, i) for i in range(4) for j in range(i + 1, 4))
    C = -(_det3(J, 0, 1, 2) + _det3(J, 0, 1, 3) + _det3(J, 0, 2, 3) + _det3(J, 1, 2, 3))
    D = (
        a(0, 0) * _det3(J, 1, 2, 3)
        - a(0, 1) * _minor(J, 0, 1)
        + a(0, 2) * _minor(J, 0, 2)
        - a(0, 3) * _minor(J, 0, 3)
    )
    return A, B, C, D


def _minor(J, row, col):
    """Determinant of J without ``row`` and ``col`` (4x4 -> 3x3)."""
    rows = [r for r in range(4) if r != row]
    cols = [c for c in range(4) if c != col]
    a = lambda r, c: J[..., rows[r], cols[c]]  # noqa: E731
    return (
        a(0, 0) * (a(1, 1) * a(2, 2) - a(1, 2) * a(2, 1))
        - a(0, 1) * (a(1, 0) * a(2, 2) - a(1, 2) * a(2, 0))
        + a(0, 2) * (a(1, 0) * a(2, 1) - a(1, 1) * a(2, 0))
    )


def characteristic_coefficients(J: np.ndarray) -> tuple[np.ndarray, ...]:
    """Coefficients c_1..c_n of det(lambda I - J) = lambda^n + c_1 lambda^(n-1) + ... + c_n.

    Faddeev-LeVerrier recursion, vectorised over leading axes.
    """
    n = J.shape[-1]
    eye = np.broadcast_to(np.eye(n), J.shape)
    M = np.zeros_like(J)
    c_prev = np.ones(J.shape[:-2])
    out = []
    for k in range(1, n + 1):
        M = J @ M + c_prev[..., None, None] * eye
        c = -np.trace(J @ M, axis1=-2, axis2=-1) / k
        out.append(c)
        c_prev = c
    return tuple(out)


def coefficients(d: Dimensionless, fp: FixedPoint | None = None):
    """Quartic coefficients (A, B, C, D) of Eq. (eigen_quartic) from the analytic Jacobian."""
    return quartic_coefficients(jacobian(d, fp))


def coefficients_closed_form(d: Dimensionless, fp: FixedPoint | None = None):
    """(A, B, C, D) as printed in Appendix B (closed forms), for cross-checking."""
    fp = fp if fp is not None else fixed_point(d)
    n, m = fp.n_c, fp.n_m
    kon, koff, Fb, fd, fs = d.k_on, d.k_off, d.F_b, d.f_d, d.f_s
    kc, km, vu, w = d.kappa_c, d.kappa_m, d.v_u, d.omega
    E1 = _exp(fs / fd)
    with np.errstate(all="ignore"):
        E2 = _exp(m * fs / (n * Fb))
    E12 = E1 * E2
    A = kon + koff * E2 + n * kc + vu * km / fs + m * km + w + E1
    B = (
        E12 * Fb * fd * fs * koff
        + E1 * Fb * (fd * fs * (kon + n * kc) + fd * vu * km + (fd - fs) * fs * m * km)
        + E2 * fd * koff * (Fb * vu * km - fs**2 * m * kc + Fb * fs * (n * kc + m * km + w))
        + Fb
        * fd
        * (
            fs * w * (n * kc + m * km)
            + vu * km * (kon + n * kc + w)
            + fs * kon * (n * kc + m * km + w)
        )
    ) / (Fb * fd * fs)
    C = (
        E12 * koff * (Fb * km * ((fd - fs) * fs * m + fd * vu) - fd * fs * kc * (fs * m - Fb * n))
        + E1
        * Fb
        * (fd * vu * km * (kon + n * kc) + fd * fs * kon * (n * kc + m * km) - fs**2 * kon * m * km)
        + Fb
        * fd
        * (kon * n * vu * kc * km + vu * km * w * (kon + n * kc) + w * fs * kon * (n * kc + m * km))
        + E2
        * fd
        * koff
        * (Fb * km * w * (vu + fs * m) + kc * (Fb * n - fs * m) * (vu * km + fs * w))
    ) / (Fb * fd * fs)
    D = vu * kc * km / (fs * Fb) * (w + E1) * (n * kon * Fb + koff * E2 * (Fb * n - fs * m))
    return A, B, C, D


def coefficients_koff0(d: Dimensionless):
    """Cubic coefficients (A', B', C') of the k_off = 0 case from its Jacobian."""
    return characteristic_coefficients(jacobian_koff0(d))


def coefficients_koff0_closed_form(d: Dimensionless, epsilon: float = 1.0):
    """(A', B', C') as printed in Appendix D; they match the Jacobian for epsilon = 1."""
    m = n_m0(d)
    E1 = _exp(d.f_s / d.f_d)
    kc, km, vu, fs, Nc, e2 = d.kappa_c, d.kappa_m, d.v_u, d.f_s, d.N_c, epsilon**2
    A = d.omega + E1 + (Nc * kc + m * km) / e2 + vu * km / fs
    B = (
        vu * km * Nc * kc / (fs * e2)
        + (d.omega + E1) * (vu * km / fs + Nc * kc / e2 + m * km / e2)
        - fs * m * km / (e2 * d.f_d) * E1
    )
    C = vu * km * Nc * kc / (fs * e2) * (d.omega + E1)
    return A, B, C


def discriminant(A, B, C, D):
    """Discriminant of lambda^4 + A lambda^3 + B lambda^2 + C lambda + D.

    Eq. (pbnosp), the node/spiral boundary, is exactly ``discriminant == 0`` (its left side
    minus its right side equals minus this discriminant).
    """
    return (
        256 * D**3
        - 192 * A * C * D**2
        - 128 * B**2 * D**2
        + 144 * B * C**2 * D
        - 27 * C**4
        + 144 * A**2 * B * D**2
        - 6 * A**2 * C**2 * D
        - 80 * A * B**2 * C * D
        + 18 * A * B * C**3
        + 16 * B**4 * D
        - 4 * B**3 * C**2
        - 27 * A**4 * D**2
        + 18 * A**3 * B * C * D
        - 4 * A**3 * C**3
        - 4 * A**2 * B**3 * D
        + A**2 * B**2 * C**2
    )


def discriminant_cubic(A, B, C):
    """Discriminant of lambda^3 + A lambda^2 + B lambda + C (node/spiral boundary, k_off = 0)."""
    return 18 * A * B * C - 4 * A**3 * C + A**2 * B**2 - 4 * B**3 - 27 * C**2


def hopf_function(A, B, C, D):
    """Routh-Hurwitz Hopf function ABC - A^2 D - C^2: zero on Eq. (pbhopf), > 0 stable spiral."""
    return A * B * C - A**2 * D - C**2


def hopf_function_koff0(A, B, C):
    """A'B' - C' for the cubic: zero on the k_off = 0 Hopf line, > 0 when stable."""
    return A * B - C


def hopf_frequency(A, C, omega_d0: float = 1.0):
    """Hopf frequency sqrt(C/A) (per tau) times omega_d0 / (2 pi): Hz when omega_d0 is in 1/s."""
    with np.errstate(invalid="ignore"):
        return np.sqrt(C / A) * omega_d0 / (2 * np.pi)


# ---------------------------------------------------------------------------------------------
# Eigenvalues and phases
# ---------------------------------------------------------------------------------------------


def eigenvalues(J: np.ndarray) -> np.ndarray:
    """Eigenvalues of (stacks of) Jacobians, NaN where the Jacobian is not finite."""
    finite = np.all(np.isfinite(J), axis=(-2, -1))
    safe = np.where(finite[..., None, None], J, 0.0)
    ev = np.linalg.eigvals(safe)
    return np.where(finite[..., None], ev, np.nan + 0j)


def classify_eigenvalues(ev: np.ndarray, exists=True) -> np.ndarray:
    """Phase codes from eigenvalues: 0 S, 1 SS, 2 US, 3 U (see :data:`PHASES`).

    S: all eigenvalues real and negative. SS: stable with a complex pair. US: the only
    eigenvalues with positive real part are a complex pair. U: a positive real eigenvalue,
    or no fixed point (``exists`` False).
    """
    scale = np.max(np.abs(ev), axis=-1, keepdims=True)
    scale = np.where(np.isfinite(scale) & (scale > 0), scale, 1.0)
    is_complex = np.abs(ev.imag) > 1e-10 * scale
    unstable = ev.real > 0
    real_unstable = np.any(unstable & ~is_complex, axis=-1)
    complex_unstable = np.any(unstable & is_complex, axis=-1)
    any_complex = np.any(is_complex, axis=-1)
    code = np.where(real_unstable, 3, np.where(complex_unstable, 2, np.where(any_complex, 1, 0)))
    bad = ~np.asarray(exists, dtype=bool) | ~np.all(np.isfinite(ev), axis=-1)
    return np.where(bad, 3, code)


def routh_unstable_count(A, B, C, D):
    """Number of roots with positive real part of the quartic, by the Routh array.

    First column (1, A, b1, c1, D) with b1 = B - C/A and c1 = C - A D / b1; the count is the
    number of sign changes (Routh-Hurwitz; stability iff A, b1, c1, D > 0, i.e. ABC > A^2 D + C^2).
    """
    with np.errstate(all="ignore"):
        b1 = B - C / A
        c1 = C - A * D / b1
    col = [np.ones_like(A), A, b1, c1, D]
    return sum((np.sign(col[i]) * np.sign(col[i + 1]) < 0).astype(int) for i in range(4))


def phase_codes(A, B, C, D, exists, J=None):
    """Phase codes (0 S, 1 SS, 2 US, 3 U) from the quartic coefficients, vectorised.

    Stable points (Routh count 0) are S when all four roots are real (discriminant > 0 with
    the depressed-quartic conditions P < 0 and D2 < 0) and SS otherwise. Unstable points are
    split into US / U by their eigenvalues (``J`` needed), computed only for those points.
    """
    A, B, C, D = np.broadcast_arrays(*(np.asarray(c, dtype=float) for c in (A, B, C, D)))
    exists = np.broadcast_to(np.asarray(exists, dtype=bool), A.shape)
    delta = discriminant(A, B, C, D)
    P = 8 * B - 3 * A**2
    D2 = 64 * D - 16 * B**2 + 16 * A**2 * B - 16 * A * C - 3 * A**4
    four_real = (delta > 0) & (P < 0) & (D2 < 0)
    n_rhp = routh_unstable_count(A, B, C, D)
    finite = np.isfinite(A) & np.isfinite(B) & np.isfinite(C) & np.isfinite(D)
    code = np.where(four_real, 0, 1)
    unstable = (n_rhp > 0) & exists & finite
    if np.any(unstable):
        if J is None:
            raise ValueError("phase_codes needs the Jacobian J to split unstable points")
        code = code.copy()
        code[unstable] = classify_eigenvalues(eigenvalues(J[unstable]))
    return np.where(exists & finite, code, 3)


def phase_codes_koff0(A, B, C, J):
    """Phase codes for the k_off = 0 cubic: stable iff A', C' > 0 and A'B' > C'; complex roots
    iff the cubic discriminant < 0; unstable points split by their eigenvalues."""
    stable = (A > 0) & (C > 0) & (A * B - C > 0)
    cplx = discriminant_cubic(A, B, C) < 0
    code = np.where(cplx, 1, 0)
    uns = ~stable & np.isfinite(A)
    if np.any(uns):
        code = code.copy()
        code[uns] = classify_eigenvalues(eigenvalues(J[uns]))
    return np.where(np.isfinite(A), code, 3)


@dataclass(frozen=True)
class StabilityResult:
    """Linear stability of the stable-branch fixed point of one parameter point."""

    params: Params
    fixed_point_exists: bool
    fixed_point: dict | None  #: SI: x_c [m], y [m], n_m, n_c
    unstable_branch_n_c: float | None
    coefficients: dict  #: A, B, C, D (dimensionless)
    coefficients_closed_form: dict
    eigenvalues_per_s: list  #: [re, im] in 1/s
    phase: Phase
    oscillation_frequency_hz: float | None
    hopf_frequency_hz: float | None
    saddle_node_N_c: float


def _clutches_only(p: Params, d: Dimensionless, sn: float) -> StabilityResult:
    """N_m = 0: no motor pulls, so Appendix A reduces to the clutches (Eqs. xcdyn, ncdyn with
    n_m = 0): x_c relaxes at rate n_c kappa_c (dimensionless) to 0 and n_c at k_on + k_off to
    N_c k_on / (k_on + k_off). A stable node; y (the mean extension of attached motors) is
    undefined and reported as 0, the simulators' value with no motor attached. The quartic
    does not apply (its coefficients are None)."""
    n_c = d.N_c * d.k_on / (d.k_on + d.k_off)
    rates = sorted([-n_c * d.kappa_c, -(d.k_on + d.k_off)], reverse=True)
    nan = {k: None for k in "ABCD"}
    return StabilityResult(
        params=p,
        fixed_point_exists=True,
        fixed_point={"x_c": 0.0, "y": 0.0, "n_m": 0.0, "n_c": float(n_c)},
        unstable_branch_n_c=None,
        coefficients=nan,
        coefficients_closed_form=nan,
        eigenvalues_per_s=[[float(r * p.omega_d0), 0.0] for r in rates],
        phase=Phase.S,
        oscillation_frequency_hz=None,
        hopf_frequency_hz=None,
        saddle_node_N_c=sn,
    )


def analyse(p: Params) -> StabilityResult:
    """Fixed point, coefficients, eigenvalues and phase of ``p`` (stable branch)."""
    d = p.dimensionless()
    sn = float(saddle_node_N_c(d))
    if p.N_m == 0:
        return _clutches_only(p, d, sn)
    fp = fixed_point(d)
    exists = bool(fp.exists)
    _, unstable_n, _ = n_c0_branches(d)
    if not exists:
        nan = {k: None for k in "ABCD"}
        return StabilityResult(p, False, None, None, nan, nan, [], Phase.U, None, None, sn)
    A, B, C, D = (float(c) for c in coefficients(d, fp))
    # Appendix B's closed forms are those of the rigid substrate
    Acf, Bcf, Ccf, Dcf = (
        (None,) * 4
        if p.compliant_substrate
        else (float(c) for c in coefficients_closed_form(d, fp))
    )
    ev = eigenvalues(jacobian(d, fp))
    phase = Phase(PHASE_NAMES[classify_eigenvalues(ev)])
    ev_s = ev * p.omega_d0
    order = np.argsort(-ev_s.real)
    ev_s = ev_s[order]
    cplx = ev_s[np.abs(ev_s.imag) > 1e-10 * np.max(np.abs(ev_s))]
    osc = float(np.max(np.abs(cplx.imag)) / (2 * np.pi)) if cplx.size else None
    hf = float(hopf_frequency(A, C, p.omega_d0)) if C > 0 else None
    fixed = {
        "x_c": float(fp.x_c) * d.l0,
        "y": float(fp.y) * d.l0,
        "n_m": float(fp.n_m),
        "n_c": float(fp.n_c),
    }
    un = float(unstable_n) if np.isfinite(unstable_n) else None
    return StabilityResult(
        params=p,
        fixed_point_exists=True,
        fixed_point=fixed,
        unstable_branch_n_c=un,
        coefficients={"A": A, "B": B, "C": C, "D": D},
        coefficients_closed_form={"A": Acf, "B": Bcf, "C": Ccf, "D": Dcf},
        eigenvalues_per_s=[[float(e.real), float(e.imag)] for e in ev_s],
        phase=phase,
        oscillation_frequency_hz=osc,
        hopf_frequency_hz=hf,
        saddle_node_N_c=sn,
    )
