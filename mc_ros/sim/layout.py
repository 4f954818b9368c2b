"""The array layout of the stochastic kernel (:mod:`mc_ros.sim.kernel`), written once.

The kernel keeps its parameters and state in four flat numpy arrays so that numba can take
them as plain arguments. Each slot has a named integer constant below; the numba code indexes
with these names (module-level ints are compile-time constants for numba), and the name ->
index dicts :data:`PAR`, :data:`IST`, :data:`FST`, :data:`OUT` used from Python are built from
the same constants.

* ``par`` (float64, SI units): the model parameters and two settings;
* ``ist`` (int64): molecule counts, totals, then cumulative event counters;
* ``fst`` (float64): the filament position and the running force and time integrals;
* ``out`` (float64, one row per sample): the columns of a sample row.

Changing a value here changes the compiled kernel: numba freezes these constants into its
cache, which the kernel checks against this module on first use (see its docstring).
"""

from __future__ import annotations

# -- par: float64 parameter vector (SI) --------------------------------------------------------
PAR_V_U = 0  #: unloaded motor velocity [m/s]
PAR_V_B = 1  #: back velocity magnitude [m/s]
PAR_OMEGA_A = 2  #: motor attachment rate [1/s]
PAR_OMEGA_D0 = 3  #: bare motor detachment rate [1/s]
PAR_K_ON = 4  #: clutch attachment rate [1/s]
PAR_K_OFF = 5  #: bare clutch detachment rate [1/s]
PAR_F_S = 6  #: stall force [N]
PAR_F_D = 7  #: motor detachment force scale [N]
PAR_F_B = 8  #: clutch rupture force scale [N]
PAR_KAPPA_M = 9  #: motor spring constant [N/m]
PAR_KAPPA_C = 10  #: clutch spring constant [N/m]
PAR_GAMMA = 11  #: friction coefficient [N s/m]
PAR_KBT = 12  #: thermal energy [J]
PAR_SIGMA = 13  #: motor step [m]
PAR_MAX_STEP = 14  #: horizon of the thinning bound [s] (speed only; the scheme is exact)
PAR_CLAMPED = 15  #: 1.0: the filament is pinned
PAR_K_S = 16  #: substrate stiffness [N/m]
PAR_COMPLIANT = 17  #: 1.0: the clutches load the substrate spring k_s (docs/substrate.md)

# -- ist: int64 state vector ------------------------------------------------------------------
IST_N_M = 0  #: attached motors n_m
IST_N_C = 1  #: attached clutches n_c
IST_N_M_TOTAL = 2  #: motors N_m
IST_N_C_TOTAL = 3  #: clutches N_c
IST_MOTOR_ATTACH = 4  #: event counters from here on (cumulative since reset)
IST_MOTOR_DETACH = 5
IST_STEP_FORWARD = 6
IST_STEP_BACK = 7
IST_CLUTCH_ATTACH = 8
IST_CLUTCH_DETACH = 9
IST_CLIPPED = 10  #: load factors clipped at the exponent cap
IST_STOPS = 11  #: kernel steps: event candidates (accepted or thinned), horizon ends, samples
IST_BOUND_EXCEEDED = 12  #: thinning candidates whose rate exceeded the bound (expected: never)

# -- fst: float64 state vector ----------------------------------------------------------------
FST_X = 0  #: filament position X in the current frame [m]
FST_X_OFFSET = 1  #: sum of the re-base shifts: the filament position is X_offset + X [m]
FST_INT_F_MOTOR = 2  #: time integral of the motors' force on the filament [N s]
FST_INT_F_CLUTCH = 3  #: time integral of the clutches' force on the filament [N s]
FST_TIME_NO_CLUTCH = 4  #: time with no clutch attached [s]
FST_TIME = 5  #: simulated time [s]
#: clutch-frame coordinate Z = X - x_s (filament minus substrate displacement) in the frame of
#: the clutch anchors [m]: a clutch's extension is Z - anchor. Rigid substrate: Z moves with X.
FST_Z = 6
#: thinning window: time left [s] of the current rate bound's horizon (<= 0: none yet) ...
FST_WIN_LEFT = 7
#: ... and the filament position X and clutch frame Z at its start, in the current frame [m]
FST_WIN_X = 8
FST_WIN_Z = 9

