"""sim_node's ROS parameters: what is declared, with which descriptor, how a value is checked,
and the pending changes.

Every model parameter of :data:`mc_ros.core.params.PARAM_SPECS` is declared with its SI unit
and range (counts as INTEGER, the rest as DOUBLE); :func:`settings_spec` lists the node's own
settings. A change accepted by the set-parameters callbacks is held in :class:`PendingChanges`
and applied at the start of the next tick, so it takes effect from the next sample computed.

:class:`ParameterGate` is the parameter part of :class:`mc_ros.ros.node.SimNode`, through
rclpy's public pre-set / on-set / post-set callbacks (rclpy's descriptor refusals are worded by
:meth:`ParameterGate.explain`, hooked in by :mod:`mc_ros.ros.rclpy_private`). Where rclpy's
own checks are loose it makes them exact, and every refusal names the parameter:

* a range is checked exactly (rclpy accepts any value within 1e-6, relative, of an end:
  ``real_time_factor = 1000.0001`` for [0.001, 1000]);
* a name the node does not declare is refused naming it (rclpy lets ``''`` through and creates
  it, and refuses other names with "undeclared parameter(s): []");
* a string with a control character is refused (a NUL never arrives: rclpy's C strings end at
  the first NUL, so ``'a\\x00b'`` leaves the client as ``'a'``);
* a ``-p NAME:=VALUE`` or params-file entry at start that names no parameter is warned about.
"""

from __future__ import annotations

import math
import sys
import threading
import unicodedata
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.node import Node
from rclpy.parameter import Parameter

from mc_ros.bag.parameter_events import type_name
from mc_ros.core.params import PARAM_SPECS, ParameterError, Params, load_params
from mc_ros.sim import MODELS as SIM_MODELS
from mc_ros.sim.stochastic import too_fast
from mc_ros.util.errors import McRosError

__all__ = [
    "MAX_COUNT",
    "MAX_TICK_RATE",
    "MODELS",
    "DEFAULT_TICK_RATE",
    "DEFAULT_STOCHASTIC_PRESET",
    "model_defaults",
    "as_parameters",
    "settings_spec",
    "model_entries",
    "descriptor",
    "double_from_integer",
    "DOUBLE_SETTINGS",
    "PendingChanges",
    "control_character",
    "in_range",
    "UnknownParameterError",
    "ParameterGate",
    "unstreamable",
]

#: Highest tick rate [Hz]: samples are published in batches, never with a timer per sample.
MAX_TICK_RATE = 100.0
#: The node's ``model`` choices: the simulators of :data:`mc_ros.sim.MODELS` declared ``live``.
MODELS = tuple(name for name, cls in SIM_MODELS.items() if cls.live)
#: Default tick rate per model [Hz]: the ODE solver's cost is mostly per call, so the mean-field
#: model publishes in fewer, larger batches.
DEFAULT_TICK_RATE = {"stochastic": MAX_TICK_RATE, "meanfield": 25.0}
#: Preset with the default parameters of the stochastic model (a regime where the traction
#: visibly cycles), config/stochastic_cycles.yaml. When it cannot be loaded the node says so and
#: exits (status 2): it never falls back to another default. The mean-field model defaults to
#: Params() (the paper's Table 1 and Fig. 3a point).
DEFAULT_STOCHASTIC_PRESET = "stochastic_cycles"
_SETTINGS = (
    "seed",
    "publish_rate",
    "tick_rate",
    "real_time_factor",
    "frame_id",
    "record",
    "record_dir",
    # -- Foxglove (mc_ros.ros.foxglove_bridge) --
    "foxglove",
    "foxglove_port",
    "foxglove_address",
)
#: Node-level cap on N_m and N_c (the kernel's cost grows with them; beyond this a real-time
#: node makes no sense).
MAX_COUNT = 100_000
#: Node settings of type DOUBLE (an INTEGER value from a params file is accepted for them).
DOUBLE_SETTINGS = frozenset({"publish_rate", "real_time_factor", "tick_rate"})
_FLOAT_MAX = sys.float_info.max


