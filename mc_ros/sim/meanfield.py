"""The mean-field simulator: :class:`MeanFieldSimulator` integrates the ODE of Appendix A
(:mod:`mc_ros.core.equations`) with LSODA behind the streaming interface of
:mod:`mc_ros.sim.base`. No ROS import here.
"""

from __future__ import annotations

import copy
import warnings

import numpy as np

from mc_ros.core.equations import LAWS, ode_rhs
from mc_ros.core.fixed_points import fixed_point
from mc_ros.core.limits import MEANFIELD_EXP_CAP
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

__all__ = ["MeanFieldSimulator", "PIECEWISE_RAMP"]

#: Width of the ramp that regularises Eq. 2's jump at stall (0 -> -v_b) for the mean-field
#: "piecewise" law, as a fraction of f_s (the discontinuous field makes LSODA crawl).
PIECEWISE_RAMP = 0.01


def _meanfield_rhs(d, law: str):
    """:func:`mc_ros.core.equations.ode_rhs` with the rate exponents capped at
    :data:`~mc_ros.core.limits.MEANFIELD_EXP_CAP` (and numpy's exp, which this simulator has
    always used).

    Only the arguments of the two exponentials are capped (|kappa_c x_c| / F_b and
    |kappa_m y| / f_d); the linear terms use the true state, so below the cap this is exactly
    ``rhs``. Above it a clutch lives < 1e-17 tau, which keeps runaway trajectories finite and
    the stiffness bounded. For ``law="piecewise"`` the back-velocity jump at stall is a ramp over
    :data:`PIECEWISE_RAMP` f_s (Filippov limit as the width -> 0).
    """
    return ode_rhs(d, law, exp_cap=MEANFIELD_EXP_CAP, stall_ramp=PIECEWISE_RAMP, exp=np.exp)


def _lsoda_odeint(fun, s0, t_eval, rtol, atol):
    """:func:`mc_ros.core.dynamics.lsoda` from t = 0 to each ``t_eval`` (> 0, ascending): the states
    there, or None if LSODA fails or returns a non-finite value (the caller falls back to Radau).
    """
    from mc_ros.core.dynamics import lsoda  # here: scipy.integrate loads on the first run

    Y = lsoda(fun, s0, np.concatenate(([0.0], t_eval)), rtol, atol)
    if Y is None or not np.all(np.isfinite(Y)):
        return None
    return Y[1:]


