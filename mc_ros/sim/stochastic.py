"""The per-molecule stochastic simulator: :class:`StochasticSimulator` drives the numba kernel
(:mod:`mc_ros.sim.kernel`, algorithm in docs/kernel.md) through the streaming interface of
:mod:`mc_ros.sim.base`. No ROS import here.
"""

from __future__ import annotations

import copy
import math
import time
from collections import deque
from types import ModuleType

import numpy as np

from mc_ros.core.params import ParameterError, Params
from mc_ros.sim.base import (
    DEFAULT_SAMPLE_PERIOD,
    GridSimulator,
    Samples,
    check_budget,
    check_duration,
    check_params,
    check_positive,
    check_sample_count,
)
from mc_ros.sim.layout import (
    FST,
    FST_INT_F_CLUTCH,
    FST_INT_F_MOTOR,
    FST_TIME,
    FST_WIN_LEFT,
    FST_X,
    FST_Z,
    IST,
    IST_FIRST_COUNTER,
    IST_N_C,
    IST_N_C_TOTAL,
    IST_N_M,
    IST_N_M_TOTAL,
    IST_STOPS,
    OUT,
    OUT_FILAMENT_POSITION,
    OUT_N_C,
    OUT_N_M,
    OUT_TRACTION,
    OUT_X_C,
    OUT_Y,
)

__all__ = ["StochasticSimulator", "DEFAULT_MAX_STEP", "MAX_MOLECULE_RATE", "too_fast"]

#: Default horizon of the stochastic kernel's rate bound [s]: a speed setting (the kernel is exact
#: for any value), the fastest at Table 1.
DEFAULT_MAX_STEP = 2.0e-4

#: Highest rate [1/s] at which the events of one molecule may recur for a live stream: a motor
#: stepping at v_u / sigma or v_b / sigma (it steps on to stall, then back and forth around
#: it), a motor or a clutch cycling between free and attached at 1 / (1 / on + 1 / off). The
#: kernel draws every event, some 1e7-1e8 per second of wall time, so one sample (5 ms at
#: 200 Hz) of one such molecule takes a minute or more to compute; below it the stream runs
#: slowly (k_on = k_off = 1e10 1/s: ~1 sample per second, flagged on /diagnostics), far above
#: it no simulated time passes at all (sigma = 1e-300 m: 1e294 steps per second).
MAX_MOLECULE_RATE = 1e12


def _cycle(on: float, off: float) -> float:
    """Rate [1/s] of a free -> attached -> free cycle (0 when one side never happens)."""
    if on <= 0 or off <= 0:
        return 0.0
    return 1.0 / (1.0 / on + 1.0 / off)


def too_fast(p: Params, limit: float = MAX_MOLECULE_RATE) -> str:
    """Why the stochastic kernel cannot stream ``p`` ("" when it can): a molecule's events
    recur faster than ``limit`` [1/s] (see :data:`MAX_MOLECULE_RATE`); names the parameters."""
    rates: tuple[tuple[str, float, str, str, str], ...]
    with np.errstate(all="ignore"):
        rates = (
            ("v_u / sigma", p.v_u / p.sigma, "a motor steps", "v_u", "sigma"),
            ("v_b / sigma", p.v_b / p.sigma, "a motor steps back", "v_b", "sigma"),
            (
                "1 / (1 / omega_a + 1 / omega_d0)",
                _cycle(p.omega_a, p.omega_d0),
                "a motor binds and unbinds",
                "omega_a",
                "omega_d0",
            ),
            (
                "1 / (1 / k_on + 1 / k_off)",
                _cycle(p.k_on, p.k_off),
                "a clutch binds and unbinds",
                "k_on",
                "k_off",
            ),
        )
    if p.N_m == 0:
        rates = rates[3:]
    for text, rate, what, a, b in rates:
        if not rate <= limit:
            return (
                f"{what} at {text} = {rate:.3g} 1/s ({a} = {getattr(p, a):g}, "
                f"{b} = {getattr(p, b):g}): faster than the {limit:g} 1/s per molecule the "
                "stochastic kernel can stream (it draws every event)"
            )
    return ""