def settings_spec() -> dict[str, dict[str, Any]]:
    """Non-model parameters: type, default, description, range, read_only."""
    return {
        "model": dict(
            type=ParameterType.PARAMETER_STRING,
            default="stochastic",
            description="simulator: 'stochastic' (per-molecule Monte Carlo) or "
            "'meanfield' (ODE of Appendix A)",
            constraints="one of: stochastic, meanfield",
            read_only=True,
        ),
        "seed": dict(
            type=ParameterType.PARAMETER_INTEGER,
            default=0,
            description="random seed of the stochastic kernel [1]; used at start and by ~/reset",
            int_range=(0, 2**32 - 1),
        ),
        "publish_rate": dict(
            type=ParameterType.PARAMETER_DOUBLE,
            default=200.0,
            description="samples per second of simulated time [Hz]; sample "
            "period = 1 / publish_rate",
            fp_range=(1.0, 10000.0),
            read_only=True,
        ),
        "tick_rate": dict(
            type=ParameterType.PARAMETER_DOUBLE,
            default=MAX_TICK_RATE,
            description="publishing ticks per second of wall time [Hz]; each "
            "tick publishes the samples due as one batch",
            fp_range=(1.0, MAX_TICK_RATE),
            read_only=True,
        ),
        "real_time_factor": dict(
            type=ParameterType.PARAMETER_DOUBLE,
            default=1.0,
            description="simulated seconds per wall second [1] (> 1: faster than real time)",
            fp_range=(0.001, 1000.0),
        ),
        "frame_id": dict(
            type=ParameterType.PARAMETER_STRING,
            default="substrate",
            description="header.frame_id of traction",
        ),
        "record": dict(
            type=ParameterType.PARAMETER_BOOL,
            default=False,
            description="record a rosbag2/MCAP bag of every published topic "
            "(true: start a new bag, false: finish it)",
        ),
        "record_dir": dict(
            type=ParameterType.PARAMETER_STRING,
            default="",
            description="directory for new bags ('' = current directory); "
            "used when a recording starts",
        ),
        # -- Foxglove (mc_ros.ros.foxglove_bridge) --
        "foxglove": dict(
            type=ParameterType.PARAMETER_BOOL,
            default=False,
            description="serve the topics, parameters and services to the Foxglove app "
            "(WebSocket, ws://foxglove_address:foxglove_port)",
            read_only=True,
        ),
        "foxglove_port": dict(
            type=ParameterType.PARAMETER_INTEGER,
            default=8765,
            description="TCP port of the Foxglove server (0: any free port)",
            int_range=(0, 65535),
            read_only=True,
        ),
        "foxglove_address": dict(
            type=ParameterType.PARAMETER_STRING,
            default="127.0.0.1",
            description="address the Foxglove server binds (loopback by default; another "
            "address lets other machines connect)",
            read_only=True,
        ),
    }


def model_entries(defaults: Params) -> dict[str, dict[str, Any]]:
    """Declaration entries of the model parameters, with ``defaults`` as default values."""
    out = {}
    for name, spec in PARAM_SPECS.items():
        unit = spec.unit if spec.unit != "1" else "count"
        if spec.boolean:  # compliant_substrate
            out[name] = dict(
                type=ParameterType.PARAMETER_BOOL,
                default=bool(getattr(defaults, name)),
                description=spec.description,
            )
        elif spec.count:
            lo = math.ceil(spec.minimum) if spec.min_inclusive else math.floor(spec.minimum) + 1
            hi = int(min(spec.maximum, MAX_COUNT))
            out[name] = dict(
                type=ParameterType.PARAMETER_INTEGER,
                default=int(round(getattr(defaults, name))),
                description=f"{spec.description} [{unit}]",
                int_range=(lo, hi),
            )
        else:
            out[name] = dict(
                type=ParameterType.PARAMETER_DOUBLE,
                default=float(getattr(defaults, name)),
                description=f"{spec.description} [{spec.unit}]",
                fp_range=(spec.minimum, min(spec.maximum, _FLOAT_MAX)),
                constraints=f"{spec.range_text()} {spec.unit}",
            )
    return out


def descriptor(name: str, entry: dict[str, Any]) -> tuple[ParameterDescriptor, str]:
    """The ParameterDescriptor of one entry and the "allowed: ..." text for refusals."""
    t = entry["type"]
    d = ParameterDescriptor(
        name=name,
        type=t,
        description=entry["description"],
        read_only=bool(entry.get("read_only", False)),
    )
    allowed = type_name(t)
    if "fp_range" in entry:
        lo, hi = entry["fp_range"]
        d.floating_point_range = [
            FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)
        ]
        allowed += " in " + entry.get("constraints", f"[{lo:g}, {hi:g}]")
    if "int_range" in entry:
        lo, hi = entry["int_range"]
        d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        allowed += f" in [{lo}, {hi}]"
    if "constraints" in entry and "fp_range" not in entry:
        allowed += f" ({entry['constraints']})"
    d.additional_constraints = (
        "allowed: " + allowed + ("; read-only (set at start)" if d.read_only else "")
    )
    return d, allowed


