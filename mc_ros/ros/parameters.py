"""sim_node's ROS parameters: what is declared, with which descriptor, how a value is checked,
and the pending changes.

Every model parameter of :data:`mc_ros.core.params.PARAM_SPECS` is declared with its SI unit
and range (counts as INTEGER, the rest as DOUBLE); :func:`settings_spec` lists the node's own
settings. A change accepted by the set-parameters callbacks is held in :class:`PendingChanges`
and applied at the start of the next tick, so it takes effect from the next sample computed.

:class:`ParametersMixin` holds the parameter half of :class:`mc_ros.ros.node.SimNode`. Where
rclpy's own checks are loose it makes them exact, and every refusal names the parameter:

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
from collections.abc import Iterable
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
from rclpy.parameter import Parameter

from mc_ros.bag.parameter_events import type_name
from mc_ros.core.params import PARAM_SPECS, ParameterError, Params, load_params
from mc_ros.sim.stochastic import too_fast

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
    "coerce_int_overrides",
    "DOUBLE_SETTINGS",
    "PendingChanges",
    "control_character",
    "in_range",
    "UnknownParameterError",
    "ParametersMixin",
    "unstreamable",
]

#: Highest tick rate [Hz]: samples are published in batches, never with a timer per sample.
MAX_TICK_RATE = 100.0
MODELS = ("stochastic", "meanfield")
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


def coerce_int_overrides(overrides: Any) -> None:
    """Params-file INTEGER values for DOUBLE parameters (``k_s: 1``) become doubles, in place
    (``overrides``: rclpy's name -> Parameter map of the command line and params files)."""
    if not isinstance(overrides, dict):
        return
    doubles = {n for n, s in PARAM_SPECS.items() if not (s.count or s.boolean)} | DOUBLE_SETTINGS
    for name in list(overrides):
        p = overrides[name]
        if name in doubles and p.type_ == Parameter.Type.INTEGER:
            overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(p.value))