class MeanFieldSimulator(DeadlineChunks, GridSimulator):
    """The mean-field ODE with the simulator interface (see the module docstring)."""

    model = "meanfield"
    run_options = frozenset({"law"})

    def __init__(
        self,
        params: Params,
        seed: int = 0,
        sample_period: float = DEFAULT_SAMPLE_PERIOD,
        law: str = "linear",
        rtol: float = 1e-6,
        atol: float = 1e-9,
        initial="fixed_point",
    ):
        check_params(params)
        if law not in LAWS:
            raise ParameterError(f"force_velocity law = {law!r}: expected 'linear' or 'piecewise'")
        self.law = law
        self.rtol = check_positive("rtol", rtol, "")
        self.atol = check_positive("atol", atol, "")
        if isinstance(initial, str) and initial not in ("fixed_point", "empty"):
            raise ParameterError(
                f"initial = {initial!r}: expected 'fixed_point', 'empty' or a "
                "state (x_c [m], y [m], n_m, n_c)"
            )
        self.initial = initial
        self._chunk: int | None = None  # samples per budgeted integration; None: no limit
        super().__init__(params, seed=seed, sample_period=sample_period)

    @property
    def state_si(self) -> np.ndarray:
        """Current (x_c [m], y [m], n_m, n_c)."""
        return self._s.copy()

    def _initial_state(self) -> np.ndarray:
        p = self._params
        if not isinstance(self.initial, str):
            s = np.asarray(self.initial, dtype=float)
            if s.shape != (4,) or not np.all(np.isfinite(s)):
                raise ParameterError("initial state must be 4 finite numbers (x_c, y, n_m, n_c)")
            return s.copy()
        if self.initial == "empty":
            return np.zeros(4)
        d = p.dimensionless()
        with np.errstate(all="ignore"):  # extreme parameters: exp(f_s/f_d) may overflow
            fp = fixed_point(d)
        if bool(fp.exists) and np.all(np.isfinite(fp.as_array())):
            # 5 % less clutch load than the fixed point, so that oscillations can develop
            return np.array(
                [0.95 * float(fp.x_c) * d.l0, float(fp.y) * d.l0, float(fp.n_m), float(fp.n_c)]
            )
        # no fixed point: every clutch bound and unloaded, motors free
        return np.array([0.0, 0.0, 0.0, p.N_c])

    def _reset_model(self) -> None:
        self._s = self._initial_state()
        self._x_ref = float(self._filament(self._s, self._params))

    def set_params(self, params: Params) -> list[str]:
        check_params(params)
        old = self._params
        t = self.t
        events = [
            f"t={t:.6f} s: {n} {getattr(old, n):g} -> {v:g}"
            for n, v in params.to_dict().items()
            if v != getattr(old, n)
        ]
        pos = self._filament(self._s, old)
        x_s = self._s[3] * old.kappa_c * self._s[0] / old.k_s  # the substrate (a read-out if rigid)
        for i, name in ((2, "N_m"), (3, "N_c")):
            total = getattr(params, name)
            if self._s[i] > total:
                events.append(
                    f"t={t:.6f} s: attached {name[2:]} count {self._s[i]:.6g} "
                    f"reduced to the new {name} = {total:g}"
                )
                self._s[i] = total
        if params.compliant_substrate:
            # the substrate relaxes at once to k_s x_s = n_c kappa_c x_c with the filament where
            # it is (x_c + x_s fixed); an identity when nothing it depends on changed
            u = self._s[0] + x_s
            x_c = u * params.k_s / (params.k_s + self._s[3] * params.kappa_c)
            if x_c != self._s[0] and abs(x_c - self._s[0]) > 1e-12 * abs(u):
                events.append(
                    f"t={t:.6f} s: substrate relaxed: x_c {self._s[0] * 1e9:.4g} -> "
                    f"{x_c * 1e9:.4g} nm"
                )
                self._s[0] = x_c
        self._params = params
        self._x_ref += self._filament(self._s, params) - pos  # the filament does not jump
        return events

    @staticmethod
    def _filament(s: np.ndarray, p: Params) -> np.ndarray:
        """The filament coordinate [m] of state(s) ``s`` (x_c, y, n_m, n_c) up to a constant:
        x_c, plus the substrate's displacement n_c kappa_c x_c / k_s when it is compliant."""
        if not p.compliant_substrate:
            return s[..., 0]
        return s[..., 0] * (1.0 + s[..., 3] * p.kappa_c / p.k_s)

    def advance(self, duration: float) -> Samples:
        return self._run(check_duration(duration), *self._clock.plan(check_duration(duration)))

    def _run_samples(self, n: int, deadline: float | None = None) -> Samples:
        c = self._clock
        dur = (c.sp - c.frac) + (n - 1) * c.sp
        return self._run(dur, [dur], [True] * n, c.k + n, 0.0, deadline)

    def _run(self, duration, segs, rec, k_new, frac_new, deadline=None) -> Samples:
        from scipy.integrate import solve_ivp

        c = self._clock
        p = self._params
        n_rec = int(sum(rec))
        k0 = c.k
        k = np.arange(k0 + 1, k0 + 1 + n_rec, dtype=np.int64)
        t = k * c.sp
        out = np.zeros((n_rec, 4))
        if segs:
            d = p.dimensionless()
            scale = np.array([d.l0, d.l0, 1.0, 1.0])
            s0 = self._s / scale
            offs = np.arange(1, n_rec + 1) * c.sp - c.frac  # [s] from now
            tau_end = float(sum(segs)) / d.tau
            ends_on_grid = n_rec > 0 and rec[-1]
            t_eval = offs / d.tau
            if ends_on_grid:
                t_eval[-1] = tau_end
            else:
                t_eval = np.append(t_eval, tau_end)
            t_eval = np.minimum(t_eval, tau_end)
            fun = _meanfield_rhs(d, self.law)
            if deadline is not None:
                fun = with_deadline(fun, deadline)
            Y = _lsoda_odeint(fun, s0, t_eval, self.rtol, self.atol)
            if Y is None:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # stiffness notes; failures are checked
                    sol = solve_ivp(
                        fun,
                        (0.0, tau_end),
                        s0,
                        method="Radau",
                        t_eval=t_eval,
                        rtol=self.rtol,
                        atol=self.atol,
                    )
                Y = sol.y.T
                if Y.shape[0] != t_eval.size or not np.all(np.isfinite(Y)):
                    raise RuntimeError(
                        f"mean-field integration failed at t = {c.t:g} s: {sol.message}"
                    )
            Y = Y * scale
            out = Y[:n_rec]
            self._s = Y[-1].copy()
        c.move(k_new, frac_new)
        x_c, y = out[:, 0], out[:, 1]
        n_m, n_c = np.maximum(out[:, 2], 0.0), np.maximum(out[:, 3], 0.0)
        traction = n_c * p.kappa_c * x_c
        events = []
        if duration > 0:
            allx = np.append(out, self._s[None, :], axis=0)
            f_m = float(np.mean(-allx[:, 2] * p.kappa_m * allx[:, 1]))
            f_c = float(np.mean(-allx[:, 3] * p.kappa_c * allx[:, 0]))
            events = self._regime.update(f_m, f_c, duration, p, c.t)
        return Samples(
            t=t,
            k=k,
            n_m=n_m,
            n_c=n_c,
            x_c=x_c.copy(),
            y=y.copy(),
            traction=traction,
            substrate_displacement=traction / p.k_s,
            filament_position=self._filament(out, p) - self._x_ref,
            events=events,
        )

    def get_state(self) -> dict:
        return {
            **self._grid_state(),
            "law": self.law,
            "rtol": self.rtol,
            "atol": self.atol,
            "s": self._s.copy(),
            "x_ref": self._x_ref,
            "initial": copy.deepcopy(self.initial),
        }

    def set_state(self, state: dict) -> None:
        self._restore_grid_state(state)
        self.law, self.rtol, self.atol = state["law"], float(state["rtol"]), float(state["atol"])
        self.initial = copy.deepcopy(state["initial"])
        self._s = np.array(state["s"], dtype=float)
        self._x_ref = float(state["x_ref"])
