"""sim_node's recording: a bag of everything the node publishes, through SessionRecorder.

:class:`RecordingMixin` holds the recording half of :class:`mc_ros.ros.node.SimNode`: start a
bag when ``record`` turns true, hand each published batch, ParameterEvent, reset and
diagnostics message to the :class:`~mc_ros.bag.SessionRecorder`, finish it when ``record``
turns false or the node shuts down. A write that fails (disk full, directory gone) stops the
recording and sets ``record`` back to false; the stream goes on.
"""

from __future__ import annotations

import time
from pathlib import Path

from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_parameter_events
from rclpy.serialization import serialize_message

from mc_ros.bag import RecordingError, SessionRecorder, cdr
from mc_ros.bag.msgdefs import qos_from_rclpy
from mc_ros.bag.parameter_events import parameter_value
from mc_ros.bag.streams import NODE_NAME
from mc_ros.core.params import ParameterError
from mc_ros.ros import parameters

__all__ = ["RecordingMixin"]


class RecordingMixin:
    """The recording methods of SimNode (which provides the state they use)."""

    def _wrap_parameter_events(self) -> None:
        """Record every /parameter_events message this node publishes, in-process."""
        pub = getattr(self, "_parameter_event_publisher", None)  # rclpy's, if events are on
        if pub is None:
            return
        original = pub.publish

        def publish(msg):
            original(msg)
            self._record_parameter_event(msg)

        pub.publish = publish

    def _record_parameter_event(self, msg) -> None:
        """The event goes in the bag at the stamp of the next sample (the change takes effect
        with the next sample computed). rclpy's bytes are only a fallback: they carry 8 bytes
        past the message and uninitialised padding, which strict CDR readers refuse."""
        with self._recorder_lock:  # called on the parameter services' thread
            self._write_parameter_event(msg)

    def _write_parameter_event(self, msg) -> None:
        if self._recorder is None:
            return
        k = self._k + 1
        stamp = msg.stamp.sec * 1_000_000_000 + msg.stamp.nanosec
        try:
            try:
                self._recorder.parameter_event(
                    k,
                    changed={p.name: parameter_value(p.value) for p in msg.changed_parameters},
                    new={p.name: parameter_value(p.value) for p in msg.new_parameters},
                    deleted=[p.name for p in msg.deleted_parameters],
                    event_stamp_ns=stamp,
                )
            except ParameterError:  # a type our CDR writer does not cover
                self._recorder.parameter_event_bytes(k, bytes(serialize_message(msg)))
        except RecordingError as exc:
            with self._pending_lock:
                self._pending.recording_failed = str(exc)

    def _recording(self, write, *args) -> None:
        """Call a recorder method; a failure stops the recording, never the stream."""
        try:
            with self._recorder_lock:
                write(*args)
        except RecordingError as exc:
            self._recording_failed(str(exc))

    def _record_clock(self, data: bytes, stamp: int) -> None:
        rec = self._recorder
        rec.add_topic("/clock", cdr.CLOCK, qos_from_rclpy(self._clock_qos))
        rec.write("/clock", data, stamp)

    def _bag_path(self) -> Path:
        base = Path(self._record_dir).expanduser() if self._record_dir else Path.cwd()
        ns = self.get_namespace().strip("/").replace("/", "_")
        prefix = f"{ns}_{NODE_NAME}" if ns else NODE_NAME
        stem = f"{prefix}_{time.strftime('%Y_%m_%d-%H_%M_%S')}"
        path = base / stem
        i = 1
        while path.exists():
            path = base / f"{stem}_{i}"
            i += 1
        return path

    def _start_recording(self) -> None:
        path = self._bag_path()
        settings = {name: self.get_parameter(name).value for name in parameters.settings_spec()}
        try:
            rec = SessionRecorder(
                path,
                self._params,
                publish_rate=self._rate,
                model=self._model,
                seed=self._sim.seed,
                namespace=self.get_namespace(),
                node=self.get_name(),
                settings=settings,
                first_sample=self._k + 1,
                simulated_time_s=self._sim.t,
                auto_flush=False,  # poll() after each tick
                stream_qos_profile=qos_from_rclpy(self._stream_qos),
                parameter_events_qos=qos_from_rclpy(qos_profile_parameter_events),
                encoder=self._encoder,
            )
            with self._recorder_lock:
                self._recorder = rec
            rec.add_topic(
                "/diagnostics",
                "diagnostic_msgs/msg/DiagnosticArray",
                qos_from_rclpy(self._diag_qos),
            )
            if self._clock_pub is not None:
                rec.add_topic("/clock", cdr.CLOCK, qos_from_rclpy(self._clock_qos))
        except RecordingError as exc:
            self._recording_failed(str(exc))
            return
        self._recording_error = ""
        self.get_logger().info(f"recording to {path}")

    def _stop_recording(self) -> None:
        with self._recorder_lock:
            rec, self._recorder = self._recorder, None
        if rec is None:
            return
        try:
            rec.close()
            self.get_logger().info(f"recording finished: {rec.path} ({rec.message_count} messages)")
        except RecordingError as exc:
            self._recording_error = str(exc)
            self.get_logger().error(f"recording failed while finishing: {exc}")

    def _recording_failed(self, error: str) -> None:
        """Disk full, unwritable directory...: log, show on /diagnostics, record -> false."""
        with self._recorder_lock:
            rec, self._recorder = self._recorder, None
        if rec is not None:
            try:
                rec.close()
            except RecordingError:
                pass
        self._recording_error = error
        self.get_logger().error(
            f"recording stopped: {error}; the simulation goes on (set record to true to try again)"
        )
        self._pending.record = None
        try:
            self.set_parameters([Parameter("record", Parameter.Type.BOOL, False)])
        except Exception as exc:  # noqa: BLE001
            self.get_logger().warning(f"could not reset 'record': {exc}")
        self._pending.record = None
