"""Numba kernel of the paper's per-molecule stochastic motor-clutch model (no ROS import).

The model (Methods, "Stochastic simulation of motor-clutch system"; docs/kernel.md gives it
equation by equation):

* ``N_m`` motors, free or attached. A free motor attaches at rate ``omega_a`` with extension
  ``y_i = 0``. An attached motor steps ``y_i -> y_i + sigma`` at rate ``v_m(kappa_m y_i)/sigma``
  below stall (Eq. 2: ``v_u`` for f <= 0, ``v_u (1 - f/f_s)`` for 0 < f <= f_s) and
  ``y_i -> y_i - sigma`` at rate ``v_b/sigma`` above stall (``v_b`` is a magnitude); it
  detaches at ``omega_d0 exp(kappa_m |y_i| / f_d)``.
* ``N_c`` clutches, free or attached. A free clutch attaches at ``k_on`` with ``x_i = 0``; an
  attached one detaches at ``k_off exp(kappa_c |x_i| / F_b)``.
* The filament position X: ``Gamma dX = F dt + sqrt(2 Gamma kBT) dW`` with
  ``F = -sum kappa_m y_i - sum kappa_c x_i``; every attached ``y_i`` and ``x_i`` moves by dX.

Algorithm (event-driven, exact; docs/kernel.md, "Algorithm"). Between two events the set of
attached molecules is fixed, so the filament is an Ornstein-Uhlenbeck process with stiffness
``K = n_m kappa_m + n_c kappa_c`` and is advanced *exactly* to any time::

    u(dt) = (F/K) (1 - a) + sqrt(kBT/K (1 - a^2)) xi,   a = exp(-K dt / Gamma)
    u(dt) = sqrt(2 kBT dt / Gamma) xi                      (K = 0)

The extension-dependent step and detachment rates are simulated by thinning: candidates come
from a Poisson process at an upper bound of the total rate, valid while the filament stays
within its reach R of where the bound started (thermal displacement within 8 standard
deviations over the bound's horizon ``max_step``: failure < 3e-15 per bound); at a candidate
the filament is moved exactly to that time, a molecule is chosen in proportion to its bound
and the candidate accepted with probability (true rate) / (bound). No rate is ever frozen:
``max_step`` only sets how long a bound is used before it is rebuilt (speed, not accuracy).
A bound is rebuilt after every event, at every sample time and at the end of its horizon.

Molecules are identical, so attached molecules are stored compactly: the first ``n_m`` entries
of ``bm`` are the anchors of the attached motors (``y_i = X - bm[i]``), likewise ``ac`` for
clutches (``x_i = Z - ac[j]``). Moving the filament is then O(1) (the force is a sum of
anchors), a candidate is O(1) plus the choice of its motor, a new bound one pass over the
attached motors. The filament coordinate is re-based (anchors shifted by X, X -> 0, which
leaves every ``X - b`` bit-identical) whenever |X| > 100 nm (or |X| kappa / force-scale > 50)
so that precision never degrades.

Exponents of the load-dependent rates are clipped at :data:`EXP_CAP`
(:data:`mc_ros.core.limits.KERNEL_EXP_CAP`: a lifetime below 1e-20 s, i.e. immediate rupture),
so runaway extensions give finite numbers: the molecule ruptures at its next candidate and,
for clutches, rebinds later at zero extension.

Parameters and state travel in flat arrays (``par``, ``ist``, ``fst``, rows of ``out``) whose
slots are named once in :mod:`mc_ros.sim.layout`; the numba code indexes them with those names.

The compiled kernel is cached (``cache=True``) and numba freezes the module's globals into it,
but keys the cache on this file only: a changed constant imported from another module
(:data:`EXP_CAP`, the layout) would leave a stale kernel. :func:`pack_params` and
:func:`new_state` (one of which precedes every run) first compare, once per process, the
constants compiled into the cache with the current ones and recompile on a mismatch
(:func:`_refresh_stale_cache`).

Random numbers come from a ``numpy.random.Generator`` passed in, whose ``bit_generator.state``
is saved and restored by :mod:`mc_ros.sim` for exact reproduction.

This module is longer than the house limit of ~400 lines because :func:`run_segments` is one
function of ~350 lines: the event loop (rate bound, candidate time, filament move, thinning,
re-base) shares some forty local variables (counts, total rates, event counters, integrals),
which numba helpers would have to take and return one by one; it reads best, and is checked
bit for bit (test_kernel_exact, test_budget), as one body.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Cap on the exponents kappa |extension| / force-scale of the detachment rates (why 50:
#: :mod:`mc_ros.core.limits`).
from mc_ros.core.limits import KERNEL_EXP_CAP as EXP_CAP
from mc_ros.core.limits import KERNEL_RATE_MAX as RATE_MAX
from mc_ros.sim.layout import (
    FST,
    FST_INT_F_CLUTCH,
    FST_INT_F_MOTOR,
    FST_TIME,
    FST_TIME_NO_CLUTCH,
    FST_WIN_LEFT,
    FST_WIN_X,
    FST_WIN_Z,
    FST_X,
    FST_X_OFFSET,
    FST_Z,
    IST,
    IST_BOUND_EXCEEDED,
    IST_CLIPPED,
    IST_CLUTCH_ATTACH,
    IST_CLUTCH_DETACH,
    IST_MOTOR_ATTACH,
    IST_MOTOR_DETACH,
    IST_N_C,
    IST_N_C_TOTAL,
    IST_N_M,
    IST_N_M_TOTAL,
    IST_STEP_BACK,
    IST_STEP_FORWARD,
    IST_STOPS,
    LAYOUT,
    OUT,
    OUT_FILAMENT_POSITION,
    OUT_N_C,
    OUT_N_M,
    OUT_TRACTION,
    OUT_X_C,
    OUT_Y,
    PAR,
    PAR_CLAMPED,
    PAR_COMPLIANT,
    PAR_F_B,
    PAR_F_D,
    PAR_F_S,
    PAR_GAMMA,
    PAR_K_OFF,
    PAR_K_ON,
    PAR_K_S,
    PAR_KAPPA_C,
    PAR_KAPPA_M,
    PAR_KBT,
    PAR_MAX_STEP,
    PAR_OMEGA_A,
    PAR_OMEGA_D0,
    PAR_SIGMA,
    PAR_V_B,
    PAR_V_U,
)

__all__ = [
    "EXP_CAP",
    "PAR",
    "IST",
    "FST",
    "OUT",
    "pack_params",
    "new_state",
    "run_segments",
    "motor_renewal_clamped",
]

_N_IST = len(IST)
_N_FST = len(FST)
_REBASE = 1.0e-7  # [m]
_G_CAP = math.exp(EXP_CAP)
_E = math.e
#: Largest exponent c * (thermal reach over the horizon) before the horizon is shortened.
Q_REACH = 1.0
#: Shortest horizon, as a fraction of max_step (keeps simulated time moving).
_H_FLOOR = 1e-9
#: Width of the filament window of a rate bound in standard deviations of the thermal
#: displacement over its horizon: the filament leaves it with probability < 3e-15 per window.
Z_SIGMA = 8.0
#: exp(k / _EXP_TABLE_RES) (rounded up by 1e-12) for k = 0 .. EXP_CAP * _EXP_TABLE_RES + 2:
#: upper bounds of the load factors for the rate bounds without an exponential
_EXP_TABLE_RES = 16.0
_EXP_TABLE = np.exp(np.arange(int(EXP_CAP * _EXP_TABLE_RES) + 3) / _EXP_TABLE_RES) * (1.0 + 1e-12)


def pack_params(p, max_step: float, clamped: bool = False) -> np.ndarray:
    """The kernel's parameter vector from a :class:`mc_ros.core.params.Params` (SI)."""
    _refresh_stale_cache()
    par = np.zeros(len(PAR))
    for name, i in PAR.items():
        if i == PAR_MAX_STEP:
            par[i] = float(max_step)
        elif i == PAR_CLAMPED:
            par[i] = 1.0 if clamped else 0.0
        else:
            par[i] = float(getattr(p, name))
    return par


