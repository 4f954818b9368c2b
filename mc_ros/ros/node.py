"""sim_node: a simulated focal adhesion streaming on ROS 2 in real time (thin rclpy glue).

    ros2 run mc_ros sim_node [--ros-args -p v_u:=2e-6 --params-file config/<preset>.yaml
                              -r __ns:=/fa1]

Shaped like demo_nodes_py: the constructor declares the parameters (descriptors with SI unit
and range, :mod:`mc_ros.ros.parameters`), then creates the publishers, services and timers;
:func:`main` spins and shuts down cleanly on Ctrl-C / SIGTERM (recording finished, node
destroyed, context shut down), then exits with 130 after Ctrl-C, 0 after SIGTERM.

Each tick (steady clock, at most 100 Hz) advances the simulator by the samples wall time says
are due (times ``real_time_factor``, see :mod:`mc_ros.sim.pacing`; at most what the compute
budget and the publishing budget of :mod:`mc_ros.ros.budget` allow) and publishes them in a
batch; sample k is stamped ``t0 + round(k * 1e9 / publish_rate)`` ns (t0 = ROS time at start)
on the traction header and as the MCAP log time. Messages are serialized once
(:class:`mc_ros.bag.StreamEncoder`), published as raw CDR and written to the bag in-process by
:class:`mc_ros.bag.SessionRecorder`. Topics, parameters, QoS and services: docs/node.md.
"""

from __future__ import annotations

import sys
import time
from typing import Any

import rclpy
import rclpy.executors
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger

from mc_ros.bag import StreamEncoder, cdr
from mc_ros.bag.streams import FLOAT64_TOPICS, NODE_NAME, TRACTION_TOPIC, stream_qos_depth
from mc_ros.core.params import PARAM_SPECS, ParameterError, Params
from mc_ros.ros import diagnostics, foxglove_bridge
from mc_ros.ros.budget import PublishBudget
from mc_ros.ros.diagnostics import NodeDiagnostics, Predictions, RunState
from mc_ros.ros.lifecycle import StopRequest, exit_status, ros_process
from mc_ros.ros.parameters import (  # noqa: F401 - DEFAULT_STOCHASTIC_PRESET, MODELS: 0.2 names
    DEFAULT_STOCHASTIC_PRESET,
    DEFAULT_TICK_RATE,
    MODELS,
    ParameterGate,
    settings_spec,
)
from mc_ros.ros.rclpy_private import ExplainingNode, on_parameter_event, start_overrides
from mc_ros.ros.recording import NodeRecorder
from mc_ros.ros.watchdog import Watchdog, guarded
from mc_ros.sim import make_simulator
from mc_ros.sim.pacing import Pacer
from mc_ros.util.cli import EXIT_INTERRUPTED, console_main

#: Share of the tick period the simulator may compute in one tick; the rest is left for
#: publishing, recording and the parameter/service callbacks, so that extreme but valid
#: parameters (very fast rates, a stiff ODE) slow the stream instead of freezing the node.
TICK_BUDGET_FRACTION = 0.8
#: Share of the tick period for putting a batch out (encode, publish, record): bounds how many
#: samples a tick publishes (:class:`mc_ros.ros.budget.PublishBudget`), so that a tick never
#: blocks the services for long, whatever real_time_factor asks for.
OUTPUT_BUDGET_FRACTION = 0.8
#: Requests ~/reset and ~/pause queue before DDS drops the oldest (a burst of this many is
#: answered; a client must size its own queue for its responses too).
SERVICE_QUEUE_DEPTH = 1000
#: Threads of the executor: the simulation's callbacks (tick, ~/reset, ~/pause, diagnostics)
#: take turns in one callback group, the parameter services run in the node's default group
#: beside them, so they answer even while a tick is stuck.
EXECUTOR_THREADS = 2
#: Wall-clock budget [s] of the start-up warm-up step (numba compile or cache load included).
WARM_UP_BUDGET = 2.0


