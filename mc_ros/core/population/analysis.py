"""The population model's answer for a parameter point (:func:`analyse`, the document that
``mc_stability --theory population --json`` prints), its Hopf points along v_u and N_c, and
the N_c-v_u phase diagram.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Callable

import numpy as np
from scipy.optimize import brentq

from mc_ros.core.labels import Phase
from mc_ros.core.params import Params
from mc_ros.core.population.grid import PopulationError
from mc_ros.core.population.stability import pick_stable, stability
from mc_ros.core.population.steady import steady_states
from mc_ros.util.cli import children_ignore_sigint

__all__ = ["analyse", "hopf_points_vu", "hopf_points_Nc", "phase_diagram", "THEORY"]

THEORY = "population"


#: what ``analyse`` says when the steady state sits at V = 0 (k_off = 0)
NONSMOOTH_NOTE = (
    "k_off = 0: steady state at V = 0, where the rates are not differentiable "
    "(kinks at y = 0; stall only 0.033 nm above 3 sigma at Table 1 values). "
    "Eigenvalues are those of the centred-transport grid Jacobian: their sign is "
    "robust, their size is not converged; decide stability with integrate()"
)
#: what ``analyse`` says for ``compliant_substrate = true``
RIGID_NOTE = (
    "compliant_substrate = true: the population model is for a rigid substrate (the "
    "clutches load against a fixed anchor); k_s is ignored here"
)
#: what the model layer may raise for parameters outside its reach (reported, never raised)
_REPORTED = (PopulationError, np.linalg.LinAlgError, ValueError, ArithmeticError, RuntimeError)


def _empty() -> dict:
    return {
        "theory": THEORY,
        "phase": Phase.NFP,
        "eigenvalues": [],
        "oscillation_frequency_hz": None,
        "fixed_point": None,
        "steady_states": [],
        "coefficients": None,
    }


def analyse(p: Params, resolution: float = 1.0) -> dict:
    """Steady states, their stability and the phase of the point (NFP without steady state).

    The keys are those of ``mc_stability --theory population --json``: ``theory``,
    ``phase`` (a :class:`~mc_ros.core.labels.Phase`), ``eigenvalues`` (the rightmost 8 of the
    chosen steady state, [re, im] in 1/s), ``oscillation_frequency_hz``, ``fixed_point`` (the
    stable steady state if there is one, else the first: x_c [m], y [m], n_m, n_c,
    traction [N], filament_velocity [m/s]), ``steady_states`` (every root, the same fields
    plus ``phase``), ``coefficients`` (None: the quartic is the paper's alone), and when they
    apply ``error`` (why the phase is NFP), ``note`` (k_off = 0 at V = 0; a compliant
    substrate, which this model ignores). Never raises for bad model input."""
    out = _empty()
    notes = [RIGID_NOTE] if p.compliant_substrate else []
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # sparse solver notes; failures are caught
            sss = steady_states(p, resolution)
            for s in sss:
                stability(p, s)
    except _REPORTED as exc:
        out["error"] = str(exc)
        return _with_notes(out, notes)
    if not sss:
        out["error"] = "no root of the force balance (P6): no steady state"
        return _with_notes(out, notes)
    fp = pick_stable(sss)
    out["phase"] = fp.phase
    ev = fp.eigenvalues if fp.eigenvalues is not None else np.zeros(0, complex)
    out["eigenvalues"] = [[float(e.real), float(e.imag)] for e in ev[:8]]
    out["oscillation_frequency_hz"] = fp.oscillation_frequency_hz
    out["fixed_point"] = {k: v for k, v in fp.as_dict().items() if k != "phase"}
    out["steady_states"] = [s.as_dict() for s in sss]
    if fp.nonsmooth:
        notes.insert(0, NONSMOOTH_NOTE)
    return _with_notes(out, notes)


def _with_notes(out: dict, notes: list[str]) -> dict:
    if notes:
        out["note"] = "; ".join(notes)
    return out


def _growth(p: Params) -> tuple[float, float | None, str]:
    a = analyse(p)
    if not a["eigenvalues"]:
        return float("nan"), None, a["phase"]
    ev = np.array([complex(*e) for e in a["eigenvalues"]])
    cpx = ev[np.abs(ev.imag) > 1e-9 * np.maximum(1, np.abs(ev.real))]
    if cpx.size == 0:
        return float("nan"), None, a["phase"]
    k = np.argmax(cpx.real)
    return float(cpx[k].real), abs(cpx[k].imag) / (2 * math.pi), a["phase"]


def _hopf_scan(p: Params, name: str, values: np.ndarray) -> dict:
    g = np.array([_growth(p.replace(**{name: float(v)}))[0] for v in values])
    pts = []
    for i in range(len(values) - 1):
        if np.isfinite(g[i]) and np.isfinite(g[i + 1]) and np.sign(g[i]) != np.sign(g[i + 1]):
            try:
                v = brentq(
                    lambda v: _growth(p.replace(**{name: float(v)}))[0],
                    values[i],
                    values[i + 1],
                    rtol=1e-4,
                )
            except ValueError:
                continue
            pts.append(
                {
                    name: float(v),
                    "frequency_hz": _growth(p.replace(**{name: float(v)}))[1],
                    "direction": "stable->unstable" if g[i] < 0 else "unstable->stable",
                }
            )
    return {
        "parameter": name,
        "searched": [float(values[0]), float(values[-1])],
        "n_grid": len(values),
        "hopf": pts,
    }


def hopf_points_vu(p: Params, v_range=None, n: int = 24) -> dict:
    """Hopf points (leading complex pair crosses Re = 0) along v_u [m/s] at p's other values."""
    lo, hi = v_range or (0.05 * p.v0, 20 * p.v0)
    return _hopf_scan(p, "v_u", np.geomspace(lo, hi, n))


def hopf_points_Nc(p: Params, Nc_range=None, n: int = 24) -> dict:
    """Hopf points along N_c at p's other values."""
    lo, hi = Nc_range or (1.0, 40.0)
    return _hopf_scan(p, "N_c", np.geomspace(lo, hi, n))


def _diagram_point(args) -> tuple[str, float, float]:
    """(phase, leading frequency [Hz] or NaN, real part of the rightmost eigenvalue [1/s])."""
    p, nc, vu, res = args
    a = analyse(p.replace(N_c=float(nc), v_u=float(vu)), res)
    lead = a["eigenvalues"][0][0] if a["eigenvalues"] else float("nan")
    return str(a["phase"]), a["oscillation_frequency_hz"] or float("nan"), lead


#: environment of the diagram's worker processes: one BLAS/OpenMP thread each (with two
#: threads per worker the dense eigenvalue survey costs ~5x the CPU on a 2-core machine)
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _pool_map(jobs: list, processes: int, progress: Callable[[int], None] | None) -> list:
    """``_diagram_point`` over ``jobs`` (in order) on ``processes`` fresh worker processes
    (spawned with :data:`WORKER_ENV`, so that numpy starts with one BLAS thread), calling
    ``progress(done)`` as points finish; in this process when ``processes`` <= 1 or the
    points are few."""
    tick = progress or (lambda _done: None)
    out: list = []
    if processes <= 1 or len(jobs) < 4 * processes:
        for j in jobs:
            out.append(_diagram_point(j))
            tick(len(out))
        return out
    import multiprocessing as mp

    saved = {k: os.environ.get(k) for k in WORKER_ENV}
    os.environ.update(WORKER_ENV)
    try:
        with children_ignore_sigint():  # Ctrl-C: this process ends the pool, quietly
            pool = mp.get_context("spawn").Pool(processes)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    chunk = max(1, min(4, len(jobs) // (8 * processes)))
    with pool:
        for r in pool.imap(_diagram_point, jobs, chunksize=chunk):
            out.append(r)
            tick(len(out))
    return out


def phase_diagram(
    p: Params,
    N_c_values,
    v_u_values,
    processes: int = 2,
    resolution: float = 1.0,
    progress: Callable[[int], None] | None = None,
) -> dict:
    """Phase (S, SS, US, U, NFP) and leading frequency [Hz] on an N_c x v_u grid [1, m/s].

    Returns ``N_c``, ``v_u`` [m/s], ``phase`` (strings, rows along N_c), ``frequency_hz``
    (NaN where the leading eigenvalue is real) and ``leading_real`` [1/s] (its zero contour
    is the Hopf line). Points are independent; ``processes`` worker processes share the work
    (one BLAS thread each). ``progress(done)`` is called with the number of points
    finished."""
    jobs = [(p, nc, vu, resolution) for nc in N_c_values for vu in v_u_values]
    res = _pool_map(jobs, processes, progress)
    shape = (len(N_c_values), len(v_u_values))
    return {
        "N_c": np.asarray(N_c_values, float),
        "v_u": np.asarray(v_u_values, float),
        "phase": np.array([r[0] for r in res], dtype=object).reshape(shape),
        "frequency_hz": np.array([r[1] for r in res], float).reshape(shape),
        "leading_real": np.array([r[2] for r in res], float).reshape(shape),
    }
