"""sim_node: a simulated focal adhesion streaming on ROS 2 in real time (thin rclpy glue).

    ros2 run mc_ros sim_node [--ros-args -p v_u:=2e-6 --params-file config/<preset>.yaml
                              -r __ns:=/fa1]

Shaped like demo_nodes_py: the constructor declares the parameters (descriptors with SI unit
and range, :mod:`mc_ros.ros.parameters`), then creates the publishers, services and timers;
:func:`main` spins and shuts down cleanly on Ctrl-C / SIGTERM (recording finished, node
destroyed, context shut down).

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
import threading
import time
import warnings

import rclpy
import rclpy.executors
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger

from mc_ros.bag import SessionRecorder, StreamEncoder, cdr
from mc_ros.bag.streams import FLOAT64_TOPICS, NODE_NAME, TRACTION_TOPIC, stream_qos_depth
from mc_ros.core.params import PARAM_SPECS, ParameterError, Params
from mc_ros.core.population.background import BackgroundAnalysis
from mc_ros.ros import diagnostics, parameters
from mc_ros.ros.budget import PublishBudget
from mc_ros.ros.diagnostics import DiagnosticsMixin
from mc_ros.ros.lifecycle import RosInitError, ros_process
from mc_ros.ros.parameters import (  # noqa: F401 - DEFAULT_STOCHASTIC_PRESET, MODELS: 0.2 names
    DEFAULT_STOCHASTIC_PRESET,
    DEFAULT_TICK_RATE,
    MODELS,
    ParametersMixin,
    PendingChanges,
)
from mc_ros.ros.recording import RecordingMixin
from mc_ros.ros.watchdog import Watchdog, guarded
from mc_ros.sim import make_simulator
from mc_ros.sim.pacing import Pacer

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


class SimNode(ParametersMixin, RecordingMixin, DiagnosticsMixin, Node):
    """The real-time simulation node (see module docstring and docs/node.md)."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        # ---- parameters (ParametersMixin) -----------------------------------------------------
        model = self._declare_parameters()
        self.add_pre_set_parameters_callback(self._pre_set)
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._post_set)

        # ---- simulator -----------------------------------------------------------------------
        self._analysis_error = ""
        self._simulation_error = ""  # the last failure of the simulator ("" = none)
        self._last_change: tuple[Params, list[str]] | None = None  # undone when it fails
        self._reverting: list[str] | None = None
        self._halted = False  # the simulator failed with nothing to revert
        self._sim = make_simulator(model, self._params, seed=self._seed, sample_period=self._dt)
        try:  # compile the numba kernels before the clock starts (a throwaway copy)
            make_simulator(
                model, self._params, seed=self._seed, sample_period=self._dt
            ).advance_samples(1, budget_s=WARM_UP_BUDGET)
        except Exception as exc:  # noqa: BLE001
            self.get_logger().warning(f"kernel warm-up failed: {exc}")
        self._prediction = self._predict(self._params)
        self._population = BackgroundAnalysis()  # population theory, off the tick (issue 14)
        self._population.submit(self._params)

        # ---- publishers ----------------------------------------------------------------------
        self._stream_qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=stream_qos_depth(self._rate),
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
        )
        # Only the traction publisher keeps rclpy's default QoS-event handlers (incompatible-QoS
        # warnings): each handler is a waitable the executor rebuilds into its wait set every
        # spin, and the six streams share one QoS, so one warning source suffices.
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        self._pubs = {
            name: self.create_publisher(Float64, name, self._stream_qos, event_callbacks=quiet)
            for name in FLOAT64_TOPICS
        }
        self._pubs[TRACTION_TOPIC] = self.create_publisher(
            WrenchStamped, TRACTION_TOPIC, self._stream_qos
        )
        self._diag_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", self._diag_qos)
        self._clock_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        self._clock_pub = None
        self._wrap_parameter_events()

        # ---- services --------------------------------------------------------------------------
        # the simulation's callbacks take turns in one group (the parameter services, in the
        # node's default group, answer beside them); each runs under the watchdog
        self._sim_group = MutuallyExclusiveCallbackGroup()
        self._watchdog = Watchdog(self._report_stuck)
        srv_qos = QoSProfile(depth=SERVICE_QUEUE_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
        self.create_service(
            Trigger,
            "~/reset",
            guarded(self._watchdog, "~/reset", self._on_reset),
            qos_profile=srv_qos,
            callback_group=self._sim_group,
        )
        self.create_service(
            SetBool,
            "~/pause",
            guarded(self._watchdog, "~/pause", self._on_pause),
            qos_profile=srv_qos,
            callback_group=self._sim_group,
        )

        # ---- state, timers -------------------------------------------------------------------
        self._recorder: SessionRecorder | None = None
        self._recorder_lock = threading.RLock()  # parameter events arrive on another thread
        self._recording_error = ""
        self._k = 0  # global sample index of the last published sample (stamps continue)
        self._paused = False
        self._last_overruns = 0
        self._last_capped = 0
        self._last_nonfinite: dict[str, int] = {}
        self._duplicates = 0  # other nodes with this name on the graph
        self._tick_jitter: list[float] = []
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        tick_rate = float(self.get_parameter("tick_rate").value)
        self._tick_period = 1.0 / min(tick_rate, self._rate)
        self._tick_budget = TICK_BUDGET_FRACTION * self._tick_period
        self._last_budget_exceeded = 0
        self._output = PublishBudget(OUTPUT_BUDGET_FRACTION * self._tick_period)
        # t0 and the pacing start at the first tick (after a recording has been opened), so
        # start-up work is not counted as lag
        self._t0 = self.get_clock().now().nanoseconds
        self._encoder = StreamEncoder(
            self._rate, self._t0, str(self.get_parameter("frame_id").value)
        )
        self._pacer = Pacer(self._rate, self._factor)
        self._started = False
        self._last_tick: float | None = None
        if self._factor != 1.0:
            self._ensure_clock_pub()
        self._timer = self.create_timer(
            self._tick_period,
            guarded(self._watchdog, "the tick", self._tick),
            clock=steady,
            callback_group=self._sim_group,
        )
        self._diag_timer = self.create_timer(
            diagnostics.DIAGNOSTICS_PERIOD,
            guarded(self._watchdog, "the diagnostics", self._publish_diagnostics),
            clock=steady,
            callback_group=self._sim_group,
        )
        self._watchdog.start()
        self.get_logger().info(
            f"{model} model at {self._rate:g} Hz, real_time_factor {self._factor:g}, "
            f"seed {self._seed}; predicted phase {self._prediction[0]}"
            + (f" ({self._prediction[1]:.3g} Hz)" if self._prediction[1] else "")
            + f"; topics under {self.get_namespace()}"
        )

    # =========================================================================================
    # tick
    # =========================================================================================
    def _predict(self, p: Params) -> tuple[str, float | None]:
        try:
            from mc_ros.core.model import analyse

            # extreme but valid parameters overflow inside the analysis; /diagnostics flags
            # them (degenerate_parameters), so numpy's warnings would only be noise
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                r = analyse(p)
            self._analysis_error = ""
            return r.phase, r.oscillation_frequency_hz
        except Exception as exc:  # noqa: BLE001
            self._analysis_error = f"the linear analysis fails ({type(exc).__name__})"
            self.get_logger().warning(f"linear analysis failed: {type(exc).__name__}: {exc}")
            return "unknown", None

    def _apply_pending(self, now: float) -> None:
        with self._pending_lock:  # the parameter callbacks run on another thread
            d = self._pending
            if not d:
                return
            self._pending = PendingChanges()
        if d.recording_failed is not None:
            self._recording_failed(d.recording_failed)
        if d.params is not None:
            self._apply_params(d.params, sorted(d.param_names))
        if d.real_time_factor is not None:
            self._factor = d.real_time_factor
            self._pacer.set_factor(self._factor, now)
            if self._factor != 1.0:
                self._ensure_clock_pub()
            self.get_logger().info(f"real_time_factor = {self._factor:g}")
        if d.frame_id is not None:
            self._encoder.frame_id = d.frame_id
            self.get_logger().info(f"frame_id = {d.frame_id!r}")
        if d.record is not None:
            if d.record and self._recorder is None:
                self._start_recording()
            elif not d.record and self._recorder is not None:
                self._stop_recording()

    def _apply_params(self, new: Params, names: list[str]) -> None:
        try:
            events = self._sim.set_params(new)
        except ParameterError as exc:  # the simulator refused what the checks let pass
            self.get_logger().error(f"parameter change not applied: {exc}; reverting")
            self.set_parameters(parameters.as_parameters(self._params, names))
            self._pending.params = None
            self._pending.param_names = set()
            return
        old, self._params = self._params, new
        if self._reverting != names:  # a change of the user's: the last failure is over
            self._last_change, self._simulation_error, self._halted = (old, names), "", False
        self._reverting = None
        self._prediction = self._predict(new)
        self._population.submit(new)
        k = self._k + 1
        txt = ", ".join(f"{n} = {getattr(new, n):g} {PARAM_SPECS[n].unit}" for n in names)
        self.get_logger().info(
            f"applied {txt} from sample k = {k} (t = {k * self._dt:.3f} s); "
            f"predicted phase {self._prediction[0]}"
        )
        for ev in events:
            self.get_logger().info(f"simulator: {ev}")
        bad = diagnostics.degenerate(new)
        if bad:
            self.get_logger().warning(f"degenerate parameters: {bad}")

    def _simulation_failed(self, exc: Exception) -> None:
        """The simulator raised: undo the last parameter change (applied at the next tick), or,
        with nothing to undo, stop the stream until a parameter changes or ~/reset; ERROR on
        /diagnostics either way. The node itself goes on."""
        error = f"{type(exc).__name__}: {exc}".splitlines()[0]
        if self._last_change is not None:
            old, names = self._last_change
            self._last_change, self._reverting = None, names
            txt = ", ".join(f"{n} = {getattr(self._params, n):g}" for n in names)
            self._simulation_error = f"{error} (with {txt}; reverted)"
            self.set_parameters(parameters.as_parameters(old, names))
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
        if self._recorder is not None:
            self._recording(self._recorder.poll)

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
        if self._recorder is not None:
            self._recording(self._recorder.write_batch, batch)
        if self._clock_pub is not None:  # once the factor was != 1, stamps are simulated time
            data = cdr.clock(batch.stamps[-1])
            self._clock_pub.publish(data)
            if self._recorder is not None:
                self._recording(self._record_clock, data, batch.stamps[-1])
        self._output.spent(m, time.perf_counter() - t_out)
        return m

    def _report_stuck(self, text: str) -> None:
        """The watchdog's report (its own thread): an ERROR status on /diagnostics now."""
        self._diag_pub.publish(
            diagnostics.stuck_array(self.get_name(), self.get_fully_qualified_name(), text)
        )
        self.get_logger().error(f"stuck: {text}")

    def _ensure_clock_pub(self) -> None:
        if self._clock_pub is None:
            self._clock_pub = self.create_publisher(ClockMsg, "/clock", self._clock_qos)

    # =========================================================================================
    # services
    # =========================================================================================
    def _on_reset(self, request, response):
        self._apply_pending(time.monotonic())
        self._sim.reset(seed=self._seed)
        self._halted, self._simulation_error = False, ""
        k = self._k + 1
        if self._recorder is not None:  # the analysis cuts the recording here
            self._recording(self._recorder.reset, k, self._seed)
        response.success = True
        response.message = (
            f"reset with seed {self._seed}: simulated time restarts at 0 from "
            f"sample k = {k} (stamps continue)"
        )
        self.get_logger().info(response.message)
        return response

    def _on_pause(self, request, response):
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
        """Finish the recording, the population analysis and the watchdog (idempotent)."""
        self._watchdog.stop()
        self._stop_recording()
        self._population.close()


_HELP = """usage: sim_node [--ros-args -p NAME:=VALUE ... --params-file FILE -r __ns:=/NS]

The mc_ros real-time simulation node. Topics (relative): n_m, n_c, x_c, y,
substrate_displacement (std_msgs/Float64), traction (geometry_msgs/WrenchStamped),
/diagnostics; services ~/reset (std_srvs/Trigger), ~/pause (std_srvs/SetBool).
Parameters (SI units): model, seed, publish_rate, tick_rate, real_time_factor, frame_id,
record, record_dir and the model parameters {names}. See docs/node.md.
"""


def main(args: list[str] | None = None) -> int:
    argv = sys.argv if args is None else list(args)
    user = argv[1 : argv.index("--ros-args")] if "--ros-args" in argv else argv[1:]
    if "-h" in user or "--help" in user:
        print(_HELP.format(names=", ".join(PARAM_SPECS)))
        return 0
    # Our own SIGINT/SIGTERM handling (mc_ros.ros.lifecycle), so that the recording is finished
    # and the node destroyed while the context is still valid, and only then the context is
    # shut down.
    try:
        with ros_process(argv) as proc:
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
    except (ParameterError, RosInitError) as exc:
        print(f"sim_node: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
