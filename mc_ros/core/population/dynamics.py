"""Time integration of the population model (relaxation, limit cycles, stick-slip cycles) and
the classification of the trajectory with :class:`mc_ros.core.labels.TrajectoryKind`'s names,
as :func:`mc_ros.core.dynamics.classify` does (docs/population.md, section 3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mc_ros.core.labels import TrajectoryKind
from mc_ros.core.params import Params
from mc_ros.core.population.grid import M_PER_SIGMA
from mc_ros.core.population.system import make_system

__all__ = ["Trajectory", "integrate"]


@dataclass
class Trajectory:
    t: np.ndarray
    n_m: np.ndarray
    n_c: np.ndarray
    x_c: np.ndarray
    y: np.ndarray
    traction: np.ndarray
    V: np.ndarray
    lost_fraction: float = 0.0  #: motor flux leaving the grid (not detaching) / binding
    cls: str = ""  #: a TrajectoryKind
    frequency_hz: float | None = None
    amplitude_x_c: float | None = None
    amplitude_traction: float | None = None

    def to_json(self):
        return {
            "class": self.cls,
            "frequency_hz": self.frequency_hz,
            "amplitude_x_c": self.amplitude_x_c,
            "amplitude_traction": self.amplitude_traction,
            "t_end_s": float(self.t[-1]),
            "lost_fraction": self.lost_fraction,
        }


def integrate(
    p: Params,
    t_end: float,
    initial="free",
    *,
    dt_out: float = 0.005,
    resolution: float = 1.0,
    V_max: float | None = None,
    rtol: float = 1e-4,
    classify: bool = True,
    perturb: float = 0.0,
    method: str = "Radau",
    refine: float | None | str = "auto",
) -> Trajectory:
    """Integrate the population model for ``t_end`` seconds and classify the trajectory.

    ``initial``: "free" (everything free, the kernel's default), "bound" (all clutches bound
    at zero extension, the kernel's initial="bound"), "steady" (the first stable steady state,
    else the first, with its clutch load scaled by 1 + ``perturb``), or a state vector of
    :func:`~mc_ros.core.population.system.make_system`'s grids."""
    sysm = make_system(p, resolution, V_max, refine)
    w0 = sysm.initial_state(initial, perturb)
    t_eval = np.arange(0.0, t_end + 0.5 * dt_out, dt_out)
    t_eval = t_eval[t_eval <= t_end]
    t, W = sysm.solve(w0, t_end, t_eval, rtol, method)
    obs = sysm.observe(W)
    tr = Trajectory(
        t=t,
        n_m=obs["n_m"],
        n_c=obs["n_c"],
        x_c=obs["x_c"],
        y=obs["y"],
        traction=obs["traction"],
        V=obs["V"],
    )
    # motor mass at the edge of the grid (should be negligible)
    m = W[: sysm.ops.gm.n]
    edge = (m[:M_PER_SIGMA].sum(0) + m[-M_PER_SIGMA:].sum(0)) / np.maximum(obs["n_m"], 1e-300)
    tr.lost_fraction = float(np.max(edge[len(edge) // 4 :])) if edge.size else 0.0
    if classify:
        _classify(p, tr)
    return tr


def _crossing_period(t, x):
    mean = 0.5 * (np.max(x) + np.min(x))
    above = x >= mean
    idx = np.nonzero(~above[:-1] & above[1:])[0]
    if idx.size < 3:
        return None
    frac = (mean - x[idx]) / (x[idx + 1] - x[idx])
    tc = t[idx] + frac * (t[idx + 1] - t[idx])
    return float((tc[-1] - tc[0]) / (tc.size - 1))


def _decay_frequency(t, x):
    """Frequency of a decaying oscillation from the sign changes of x - x_end while the
    deviation is above 1e-3 of its largest value (above the integrator's noise)."""
    dev = x - x[-1]
    k = np.nonzero(np.abs(dev) > 1e-3 * np.max(np.abs(dev)))[0]
    if k.size < 3:
        return None
    sgn = np.signbit(dev[k])
    ch = np.nonzero(sgn[1:] != sgn[:-1])[0]
    ch = ch[2:] if ch.size >= 5 else ch  # skip the start-up transient
    if ch.size < 3:
        return None
    tc = t[k[ch]]
    return float((ch.size - 1) / (2.0 * (tc[-1] - tc[0])))


def _classify(p: Params, tr: Trajectory):
    """steady / decaying_oscillation / limit_cycle / runaway, as mc_ros.core.dynamics names them."""
    t, x, T = tr.t, tr.x_c, tr.traction
    n = len(t)
    q3, q4 = slice(n // 2, 3 * n // 4), slice(3 * n // 4, n)
    a3 = 0.5 * np.ptp(x[q3])
    a4 = 0.5 * np.ptp(x[q4])
    scale = max(abs(np.mean(x[q4])), 1e-12)
    # runaway: clutches carry < 30 % of the mean motor force (kernel's regime rule)
    Fm = -tr.traction[q4].mean() + p.Gamma * tr.V[q4].mean()  # F_m = traction + Gamma V
    if abs(Fm) > 0 and abs(T[q4].mean()) < 0.3 * abs(Fm):
        tr.cls = TrajectoryKind.RUNAWAY
        return tr
    tr.amplitude_x_c = float(a4)
    tr.amplitude_traction = float(0.5 * np.ptp(T[q4]))
    if a4 < 1e-4 * scale or (a4 < 0.7 * a3 and a4 < 0.05 * scale):
        dev = x[n // 4 :] - x[-1]
        sig = dev[np.abs(dev) > 1e-3 * max(np.max(np.abs(dev)), 1e-300)]
        sc = int(np.count_nonzero(np.signbit(sig[1:]) != np.signbit(sig[:-1])))
        tr.cls = TrajectoryKind.DECAYING_OSCILLATION if sc >= 3 else TrajectoryKind.STEADY
        tr.frequency_hz = _decay_frequency(t, x) if sc >= 3 else None
        return tr
    per = _crossing_period(t[n // 2 :], x[n // 2 :])
    tr.frequency_hz = 1 / per if per else None
    sustained = abs(a4 / max(a3, 1e-300) - 1) < 0.05 or a4 >= a3
    tr.cls = TrajectoryKind.LIMIT_CYCLE if sustained else TrajectoryKind.DECAYING_OSCILLATION
    return tr