def model_defaults(model: str) -> Params:
    """Default model parameters: the preset :data:`DEFAULT_STOCHASTIC_PRESET` for the
    stochastic model (a :class:`ParameterError` saying so when it cannot be loaded), Params()
    for the mean-field model."""
    if model != "stochastic":
        return Params()
    try:
        return load_params(DEFAULT_STOCHASTIC_PRESET)[0]
    except ParameterError as exc:
        raise ParameterError(
            f"the default parameters of the stochastic model, preset "
            f"{DEFAULT_STOCHASTIC_PRESET!r}, cannot be loaded ({exc}); the installation is "
            "incomplete (reinstall mc_ros)"
        ) from None


def as_parameters(p: Params, names: Iterable[str]) -> list[Parameter]:
    """The ROS parameters of ``names`` with their values in ``p`` (counts as integers)."""
    return [
        Parameter(
            n,
            value=(
                int(round(getattr(p, n)))
                if PARAM_SPECS[n].count
                else bool(getattr(p, n))
                if PARAM_SPECS[n].boolean
                else float(getattr(p, n))
            ),
        )
        for n in names
    ]


def double_from_integer(p: Parameter, declared_type: int | None) -> Parameter:
    """An INTEGER value for a DOUBLE parameter as a DOUBLE (``ros2 param set ... v_u 0``)."""
    if declared_type == ParameterType.PARAMETER_DOUBLE and p.type_ == Parameter.Type.INTEGER:
        return Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
    return p


@dataclass
class PendingChanges:
    """Changes accepted by a set-parameters callback, applied at the start of the next tick.

    ``params``/``param_names``: the new model parameters and which were set.
    """

    params: Params | None = None
    param_names: set[str] = field(default_factory=set)
    real_time_factor: float | None = None
    frame_id: str | None = None
    record: bool | None = None

    def __bool__(self) -> bool:
        return any(
            v is not None for v in (self.params, self.real_time_factor, self.frame_id, self.record)
        )


def control_character(text: str) -> str | None:
    """The first control character of ``text`` as ``U+XXXX`` (None when there is none)."""
    for c in text:
        if unicodedata.category(c) == "Cc":
            return f"U+{ord(c):04X}"
    return None


def in_range(value: float, fp_range: FloatingPointRange) -> bool:
    """``value`` within ``fp_range``, ends included, exactly (no tolerance; NaN is not)."""
    lo, hi = sorted((fp_range.from_value, fp_range.to_value))
    return lo <= value <= hi


def unstreamable(model: str, p: Params) -> str:
    """Why ``model`` cannot stream ``p`` live ("" when it can): for the stochastic kernel, a
    molecule whose events recur too fast (:func:`mc_ros.sim.stochastic.too_fast`)."""
    return too_fast(p) if model == "stochastic" else ""


class UnknownParameterError(McRosError, ParameterNotDeclaredException):
    """A name the node does not declare (``''`` included); the message names it. A subclass of
    rclpy's exception, so that the parameter services answer with this message."""

    def __init__(self, names: list[str], known: Iterable[str]):
        shown = ", ".join(repr(n) for n in names)
        Exception.__init__(
            self,
            f"unknown parameter {shown}: not a parameter of this node "
            f"(its parameters: {', '.join(known)})",
        )


