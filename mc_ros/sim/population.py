"""The population simulator: :class:`PopulationSimulator` streams the population model
(:mod:`mc_ros.core.population`, docs/population.md: the large-N limit of the stochastic
kernel, densities of motors and clutches over extension) behind the interface of
:mod:`mc_ros.sim.base`. It is deterministic (``seed`` is accepted and ignored); ``n_m`` and
``n_c`` are real. No ROS import here.

``PopulationSimulator(params, seed=0, sample_period=0.005, resolution=0.5, rtol=1e-4,
initial="free")``: ``resolution`` scales the grids (0.5: half of the steady-state default,
the setting of docs/population.md's trajectories), ``initial`` as in
:func:`mc_ros.core.population.integrate` ("free": everything free, the kernel's default;
"bound"; "steady"). The filament position is the trapezoidal integral of the filament
velocity over the sample grid. A parameter change rebuilds the grids and carries the
densities over (conservative remap; attached counts reduced to a lowered N_m / N_c).
"""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING

import numpy as np

from mc_ros.core.params import ParameterError, Params
from mc_ros.sim.base import (
    DEFAULT_SAMPLE_PERIOD,
    GridSimulator,
    Samples,
    check_duration,
    check_params,
    check_positive,
)
from mc_ros.sim.deadline import DeadlineChunks, with_deadline

if TYPE_CHECKING:
    from mc_ros.core.population.system import System

__all__ = ["PopulationSimulator"]

#: budgeted runs: at most this many samples per integration before the deadline is checked


class PopulationSimulator(DeadlineChunks, GridSimulator):
    """The population model with the simulator interface (see the module docstring)."""

    model = "population"
    live = False  #: offline tools only: not one of sim_node's models

    def __init__(
        self,
        params: Params,
        seed: int = 0,
        sample_period: float = DEFAULT_SAMPLE_PERIOD,
        resolution: float = 0.5,
        rtol: float = 1e-4,
        initial="free",
    ):
        check_params(params)
        self.resolution = check_positive("resolution", resolution, "")
        self.rtol = check_positive("rtol", rtol, "")
        if isinstance(initial, str) and initial not in ("free", "bound", "steady"):
            raise ParameterError(f"initial = {initial!r}: expected 'free', 'bound' or 'steady'")
        self.initial = initial
        self._chunk: int | None = None
        super().__init__(params, seed=seed, sample_period=sample_period)

    # -- state -----------------------------------------------------------------------------

    def _build(self, p: Params) -> System:
        # here: scipy (sparse, integrate) loads with the first system, not on import
        from mc_ros.core.population.grid import PopulationError
        from mc_ros.core.population.system import make_system

        try:
            return make_system(p, self.resolution)
        except PopulationError as exc:
            raise ParameterError(f"population model: {exc}") from None

    def _reset_model(self) -> None:
        self._sys = self._build(self._params)
        self._w = self._sys.initial_state(self.initial)
        self._X = 0.0  # filament position [m]

    def set_params(self, params: Params) -> list[str]:
        check_params(params)
        old, t = self._params, self.t
        events = [
            f"t={t:.6f} s: {n} {getattr(old, n):g} -> {v:g}"
            for n, v in params.to_dict().items()
            if v != getattr(old, n)
        ]
        if not events:
            self._params = params
            return events
        new = self._build(params)
        self._w, notes = _carry_over(self._sys, self._w, new)
        events += [f"t={t:.6f} s: {n}" for n in notes]
        self._sys, self._params = new, params
        return events

    def get_state(self) -> dict:
        return {
            **self._grid_state(),
            "resolution": self.resolution,
            "rtol": self.rtol,
            "initial": copy.deepcopy(self.initial),
            "w": self._w.copy(),
            "X": self._X,
        }

    def set_state(self, state: dict) -> None:
        self._restore_grid_state(state)
        self.resolution, self.rtol = float(state["resolution"]), float(state["rtol"])
        self.initial = copy.deepcopy(state["initial"])
        self._sys = self._build(self._params)
        self._w = np.array(state["w"], dtype=float)
        self._X = float(state["X"])

    # -- stepping --------------------------------------------------------------------------

    def advance(self, duration: float) -> Samples:
        d = check_duration(duration)
        return self._run(d, *self._clock.plan(d))

    def _run_samples(self, n: int, deadline: float | None = None) -> Samples:
        c = self._clock
        dur = c.rest() + (n - 1) * c.sp
        return self._run(dur, [dur], [True] * n, c.k + n, 0.0, deadline)

    def _run(self, duration, segs, rec, k_new, frac_new, deadline=None) -> Samples:
        c, p, sysm = self._clock, self._params, self._sys
        n_rec = int(sum(rec))
        k = np.arange(c.k + 1, c.k + 1 + n_rec, dtype=np.int64)
        t = k * c.sp
        total = float(sum(segs))
        if total <= 0:
            c.move(k_new, frac_new)
            return _samples(t, k, sysm.observe(np.zeros((sysm.nz + 1, 0))), p, np.zeros(0), [])
        offs = np.minimum(np.arange(1, n_rec + 1) * c.sp - c.frac, total)
        if n_rec and rec[-1]:
            offs[-1] = total
        t_eval = np.unique(np.concatenate([[0.0], offs, [total]]))
        sysm_f = sysm.f
        if deadline is not None:
            sysm.f = with_deadline(sysm_f, deadline)
        try:
            tt, W = sysm.solve(self._w, total, t_eval, self.rtol)
        finally:
            sysm.f = sysm_f
        obs = sysm.observe(W)
        X = self._X + np.concatenate(
            [[0.0], np.cumsum(0.5 * np.diff(tt) * (obs["V"][1:] + obs["V"][:-1]))]
        )
        idx = np.searchsorted(tt, offs)
        self._w, self._X = W[:, -1].copy(), float(X[-1])
        c.move(k_new, frac_new)
        f_m = float(np.mean(-p.kappa_m * obs["n_m"] * obs["y"]))
        f_c = float(np.mean(-obs["traction"]))
        events = self._regime.update(f_m, f_c, duration, p, c.t)
        return _samples(t, k, {q: v[idx] for q, v in obs.items()}, p, X[idx], events)