def new_state(N_m: int, N_c: int, clutches_bound: bool = False):
    """Fresh state arrays ``(bm, ac, ist, fst)``: everything free, filament at 0.

    ``clutches_bound=True`` starts with every clutch attached at zero extension.
    """
    _refresh_stale_cache()
    bm = np.zeros(int(N_m))
    ac = np.zeros(int(N_c))
    ist = np.zeros(_N_IST, dtype=np.int64)
    fst = np.zeros(_N_FST)
    ist[IST_N_M_TOTAL] = int(N_m)
    ist[IST_N_C_TOTAL] = int(N_c)
    if clutches_bound:
        ist[IST_N_C] = int(N_c)
    return bm, ac, ist, fst


@njit(cache=True, inline="always")
def _exp_up(e):
    """An upper bound of exp(e) for 0 <= e <= EXP_CAP within a factor exp(1/16) (table)."""
    return _EXP_TABLE[int(e * _EXP_TABLE_RES) + 1]


@njit(cache=True, inline="always")
def _exponent(c, ext):
    """min(c |ext|, EXP_CAP) (NaN, e.g. inf * 0 for a subnormal force scale: EXP_CAP) and
    whether it was clipped."""
    e = c * abs(ext)
    if e < EXP_CAP:
        return e, 0
    return EXP_CAP, 1