class ParameterGate:
    """sim_node's parameters: declares them on ``node``, checks every change, holds the
    accepted ones in :attr:`pending` until the next tick.

    ``node``: the rclpy node (its public parameter API only); ``start``: its start values,
    name -> Parameter (:func:`mc_ros.ros.rclpy_private.start_overrides`). :meth:`declare`
    declares every parameter and registers the pre-set (integers for doubles, unknown names
    refused), on-set (exact ranges, control characters, the model's own checks) and post-set
    (the pending changes) callbacks; :meth:`explain` words the refusals of rclpy's descriptor
    check. The node applies the pending changes and reports what it applied
    (:attr:`params`).

    The parameter services run on another thread of the executor than the tick: the pending
    changes are read and replaced under :attr:`lock`."""

    def __init__(self, node: Node, start: Mapping[str, Parameter]):
        self._node = node
        self._start = dict(start)
        self.allowed: dict[str, str] = {}  #: name -> "allowed: ..." text of the refusals
        self.types: dict[str, int] = {}  #: name -> declared ParameterType
        self._ranges: dict[str, FloatingPointRange] = {}
        self.model = ""
        self.params = Params()  #: the model parameters the simulator runs (set by the node)
        self.seed = 0
        self.publish_rate = 1.0  #: [Hz]
        self.real_time_factor = 1.0
        self.record_dir = ""
        self.pending = PendingChanges()
        self.lock = threading.RLock()  #: guards :attr:`pending` (the tick takes it elsewhere)

    # ---- declaration --------------------------------------------------------------------------
    def declare(self) -> str:
        """Declare the settings and the model parameters (ParameterError on a bad start
        value), register the callbacks; the model's name."""
        node = self._node
        settings = settings_spec()
        model = str(self._declare("model", settings["model"]))
        if model not in MODELS:
            raise ParameterError(f"model = {model!r}: expected one of {', '.join(MODELS)}")
        settings["tick_rate"]["default"] = DEFAULT_TICK_RATE[model]
        for name in _SETTINGS:
            self._declare(name, settings[name])
        for name, entry in model_entries(model_defaults(model)).items():
            self._declare(name, entry)
        self._warn_unknown_start_values()
        values = {name: node.get_parameter(name).value for name in PARAM_SPECS}
        try:
            self.params = Params.from_mapping(values, ignore=())
        except ParameterError as exc:
            raise ParameterError(f"initial parameters: {exc}") from None
        why = unstreamable(model, self.params)
        if why:
            raise ParameterError(f"initial parameters refused: {why}")
        self.model = model
        self.seed = int(node.get_parameter("seed").value)
        self.publish_rate = float(node.get_parameter("publish_rate").value)
        self.real_time_factor = float(node.get_parameter("real_time_factor").value)
        self.record_dir = str(node.get_parameter("record_dir").value)
        self.pending = PendingChanges(record=True if node.get_parameter("record").value else None)
        node.add_pre_set_parameters_callback(self._pre_set)
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)
        return model

    def _declare(self, name: str, entry: dict[str, Any]) -> Any:
        d, allowed = descriptor(name, entry)
        self.allowed[name] = allowed
        self.types[name] = entry["type"]
        if d.floating_point_range:
            self._ranges[name] = d.floating_point_range[0]
        start = self._start.get(name)
        try:
            if entry["type"] == ParameterType.PARAMETER_DOUBLE and _is_integer(start):
                # a params file's ``k_s: 1`` for a DOUBLE: declared as the double
                assert start is not None
                value = self._node.declare_parameter(
                    name, float(start.value), d, ignore_override=True
                ).value
            else:
                value = self._node.declare_parameter(name, entry["default"], d).value
        except Exception as exc:  # noqa: BLE001 - rclpy's InvalidParameter*Exception
            raise ParameterError(f"{name}: {exc}; allowed: {allowed}".replace("\n", " ")) from None
        if isinstance(value, str) and control_character(value):
            raise ParameterError(self._control_reason(name, value))
        if name in self._ranges and not in_range(value, self._ranges[name]):
            raise ParameterError(self._refusal(name, value, "DOUBLE"))
        return value

    def _known(self) -> list[str]:
        return list(self._node.get_parameters_by_prefix(""))

    def _warn_unknown_start_values(self) -> None:
        """Warn about start values (``-p``, params file) that name no parameter of the node."""
        known = self._known()
        unknown = [n for n in self._start if n not in known]
        if unknown:
            self._node.get_logger().warning(
                f"ignoring unknown parameter(s) given at start: {', '.join(map(repr, unknown))} "
                f"(this node's parameters: {', '.join(known)})"
            )

    # ---- refusals -----------------------------------------------------------------------------
    def _refusal(self, name: str, value: Any, type_name: str) -> str:
        return f"{name} = {value!r} ({type_name}) refused: allowed {self.allowed[name]}"

    def _control_reason(self, name: str, value: str) -> str:
        return (
            f"{name} = {value!r} refused: control character {control_character(value)} "
            f"(allowed: {self.allowed[name]}, printable characters only)"
        )

    def explain(self, parameter: Parameter, rclpy_reason: str) -> str | None:
        """The reason for a value rclpy's descriptor check refused (wrong type, out of range,
        read-only), naming the parameter and its range; None for a name not declared here."""
        name = parameter.name
        if name not in self.allowed:
            return None
        if "read-only" in rclpy_reason:
            return (
                f"{name} is read-only: set it at start "
                f"(--ros-args -p {name}:=...); allowed: {self.allowed[name]}"
            )
        return self._refusal(name, parameter.value, parameter.type_.name)

    # ---- the set-parameters callbacks -----------------------------------------------------------
    def _pre_set(self, params: list[Parameter]) -> list[Parameter]:
        """Refuse names the node does not declare (``''`` too), naming them; accept integers
        for DOUBLE parameters (``ros2 param set ... v_u 0``)."""
        known = self._known()
        unknown = [p.name for p in params if isinstance(p, Parameter) and p.name not in known]
        if unknown:
            raise UnknownParameterError(unknown, known)
        return [double_from_integer(p, self.types.get(p.name)) for p in params]

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            fp_range = self._ranges.get(p.name)
            if (
                fp_range is not None
                and p.type_ == Parameter.Type.DOUBLE
                and not in_range(p.value, fp_range)
            ):  # rclpy lets values within 1e-6 (relative) of an end through
                return SetParametersResult(
                    successful=False, reason=self._refusal(p.name, p.value, p.type_.name)
                )
            if isinstance(p.value, str) and control_character(p.value):
                return SetParametersResult(
                    successful=False, reason=self._control_reason(p.name, p.value)
                )
        changes = {p.name: p.value for p in params if p.name in PARAM_SPECS}
        if changes:
            try:
                with self.lock:
                    base = self.pending.params or self.params
                new = base.replace(**changes)
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            why = unstreamable(self.model, new)
            if why:
                text = ", ".join(f"{n} = {v!r}" for n, v in changes.items())
                return SetParametersResult(successful=False, reason=f"{text} refused: {why}")
        return SetParametersResult(successful=True)

    def _post_set(self, params: list[Parameter]) -> None:
        with self.lock:
            self._hold(params)

    def _hold(self, params: list[Parameter]) -> None:
        pending, log = self.pending, self._node.get_logger()
        changes = {p.name: p.value for p in params if p.name in PARAM_SPECS}
        if changes:
            pending.params = (pending.params or self.params).replace(**changes)
            pending.param_names.update(changes)
        for p in params:
            if p.name == "real_time_factor":
                pending.real_time_factor = float(p.value)
            elif p.name == "frame_id":
                pending.frame_id = str(p.value)
            elif p.name == "record":
                pending.record = bool(p.value)
            elif p.name == "seed":
                self.seed = int(p.value)
                log.info(f"seed = {self.seed} (used by the next ~/reset)")
            elif p.name == "record_dir":
                self.record_dir = str(p.value)
                log.info(f"record_dir = {self.record_dir!r} (used when the next recording starts)")

    # ---- changes made by the node itself ------------------------------------------------------
    def take_pending(self) -> PendingChanges:
        """The changes accepted since the last call (applied by the node at a tick)."""
        with self.lock:
            pending, self.pending = self.pending, PendingChanges()
        return pending

    def set_model_values(self, p: Params, names: Iterable[str]) -> None:
        """Set the parameters ``names`` to their values in ``p`` (a revert: a normal change,
        with its /parameter_events message)."""
        self._node.set_parameters(as_parameters(p, names))

    def drop_pending_params(self) -> None:
        """Forget the pending model parameters (the simulator refused them)."""
        with self.lock:
            self.pending.params = None
            self.pending.param_names = set()

    def record_off(self) -> None:
        """Set ``record`` back to false (a recording failed) without a pending restart."""
        with self.lock:
            self.pending.record = None
        try:
            self._node.set_parameters([Parameter("record", Parameter.Type.BOOL, False)])
        except Exception as exc:  # noqa: BLE001
            self._node.get_logger().warning(f"could not reset 'record': {exc}")
        with self.lock:
            self.pending.record = None


def _is_integer(p: Parameter | None) -> bool:
    return p is not None and p.type_ == Parameter.Type.INTEGER