@dataclass
class PendingChanges:
    """Changes accepted by a set-parameters callback, applied at the start of the next tick.

    ``params``/``param_names``: the new model parameters and which were set;
    ``recording_failed``: a recording error raised inside a callback (handled in the tick).
    """

    params: Params | None = None
    param_names: set[str] = field(default_factory=set)
    real_time_factor: float | None = None
    frame_id: str | None = None
    record: bool | None = None
    recording_failed: str | None = None

    def __bool__(self) -> bool:
        return any(
            v is not None
            for v in (
                self.params,
                self.real_time_factor,
                self.frame_id,
                self.record,
                self.recording_failed,
            )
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


class UnknownParameterError(ParameterNotDeclaredException):
    """A name the node does not declare (``''`` included); the message names it. A subclass of
    rclpy's exception, so that the parameter services answer with this message."""

    def __init__(self, names: list[str], known: Iterable[str]):
        shown = ", ".join(repr(n) for n in names)
        Exception.__init__(
            self,
            f"unknown parameter {shown}: not a parameter of this node "
            f"(its parameters: {', '.join(known)})",
        )


class ParametersMixin:
    """The parameter methods of SimNode: :meth:`_declare_parameters` declares every parameter
    and sets ``_model``, ``_params``, ``_seed``, ``_rate``, ``_dt``, ``_factor``,
    ``_record_dir`` and ``_pending``; the callbacks check and hold the changes."""

    def _declare_parameters(self) -> str:
        """Declare the settings and the model parameters; the model's name."""
        self._allowed: dict[str, str] = {}
        self._types: dict[str, int] = {}
        coerce_int_overrides(getattr(self, "_parameter_overrides", None))
        settings = settings_spec()
        model = self._declare("model", settings["model"])
        if model not in MODELS:
            raise ParameterError(f"model = {model!r}: expected one of {', '.join(MODELS)}")
        settings["tick_rate"]["default"] = DEFAULT_TICK_RATE[model]
        for name in _SETTINGS:
            self._declare(name, settings[name])
        for name, entry in model_entries(model_defaults(model)).items():
            self._declare(name, entry)
        self._warn_unknown_overrides()
        values = {name: self.get_parameter(name).value for name in PARAM_SPECS}
        try:
            self._params = Params.from_mapping(values, ignore=())
        except ParameterError as exc:
            raise ParameterError(f"initial parameters: {exc}") from None
        why = unstreamable(model, self._params)
        if why:
            raise ParameterError(f"initial parameters refused: {why}")
        self._model = model
        self._seed = int(self.get_parameter("seed").value)
        self._rate = float(self.get_parameter("publish_rate").value)
        self._dt = 1.0 / self._rate
        self._factor = float(self.get_parameter("real_time_factor").value)
        self._record_dir = str(self.get_parameter("record_dir").value)
        self._pending = PendingChanges(record=True if self.get_parameter("record").value else None)
        self._pending_lock = threading.RLock()  # the tick takes the changes on another thread
        return model

    def _declare(self, name: str, entry: dict) -> Any:
        d, allowed = descriptor(name, entry)
        self._allowed[name] = allowed
        self._types[name] = entry["type"]
        try:
            value = self.declare_parameter(name, entry["default"], d).value
        except Exception as exc:  # noqa: BLE001 - rclpy's InvalidParameter*Exception
            raise ParameterError(f"{name}: {exc}; allowed: {allowed}".replace("\n", " ")) from None
        if isinstance(value, str) and control_character(value):
            raise ParameterError(self._control_reason(name, value))
        return value

    def _control_reason(self, name: str, value: str) -> str:
        return (
            f"{name} = {value!r} refused: control character {control_character(value)} "
            f"(allowed: {self._allowed[name]}, printable characters only)"
        )

    def _warn_unknown_overrides(self) -> None:
        """Warn about start values (``-p``, params file) that name no parameter of the node."""
        overrides = getattr(self, "_parameter_overrides", None) or {}
        unknown = [n for n in overrides if n not in self._parameters]
        if unknown:
            self.get_logger().warning(
                f"ignoring unknown parameter(s) given at start: {', '.join(map(repr, unknown))} "
                f"(this node's parameters: {', '.join(self._parameters)})"
            )

    def _check_undeclared_parameters(self, parameter_list: list[Parameter]) -> None:
        """rclpy's check, naming the parameter, and refusing ``''`` too."""
        unknown = [
            p.name
            for p in parameter_list
            if isinstance(p, Parameter) and p.name not in self._parameters
        ]
        if unknown:
            raise UnknownParameterError(unknown, self._parameters)
        super()._check_undeclared_parameters(parameter_list)

    def _apply_floating_point_range(
        self, parameter: Parameter, floating_point_range: FloatingPointRange
    ):
        """The range check made exact (the reason is rewritten by :meth:`_apply_descriptor`)."""
        if in_range(parameter.value, floating_point_range):
            return SetParametersResult(successful=True)
        return SetParametersResult(successful=False, reason=f"{parameter.name} out of range")

    def _apply_descriptor(self, parameter, descriptor=None, check_read_only=True):
        """rclpy's type/range/read-only check, with a reason naming the parameter and range."""
        result = super()._apply_descriptor(parameter, descriptor, check_read_only)
        name = parameter.name
        allowed = getattr(self, "_allowed", {})  # rclpy calls this during Node.__init__ too
        if not result.successful and name in allowed:
            if "read-only" in result.reason:
                result.reason = (
                    f"{name} is read-only: set it at start "
                    f"(--ros-args -p {name}:=...); allowed: {allowed[name]}"
                )
            else:
                result.reason = (
                    f"{name} = {parameter.value!r} ({parameter.type_.name}) refused: "
                    f"allowed {allowed[name]}"
                )
        return result

    def _pre_set(self, params: list[Parameter]) -> list[Parameter]:
        """Accept integers for DOUBLE parameters (``ros2 param set ... v_u 0``)."""
        return [double_from_integer(p, self._types.get(p.name)) for p in params]

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if isinstance(p.value, str) and control_character(p.value):
                return SetParametersResult(
                    successful=False, reason=self._control_reason(p.name, p.value)
                )
        changes = {p.name: p.value for p in params if p.name in PARAM_SPECS}
        if changes:
            try:
                with self._pending_lock:
                    base = self._pending.params or self._params
                new = base.replace(**changes)
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            why = unstreamable(self._model, new)
            if why:
                text = ", ".join(f"{n} = {v!r}" for n, v in changes.items())
                return SetParametersResult(successful=False, reason=f"{text} refused: {why}")
        return SetParametersResult(successful=True)

    def _post_set(self, params: list[Parameter]) -> None:
        with self._pending_lock:
            self._hold(params)

    def _hold(self, params: list[Parameter]) -> None:
        pending = self._pending
        changes = {p.name: p.value for p in params if p.name in PARAM_SPECS}
        if changes:
            pending.params = (pending.params or self._params).replace(**changes)
            pending.param_names.update(changes)
        for p in params:
            if p.name == "real_time_factor":
                pending.real_time_factor = float(p.value)
            elif p.name == "frame_id":
                pending.frame_id = str(p.value)
            elif p.name == "record":
                pending.record = bool(p.value)
            elif p.name == "seed":
                self._seed = int(p.value)
                self.get_logger().info(f"seed = {self._seed} (used by the next ~/reset)")
            elif p.name == "record_dir":
                self._record_dir = str(p.value)
                self.get_logger().info(
                    f"record_dir = {self._record_dir!r} (used when the next recording starts)"
                )