class SimNode(ExplainingNode):
    """The real-time simulation node (see module docstring and docs/node.md).

    It owns four parts, each given what it uses: :attr:`gate`
    (:class:`~mc_ros.ros.parameters.ParameterGate`: declarations, checks, pending changes),
    :attr:`recorder` (:class:`~mc_ros.ros.recording.NodeRecorder`), :attr:`diagnostics`
    (:class:`~mc_ros.ros.diagnostics.NodeDiagnostics`, with the theories' predictions in
    :attr:`predictions`) and :attr:`watchdog` (:class:`~mc_ros.ros.watchdog.Watchdog`: the
    simulation's callbacks that have not returned, reported through the diagnostics). The
    node itself keeps the run: simulator, pacing, stamps, the tick and the services."""

    def __init__(self, **kwargs: Any):
        super().__init__(NODE_NAME, **kwargs)
        log = self.get_logger()
        # ---- parameters ------------------------------------------------------------------------
        self.gate = gate = ParameterGate(self, start_overrides(self))
        self.explain_refusal = gate.explain
        model = gate.declare()
        rate = gate.publish_rate
        self._dt = 1.0 / rate

        # ---- simulator ---------------------------------------------------------------------------
        self._simulation_error = ""  # the last failure of the simulator ("" = none)
        self._last_change: tuple[Params, list[str]] | None = None  # undone when it fails
        self._reverting: list[str] | None = None
        self._halted = False  # the simulator failed with nothing to revert
        self._sim = make_simulator(model, gate.params, seed=gate.seed, sample_period=self._dt)
        try:  # compile the numba kernels before the clock starts (a throwaway copy)
            make_simulator(
                model, gate.params, seed=gate.seed, sample_period=self._dt
            ).advance_samples(1, budget_s=WARM_UP_BUDGET)
        except Exception as exc:  # noqa: BLE001
            log.warning(f"kernel warm-up failed: {exc}")
        self.predictions = Predictions(log)  # the population model runs off the tick
        self.predictions.update(gate.params)

        # ---- publishers --------------------------------------------------------------------------
        stream_qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=stream_qos_depth(rate),
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
        )
        # Only the traction publisher keeps rclpy's default QoS-event handlers (incompatible-QoS
        # warnings): each handler is a waitable the executor rebuilds into its wait set every
        # spin, and the six streams share one QoS, so one warning source suffices.
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        self._pubs = {
            name: self.create_publisher(Float64, name, stream_qos, event_callbacks=quiet)
            for name in FLOAT64_TOPICS
        }
        self._pubs[TRACTION_TOPIC] = self.create_publisher(
            WrenchStamped, TRACTION_TOPIC, stream_qos
        )
        diag_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", diag_qos)
        self._clock_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        self._clock_pub: Publisher | None = None

        # ---- services ----------------------------------------------------------------------------
        # the simulation's callbacks take turns in one group (the parameter services, in the
        # node's default group, answer beside them); each runs under the watchdog
        self._sim_group = MutuallyExclusiveCallbackGroup()
        self.watchdog = watchdog = Watchdog(self._report_stuck)
        srv_qos = QoSProfile(depth=SERVICE_QUEUE_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
        reset = self.create_service(
            Trigger,
            "~/reset",
            guarded(watchdog, "~/reset", self._on_reset),
            qos_profile=srv_qos,
            callback_group=self._sim_group,
        )
        pause = self.create_service(
            SetBool,
            "~/pause",
            guarded(watchdog, "~/pause", self._on_pause),
            qos_profile=srv_qos,
            callback_group=self._sim_group,
        )

        # ---- Foxglove (mc_ros.ros.foxglove_bridge; None unless -p foxglove:=true) ---------------
        # its clients' requests run in the simulation's group, never beside a tick
        self.foxglove = foxglove_bridge.start(
            self,
            {**self._pubs, "/diagnostics": diag_pub},
            services=(reset, pause),
            publish_rate=rate,
            callback_group=self._sim_group,
        )

        # ---- the run: stamps, pacing, budgets; recording and diagnostics -------------------------
        self._k = 0  # global sample index of the last published sample (stamps continue)
        self._paused = False
        self._tick_jitter: list[float] = []
        tick_rate = float(self.get_parameter("tick_rate").value)
        self._tick_period = 1.0 / min(tick_rate, rate)
        self._tick_budget = TICK_BUDGET_FRACTION * self._tick_period
        self._output = PublishBudget(OUTPUT_BUDGET_FRACTION * self._tick_period)
        # t0 and the pacing start at the first tick (after a recording has been opened), so
        # start-up work is not counted as lag
        self._t0 = self.get_clock().now().nanoseconds
        self._encoder = StreamEncoder(rate, self._t0, str(self.get_parameter("frame_id").value))
        self._pacer = Pacer(rate, gate.real_time_factor)
        self._started = False
        self._last_tick: float | None = None
        self.recorder = NodeRecorder(
            log,
            namespace=self.get_namespace(),
            node_name=self.get_name(),
            encoder=self._encoder,
            stream_qos=stream_qos,
            diagnostics_qos=diag_qos,
            clock_qos=self._clock_qos,
            record_off=gate.record_off,
        )
        on_parameter_event(self, lambda msg: self.recorder.parameter_event(msg, self._k + 1))
        self.diagnostics = NodeDiagnostics(
            self,
            diag_pub,
            model=model,
            publish_rate=rate,
            tick_budget_s=self._tick_budget,
            sim=self._sim,
            pacer=self._pacer,
            encoder=self._encoder,
            output=self._output,
            recorder=self.recorder,
            predictions=self.predictions,
            tick_jitter=self._tick_jitter,
            watchdog=watchdog,
            foxglove=self.foxglove,
        )
        if gate.real_time_factor != 1.0:
            self._ensure_clock_pub()

        # ---- timers ------------------------------------------------------------------------------
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(
            self._tick_period,
            guarded(watchdog, "the tick", self._tick),
            clock=steady,
            callback_group=self._sim_group,
        )
        self._diag_timer = self.create_timer(
            diagnostics.DIAGNOSTICS_PERIOD,
            guarded(watchdog, "the diagnostics", self._publish_diagnostics),
            clock=steady,
            callback_group=self._sim_group,
        )
        watchdog.start()
        # The population theory's prediction takes ~0.15 s (off the tick): the first line says
        # the paper's at once, the tick logs the population's beside it when it is ready.
        self._start_prediction_logged = False
        log.info(
            f"{model} model at {rate:g} Hz, real_time_factor {gate.real_time_factor:g}, "
            f"seed {gate.seed}; {self.predictions.paper_text()} (paper's mean field), "
            f"population theory: {self.predictions.population_text() or 'computing'}; "
            f"topics under {self.get_namespace()}"
        )
        self._log_start_prediction()

    # =========================================================================================
    # state seen by the diagnostics
    # =========================================================================================
    def run_state(self) -> RunState:
        return RunState(
            samples=self._k,
            paused=self._paused,
            real_time_factor=self._pacer.factor,
            params=self.gate.params,
            simulation_error=self._simulation_error,
        )

    def diagnostics_values(self) -> dict[str, str]:
        """The /diagnostics values now (docs/node.md)."""
        return self.diagnostics.values(self.run_state())

    def _publish_diagnostics(self) -> None:
        self.diagnostics.publish(self.run_state(), self._t0)

    def _report_stuck(self, text: str) -> None:
        """The watchdog's report (its own thread): an ERROR status on /diagnostics now."""
        self.diagnostics.report_stuck(text)

    def _log_start_prediction(self) -> None:
        """Once the population analysis of the start parameters is done: say it, beside the
        paper's prediction (one line, once)."""
        if self._start_prediction_logged:
            return
        text = self.predictions.population_text()
        if text is None:
            return
        self._start_prediction_logged = True
        self.get_logger().info(
            f"start parameters: {text}; paper's mean field: {self.predictions.paper_text()}"
        )

    # =========================================================================================
    # tick
    # =========================================================================================
    def _apply_pending(self, now: float) -> None:
        failure = self.recorder.take_deferred()
        if failure is not None:
            self.recorder.failed(failure)
        d = self.gate.take_pending()
        if not d:
            return
        log = self.get_logger()
        if d.params is not None:
            self._apply_params(d.params, sorted(d.param_names))
        if d.real_time_factor is not None:
            factor = d.real_time_factor
            self._pacer.set_factor(factor, now)
            if factor != 1.0:
                self._ensure_clock_pub()
            log.info(f"real_time_factor = {factor:g}")
        if d.frame_id is not None:
            self._encoder.frame_id = d.frame_id
            log.info(f"frame_id = {d.frame_id!r}")
        if d.record is not None:
            if d.record and not self.recorder.active:
                self._start_recording()
            elif not d.record and self.recorder.active:
                self.recorder.stop()

    def _start_recording(self) -> None:
        gate = self.gate
        self.recorder.start(
            record_dir=gate.record_dir,
            params=gate.params,
            publish_rate=gate.publish_rate,
            model=gate.model,
            seed=self._sim.seed,
            settings={name: self.get_parameter(name).value for name in settings_spec()},
            first_sample=self._k + 1,
            simulated_time_s=self._sim.t,
            clock_published=self._clock_pub is not None,
        )

    def _apply_params(self, new: Params, names: list[str]) -> None:
        gate, log = self.gate, self.get_logger()
        try:
            events = self._sim.set_params(new)
        except ParameterError as exc:  # the simulator refused what the checks let pass
            log.error(f"parameter change not applied: {exc}; reverting")
            gate.set_model_values(gate.params, names)
            gate.drop_pending_params()
            return
        old, gate.params = gate.params, new
        if self._reverting != names:  # a change of the user's: the last failure is over
            self._last_change, self._simulation_error, self._halted = (old, names), "", False
        self._reverting = None
        self.predictions.update(new)
        k = self._k + 1
        txt = ", ".join(f"{n} = {getattr(new, n):g} {PARAM_SPECS[n].unit}" for n in names)
        log.info(
            f"applied {txt} from sample k = {k} (t = {k * self._dt:.3f} s); "
            f"predicted phase {self.predictions.phase}"
        )
        for ev in events:
            log.info(f"simulator: {ev}")
        bad = diagnostics.degenerate(new)
        if bad:
            log.warning(f"degenerate parameters: {bad}")

    def _simulation_failed(self, exc: Exception) -> None:
        """The simulator raised: undo the last parameter change (applied at the next tick), or,
        with nothing to undo, stop the stream until a parameter changes or ~/reset; ERROR on
        /diagnostics either way. The node itself goes on."""
        error = f"{type(exc).__name__}: {exc}".splitlines()[0]
        if self._last_change is not None:
            old, names = self._last_change
            self._last_change, self._reverting = None, names
            txt = ", ".join(f"{n} = {getattr(self.gate.params, n):g}" for n in names)
            self._simulation_error = f"{error} (with {txt}; reverted)"
            self.gate.set_model_values(old, names)
        else:
            self._simulation_error = (
                f"{error}; the stream stopped (change a parameter or call ~/reset)"
            )
            self._halted = True
        self.get_logger().error(f"simulation failed: {self._simulation_error}")

    def _tick(self) -> None:
        if not self._started:
            self._t0 = self.get_clock().now().nanoseconds
            self._encoder.set_origin(self._t0)
            self._apply_pending(time.monotonic())
            self._started = True
            self._pacer.start(time.monotonic())
            return
        now = time.monotonic()
        if self._last_tick is not None:
            self._tick_jitter.append(abs(now - self._last_tick - self._tick_period))
            if len(self._tick_jitter) > 1000:
                del self._tick_jitter[:500]
        self._last_tick = now
        self._apply_pending(now)
        n = self._pacer.due(now)
        if n > 0:
            m = self._produce(n)
            self._pacer.produced(m, time.monotonic())
        self.recorder.poll()
        if not self._start_prediction_logged:
            self._log_start_prediction()

    def _produce(self, n: int) -> int:
        if self._halted:
            return 0
        try:
            samples = self._sim.advance_samples(self._output.limit(n), budget_s=self._tick_budget)
        except Exception as exc:  # noqa: BLE001 - a simulator failure must not end the node
            self._simulation_failed(exc)
            return 0
        t_out = time.perf_counter()
        for ev in samples.events:
            self.get_logger().info(f"simulator: {ev}")
        m = len(samples.t)
        if m == 0:
            return 0
        batch = self._encoder.encode(samples, k0=self._k + 1)
        self._k += m
        for name, datas in batch.datas.items():
            publish = self._pubs[name].publish
            for data in datas:
                publish(data)
        if self.foxglove is not None:
            self.foxglove.publish_batch(batch)
        self.recorder.write_batch(batch)
        if self._clock_pub is not None:  # once the factor was != 1, stamps are simulated time
            data = cdr.clock(batch.stamps[-1])
            self._clock_pub.publish(data)
            self.recorder.write_clock(data, batch.stamps[-1])
        self._output.spent(m, time.perf_counter() - t_out)
        return m

    def _ensure_clock_pub(self) -> None:
        if self._clock_pub is None:
            self._clock_pub = self.create_publisher(ClockMsg, "/clock", self._clock_qos)

    # =========================================================================================
    # services
    # =========================================================================================
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self._apply_pending(time.monotonic())
        seed = self.gate.seed
        self._sim.reset(seed=seed)
        self._halted, self._simulation_error = False, ""
        k = self._k + 1
        self.recorder.reset(k, seed)  # the analysis cuts the recording here
        response.success = True
        response.message = (
            f"reset with seed {seed}: simulated time restarts at 0 from "
            f"sample k = {k} (stamps continue)"
        )
        self.get_logger().info(response.message)
        return response

    def _on_pause(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        now = time.monotonic()
        if request.data and not self._paused:
            self._paused = True
            self._pacer.pause(now)
            response.message = f"paused after sample k = {self._k}"
        elif not request.data and self._paused:
            self._paused = False
            self._pacer.resume(now)
            response.message = f"resumed from sample k = {self._k + 1}"
        else:
            response.message = "already paused" if self._paused else "already running"
        response.success = True
        self.get_logger().info(response.message)
        return response

    # =========================================================================================
    def shutdown(self) -> None:
        """Finish Foxglove, the watchdog, the recording and the population analysis
        (idempotent)."""
        if self.foxglove is not None:
            self.foxglove.close()
        self.watchdog.stop()
        self.recorder.stop()
        self.predictions.close()


_HELP = """usage: sim_node [--ros-args -p NAME:=VALUE ... --params-file FILE -r __ns:=/NS]

The mc_ros real-time simulation node. Topics (relative): n_m, n_c, x_c, y,
substrate_displacement (std_msgs/Float64), traction (geometry_msgs/WrenchStamped),
/diagnostics; services ~/reset (std_srvs/Trigger), ~/pause (std_srvs/SetBool).
Parameters (SI units): model, seed, publish_rate, tick_rate, real_time_factor, frame_id,
record, record_dir, foxglove, foxglove_port, foxglove_address and the model
parameters {names}. See docs/node.md.
"""


@console_main("sim_node")
def main(args: list[str] | None = None) -> int:
    argv = sys.argv if args is None else list(args)
    user = argv[1 : argv.index("--ros-args")] if "--ros-args" in argv else argv[1:]
    if "-h" in user or "--help" in user:
        print(_HELP.format(names=", ".join(PARAM_SPECS)))
        return 0
    # Our own SIGINT/SIGTERM handling (mc_ros.ros.lifecycle), so that the recording is finished
    # and the node destroyed while the context is still valid, and only then the context is
    # shut down.
    # Exit status: 130 after Ctrl-C, 0 after SIGTERM, both after the same clean stop.
    stop = StopRequest()
    try:
        with ros_process(argv, stop) as proc:
            proc.node = node = SimNode()
            proc.finish = node.shutdown
            executor = rclpy.executors.MultiThreadedExecutor(num_threads=EXECUTOR_THREADS)
            executor.add_node(node)
            try:
                while not proc.stop and rclpy.ok():
                    executor.spin_once(timeout_sec=0.1)
            finally:  # the callbacks in progress complete before the node is finished
                executor.shutdown(timeout_sec=30.0)
            if proc.stop:
                node.get_logger().info(f"{proc.stop.signal_name}: shutting down")
    except KeyboardInterrupt:  # SIGINT before our handlers were in place
        return EXIT_INTERRUPTED
    except ExternalShutdownException:
        pass
    return exit_status(stop)


if __name__ == "__main__":
    sys.exit(main())
