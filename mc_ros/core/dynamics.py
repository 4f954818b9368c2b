"""Time integration of the mean-field ODE (Appendix A) and trajectory classification.

Model (:func:`mc_ros.core.equations.ode_rhs`), solver (``scipy.integrate.solve_ivp``,
stiff-capable methods) and output (SI arrays, a classification) are kept apart. Classes
(:class:`~mc_ros.core.labels.TrajectoryKind`):

``steady``
    settles to the fixed point with fewer than 3 sign changes of x_c - x_c0 (a node).
``decaying_oscillation``
    settles, with at least 3 sign changes of x_c - x_c0 above the numerical floor (a spiral).
``limit_cycle``
    the x_c oscillation amplitude stops changing (relative change per chunk < ``cycle_tol``).
``runaway``
    |x_c| exceeds ``runaway_factor`` times the natural scale n_m0 f_s / (N_c kappa_c), or no
    fixed point exists and the trajectory does not settle.

No ROS import here.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from mc_ros.core import model
from mc_ros.core.equations import ode_rhs
from mc_ros.core.fixed_points import n_m0
from mc_ros.core.labels import Phase, TrajectoryKind
from mc_ros.core.params import Params

__all__ = [
    "Trajectory",
    "TrajectoryClass",
    "integrate",
    "classify",
    "limit_cycle_measure",
    "initial_state",
]

METHODS = ("LSODA", "Radau", "BDF", "RK45")


@dataclass
class Trajectory:
    """A solution in SI units: t [s], x_c [m], y [m], n_m, n_c; ``runaway`` if stopped."""

    t: np.ndarray
    x_c: np.ndarray
    y: np.ndarray
    n_m: np.ndarray
    n_c: np.ndarray
    runaway: bool = False
    #: final dimensionless state (x_c, y, n_m, n_c), to continue an integration
    final_state: np.ndarray = field(default_factory=lambda: np.zeros(4))


@dataclass
class TrajectoryClass:
    """Outcome of :func:`classify`. Frequencies in Hz, amplitude and x_c in metres."""

    cls: TrajectoryKind
    frequency_hz: float | None = None
    amplitude_x_c: float | None = None
    period_s: float | None = None
    t_end_s: float = 0.0
    sign_changes: int = 0
    trajectory: Trajectory | None = None
    #: dimensionless end state: a start for a neighbouring point (continuation)
    final_state: np.ndarray | None = None

    def to_json(self) -> dict:
        return {
            "class": self.cls,
            "frequency_hz": self.frequency_hz,
            "amplitude_x_c": self.amplitude_x_c,
            "period_s": self.period_s,
            "t_end_s": self.t_end_s,
        }


def _x_scale(p: Params) -> float:
    """Natural clutch-extension scale n_m0 f_s / (N_c kappa_c) (dimensionless)."""
    d = p.dimensionless()
    return float(float(n_m0(d)) * d.f_s / (d.N_c * d.kappa_c))


def initial_state(p: Params, perturbation: float = 0.05) -> np.ndarray:
    """Dimensionless start: the stable fixed point with x_c and n_m scaled by (1 + perturbation),
    or, without a fixed point, (x_c, y, n_m, n_c) = (0, 0, n_m0, N_c)."""
    d = p.dimensionless()
    fp = model.fixed_point(d)
    if bool(fp.exists):
        s = fp.as_array().astype(float)
        s[0] *= 1 + perturbation
        s[2] *= 1 + perturbation
        return s
    return np.array([0.0, 0.0, float(n_m0(d)), d.N_c])


def integrate(
    p: Params,
    t_end: float,
    state0: np.ndarray | None = None,
    *,
    law: str = "linear",
    method: str = "LSODA",
    rtol: float = 1e-10,
    n_points: int | None = None,
    runaway_factor: float = 1e3,
    fallback: bool = True,
) -> Trajectory:
    """Integrate Appendix A from ``state0`` (dimensionless, default :func:`initial_state`)
    for ``t_end`` seconds. Stops early (``runaway=True``) when |x_c| runs away. If the solver
    fails and ``fallback`` is set, the chunk is retried with Radau at rtol >= 1e-8."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    d = p.dimensionless()
    s0 = initial_state(p) if state0 is None else np.asarray(state0, dtype=float)
    T = t_end / d.tau
    x_big = runaway_factor * max(_x_scale(p), abs(s0[0]), 1.0)

    f = ode_rhs(d, law)  # plain floats: several times faster than numpy on a 4-vector
    if law == "piecewise" and method == "LSODA":
        # the fixed point sits on the kink of Eq. (piecewise): implicit/LSODA steps chatter
        # there for ever, an explicit Runge-Kutta method steps across it
        method, rtol = "RK45", max(rtol, 1e-6)

    # Runaway: |x_c| far beyond its natural scale, or a clutch load of 30 F_b (every bond
    # ruptures within e^-30 tau); beyond that the ODE is only stiffness, no new physics.
    x_load = 30.0 * d.F_b / d.kappa_c
    x_big = min(x_big, max(x_load, 2 * abs(s0[0])))

    def run_away(_t, s):
        return x_big - abs(s[0])

    run_away.terminal = True  # type: ignore[attr-defined]  # solve_ivp's event attribute
    scale = np.array([max(abs(s0[0]), 1.0), max(abs(s0[1]), 1.0), max(d.N_m, 1.0), max(d.N_c, 1.0)])
    n = n_points or max(200, int(T * 2))
    t_eval = np.linspace(0.0, T, n)
    if method == "LSODA":
        tr = _integrate_odeint(f, s0, t_eval, rtol, 1e-3 * rtol * scale, x_big, d)
        if tr is not None:
            return tr
    sol = solve_ivp(
        f,
        (0.0, T),
        s0,
        method=method,
        t_eval=t_eval,
        rtol=rtol,
        atol=1e-3 * rtol * scale,
        events=run_away,
    )
    if sol.status < 0 and fallback:  # stiff relaxation oscillations: retry, looser and implicit
        sol = solve_ivp(
            f,
            (0.0, T),
            s0,
            method="Radau",
            t_eval=t_eval,
            rtol=max(rtol, 1e-8),
            atol=1e-3 * max(rtol, 1e-8) * scale,
            events=run_away,
        )
    if sol.status < 0:
        if sol.y.shape[1] and np.max(np.abs(sol.y[0])) > 0.1 * x_big:
            sol.status = 1  # the solver gave up on a running-away trajectory
        else:
            raise RuntimeError(f"ODE integration failed: {sol.message}")
    runaway = sol.status == 1
    s = sol.y
    final = s[:, -1] if s.shape[1] else s0
    return Trajectory(
        t=sol.t * d.tau,
        x_c=s[0] * d.l0,
        y=s[1] * d.l0,
        n_m=s[2].copy(),
        n_c=s[3].copy(),
        runaway=runaway,
        final_state=final.copy(),
    )


