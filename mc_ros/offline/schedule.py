"""Parameter-change schedules: parse, check, and run a simulator through one (no ROS).

A schedule is ``[(t_s, {name: value}), ...]``. A change at ``t_s`` takes effect from the
sample after ``round(t_s / sample_period)``: the simulator is advanced to that grid point,
``set_params`` is called, and the change belongs to the next sample (sim_node's rule: a
parameter set between ticks applies from the next sample computed). ``mc_simulate --change``
and :func:`mc_ros.offline.session.record_session` both run their schedules with
:func:`run_schedule`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

from mc_ros.core.params import PARAM_SPECS, ParameterError, Params, parse_overrides

__all__ = ["Schedule", "normalize_schedule", "parse_schedule_text", "run_schedule"]

Schedule = list[tuple[float, dict[str, Any]]]


def normalize_schedule(
    schedule: Iterable[tuple[float, Mapping[str, Any]]] | None, duration: float
) -> Schedule:
    """Sorted ``[(t_s, {name: value})]``; refuses negative times and times past ``duration``."""
    out: Schedule = []
    for item in schedule or ():
        try:
            t, changes = item
            t = float(t)
        except (TypeError, ValueError):
            raise ParameterError(
                f"schedule entry {item!r}: expected (t_s, {{name: value}})"
            ) from None
        if not (math.isfinite(t) and 0 <= t <= duration):
            raise ParameterError(f"schedule time {t!r} s outside [0, {duration:g}] s")
        if not isinstance(changes, Mapping) or not changes:
            raise ParameterError(f"schedule entry at t = {t:g} s: expected a non-empty mapping")
        out.append((t, dict(changes)))
    out.sort(key=lambda e: e[0])
    return out


def parse_schedule_text(items: Sequence[str]) -> Schedule:
    """``["5:v_u=1.2e-6,N_c=10", ...]`` -> schedule (for command lines)."""
    out: Schedule = []
    for item in items:
        t, _, rest = item.partition(":")
        if not rest:
            raise ParameterError(f"schedule entry {item!r}: expected T:name=value[,name=value]")
        changes: dict[str, Any] = {}
        for kv in rest.split(","):
            name, eq, value = kv.partition("=")
            name = name.strip()
            if not eq:
                raise ParameterError(f"schedule entry {item!r}: expected name=value")
            if name in PARAM_SPECS and PARAM_SPECS[name].boolean:  # a switch: true / false
                changes.update(parse_overrides([f"{name}={value}"]))
                continue
            try:
                changes[name] = float(value)
            except ValueError:
                raise ParameterError(
                    f"schedule entry {item!r}: {value!r} is not a number"
                ) from None
        try:
            out.append((float(t), changes))
        except ValueError:
            raise ParameterError(f"schedule entry {item!r}: time {t!r} is not a number") from None
    return out


def run_schedule(
    simulator: Any,
    schedule: Schedule,
    n_samples: int,
    *,
    chunk: int,
    on_samples: Callable[[Any], None],
    on_change: Callable[[int, dict[str, Any], list[str]], None] | None = None,
) -> Params:
    """Advance ``simulator`` by ``n_samples`` grid samples through ``schedule``.

    Samples come in calls of at most ``chunk`` samples, each handed to ``on_samples``. At each
    change, the model parameters in it are applied with ``set_params`` (other names, node
    settings, are only reported) and ``on_change(k, changes, simulator_events)`` is called with
    k, the first sample computed with the new values. Returns the final parameters.
    """
    dt = float(simulator.sample_period)
    current: Params = simulator.params
    stops: list[tuple[int, dict[str, Any] | None]] = [
        (int(round(t / dt)), ch) for t, ch in schedule
    ]
    stops.append((n_samples, None))
    done = 0
    for k_stop, changes in stops:
        while done < min(k_stop, n_samples):
            samples = simulator.advance_samples(min(chunk, k_stop - done))
            if len(samples.t) == 0:
                raise RuntimeError("simulator returned no samples")
            done += len(samples.t)
            on_samples(samples)
        if changes is None:
            break
        model = {
            n: v if PARAM_SPECS[n].boolean else float(v)
            for n, v in changes.items()
            if n in PARAM_SPECS
        }
        events: list[str] = []
        if model:
            current = current.replace(**model)
            events = simulator.set_params(current)
        if on_change is not None:
            on_change(done + 1, changes, events)
    return current