# -- out: columns of a sample row -------------------------------------------------------------
OUT_N_M = 0  #: attached motors
OUT_N_C = 1  #: attached clutches
OUT_Y = 2  #: mean motor extension [m]
OUT_X_C = 3  #: mean clutch extension [m]
OUT_TRACTION = 4  #: sum of kappa_c x_i [N]
OUT_FILAMENT_POSITION = 5  #: filament displacement since the start [m]

#: Name -> index of ``par`` (the names are the :class:`~mc_ros.core.params.Params` fields).
PAR = {
    "v_u": PAR_V_U,
    "v_b": PAR_V_B,
    "omega_a": PAR_OMEGA_A,
    "omega_d0": PAR_OMEGA_D0,
    "k_on": PAR_K_ON,
    "k_off": PAR_K_OFF,
    "f_s": PAR_F_S,
    "f_d": PAR_F_D,
    "F_b": PAR_F_B,
    "kappa_m": PAR_KAPPA_M,
    "kappa_c": PAR_KAPPA_C,
    "Gamma": PAR_GAMMA,
    "kBT": PAR_KBT,
    "sigma": PAR_SIGMA,
    "max_step": PAR_MAX_STEP,
    "clamped": PAR_CLAMPED,
    "k_s": PAR_K_S,
    "compliant_substrate": PAR_COMPLIANT,
}
#: Name -> index of ``ist``: counts, totals, then the counters of ``StochasticSimulator.counters``.
IST = {
    "n_m": IST_N_M,
    "n_c": IST_N_C,
    "N_m": IST_N_M_TOTAL,
    "N_c": IST_N_C_TOTAL,
    "motor_attach": IST_MOTOR_ATTACH,
    "motor_detach": IST_MOTOR_DETACH,
    "step_forward": IST_STEP_FORWARD,
    "step_back": IST_STEP_BACK,
    "clutch_attach": IST_CLUTCH_ATTACH,
    "clutch_detach": IST_CLUTCH_DETACH,
    "clipped": IST_CLIPPED,
    "stops": IST_STOPS,
    "bound_exceeded": IST_BOUND_EXCEEDED,
}
#: Index of the first event counter in ``ist``.
IST_FIRST_COUNTER = IST_MOTOR_ATTACH
#: Name -> index of ``fst``.
FST = {
    "X": FST_X,
    "X_offset": FST_X_OFFSET,
    "int_F_motor": FST_INT_F_MOTOR,
    "int_F_clutch": FST_INT_F_CLUTCH,
    "time_no_clutch": FST_TIME_NO_CLUTCH,
    "time": FST_TIME,
    "Z": FST_Z,
    "win_left": FST_WIN_LEFT,
    "win_X": FST_WIN_X,
    "win_Z": FST_WIN_Z,
}
#: Name -> column of a sample row ``out``.
OUT = {
    "n_m": OUT_N_M,
    "n_c": OUT_N_C,
    "y": OUT_Y,
    "x_c": OUT_X_C,
    "traction": OUT_TRACTION,
    "filament_position": OUT_FILAMENT_POSITION,
}

for _name, _table in (("PAR", PAR), ("IST", IST), ("FST", FST), ("OUT", OUT)):
    if sorted(_table.values()) != list(range(len(_table))):
        raise ImportError(f"mc_ros.sim.layout: {_name} indices must be 0..{len(_table) - 1}")

#: Every index above, in one tuple: what the kernel's stale-cache check compares.
LAYOUT = tuple(i for t in (PAR, IST, FST, OUT) for i in t.values())

__all__ = ["PAR", "IST", "FST", "OUT", "LAYOUT"] + sorted(
    name for name in dir() if name.startswith(("PAR_", "IST_", "FST_", "OUT_"))
)
