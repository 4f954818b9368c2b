"""sim_node's /diagnostics: the key-value table and the level with its message.

:class:`DiagnosticsMixin` holds the /diagnostics half of :class:`mc_ros.ros.node.SimNode`
(the table of docs/node.md, published once per :data:`DIAGNOSTICS_PERIOD`), and watches the
graph for another node with the same fully qualified name.

:func:`status` judges one diagnostics period from plain values (no rclpy), so the rules are
readable in one place: WARN when the node cannot keep up (overruns, an achieved real-time
factor below 90 % of the request, ticks that used their whole compute budget or were cut to
the publishing budget), when non-finite values were replaced by 0 (naming the signals), when
the parameters are degenerate in float64 (:func:`degenerate`), when another node has the same
name, in the runaway regime; ERROR when the simulation or a recording failed.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from dataclasses import dataclass, field

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.serialization import serialize_message

from mc_ros.core.params import PARAM_SPECS, Params

__all__ = [
    "DIAGNOSTICS_PERIOD",
    "Period",
    "jitter_percentiles",
    "degenerate",
    "status",
    "stuck_array",
    "DiagnosticsMixin",
]

DIAGNOSTICS_PERIOD = 1.0  # [s]


@dataclass
class Period:
    """What happened in the last diagnostics period."""

    paused: bool
    factor: float  #: requested real_time_factor
    achieved: str  #: achieved real_time_factor as published ("" when unknown)
    new_overruns: int
    resyncs: int
    new_budget_exceeded: int
    tick_budget_s: float
    regime: str
    recording_error: str
    #: non-finite values replaced by 0 in this period, per signal
    new_nonfinite: dict[str, int] = field(default_factory=dict)
    degenerate: str = ""  #: why the parameters are degenerate ("" when they are not)
    duplicates: int = 0  #: other nodes on the graph with this node's name
    node: str = ""  #: this node's fully qualified name
    simulation_error: str = ""
    new_output_capped: int = 0  #: ticks whose batch was cut to the publishing budget
    max_output: int = 0  #: samples a tick may put out (publishing budget)
    stuck: str = ""  #: callbacks that did not return within the watchdog's limit


def jitter_percentiles(jitter: list[float]) -> tuple[float, float]:
    """Median and 99th percentile [s] of the tick jitter samples (0 when none)."""
    jit = sorted(jitter)
    if not jit:
        return 0.0, 0.0
    return jit[int(0.50 * (len(jit) - 1))], jit[int(0.99 * (len(jit) - 1))]


def degenerate(p: Params) -> str:
    """Why ``p`` is degenerate in float64 ("" when it is not): a scale or a dimensionless
    parameter of Appendix A that cannot be computed, overflows to inf, underflows to 0 (while
    the physical value is not 0) or to a subnormal number, or a 1 / k_s that overflows
    (substrate_displacement)."""
    try:
        d = p.dimensionless()
    except (ArithmeticError, ValueError) as exc:
        return f"the scales of Appendix A cannot be computed ({type(exc).__name__})"
    bad = []
    for f in dataclasses.fields(d):
        x = getattr(d, f.name)
        physical = getattr(p, f.name) if f.name in PARAM_SPECS else None
        if not math.isfinite(x):
            bad.append(f"{f.name} (dimensionless) overflows")
        elif x == 0 and physical != 0:
            bad.append(f"{f.name} (dimensionless) underflows to 0")
        elif 0 < abs(x) < sys.float_info.min:
            bad.append(f"{f.name} (dimensionless) = {x:.3g} is subnormal (precision lost)")
    if not math.isfinite(1.0 / p.k_s):
        bad.append("1 / k_s overflows")
    return ", ".join(bad)


def _behind(p: Period) -> str:
    text = (
        f"cannot keep up: achieved real_time_factor {p.achieved or '?'} of "
        f"{p.factor:g} requested, {p.new_overruns} overruns in the last "
        f"{DIAGNOSTICS_PERIOD:g} s, {p.resyncs} resyncs"
    )
    if p.new_budget_exceeded:
        text += (
            f"; {p.new_budget_exceeded} ticks used their whole "
            f"{p.tick_budget_s * 1e3:.3g} ms compute budget (the simulation "
            "itself is slower than requested: very fast rates or a stiff "
            "parameter set)"
        )
    if p.new_output_capped:
        text += (
            f"; {p.new_output_capped} ticks put out only {p.max_output} samples "
            "(their publishing budget)"
        )
    return text


def _rules(p: Period) -> list[tuple[str, str, bool]]:
    """(level, text, log it) of each rule that holds, in the order of the message."""
    out = []
    behind = p.new_overruns > 0 or bool(p.achieved and float(p.achieved) < 0.9 * p.factor)
    if behind and not p.paused:
        out.append(("warn", _behind(p), True))
    if p.new_nonfinite:
        counts = ", ".join(f"{k} {v}" for k, v in sorted(p.new_nonfinite.items()))
        out.append(
            (
                "warn",
                f"non-finite values replaced by 0 in the last {DIAGNOSTICS_PERIOD:g} s: {counts}",
                True,
            )
        )
    if p.degenerate:
        out.append(("warn", f"degenerate parameters: {p.degenerate}", False))
    if p.duplicates:
        out.append(
            (
                "warn",
                f"{p.duplicates + 1} nodes named {p.node} on the graph: their "
                "streams mix on the same topics (give each its own namespace, "
                "-r __ns:=/fa2)",
                False,
            )
        )
    if p.regime == "runaway":
        out.append(("warn", "runaway regime (clutches slipping)", False))
    if p.stuck:
        out.append(("error", f"stuck: {p.stuck}", True))
    if p.simulation_error:
        out.append(("error", f"simulation failed: {p.simulation_error}", False))
    if p.recording_error:
        out.append(("error", f"recording failed: {p.recording_error}", False))
    return out


_RANK = {"ok": 0, "warn": 1, "error": 2}


def status(p: Period) -> tuple[str, str, str | None]:
    """(level "ok"/"warn"/"error", message, warning) for one period; ``warning``: what to log
    (the node could not keep up, values were replaced), else None."""
    rules = _rules(p)
    texts = [text for _, text, _ in rules]
    if not (texts and texts[0].startswith("cannot keep up")):
        texts.insert(0, "paused" if p.paused else "running")
    level = max((lv for lv, _, _ in rules), key=_RANK.__getitem__, default="ok")
    logged = [text for _, text, log in rules if log]
    return level, "; ".join(texts), "; ".join(logged) or None


_DIAG_LEVEL = {
    "ok": DiagnosticStatus.OK,
    "warn": DiagnosticStatus.WARN,
    "error": DiagnosticStatus.ERROR,
}


def stuck_array(name: str, fqn: str, text: str) -> DiagnosticArray:
    """The ERROR status the watchdog publishes while a callback is stuck (``text``: what, for
    how long), for node ``name`` (fully qualified ``fqn``), stamped with the wall clock."""
    entry = DiagnosticStatus(
        level=DiagnosticStatus.ERROR,
        name=f"{name}: simulation",
        message=f"stuck: {text}",
        hardware_id=fqn,
        values=[KeyValue(key="stuck", value=text)],
    )
    msg = DiagnosticArray(status=[entry])
    t = time.time_ns()
    msg.header.stamp.sec, msg.header.stamp.nanosec = t // 1_000_000_000, t % 1_000_000_000
    return msg


class DiagnosticsMixin:
    """The diagnostics methods of SimNode (which provides the state they use)."""

    def diagnostics_values(self) -> dict[str, str]:
        now = time.monotonic()
        achieved = None if self._paused else self._pacer.achieved_factor(now)
        phase, freq = self._prediction
        p50, p99 = jitter_percentiles(self._tick_jitter)
        return {
            "real_time_factor": f"{self._factor:g}",
            "achieved_real_time_factor": "" if achieved is None else f"{achieved:.4g}",
            "predicted_phase": phase,
            "predicted_frequency_hz": "none" if freq is None else f"{freq:.6g}",
            **self._population.values(),
            "overruns": str(self._pacer.overruns),
            "recording_path": str(self._recorder.path) if self._recorder is not None else "",
            "recording_error": self._recording_error,
            "model": self._model,
            "publish_rate": f"{self._rate:g}",
            "samples": str(self._k),
            "simulated_time_s": f"{self._sim.t:.6g}",
            "lag_s": f"{self._pacer.lag_s(now):.3g}",
            "resyncs": str(self._pacer.resyncs),
            "tick_jitter_p50_s": f"{p50:.3g}",
            "tick_jitter_p99_s": f"{p99:.3g}",
            "paused": str(self._paused).lower(),
            "regime": str(self._sim.regime),
            "non_finite_replaced": str(self._encoder.nonfinite_total),
            "budget_exceeded": str(self._sim.budget_exceeded),
            "non_finite_signals": ", ".join(
                f"{k}={v}" for k, v in sorted(self._encoder.nonfinite.items())
            ),
            "degenerate_parameters": "; ".join(
                filter(None, (degenerate(self._params), self._analysis_error))
            ),
            "duplicate_nodes": str(self._duplicates),
            "simulation_error": self._simulation_error,
            "output_capped": str(self._output.capped),
        }

    def _check_duplicates(self) -> None:
        """Count the other nodes with this node's name on the graph; log when it changes."""
        try:
            names = self.get_node_names_and_namespaces()
        except Exception:  # noqa: BLE001 - the graph is advisory; never stop the node for it
            return
        me = (self.get_name(), self.get_namespace())
        dup = max(0, sum(1 for n in names if tuple(n) == me) - 1)
        if dup > self._duplicates:
            self.get_logger().warning(
                f"{dup + 1} nodes named {self.get_fully_qualified_name()} on the graph: their "
                "streams mix on the same topics; give each its own namespace (-r __ns:=/fa2)"
            )
        elif dup < self._duplicates and dup == 0:
            self.get_logger().info(
                f"no other node named {self.get_fully_qualified_name()} on the graph any more"
            )
        self._duplicates = dup

    def _new_nonfinite(self) -> dict[str, int]:
        """Non-finite values replaced since the last call, per signal."""
        now = dict(self._encoder.nonfinite)
        last, self._last_nonfinite = self._last_nonfinite, now
        return {k: v - last.get(k, 0) for k, v in now.items() if v > last.get(k, 0)}

    def _publish_diagnostics(self) -> None:
        self._check_duplicates()
        values = self.diagnostics_values()
        values["stuck"] = stuck = self._watchdog.stalls()
        overruns, budget = self._pacer.overruns, self._sim.budget_exceeded
        capped = self._output.capped
        level, message, warning = status(
            Period(
                paused=self._paused,
                factor=self._factor,
                achieved=values["achieved_real_time_factor"],
                new_overruns=overruns - self._last_overruns,
                resyncs=self._pacer.resyncs,
                new_budget_exceeded=budget - self._last_budget_exceeded,
                tick_budget_s=self._tick_budget,
                regime=values["regime"],
                recording_error=self._recording_error,
                new_nonfinite=self._new_nonfinite(),
                degenerate=values["degenerate_parameters"],
                duplicates=self._duplicates,
                node=self.get_fully_qualified_name(),
                simulation_error=self._simulation_error,
                new_output_capped=capped - self._last_capped,
                max_output=self._output.max_samples,
                stuck=stuck,
            )
        )
        self._last_overruns, self._last_budget_exceeded = overruns, budget
        self._last_capped = capped
        if warning:
            self.get_logger().warning(warning)
        entry = DiagnosticStatus(
            level=_DIAG_LEVEL[level],
            name=f"{self.get_name()}: simulation",
            message=message,
            hardware_id=self.get_fully_qualified_name(),
            values=[KeyValue(key=k, value=v) for k, v in values.items()],
        )
        msg = DiagnosticArray(status=[entry])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)
        if self._recorder is not None:
            self._recording(
                self._recorder.write,
                "/diagnostics",
                bytes(serialize_message(msg)),
                self._encoder.stamp(self._k) if self._k else self._t0,
            )