def lsoda(f, s0, t_eval, rtol, atol) -> np.ndarray | None:
    """LSODA through ``scipy.integrate.odeint``: the states at ``t_eval`` (ascending, starting
    at the time of ``s0``), one row each, or None if LSODA reports a failure.

    Not ``solve_ivp(method="LSODA")``: odeint's stepping loop runs in Fortran (~3x faster on
    these 4 variables), and in scipy 1.17 each ``solve_ivp`` LSODA call leaks ~1 kB of work
    arrays, which a node calling it 25 times a second turns into ~90 MB an hour.
    """
    from scipy.integrate import odeint

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        y, info = odeint(
            f, s0, t_eval, rtol=rtol, atol=atol, tfirst=True, full_output=True, mxstep=200_000
        )
    # rows after a failure are not trustworthy: the caller redoes the chunk
    return y if info.get("message", "") == "Integration successful." else None


def _integrate_odeint(f, s0, t_eval, rtol, atol, x_big, d) -> Trajectory | None:
    """:func:`lsoda` with runaway found on the output grid and the trajectory cut there.
    None if LSODA reports a failure (the caller falls back to ``solve_ivp``)."""
    y = lsoda(f, s0, t_eval, rtol, atol)
    if y is None:
        return None
    over = np.nonzero(~np.isfinite(y[:, 0]) | (np.abs(y[:, 0]) > x_big))[0]
    if over.size:
        k = max(int(over[0]), 1)
        y, t = y[:k], t_eval[:k]
        runaway = True
    else:
        t, runaway = t_eval, False
    y = y.T
    return Trajectory(
        t=t * d.tau,
        x_c=y[0] * d.l0,
        y=y[1] * d.l0,
        n_m=y[2].copy(),
        n_c=y[3].copy(),
        runaway=runaway,
        final_state=y[:, -1].copy(),
    )


def limit_cycle_measure(t: np.ndarray, x: np.ndarray) -> tuple[float | None, float]:
    """Mean period [same unit as t] from upward mean crossings, and half the peak-to-peak
    range of ``x`` over the whole cycles covered. Period None if fewer than 2 crossings."""
    mean = 0.5 * (np.max(x) + np.min(x))
    above = x >= mean
    idx = np.nonzero(~above[:-1] & above[1:])[0]
    if idx.size < 2:
        return None, float(0.5 * (np.max(x) - np.min(x)))
    frac = (mean - x[idx]) / (x[idx + 1] - x[idx])
    tc = t[idx] + frac * (t[idx + 1] - t[idx])
    seg = slice(idx[0], idx[-1] + 1)
    amp = 0.5 * (np.max(x[seg]) - np.min(x[seg]))
    return float((tc[-1] - tc[0]) / (tc.size - 1)), float(amp)


def _sign_changes(dev: np.ndarray, floor: float) -> int:
    sig = dev[np.abs(dev) > floor]
    return int(np.count_nonzero(np.signbit(sig[1:]) != np.signbit(sig[:-1])))


