"""sim_node's /diagnostics: the key-value table and the level with its message.

:class:`NodeDiagnostics` is the /diagnostics part of :class:`mc_ros.ros.node.SimNode` (the
table of docs/node.md, published once per :data:`DIAGNOSTICS_PERIOD`); it also watches the
graph for another node with the same fully qualified name. :class:`Predictions` holds what the
theories predict for the current parameters (the paper's linear analysis and the population
model, the latter computed off the tick).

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
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.serialization import serialize_message

from mc_ros.bag import StreamEncoder
from mc_ros.core.params import PARAM_SPECS, Params
from mc_ros.core.population.background import BackgroundAnalysis
from mc_ros.core.theory import get_theory
from mc_ros.ros.budget import PublishBudget
from mc_ros.ros.recording import NodeRecorder
from mc_ros.ros.watchdog import Watchdog
from mc_ros.sim import Simulator
from mc_ros.sim.pacing import Pacer

if TYPE_CHECKING:
    from mc_ros.ros.foxglove_bridge import FoxgloveBridge

__all__ = [
    "DIAGNOSTICS_PERIOD",
    "Period",
    "jitter_percentiles",
    "degenerate",
    "status",
    "stuck_array",
    "Predictions",
    "RunState",
    "NodeDiagnostics",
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


class Predictions:
    """What the theories of :mod:`mc_ros.core.theory` predict for the current parameters: the
    paper's linear analysis (``meanfield``, at once) and the population model (``population``,
    off the caller's thread, in the worker process of a
    :class:`~mc_ros.core.population.background.BackgroundAnalysis` with its time and memory
    budgets).

    ``logger``: where a failed analysis is said."""

    def __init__(self, logger: RcutilsLogger):
        self._log = logger
        self.phase = "unknown"  #: the paper's phase (S/SS/US/U), ``unknown`` when it fails
        self.frequency_hz: float | None = None  #: its oscillation frequency, None if none
        self.error = ""  #: why the linear analysis failed ("" = it did not)
        self._paper = get_theory("meanfield")
        self.population = BackgroundAnalysis()  # the registry's "population" theory

    def update(self, p: Params) -> None:
        """Predict for ``p``: the linear analysis now, the population model in the background."""
        try:
            # extreme but valid parameters overflow inside the analysis; /diagnostics flags
            # them (degenerate_parameters), so numpy's warnings would only be noise
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                r = self._paper.analyse(p)
            self.error = ""
            self.phase, self.frequency_hz = r.phase, r.oscillation_frequency_hz
        except Exception as exc:  # noqa: BLE001
            self.error = f"the linear analysis fails ({type(exc).__name__})"
            self._log.warning(f"linear analysis failed: {type(exc).__name__}: {exc}")
            self.phase, self.frequency_hz = "unknown", None
        self.population.submit(p)

    def paper_text(self) -> str:
        """``predicted phase U`` (with `` (7.1 Hz)`` when oscillatory), for the log."""
        f = self.frequency_hz
        return f"predicted phase {self.phase}" + (f" ({f:.3g} Hz)" if f else "")

    def population_text(self) -> str | None:
        """``population theory: phase S, traction -2.1e-11 N`` once the population analysis of
        the current parameters is done (None while it runs)."""
        res = self.population.result()
        if res is None:
            return None
        values = self.population.values()
        traction = values["predicted_traction_population"]
        text = f"population theory: phase {values['predicted_phase_population']}"
        return text + (f", traction {traction} N" if traction != "none" else ", no steady state")

    def values(self) -> dict[str, str]:
        return {
            "predicted_phase": self.phase,
            "predicted_frequency_hz": "none"
            if self.frequency_hz is None
            else f"{self.frequency_hz:.6g}",
            **self.population.values(),
        }

    def close(self) -> None:
        """Stop the population analysis and its worker process (shutdown)."""
        self.population.close()


@dataclass
class RunState:
    """What the node tells the diagnostics each period (the rest they read from the objects
    they were given)."""

    samples: int  #: index k of the last published sample
    paused: bool
    real_time_factor: float  #: requested
    params: Params  #: the parameters the simulator runs
    simulation_error: str  #: the last failure of the simulator ("" = none)


class NodeDiagnostics:
    """The node's /diagnostics: the values of docs/node.md and the level of :func:`status`,
    once per :data:`DIAGNOSTICS_PERIOD`; also watches the graph for another node with the same
    fully qualified name.

    ``node``: the rclpy node (its name, logger, clock and graph); ``publisher``: of
    /diagnostics; ``model``, ``publish_rate`` [Hz], ``tick_budget_s`` [s]: fixed settings; the
    node's ``sim``, ``pacer``, ``encoder``, ``output`` (publishing budget), ``recorder`` and
    ``predictions``, read each period; ``tick_jitter``: the node's list of tick jitters [s];
    ``watchdog``: the node's :class:`~mc_ros.ros.watchdog.Watchdog` (the callbacks that were
    stuck, ERROR for the period; :meth:`report_stuck` says what is stuck now);
    ``foxglove``: the node's Foxglove server (None when off): its values join the table and
    each status goes to its clients too."""

    def __init__(
        self,
        node: Node,
        publisher: Publisher,
        *,
        model: str,
        publish_rate: float,
        tick_budget_s: float,
        sim: Simulator,
        pacer: Pacer,
        encoder: StreamEncoder,
        output: PublishBudget,
        recorder: NodeRecorder,
        predictions: Predictions,
        tick_jitter: list[float],
        watchdog: Watchdog,
        foxglove: FoxgloveBridge | None = None,
    ):
        self._node = node
        self._pub = publisher
        self._model = model
        self._rate = publish_rate
        self._tick_budget = tick_budget_s
        self._sim = sim
        self._pacer = pacer
        self._encoder = encoder
        self._output = output
        self._recorder = recorder
        self._predictions = predictions
        self._tick_jitter = tick_jitter
        self._watchdog = watchdog
        self._foxglove = foxglove
        self._last_overruns = 0
        self._last_capped = 0
        self._last_budget_exceeded = 0
        self._last_nonfinite: dict[str, int] = {}
        self.duplicates = 0  #: other nodes with this node's name on the graph

    def values(self, run: RunState) -> dict[str, str]:
        """The key-value table of one /diagnostics status (docs/node.md)."""
        now = time.monotonic()
        achieved = None if run.paused else self._pacer.achieved_factor(now)
        p50, p99 = jitter_percentiles(self._tick_jitter)
        path = self._recorder.path
        pred = self._predictions.values()
        return {
            "real_time_factor": f"{run.real_time_factor:g}",
            "achieved_real_time_factor": "" if achieved is None else f"{achieved:.4g}",
            "predicted_phase": pred.pop("predicted_phase"),
            "predicted_frequency_hz": pred.pop("predicted_frequency_hz"),
            **pred,
            "overruns": str(self._pacer.overruns),
            "recording_path": "" if path is None else str(path),
            "recording_error": self._recorder.error,
            "model": self._model,
            "publish_rate": f"{self._rate:g}",
            "samples": str(run.samples),
            "simulated_time_s": f"{self._sim.t:.6g}",
            "lag_s": f"{self._pacer.lag_s(now):.3g}",
            "resyncs": str(self._pacer.resyncs),
            "tick_jitter_p50_s": f"{p50:.3g}",
            "tick_jitter_p99_s": f"{p99:.3g}",
            "paused": str(run.paused).lower(),
            "regime": str(self._sim.regime),
            "non_finite_replaced": str(self._encoder.nonfinite_total),
            "budget_exceeded": str(self._sim.budget_exceeded),
            "non_finite_signals": ", ".join(
                f"{k}={v}" for k, v in sorted(self._encoder.nonfinite.items())
            ),
            "degenerate_parameters": "; ".join(
                filter(None, (degenerate(run.params), self._predictions.error))
            ),
            "duplicate_nodes": str(self.duplicates),
            "simulation_error": run.simulation_error,
            "output_capped": str(self._output.capped),
            **(self._foxglove.diagnostics_values() if self._foxglove is not None else {}),
        }

    def check_duplicates(self) -> None:
        """Count the other nodes with this node's name on the graph; log when it changes."""
        node = self._node
        try:
            names = node.get_node_names_and_namespaces()
        except Exception:  # noqa: BLE001 - the graph is advisory; never stop the node for it
            return
        me = (node.get_name(), node.get_namespace())
        dup = max(0, sum(1 for n in names if tuple(n) == me) - 1)
        if dup > self.duplicates:
            node.get_logger().warning(
                f"{dup + 1} nodes named {node.get_fully_qualified_name()} on the graph: their "
                "streams mix on the same topics; give each its own namespace (-r __ns:=/fa2)"
            )
        elif dup < self.duplicates and dup == 0:
            node.get_logger().info(
                f"no other node named {node.get_fully_qualified_name()} on the graph any more"
            )
        self.duplicates = dup

    def _new_nonfinite(self) -> dict[str, int]:
        """Non-finite values replaced since the last call, per signal."""
        now = dict(self._encoder.nonfinite)
        last, self._last_nonfinite = self._last_nonfinite, now
        return {k: v - last.get(k, 0) for k, v in now.items() if v > last.get(k, 0)}

    def report_stuck(self, text: str) -> None:
        """The watchdog's report (called on its own thread while the diagnostics timer waits
        behind a stuck callback): an ERROR status on /diagnostics now, and in the log."""
        node = self._node
        self._pub.publish(stuck_array(node.get_name(), node.get_fully_qualified_name(), text))
        node.get_logger().error(f"stuck: {text}")

    def publish(self, run: RunState, t0_ns: int) -> None:
        """Publish (and record) the status of the period that ends now; ``t0_ns``: the stamp
        origin (the recorded message's log time before the first sample)."""
        node = self._node
        self.check_duplicates()
        values = self.values(run)
        values["stuck"] = stuck = self._watchdog.stalls()
        overruns, budget = self._pacer.overruns, self._sim.budget_exceeded
        capped = self._output.capped
        level, message, warning = status(
            Period(
                paused=run.paused,
                factor=run.real_time_factor,
                achieved=values["achieved_real_time_factor"],
                new_overruns=overruns - self._last_overruns,
                resyncs=self._pacer.resyncs,
                new_budget_exceeded=budget - self._last_budget_exceeded,
                tick_budget_s=self._tick_budget,
                regime=values["regime"],
                recording_error=self._recorder.error,
                new_nonfinite=self._new_nonfinite(),
                degenerate=values["degenerate_parameters"],
                duplicates=self.duplicates,
                node=node.get_fully_qualified_name(),
                simulation_error=run.simulation_error,
                new_output_capped=capped - self._last_capped,
                max_output=self._output.max_samples,
                stuck=stuck,
            )
        )
        self._last_overruns, self._last_budget_exceeded = overruns, budget
        self._last_capped = capped
        if warning:
            node.get_logger().warning(warning)
        entry = DiagnosticStatus(
            level=_DIAG_LEVEL[level],
            name=f"{node.get_name()}: simulation",
            message=message,
            hardware_id=node.get_fully_qualified_name(),
            values=[KeyValue(key=k, value=v) for k, v in values.items()],
        )
        msg = DiagnosticArray(status=[entry])
        msg.header.stamp = node.get_clock().now().to_msg()
        self._pub.publish(msg)
        if self._recorder.active or self._foxglove is not None:
            data = bytes(serialize_message(msg))
            if self._recorder.active:
                self._recorder.write_diagnostics(
                    data, self._encoder.stamp(run.samples) if run.samples else t0_ns
                )
            if self._foxglove is not None:
                stamp = msg.header.stamp
                self._foxglove.publish_diagnostics(data, stamp.sec * 10**9 + stamp.nanosec)