def _kernel() -> ModuleType:
    """:mod:`mc_ros.sim.kernel`, imported on first use: numba loads with the first simulator,
    not with this module."""
    from mc_ros.sim import kernel

    return kernel


def _text(value) -> str:
    """A parameter value for a change description (a switch as true/false)."""
    return str(value).lower() if isinstance(value, bool) else f"{value:g}"


def _check_count(name: str, value: float) -> int:
    if value != math.floor(value):
        raise ParameterError(
            f"{name} = {value!r} must be an integer for the stochastic model (molecule count)"
        )
    return int(value)


class StochasticSimulator(GridSimulator):
    """The per-molecule stochastic model (see the module docstring for the interface)."""

    model = "stochastic"
    integral_counts = True
    run_options = frozenset({"max_step"})

    def __init__(
        self,
        params: Params,
        seed: int = 0,
        sample_period: float = DEFAULT_SAMPLE_PERIOD,
        max_step: float = DEFAULT_MAX_STEP,
        clamped: bool = False,
        initial: str = "free",
    ):
        check_params(params)
        self.max_step = check_positive("max_step", max_step)
        self.clamped = bool(clamped)
        if initial not in ("free", "bound"):
            raise ParameterError(f"initial = {initial!r}: expected 'free' or 'bound'")
        self.initial = initial
        self._counts(params)
        self._stop_costs: deque[float] = deque(maxlen=9)  # see _STOP_COST_GUESS
        super().__init__(params, seed=seed, sample_period=sample_period)

    # -- properties -------------------------------------------------------------------------
    @property
    def counters(self) -> dict:
        """Cumulative event counts since reset (motor_attach, ..., stops) and clip count."""
        return {name: int(self._ist[i]) for name, i in IST.items() if i >= IST_FIRST_COUNTER}

    # -- helpers ----------------------------------------------------------------------------
    @staticmethod
    def _counts(p: Params) -> tuple[int, int]:
        return _check_count("N_m", p.N_m), _check_count("N_c", p.N_c)

    def _alloc_scratch(self) -> None:
        """The kernel's scratch array: the motors' cumulative rate bounds."""
        self._scratch = (np.zeros(int(self._ist[IST_N_M_TOTAL])),)

    # -- interface --------------------------------------------------------------------------
    def _reset_model(self) -> None:
        N_m, N_c = self._counts(self._params)
        self._rng = np.random.Generator(np.random.PCG64(self.seed))
        self._bm, self._ac, self._ist, self._fst = _kernel().new_state(
            N_m, N_c, clutches_bound=(self.initial == "bound")
        )
        self._par = _kernel().pack_params(self._params, self.max_step, self.clamped)
        self._alloc_scratch()

    def set_params(self, params: Params) -> list[str]:
        """Use ``params`` from now on; returns a description of the changes."""
        check_params(params)
        N_m, N_c = self._counts(params)
        old = self._params
        events: list[str] = []
        t = self.t
        for name, value in params.to_dict().items():
            before = getattr(old, name)
            if value != before and name not in ("N_m", "N_c"):
                events.append(f"t={t:.6f} s: {name} {_text(before)} -> {_text(value)}")
        n_c_before = int(self._ist[IST_N_C])
        x_s_before = self._traction(old) / old.k_s
        events += self._resize("N_m", N_m, "motor", IST_N_M, IST_N_M_TOTAL, "_bm", t)
        events += self._resize("N_c", N_c, "clutch", IST_N_C, IST_N_C_TOTAL, "_ac", t)
        self._params = params
        if params.compliant_substrate and (
            params.k_s != old.k_s
            or params.kappa_c != old.kappa_c
            or int(self._ist[IST_N_C]) != n_c_before
        ):
            events += self._relax_substrate(x_s_before, t)
        self._par = _kernel().pack_params(params, self.max_step, self.clamped)
        self._fst[FST_WIN_LEFT] = 0.0  # the kernel's rate bound is for the old parameters
        self._alloc_scratch()
        return events

    def _traction(self, p: Params) -> float:
        """Traction [N] = kappa_c sum of the attached clutches' extensions, with ``p``."""
        n_c = int(self._ist[IST_N_C])
        return float(p.kappa_c * np.sum(self._fst[FST_Z] - self._ac[:n_c]))

    def _relax_substrate(self, x_s_before: float, t: float) -> list[str]:
        """The compliant substrate relaxes at once to force balance, k_s x_s = traction, with
        the current parameters and attached clutches, from the displacement ``x_s_before`` [m]
        it had (traction / k_s before the change; for a rigid substrate the read-out). The
        filament and the clutch anchors stay; every clutch extension moves by the substrate's
        change (docs/substrate.md, "Switching live")."""
        p = self._params
        n_c = int(self._ist[IST_N_C])
        before = self._traction(p)
        u = self._fst[FST_Z] + x_s_before  # Z with the substrate back at rest
        x_s = p.kappa_c * (n_c * u - float(np.sum(self._ac[:n_c]))) / (p.k_s + n_c * p.kappa_c)
        self._fst[FST_Z] = u - x_s
        after = self._traction(p)
        return [
            f"t={t:.6f} s: substrate relaxed to k_s x_s = traction: x_s "
            f"{x_s_before * 1e9:.4g} -> {x_s * 1e9:.4g} nm, traction {before * 1e12:.4g} -> "
            f"{after * 1e12:.4g} pN"
        ]

    def _resize(self, name, new_total, noun, i_att, i_tot, arr_name, t) -> list[str]:
        old_total = int(self._ist[i_tot])
        if new_total == old_total:
            return []
        n_att = int(self._ist[i_att])
        arr = getattr(self, arr_name)
        msg = f"t={t:.6f} s: {name} {old_total} -> {new_total}: "
        if new_total > old_total:
            msg += (
                f"added {new_total - old_total} free {noun}es"
                if noun == "clutch"
                else f"added {new_total - old_total} free {noun}s"
            )
            new_arr = np.zeros(new_total)
            new_arr[:n_att] = arr[:n_att]
        else:
            free = old_total - n_att
            drop = old_total - new_total
            drop_free = min(free, drop)
            drop_att = drop - drop_free
            plural = "es" if noun == "clutch" else "s"
            msg += f"removed {drop_free} free {noun}{plural}"
            if drop_att:
                X = self._fst[FST_X]
                ext = X - arr[n_att - drop_att : n_att]
                kappa = self._params.kappa_c if noun == "clutch" else self._params.kappa_m
                msg += (
                    f" and {drop_att} attached {noun}{plural} (carrying "
                    f"{kappa * ext.sum() * 1e12:.4g} pN)"
                )
                self._ist[i_att] = n_att - drop_att
            new_arr = np.zeros(new_total)
            keep = n_att - drop_att
            new_arr[:keep] = arr[:keep]
        setattr(self, arr_name, new_arr)
        self._ist[i_tot] = new_total
        return [msg]

    def advance(self, duration: float) -> Samples:
        """Simulate ``duration`` [s]; samples with t in (t_prev, t_prev + duration]."""
        return self._run(*self._clock.plan(check_duration(duration)))

    def advance_samples(self, n: int, budget_s: float | None = None) -> Samples:
        """Simulate up to exactly ``n`` more grid samples (fewer if ``budget_s`` [s] runs out)."""
        n = check_sample_count(n)
        budget = check_budget(budget_s)
        c = self._clock
        segs = ([c.rest()] + [c.sp] * (int(n) - 1)) if n > 0 else []
        if budget is None:
            return self._run(segs, [True] * len(segs), c.k + int(n), 0.0 if n > 0 else c.frac)
        return self._run_budgeted(segs, budget)

    #: the kernel's cost [s] per stop and "visit" (each stop visits every attached motor and
    #: clutch, plus a fixed part worth ~:data:`_STOP_FIXED_VISITS` visits: random draws, the
    #: filament move): a first guess, then the median of the last measurements (robust to a
    #: compile or a GC pause), each from a call of >= :data:`_MEASURE_VISITS` visits with the
    #: Python-to-numba call overhead :data:`_CALL_OVERHEAD` [s] taken off
    _STOP_COST_GUESS = 2e-8
    _STOP_FIXED_VISITS = 4
    _MEASURE_VISITS = 200
    _CALL_OVERHEAD = 4e-5

    def _stop_cost(self) -> float:
        costs = self._stop_costs
        return float(np.median(costs)) if costs else self._STOP_COST_GUESS

    def _measured(self, seconds: float, visits: float) -> None:
        if visits >= self._MEASURE_VISITS:
            busy = max(seconds - self._CALL_OVERHEAD, 0.2 * seconds)
            self._stop_costs.append(busy / visits)

    def _visits(self, motors: str = "n_m", clutches: str = "n_c") -> int:
        """Visits per stop with the attached (default) or, with "N_m", "N_c", all molecules."""
        ist = self._ist
        return self._STOP_FIXED_VISITS + int(ist[IST[motors]] + ist[IST[clutches]])

    def _run_budgeted(self, segs: list[float], budget: float) -> Samples:
        """``advance_samples`` in kernel calls of a bounded number of stops until ``budget``
        [s] of wall time is used; the interrupted sample's progress is kept in the clock.

        Each call is given half the time left, at the measured cost per stop and attached
        molecule, assuming every stop binds one more molecule, so a growing population cannot
        overrun the budget by much.
        """
        c = self._clock
        deadline = time.perf_counter() + budget
        before = self._fst[list(self._INTEGRALS)].copy()
        seg = np.asarray(segs, dtype=np.float64)
        rows: list[np.ndarray] = []
        done = 0
        i_stops = IST_STOPS
        n_all = self._visits("N_m", "N_c")
        while seg.size:
            left = deadline - time.perf_counter() - self._CALL_OVERHEAD
            if left <= 0 and rows:  # every call makes some progress, however small the budget
                break
            left = max(left, 0.0)
            n_att = self._visits()
            cost = self._stop_cost()
            # worst case every stop binds one more molecule until all are bound: S stops cost
            # at most cost * S * min(n_att + S / 2, n_all); spend half the time left
            s_grow = math.sqrt(n_att * n_att + left / cost) - n_att
            s_full = 0.5 * left / (cost * n_all)
            max_stops = max(10, int(max(s_grow, s_full)))
            stops0, t_start = int(self._ist[i_stops]), time.perf_counter()
            out, s_stop = self._kernel(seg, np.ones(seg.size, dtype=np.bool_), max_stops)
            visits = (int(self._ist[i_stops]) - stops0) * 0.5 * (n_att + self._visits())
            self._measured(time.perf_counter() - t_start, visits)
            rows.append(out)
            done += out.shape[0]
            if s_stop < 0:
                seg = seg[:0]
                break
            seg = seg[s_stop:]
        rest: float | None = None  # exact time still to simulate in the unfinished sample
        if seg.size:
            self._budget_exceeded += 1
            rest = float(seg[0])
        out = np.concatenate(rows) if rows else np.zeros((0, len(OUT)))
        return self._samples(out, c.k + done, 0.0 if rest is None else c.sp - rest, before, rest)

    def _kernel(self, seg: np.ndarray, rec: np.ndarray, max_stops: int = 0):
        """One kernel call over ``seg`` (modified in place when interrupted): (rows, s_stop)."""
        out = np.zeros((int(rec.sum()), len(OUT)))
        irow, s_stop = _kernel().run_segments(
            self._rng,
            self._par,
            self._bm,
            self._ac,
            self._ist,
            self._fst,
            seg,
            rec,
            out,
            *self._scratch,
            max_stops,
        )
        return out[:irow], int(s_stop)

    def _run(self, segs, rec, k_new, frac_new) -> Samples:
        before = self._fst[list(self._INTEGRALS)].copy()
        out = np.zeros((0, len(OUT)))
        if segs:
            out, _ = self._kernel(
                np.asarray(segs, dtype=np.float64), np.asarray(rec, dtype=np.bool_)
            )
        return self._samples(out, k_new, frac_new, before)

    _INTEGRALS = (FST_INT_F_MOTOR, FST_INT_F_CLUTCH, FST_TIME)

    def _samples(
        self,
        out: np.ndarray,
        k_new: int,
        frac_new: float,
        before: np.ndarray,
        left: float | None = None,
    ) -> Samples:
        """Samples from the kernel's rows; moves the clock to (k_new, frac_new). ``before``:
        the force and time integrals (``_INTEGRALS``) before the kernel ran."""
        c = self._clock
        n_rec = out.shape[0]
        fst = self._fst
        k0 = c.k
        c.move(k_new, frac_new, left)
        k = np.arange(k0 + 1, k0 + 1 + n_rec, dtype=np.int64)
        t = k * c.sp
        p = self._params
        traction = out[:, OUT_TRACTION].copy()
        d_fm, d_fc, d_t = fst[list(self._INTEGRALS)] - before
        events = []
        if d_t > 0:
            events = self._regime.update(d_fm / d_t, d_fc / d_t, d_t, p, c.t)
        return Samples(
            t=t,
            k=k,
            n_m=out[:, OUT_N_M].copy(),
            n_c=out[:, OUT_N_C].copy(),
            y=out[:, OUT_Y].copy(),
            x_c=out[:, OUT_X_C].copy(),
            traction=traction,
            substrate_displacement=traction / p.k_s,
            filament_position=out[:, OUT_FILAMENT_POSITION].copy(),
            events=events,
        )

    def get_state(self) -> dict:
        """Complete snapshot (copies); :meth:`set_state` restores it exactly."""
        return {
            **self._grid_state(),
            "max_step": self.max_step,
            "clamped": self.clamped,
            "initial": self.initial,
            "bm": self._bm.copy(),
            "ac": self._ac.copy(),
            "ist": self._ist.copy(),
            "fst": self._fst.copy(),
            "rng": copy.deepcopy(self._rng.bit_generator.state),
        }

    def set_state(self, state: dict) -> None:
        """Restore a snapshot from :meth:`get_state`."""
        self._restore_grid_state(state)
        self._counts(self._params)
        self.max_step = float(state["max_step"])
        self.clamped = bool(state["clamped"])
        self.initial = state["initial"]
        self._bm = np.array(state["bm"], dtype=np.float64)
        self._ac = np.array(state["ac"], dtype=np.float64)
        self._ist = np.array(state["ist"], dtype=np.int64)
        if self._ist.size < len(IST):  # a state from before the newer counters
            self._ist = np.append(self._ist, np.zeros(len(IST) - self._ist.size, dtype=np.int64))
        self._fst = np.array(state["fst"], dtype=np.float64)
        if self._fst.size < len(FST):  # a state from before the newer slots (zero: no bound)
            size = self._fst.size
            self._fst = np.append(self._fst, np.zeros(len(FST) - size))
            if size <= FST_Z:  # from before the substrate slot: Z moved with X
                self._fst[FST_Z] = self._fst[FST_X]
        self._rng = np.random.Generator(np.random.PCG64())
        self._rng.bit_generator.state = copy.deepcopy(state["rng"])
        self._par = _kernel().pack_params(self._params, self.max_step, self.clamped)
        self._alloc_scratch()