def classify(
    p: Params,
    *,
    law: str = "linear",
    method: str = "LSODA",
    rtol: float = 1e-10,
    cycle_tol: float = 2e-4,
    max_periods: float = 3000.0,
    keep_trajectory: bool = False,
    state0: np.ndarray | None = None,
) -> TrajectoryClass:
    """Integrate from :func:`initial_state` (or ``state0``, dimensionless) in chunks and
    classify the trajectory.

    Chunks are 20 periods of the linear oscillation (or 200 tau); integration stops when the
    deviation from the fixed point falls below 1e-9 of its start (settled), when the cycle
    amplitude changes by less than ``cycle_tol`` between chunks (limit cycle), on runaway, or
    after ``max_periods`` periods.
    """
    d = p.dimensionless()
    res = model.analyse(p)
    # "settled": deviation below this fraction of the initial one (above the solver's noise)
    settle_tol = 1e-9 if law == "linear" else 1e-2  # piecewise: RK45 chatters at the kink
    if res.oscillation_frequency_hz:
        period_tau = 1.0 / (res.oscillation_frequency_hz * d.tau)
        chunk = max(20 * period_tau, 200.0) * d.tau
        t_max = max(max_periods * period_tau * d.tau, 20 * chunk)
    else:  # no linear frequency: relaxation cycles can be slow, use long chunks, few of them
        period_tau = 200.0
        chunk = 4000.0 * d.tau
        t_max = 15 * chunk
    state = initial_state(p) if state0 is None else np.asarray(state0, dtype=float).copy()
    fp = res.fixed_point if res.fixed_point_exists else None
    x0 = float(fp["x_c"]) if fp is not None else None
    pts = int(max(400, 40 * chunk / (period_tau * d.tau)))
    ts, xs, ys, nms, ncs, amps = [], [], [], [], [], []
    t0 = 0.0
    dev0 = abs(state[0] * d.l0 - x0) if x0 is not None else 0.0  # used only with x0
    out: TrajectoryClass | None = None
    while t0 < t_max:
        tr = integrate(p, chunk, state, law=law, method=method, rtol=rtol, n_points=pts)
        ts.append(tr.t + t0)
        xs.append(tr.x_c)
        ys.append(tr.y)
        nms.append(tr.n_m)
        ncs.append(tr.n_c)
        t0 += tr.t[-1] if tr.t.size else chunk
        state = tr.final_state
        if tr.runaway or not np.all(np.isfinite(state)):
            out = TrajectoryClass(TrajectoryKind.RUNAWAY)
            break
        half = tr.x_c[tr.x_c.size // 2 :]
        amp = 0.5 * (np.max(half) - np.min(half))
        amps.append(amp)
        if x0 is not None and (
            np.max(np.abs(half - x0)) < settle_tol * dev0 or amp < settle_tol * dev0
        ):
            break  # settled (at the fixed point, or at the stall kink of the piecewise law)
        if len(amps) >= 3 and amps[-1] > 0:
            r1 = abs(amps[-1] / amps[-2] - 1)
            r2 = abs(amps[-2] / amps[-3] - 1)
            if r1 < cycle_tol and r2 < cycle_tol:
                per, a = limit_cycle_measure(tr.t, tr.x_c)
                if per is not None:
                    out = TrajectoryClass(TrajectoryKind.LIMIT_CYCLE, 1.0 / per, a, per)
                    break
    t = np.concatenate(ts)
    x = np.concatenate(xs)
    if out is None:
        if x0 is None:
            out = TrajectoryClass(TrajectoryKind.RUNAWAY)
        else:
            n_sc = _sign_changes(x - x0, 1e-8 * dev0)
            tail = x[x.size * 3 // 4 :]
            settled = (
                np.max(np.abs(tail - x0)) < 1e-3 * dev0 or 0.5 * np.ptp(tail) < settle_tol * dev0
            )
            # a shrinking amplitude counts as decay only towards a fixed point that can attract
            # (a trajectory cannot settle on a hyperbolic unstable one)
            decaying = (
                len(amps) >= 3
                and amps[-1] < amps[-2] < amps[-3]
                and res.phase in (Phase.S, Phase.SS)
            )
            if settled or decaying:
                out = TrajectoryClass(
                    TrajectoryKind.DECAYING_OSCILLATION if n_sc >= 3 else TrajectoryKind.STEADY,
                    sign_changes=n_sc,
                )
            else:  # neither settles nor decays: a (slow, relaxation) cycle
                per, a = limit_cycle_measure(t[t.size // 2 :], x[x.size // 2 :])
                out = TrajectoryClass(
                    TrajectoryKind.LIMIT_CYCLE, 1.0 / per if per else None, a, per
                )
    out.t_end_s = float(t[-1]) if t.size else 0.0
    out.final_state = np.asarray(state, dtype=float).copy()
    if keep_trajectory:
        out.trajectory = Trajectory(
            t=t,
            x_c=x,
            y=np.concatenate(ys),
            n_m=np.concatenate(nms),
            n_c=np.concatenate(ncs),
            runaway=out.cls == TrajectoryKind.RUNAWAY,
            final_state=state,
        )
    return out
