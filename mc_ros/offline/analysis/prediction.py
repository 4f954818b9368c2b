"""The mean-field prediction of a segment's parameters, and its caches (docs/analysis.md).

:func:`predict` gives the ``predicted`` object of ``mc_analyze --json``: the linear analysis
(the registry's mean-field theory, :func:`mc_ros.core.theory.get_theory`, milliseconds) and,
for US/U points, the fate of the mean-field ODE (:func:`mc_ros.core.dynamics.classify`, about
a second).
:func:`mean_field_reference` is the mean-field trajectory the report draws beside a recording.
Each is cached per parameter set (:func:`params_key`);
:func:`limit_cycles_in_background` fills the ODE cache while the statistics are computed.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import functools
from collections.abc import Iterable, Iterator, Mapping
from typing import Any

import numpy as np

from mc_ros.core.labels import Phase, TrajectoryKind
from mc_ros.core.params import Params
from mc_ros.core.theory import get_theory
from mc_ros.offline.analysis.classify import expected_classes

__all__ = ["predict", "params_key", "limit_cycles_in_background", "mean_field_reference"]


def params_key(p: Params) -> tuple:
    """A hashable key of a parameter set (the caches' key)."""
    return tuple(sorted(p.to_dict().items()))


@functools.lru_cache(maxsize=256)
def _linear_cached(key: tuple) -> dict:
    """The linear part of the prediction (milliseconds): the mean-field theory's result and
    its Hopf points along v_u."""
    theory = get_theory("meanfield")
    p = Params.from_mapping(dict(key), ignore=())
    res = theory.analyse(p)
    try:
        hopf = theory.boundaries(p, v_u_max=max(15 * p.v0, 2 * p.v_u))["boundaries"]["hopf_v_u"]
    except Exception:  # noqa: BLE001 - boundaries are extra information
        hopf = []
    dist = None
    if hopf:
        nearest = min(hopf, key=lambda h: abs(p.v_u - h))
        dist = float(p.v_u - nearest)
    re = [e[0] for e in res.eigenvalues]
    slow = min((abs(r) for r in re if abs(r) > 1e-9), default=None)
    mf = {Phase.S: TrajectoryKind.STEADY, Phase.SS: TrajectoryKind.DECAYING_OSCILLATION}.get(
        res.phase
    )
    return {
        "phase": res.phase,
        "hopf_distance_v_u": dist,
        "oscillation_frequency_hz": res.oscillation_frequency_hz,
        "limit_cycle": None,
        "fixed_point_exists": res.fixed_point is not None,
        "fixed_point": res.fixed_point,
        "hopf_v_u": [float(h) for h in hopf],
        "hopf_frequency_hz": res.details["hopf_frequency_hz"],
        "slowest_rate_per_s": slow,
        "mean_field_class": mf,
    }


@functools.lru_cache(maxsize=256)
def _limit_cycle_cached(key: tuple) -> dict:
    """The mean-field ODE's fate (about a second; only for US/U points)."""
    from mc_ros.core.dynamics import classify

    p = Params.from_mapping(dict(key), ignore=())
    try:
        c = classify(p, rtol=1e-7)  # the same cycle as rtol 1e-10 to 6 digits, 1.6 x faster
    except Exception as exc:  # noqa: BLE001 - keep the linear prediction
        return {"mean_field_error": f"{type(exc).__name__}: {exc}"}
    out: dict[str, Any] = {"mean_field_class": c.cls}
    if c.cls == TrajectoryKind.LIMIT_CYCLE and c.frequency_hz:
        out["limit_cycle"] = {
            "frequency_hz": float(c.frequency_hz),
            "amplitude_x_c": None if c.amplitude_x_c is None else float(c.amplitude_x_c),
        }
    return out


def _needs_ode(lin: dict) -> bool:
    """Whether only the mean-field ODE tells the fate (a US or U point)."""
    return lin["phase"] in (Phase.US, Phase.U)


def predict(p: Params, *, limit_cycle: bool = True) -> dict:
    """The ``predicted`` object of one parameter set (cached per parameter set).

    ``phase`` (S/SS/US/U, linear analysis), ``hopf_distance_v_u`` [m/s] = v_u minus the
    nearest Hopf v_u at these parameters (positive on the high-v_u side; None without a Hopf
    line), ``oscillation_frequency_hz`` (imaginary part of the leading complex eigenvalue),
    ``limit_cycle`` (mean-field ODE: ``frequency_hz``, ``amplitude_x_c`` [m], or None), and
    extras (``mean_field_class``, ``fixed_point``, ``hopf_v_u``, ``expected_classes``).
    ``limit_cycle=False`` skips the ODE integration (then US/U allow both
    sustained_oscillation and runaway).
    """
    key = params_key(p)
    out = dict(_linear_cached(key))
    if limit_cycle and _needs_ode(out):
        out.update(_limit_cycle_cached(key))
    out["expected_classes"] = expected_classes(out)
    return out


@contextlib.contextmanager
def limit_cycles_in_background(parameter_sets: Iterable[Mapping[str, float]]) -> Iterator[None]:
    """Integrate the mean-field ODEs of the US/U ``parameter_sets`` in a background thread
    while the body runs (numpy/scipy release the GIL for the long array operations); on exit
    wait for them, so that :func:`predict` then finds them cached."""
    todo: dict[tuple, None] = {}  # ordered, without repeats
    for values in parameter_sets:
        key = params_key(Params.from_mapping(values, ignore=()))
        if _needs_ode(_linear_cached(key)):
            todo[key] = None
    if not todo:
        yield
        return
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=1)
    futures = [pool.submit(_limit_cycle_cached, key) for key in todo]
    try:
        yield
    finally:
        for fut in futures:
            fut.result()
        pool.shutdown()


@functools.lru_cache(maxsize=64)
def _mf_cached(key: tuple, span: float):
    from mc_ros.core.dynamics import initial_state, integrate

    p = Params.from_mapping(dict(key), ignore=())
    settle = 4.0
    s0 = initial_state(p)
    tr = integrate(p, settle, s0, rtol=1e-7, n_points=int(settle * 200))
    if tr.runaway:
        return tr.t, tr.x_c, tr.n_m
    tr2 = integrate(p, span, tr.final_state, rtol=1e-7, n_points=max(200, int(span * 400)))
    return tr2.t, tr2.x_c, tr2.n_m


def mean_field_reference(p: Params, span: float = 2.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t [s], x_c [m], n_m) of the mean-field ODE at ``p`` over ``span`` seconds, after
    4 s from the perturbed fixed point (the limit cycle, the fixed point, or a runaway)."""
    return _mf_cached(params_key(p), float(round(span, 3)))
