"""Run a simulator through a schedule of parameter changes and record it as sim_node would.

:func:`record_session` drives a :class:`~mc_ros.sim.MeanFieldSimulator` or
:class:`~mc_ros.sim.StochasticSimulator` for ``duration`` seconds of simulated time,
applying ``schedule = [(t_s, {name: value}), ...]`` on the way, and writes a rosbag2/MCAP bag
with the recording writer (:mod:`mc_ros.bag`) laid out exactly as ``sim_node`` records a
session:

* the six sample streams (``n_m``, ``n_c``, ``x_c``, ``y``, ``substrate_displacement`` as
  ``std_msgs/msg/Float64``, ``traction`` as ``geometry_msgs/msg/WrenchStamped``) under the
  namespace, stamped ``t0 + round(k 1e9 / publish_rate)`` for sample k >= 1;
* the ``mc_ros`` metadata record with the starting parameters, seed, model, node settings,
  topic map, ``stamp_origin_ns``, ``publish_rate``, ``sample_period``, ``node``,
  ``first_sample`` = 1;
* ``/parameter_events`` (``rcl_interfaces/msg/ParameterEvent``, CDR as rclpy serializes it,
  node ``/sim_node`` or ``/<ns>/sim_node``), one message per schedule entry, with log time =
  the stamp of the first sample computed with the new values (as sim_node logs it). Model
  parameters N_m and N_c go out as INTEGER (as sim_node declares them) when integral, every
  other model parameter as DOUBLE; node settings in a schedule (``record``, ``frame_id``, ...)
  are written as events too (BOOL/STRING/DOUBLE/INTEGER by Python type) but do not touch the
  simulator.

A change at ``t_s`` takes effect from the sample after ``round(t_s / sample_period)``: the
simulator is advanced to that grid point, ``set_params`` is called, and the event is logged at
the next sample's stamp (:mod:`mc_ros.offline.schedule`). The bag is written by
:class:`mc_ros.bag.SessionRecorder`, as sim_node and ``mc_simulate --out x.mcap`` write theirs.
No rclpy import.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mc_ros.bag.parameter_events import (
    PARAMETER_EVENT_TYPE,
    PARAMETER_EVENTS_TOPIC,
    event_value,
    parameter_event_cdr,
)
from mc_ros.bag.streams import NODE_NAME
from mc_ros.core.params import ParameterError, Params
from mc_ros.offline.schedule import normalize_schedule, run_schedule

__all__ = [
    "record_session",
    "SessionResult",
    "parameter_event_cdr",
    "normalize_schedule",
    "PARAMETER_EVENTS_TOPIC",
    "PARAMETER_EVENT_TYPE",
    "NODE_NAME",
]

#: simulated seconds per simulator call (bounds memory for long sessions)
_CHUNK_S = 20.0


@dataclass
class SessionResult:
    """What :func:`record_session` wrote."""

    path: Path  #: the bag directory
    mcap_path: Path
    messages: int
    samples: int
    duration_s: float
    changes: list[tuple[float, dict[str, Any]]] = field(default_factory=list)  #: (t applied, ...)
    events: list[str] = field(default_factory=list)  #: simulator event strings
    params_final: Params | None = None


def record_session(
    path: str | Path,
    params: Params,
    schedule=None,
    *,
    duration: float,
    model: str = "meanfield",
    seed: int = 0,
    sample_period: float = 0.005,
    namespace: str = "/",
    frame_id: str = "substrate",
    t0_ns: int = 0,
    compression: str = "zstd",
    simulator: Any = None,
    simulator_options: Mapping[str, Any] | None = None,
    settings: Mapping[str, Any] | None = None,
    progress=None,
) -> SessionResult:
    """Simulate ``duration`` s through ``schedule`` and write the bag at ``path`` (new dir).

    ``simulator``: an already built simulator (its ``params`` must equal ``params``);
    otherwise one is made with :func:`mc_ros.sim.make_simulator` (``model``, ``seed``,
    ``sample_period``, ``simulator_options``). ``settings``: extra node settings for the
    ``mc_ros`` record. ``progress(t)`` is called after each chunk.
    """
    from mc_ros.bag.recorder import SessionRecorder

    if not isinstance(params, Params):
        raise ParameterError(f"params: expected a Params object, got {type(params).__name__}")
    duration = float(duration)
    if not (math.isfinite(duration) and duration > 0):
        raise ParameterError(f"duration = {duration!r} s: must be > 0")
    sched = normalize_schedule(schedule, duration)
    if simulator is None:
        from mc_ros.sim import make_simulator

        simulator = make_simulator(
            model, params, seed=seed, sample_period=sample_period, **dict(simulator_options or {})
        )
    model = simulator.model
    dt = float(simulator.sample_period)
    node_settings: dict[str, Any] = {
        "model": model,
        "seed": int(simulator.seed),
        "publish_rate": 1.0 / dt,
        "real_time_factor": 1.0,
        "frame_id": frame_id,
        "record": True,
        "record_dir": "",
    }
    node_settings.update(dict(settings or {}))
    rec = SessionRecorder(
        path,
        params,
        publish_rate=1.0 / dt,
        model=model,
        seed=node_settings["seed"],
        namespace=namespace,
        t0_ns=t0_ns,
        frame_id=frame_id,
        settings=node_settings,
        simulated_time_s=float(simulator.t),
        metadata={"writer": "record_session"},
        compression=compression,
    )
    result = SessionResult(
        path=rec.path, mcap_path=rec.mcap_path, messages=0, samples=0, duration_s=duration
    )

    def on_samples(samples) -> None:
        rec.write_samples(samples)
        result.events.extend(samples.events)
        result.samples += len(samples.t)
        if progress is not None:
            progress(result.samples * dt)

    def on_change(k: int, changes: dict[str, Any], events: list[str]) -> None:
        result.events.extend(events)
        rec.parameter_event(k, changed={n: event_value(n, v) for n, v in changes.items()})
        result.changes.append((k * dt, dict(changes)))

    with rec:
        result.params_final = run_schedule(
            simulator,
            sched,
            int(round(duration / dt)),
            chunk=max(1, int(_CHUNK_S / dt)),
            on_samples=on_samples,
            on_change=on_change,
        )
    result.messages = rec.message_count
    return result