def _samples(t, k, obs: dict, p: Params, X: np.ndarray, events: list) -> Samples:
    traction = np.asarray(obs["traction"], float)
    return Samples(
        t=t,
        k=k,
        n_m=np.maximum(obs["n_m"], 0.0),
        n_c=np.maximum(obs["n_c"], 0.0),
        x_c=np.asarray(obs["x_c"], float),
        y=np.asarray(obs["y"], float),
        traction=traction,
        substrate_displacement=traction / p.k_s,
        filament_position=np.asarray(X, float),
        events=events,
    )


def _carry_over(old: System, w: np.ndarray, new: System) -> tuple[np.ndarray, list[str]]:
    """The state ``w`` of ``old`` on ``new``'s grids: motor and clutch masses remapped
    (cumulative mass), k_off = 0 <-> k_off > 0 through (n_c, S_c), attached counts capped at
    the new N_m / N_c; the filament velocity from the new force balance."""
    from mc_ros.core.population.system import remap_masses

    notes: list[str] = []
    gm0, gm1 = old.ops.gm, new.ops.gm
    m = remap_masses(gm0.faces, w[: gm0.n], gm1.faces)
    m *= _cap(m.sum(), new.p.N_m, "motor", notes)
    nm1 = gm1.n
    z = np.zeros(new.nz)
    z[:nm1] = m
    if old.koff0:
        n_c, S_c = w[gm0.n], w[gm0.n + 1]
    else:
        c0 = w[gm0.n : old.nz]
        n_c, S_c = c0.sum(), old.ops.xm @ c0
    scale = _cap(n_c, new.p.N_c, "clutch", notes)
    if new.koff0:
        z[nm1], z[nm1 + 1] = n_c * scale, S_c * scale
    elif not old.koff0:
        z[nm1:] = scale * remap_masses(
            old.ops.clutch_grid.faces, w[gm0.n : old.nz], new.ops.clutch_grid.faces
        )
    elif n_c > 0:  # all attached clutches at their mean extension
        x = S_c / n_c
        gc = new.ops.clutch_grid
        j = int(np.clip(np.searchsorted(gc.faces, x) - 1, 0, gc.n - 1))
        z[nm1 + j] = n_c * scale
    return np.concatenate([z, [new.V_of(z)]]), notes


def _cap(count: float, total: float, what: str, notes: list[str]) -> float:
    """Factor that brings an attached ``count`` down to ``total`` (1 if it fits)."""
    if count <= total or count <= 0:
        return 1.0
    notes.append(f"attached {what} count {count:.6g} reduced to the new total {total:g}")
    return total / count