@njit(cache=True, inline="always")
def _pick(cum, n, w):
    """The first index i < n with w < cum[i] (cum increasing; always some index < n, also for
    a NaN w): a branch-free count for a few molecules, a bisection for many."""
    if n <= 64:
        i = 0
        for k in range(n - 1):
            i += cum[k] <= w
        return i
    lo = 0
    hi = n - 1
    while lo < hi:
        mid = (lo + hi) >> 1
        if w < cum[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


@njit(cache=True)
def run_segments(rng, par, bm, ac, ist, fst, seg, rec, out, cum_m, max_stops):
    """Simulate consecutive segments of durations ``seg`` [s] (event-driven, exact).

    At the end of segment s with ``rec[s]`` true, a sample row (columns :data:`OUT`) is written
    to the next row of ``out``. ``cum_m`` (size >= N_m) is scratch (the motors'
    cumulative load-factor bounds). State arrays are updated in place.

    ``max_stops`` > 0 bounds the work of the call: after that many kernel steps (event
    candidates, accepted or thinned, and horizon ends) it returns early, mid-segment, with the
    time still to simulate in that segment written back to ``seg[s]``; calling again with
    ``seg[s:]`` continues the same trajectory bit for bit (the random stream, every state
    variable and the current rate bound carry over). ``max_stops`` <= 0: no bound.

    Returns ``(rows written, s)``: s = -1 when every segment was completed, else the index of
    the interrupted segment.
    """
    v_u = par[PAR_V_U]
    v_b = par[PAR_V_B]
    omega_a = par[PAR_OMEGA_A]
    omega_d0 = par[PAR_OMEGA_D0]
    k_on = par[PAR_K_ON]
    k_off = par[PAR_K_OFF]
    f_s = par[PAR_F_S]
    f_d = par[PAR_F_D]
    F_b = par[PAR_F_B]
    kappa_m = par[PAR_KAPPA_M]
    kappa_c = par[PAR_KAPPA_C]
    Gamma = par[PAR_GAMMA]
    kBT = par[PAR_KBT]
    sigma = par[PAR_SIGMA]
    horizon = par[PAR_MAX_STEP]
    clamped = par[PAR_CLAMPED] != 0.0
    k_s = par[PAR_K_S]
    compliant = par[PAR_COMPLIANT] != 0.0

    c_m = kappa_m / f_d
    c_c = kappa_c / F_b
    diff = math.sqrt(2.0 * kBT / Gamma)
    # step rates [1/s]; a subnormal sigma or f_s (allowed: any positive value) must not
    # divide by an underflowed zero or give inf * 0 = NaN, so the rates are kept finite
    fwd0 = min(v_u / sigma, RATE_MAX)
    back = min(v_b / sigma, RATE_MAX)
    s_max = max(fwd0, back)  # bound of any motor's step rate
    stall = sigma * f_s
    slope = v_u / stall if stall > 0.0 else math.inf
    inv_gamma = 1.0 / Gamma
    # the horizon over which the thermal reach is Q_REACH / c (inf: no limit; a huge Gamma
    # can make diff underflow to 0)
    q = Z_SIGMA * diff * c_m
    h_reach_m = (Q_REACH / q) ** 2 if q > 0.0 else math.inf
    h_reach_c = horizon
    inv_s_max = 1.0 / s_max if s_max > 0.0 else 0.0
    inv_omega_d0 = 1.0 / omega_d0
    inv_k_off = 1.0 / k_off if k_off > 0.0 else 0.0

    n_m = ist[IST_N_M]
    n_c = ist[IST_N_C]
    N_m = ist[IST_N_M_TOTAL]
    N_c = ist[IST_N_C_TOTAL]
    X = fst[FST_X]
    Z = fst[FST_Z]  # clutch frame: x_j = Z - ac[j]; rigid substrate: Z moves with X
    win_left = fst[FST_WIN_LEFT]  # the current rate bound: time left of its horizon [s] ...
    X_w = fst[FST_WIN_X]  # ... and the filament and clutch frame where it started
    Z_w = fst[FST_WIN_Z]
    # re-base threshold: |X| <= 100 nm and |c X| <= 50 for both load factors
    rebase = _REBASE
    if c_m * rebase > EXP_CAP:
        rebase = EXP_CAP / c_m
    if c_c * rebase > EXP_CAP:
        rebase = EXP_CAP / c_c
    if abs(X) > rebase:
        for i in range(n_m):
            bm[i] -= X
        fst[FST_X_OFFSET] += X
        X = 0.0
        win_left = 0.0
    if abs(Z) > rebase:
        for j in range(n_c):
            ac[j] -= Z
        Z = 0.0
        win_left = 0.0

    c_ma = 0
    c_md = 0
    c_sf = 0
    c_sb = 0
    c_ca = 0
    c_cd = 0
    c_clip = 0
    c_stop = 0
    c_exceed = 0
    int_fm = 0.0
    int_fc = 0.0
    t_noc = 0.0
    t_tot = 0.0

    # quantities of the attached set and the rate bound, recomputed after any change (dirty)
    dirty = True
    c_dirty = True
    lo_a = 0.0
    hi_a = 0.0
    inv_lam = 0.0
    b_c = 0.0
    s_b = 0.0
    s_a = 0.0
    rho = 1.0
    stiff = 0.0
    th = 0.0
    kt = 0.0
    i_st = 0.0
    r_ma = 0.0
    r_ca = 0.0
    lam_s = 0.0
    lam_d = 0.0
    lam_c = 0.0
    lam = 0.0
    f_m = 0.0
    f_c = 0.0

    irow = 0
    s_stop = -1
    for s in range(seg.shape[0]):
        remaining = seg[s]
        while remaining > 0.0:
            if max_stops > 0 and c_stop >= max_stops:
                seg[s] = remaining
                s_stop = s
                break
            c_stop += 1
            if c_dirty:
                # ---- the attached clutches changed (or a new frame): sum and extremes -------
                s_a = 0.0
                lo_a = math.inf
                hi_a = -math.inf
                for j in range(n_c):
                    a = ac[j]
                    s_a += a
                    lo_a = min(lo_a, a)
                    hi_a = max(hi_a, a)
                # compliant substrate: the clutches in series with k_s, K_eff = n_c kappa_c rho
                # with rho = k_s / (k_s + n_c kappa_c), and each extension moves by rho dX
                rho = k_s / (k_s + kappa_c * n_c) if compliant else 1.0
                r_ca = min(k_on * (N_c - n_c), RATE_MAX)
                q = Z_SIGMA * diff * c_c * rho
                h_reach_c = (Q_REACH / q) ** 2 if q > 0.0 else math.inf
                c_dirty = False
            if dirty:
                # ---- the filament's OU constants and the attachment rate -------------------
                stiff = kappa_m * n_m + kappa_c * n_c * rho
                th = stiff * inv_gamma
                if stiff > 0.0:
                    i_st = 1.0 / stiff
                    kt = kBT * i_st
                r_ma = min(omega_a * (N_m - n_m), RATE_MAX)
                # ---- the rate bound over the horizon h from (X_w, Z_w) ---------------------
                # dX = (F_w - K (X - X_w)) / Gamma ds + diff dW. Soft (K h / Gamma <= 1/2): if
                # sup |diff W| <= w on [0, h], sup |X - X_w| <= R = (h |F_w| / Gamma + w) /
                # (1 - K h / Gamma); w = Z_SIGMA diff sqrt(h) is exceeded with probability
                # <= 2 erfc(Z_SIGMA / sqrt 2) < 3e-15 (reflection principle). Stiff: the mean
                # moves by at most |F_w| / K and the noise e^(-K s / Gamma) diff B(tau(s)),
                # on each of m pieces of length Gamma / 2K, stays below
                # z sqrt(e kBT / K) with z^2 = Z_SIGMA^2 + 2 ln(2 m): failure < 2e-14.
                # The horizon is max_step, shortened where the thermal reach alone would make
                # a load factor's bound exceed e^Q_REACH (steep load dependence, soft filament):
                # then the bound is rebuilt more often instead of thinning hopelessly.
                h = horizon
                if n_m > 0 and h_reach_m < h:
                    h = h_reach_m
                if n_c > 0 and h_reach_c < h:
                    h = h_reach_c
                if not (h >= horizon * _H_FLOOR):  # also NaN
                    h = horizon * _H_FLOOR
                new = win_left <= 0.0
                if new:
                    X_w = X
                    Z_w = Z
                    win_left = h
                s_b = 0.0
                for i in range(n_m):
                    s_b += bm[i]
                R = 0.0
                ok = True
                if not clamped:
                    f_w = -kappa_m * (n_m * X_w - s_b) - kappa_c * (n_c * Z_w - s_a)
                    if th * h <= 0.5:
                        R = (h * abs(f_w) * inv_gamma + Z_SIGMA * diff * math.sqrt(h)) / (
                            1.0 - th * h
                        )
                    else:
                        m = 2.0 * th * h + 1.0
                        z = math.sqrt(Z_SIGMA * Z_SIGMA + 2.0 * math.log(2.0 * m))
                        R = abs(f_w) * i_st + z * math.sqrt(_E * kt)
                    ok = R < math.inf
                # per motor: exp(c |X - b_i|) <= exp(c (|X_w - b_i| + R)) while |X - X_w| <= R
                g = 0.0
                for i in range(n_m):
                    e = EXP_CAP
                    if ok:
                        e, cl = _exponent(c_m, abs(X_w - bm[i]) + R)
                    g += _exp_up(e)
                    cum_m[i] = g
                lam_d = min(omega_d0 * g, RATE_MAX)
                b_c = 0.0
                if n_c > 0:
                    e = EXP_CAP
                    if ok:
                        Rz = rho * R
                        e, cl = _exponent(c_c, max(Z_w + Rz - lo_a, hi_a - Z_w + Rz))
                    b_c = min(k_off * _exp_up(e), RATE_MAX)
                lam_c = n_c * b_c
                lam_s = n_m * s_max
                lam = r_ma + lam_s + lam_d + r_ca + lam_c
                inv_lam = 1.0 / lam if lam > 0.0 else 0.0
                f_m = -kappa_m * (n_m * X - s_b)
                f_c = -kappa_c * (n_c * Z - s_a)
                dirty = False

            dt = remaining
            if win_left < dt:
                dt = win_left
            fire = False
            if lam > 0.0:
                tau = rng.standard_exponential() * inv_lam
                if tau < dt:
                    dt = tau
                    fire = True

            # ---- exact Ornstein-Uhlenbeck move of the filament over dt ---------------------
            if n_c == 0:
                t_noc += dt
            t_tot += dt
            if not clamped:
                xi = rng.standard_normal()
                if stiff > 0.0:
                    oma = -math.expm1(-th * dt)  # 1 - a
                    dX = (f_m + f_c) * i_st * oma + math.sqrt(kt * oma * (2.0 - oma)) * xi
                else:
                    dX = diff * math.sqrt(dt) * xi
                X += dX
                if compliant:
                    Z += rho * dX
                else:
                    Z += dX
                f_m1 = -kappa_m * (n_m * X - s_b)
                f_c1 = -kappa_c * (n_c * Z - s_a)
                int_fm += 0.5 * (f_m + f_m1) * dt  # force integrals: trapezoid over the move
                int_fc += 0.5 * (f_c + f_c1) * dt
                f_m = f_m1
                f_c = f_c1
            else:
                int_fm += f_m * dt
                int_fc += f_c * dt

            if fire:
                remaining -= dt
                win_left -= dt
            else:
                if dt == remaining:
                    # a sample time: the bound ends here too, so that a state saved on the
                    # sample grid holds no bound (and one without the bound's slots continues
                    # bit for bit)
                    remaining = 0.0
                    win_left = 0.0
                    dirty = True
                elif dt == win_left:
                    remaining -= dt
                    win_left = 0.0
                    dirty = True  # horizon over: a new bound
                else:
                    remaining -= dt
                    win_left -= dt

            # ---- a candidate event, accepted with probability rate / bound -----------------
            if fire:
                u = rng.random() * lam
                if u < r_ma:
                    bm[n_m] = X  # binds at zero extension
                    n_m += 1
                    c_ma += 1
                    dirty = True
                else:
                    u -= r_ma
                    if u < lam_s:
                        # a step candidate: motor i, uniform v on [0, s_max)
                        q = u * inv_s_max
                        i = int(q) if (q >= 0.0 and q < n_m) else n_m - 1
                        v = u - i * s_max
                        f = kappa_m * (X - bm[i])
                        if f > f_s:
                            if v < back:
                                bm[i] += sigma
                                c_sb += 1
                                dirty = True
                        else:
                            if f > 0.0:
                                r = fwd0 - slope * f if stall > 0.0 else fwd0 * (1.0 - f / f_s)
                            else:
                                r = fwd0
                            if v < r:
                                bm[i] -= sigma
                                c_sf += 1
                                dirty = True
                    else:
                        u -= lam_s
                        if u < lam_d:
                            # a detachment candidate: motor i in proportion to its bound
                            w = u * inv_omega_d0
                            i = _pick(cum_m, n_m, w)
                            lo = cum_m[i - 1] if i > 0 else 0.0
                            w -= lo  # uniform on [0, bound of i)
                            e, cl = _exponent(c_m, X - bm[i])
                            c_clip += cl
                            detach = w < 1.0  # the load factor is >= 1: no exponential
                            if not detach:
                                a = math.exp(e)
                                detach = w < a
                                if a > cum_m[i] - lo:
                                    c_exceed += 1
                            if detach:
                                n_m -= 1
                                bm[i] = bm[n_m]
                                c_md += 1
                                dirty = True
                        else:
                            u -= lam_d
                            if u < r_ca or lam_c <= 0.0:
                                if r_ca > 0.0:
                                    ac[n_c] = Z  # binds at zero extension: x_s unchanged
                                    n_c += 1
                                    c_ca += 1
                                    dirty = True
                                    c_dirty = True
                            else:
                                # a clutch detachment candidate: clutch j, uniform w on
                                # [0, b_c / k_off)
                                q = (u - r_ca) / b_c
                                j = int(q) if (q >= 0.0 and q < n_c) else n_c - 1
                                w = (u - r_ca - j * b_c) * inv_k_off
                                x_j = Z - ac[j]
                                e, cl = _exponent(c_c, x_j)
                                c_clip += cl
                                detach = w < 1.0
                                if not detach:
                                    a = math.exp(e)
                                    detach = w < a
                                    if a * k_off > b_c:
                                        c_exceed += 1
                                if detach:
                                    n_c -= 1
                                    ac[j] = ac[n_c]
                                    c_cd += 1
                                    dirty = True
                                    c_dirty = True
                                    if compliant:
                                        # the substrate relaxes at once: x_s drops by
                                        # kappa_c x_j / (k_s + n_c kappa_c), Z = X - x_s
                                        # rises by it
                                        Z += kappa_c * x_j / (k_s + kappa_c * n_c)
                if dirty:
                    win_left = 0.0  # the filament's dynamics changed: a new bound

            # ---- keep the filament coordinate small (a new frame: a new bound) -------------
            if abs(X) > rebase:
                for i in range(n_m):
                    bm[i] -= X
                fst[FST_X_OFFSET] += X
                X = 0.0
                win_left = 0.0
                dirty = True
            if abs(Z) > rebase:
                for j in range(n_c):
                    ac[j] -= Z
                Z = 0.0
                win_left = 0.0
                dirty = True
                c_dirty = True

        if s_stop >= 0:
            break
        if rec[s]:
            sy = 0.0
            for i in range(n_m):
                sy += X - bm[i]
            sx = 0.0
            for j in range(n_c):
                sx += Z - ac[j]
            out[irow, OUT_N_M] = n_m
            out[irow, OUT_N_C] = n_c
            out[irow, OUT_Y] = sy / n_m if n_m > 0 else 0.0
            out[irow, OUT_X_C] = sx / n_c if n_c > 0 else 0.0
            out[irow, OUT_TRACTION] = kappa_c * sx
            out[irow, OUT_FILAMENT_POSITION] = fst[FST_X_OFFSET] + X
            irow += 1

    ist[IST_N_M] = n_m
    ist[IST_N_C] = n_c
    ist[IST_MOTOR_ATTACH] += c_ma
    ist[IST_MOTOR_DETACH] += c_md
    ist[IST_STEP_FORWARD] += c_sf
    ist[IST_STEP_BACK] += c_sb
    ist[IST_CLUTCH_ATTACH] += c_ca
    ist[IST_CLUTCH_DETACH] += c_cd
    ist[IST_CLIPPED] += c_clip
    ist[IST_STOPS] += c_stop
    ist[IST_BOUND_EXCEEDED] += c_exceed
    fst[FST_X] = X
    fst[FST_Z] = Z
    fst[FST_WIN_LEFT] = win_left if not dirty else 0.0
    fst[FST_WIN_X] = X_w
    fst[FST_WIN_Z] = Z_w
    fst[FST_INT_F_MOTOR] += int_fm
    fst[FST_INT_F_CLUTCH] += int_fc
    fst[FST_TIME_NO_CLUTCH] += t_noc
    fst[FST_TIME] += t_tot
    return irow, s_stop


def motor_renewal_clamped(p, k_max: int = 400):
    """Exact single-motor statistics with the filament clamped (no filament motion).

    A motor attaches at y = 0 and walks on the lattice y = k sigma (k >= 0 can only be left
    to k - 1 above stall); it leaves state k at the step rate |v_m| / sigma of Eq. 2 or detaches
    at omega_d0 exp(kappa_m k sigma / f_d). Solving the absorbing chain for the expected
    time T_k spent in each state gives the mean attached lifetime L = sum T_k and the mean
    extension over the attached time, sum k sigma T_k / L. Attached/free is then an
    alternating renewal process, so each motor is attached with probability
    omega_a L / (1 + omega_a L) and n_m is exactly Binomial(N_m, that).

    Returns ``(L [s], mean y [m], attached probability)``.
    """
    k = np.arange(k_max + 1)
    y = k * p.sigma
    f = p.kappa_m * y
    fwd = np.where(f <= 0, p.v_u, np.where(f <= p.f_s, p.v_u * (1 - f / p.f_s), 0.0)) / p.sigma
    back = np.where(f > p.f_s, p.v_b, 0.0) / p.sigma
    det = p.omega_d0 * np.exp(np.minimum(p.kappa_m * np.abs(y) / p.f_d, EXP_CAP))
    out = fwd + back + det
    # Expected occupation times T solve T (diag(out) - P) = e_0 with the jump rates P.
    A = np.diag(out)
    for i in range(k_max):
        A[i, i + 1] -= fwd[i]
    for i in range(1, k_max + 1):
        A[i, i - 1] -= back[i]
    e0 = np.zeros(k_max + 1)
    e0[0] = 1.0
    T = np.linalg.solve(A.T, e0)
    L = float(T.sum())
    ybar = float((y * T).sum() / L)
    q = p.omega_a * L / (1.0 + p.omega_a * L)
    return L, ybar, q


# ---------------------------------------------------------------------------------------------
# Stale-cache guard (numba keys its cache on this file, not on imported constants)
# ---------------------------------------------------------------------------------------------


def _constants() -> tuple:
    """The module-level constants the kernel code reads, as Python has them now."""
    return (
        float(EXP_CAP),
        float(_G_CAP),
        float(Z_SIGMA),
        float(Q_REACH),
        float(_H_FLOOR),
        float(_EXP_TABLE_RES),
        float(_EXP_TABLE[-1]),
        float(_REBASE),
    ) + LAYOUT


@njit(cache=True)
def _compiled_constants():
    """The same constants as frozen into the cached machine code."""
    return (
        EXP_CAP,
        _G_CAP,
        Z_SIGMA,
        Q_REACH,
        _H_FLOOR,
        _EXP_TABLE_RES,
        _EXP_TABLE[-1],
        _REBASE,
    ) + LAYOUT


_fresh = False  # the cache has been checked in this process


def _refresh_stale_cache() -> None:
    """Recompile every cached function of this module if its frozen constants are stale
    (checked once per process: loading the small check function costs ~0.5 s of numba start-up,
    which the kernel's first call would pay anyway)."""
    global _fresh
    if _fresh:
        return
    if tuple(_compiled_constants()) != _constants():
        for f in (_compiled_constants, _exp_up, _exponent, _pick, run_segments):
            f.recompile()
    _fresh = True
