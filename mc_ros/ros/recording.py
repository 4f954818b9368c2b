"""sim_node's recording: a bag of everything the node publishes, through SessionRecorder.

:class:`NodeRecorder` is the recording part of :class:`mc_ros.ros.node.SimNode`: it starts a
bag when ``record`` turns true, takes each published batch, ``/clock`` message,
ParameterEvent, reset and diagnostics message to the :class:`~mc_ros.bag.SessionRecorder`,
and finishes it when ``record`` turns false or the node shuts down. A write that fails (disk
full, directory gone) stops the recording and sets ``record`` back to false; the stream goes
on.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import ParameterEvent
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.qos import QoSProfile, qos_profile_parameter_events
from rclpy.serialization import serialize_message

from mc_ros.bag import RecordingError, SessionRecorder, StreamEncoder, cdr
from mc_ros.bag.msgdefs import qos_from_rclpy
from mc_ros.bag.parameter_events import parameter_value
from mc_ros.bag.streams import NODE_NAME
from mc_ros.core.params import ParameterError, Params

__all__ = ["NodeRecorder", "bag_path"]


def bag_path(record_dir: str, namespace: str) -> Path:
    """A new bag directory ``<record_dir>/<ns>_sim_node_YYYY_MM_DD-HH_MM_SS[_i]`` (``record_dir``
    "" = the current directory)."""
    base = Path(record_dir).expanduser() if record_dir else Path.cwd()
    ns = namespace.strip("/").replace("/", "_")
    prefix = f"{ns}_{NODE_NAME}" if ns else NODE_NAME
    stem = f"{prefix}_{time.strftime('%Y_%m_%d-%H_%M_%S')}"
    path = base / stem
    i = 1
    while path.exists():
        path = base / f"{stem}_{i}"
        i += 1
    return path


class NodeRecorder:
    """The node's recording, one bag at a time.

    ``logger``: the node's logger; ``namespace``/``node_name``: the node's, for the bag's name
    and metadata; ``encoder``: the node's stream encoder (the bag reuses its bytes); the QoS
    profiles of the streams, /diagnostics and /clock as published; ``record_off``: called when
    a recording fails, to set the ``record`` parameter back to false.

    Thread-safe: the tick writes the samples while the parameter services (in another
    callback group of the executor) write the parameter events; one lock orders the writes.
    """

    def __init__(
        self,
        logger: RcutilsLogger,
        *,
        namespace: str,
        node_name: str,
        encoder: StreamEncoder,
        stream_qos: QoSProfile,
        diagnostics_qos: QoSProfile,
        clock_qos: QoSProfile,
        record_off: Callable[[], None],
    ):
        self._log = logger
        self._namespace = namespace
        self._node_name = node_name
        self._encoder = encoder
        self._stream_qos = stream_qos
        self._diag_qos = diagnostics_qos
        self._clock_qos = clock_qos
        self._record_off = record_off
        self._rec: SessionRecorder | None = None
        self.error = ""  #: the last recording failure ("" = none), shown on /diagnostics
        #: a failure inside a parameter callback, handled at the next tick (:meth:`take_deferred`)
        self._deferred: str | None = None
        self._lock = threading.RLock()  # parameter events arrive on another thread

    @property
    def active(self) -> bool:
        return self._rec is not None

    @property
    def path(self) -> Path | None:
        """The bag being written (None when not recording)."""
        return self._rec.path if self._rec is not None else None

    # ---- start and stop -------------------------------------------------------------------------
    def start(
        self,
        *,
        record_dir: str,
        params: Params,
        publish_rate: float,
        model: str,
        seed: int,
        settings: dict[str, Any],
        first_sample: int,
        simulated_time_s: float,
        clock_published: bool,
    ) -> None:
        """Open a new bag under ``record_dir``; ``first_sample``: the index k of the next sample."""
        path = bag_path(record_dir, self._namespace)
        try:
            rec = SessionRecorder(
                path,
                params,
                publish_rate=publish_rate,
                model=model,
                seed=seed,
                namespace=self._namespace,
                node=self._node_name,
                settings=settings,
                first_sample=first_sample,
                simulated_time_s=simulated_time_s,
                auto_flush=False,  # poll() after each tick
                stream_qos_profile=qos_from_rclpy(self._stream_qos),
                parameter_events_qos=qos_from_rclpy(qos_profile_parameter_events),
                encoder=self._encoder,
            )
            with self._lock:
                self._rec = rec
            rec.add_topic(
                "/diagnostics",
                "diagnostic_msgs/msg/DiagnosticArray",
                qos_from_rclpy(self._diag_qos),
            )
            if clock_published:
                rec.add_topic("/clock", cdr.CLOCK, qos_from_rclpy(self._clock_qos))
        except RecordingError as exc:
            self.failed(str(exc))
            return
        self.error = ""
        self._log.info(f"recording to {path}")

    def stop(self) -> None:
        """Finish the bag (idempotent)."""
        with self._lock:
            rec, self._rec = self._rec, None
        if rec is None:
            return
        try:
            rec.close()
            self._log.info(f"recording finished: {rec.path} ({rec.message_count} messages)")
        except RecordingError as exc:
            self.error = str(exc)
            self._log.error(f"recording failed while finishing: {exc}")

    def failed(self, error: str) -> None:
        """Disk full, unwritable directory...: log, show on /diagnostics, record -> false."""
        with self._lock:
            rec, self._rec = self._rec, None
        if rec is not None:
            try:
                rec.close()
            except RecordingError:
                pass
        self.error = error
        self._log.error(
            f"recording stopped: {error}; the simulation goes on (set record to true to try again)"
        )
        self._record_off()

    def take_deferred(self) -> str | None:
        """A failure met inside a parameter callback (None if none); handle it with
        :meth:`failed` outside the callback."""
        with self._lock:
            error, self._deferred = self._deferred, None
        return error

    # ---- writes (a failure stops the recording, never the stream) -------------------------------
    def _guard(self, write: Callable[..., Any], *args: Any) -> None:
        try:
            with self._lock:
                write(*args)
        except RecordingError as exc:
            self.failed(str(exc))

    def write_batch(self, batch: Any) -> None:
        """One published batch of samples (:meth:`mc_ros.bag.StreamEncoder.encode`)."""
        if self._rec is not None:
            self._guard(self._rec.write_batch, batch)

    def write_clock(self, data: bytes, stamp_ns: int) -> None:
        """One published /clock message (raw CDR)."""
        rec = self._rec
        if rec is not None:

            def write() -> None:
                rec.add_topic("/clock", cdr.CLOCK, qos_from_rclpy(self._clock_qos))
                rec.write("/clock", data, stamp_ns)

            self._guard(write)

    def write_diagnostics(self, data: bytes, stamp_ns: int) -> None:
        """One published /diagnostics message (serialized)."""
        if self._rec is not None:
            self._guard(self._rec.write, "/diagnostics", data, stamp_ns)

    def reset(self, k: int, seed: int) -> None:
        """The simulation restarted from sample ``k`` with ``seed`` (a metadata record)."""
        if self._rec is not None:
            self._guard(self._rec.reset, k, seed)

    def poll(self) -> None:
        """Close a chunk when its second is over (after each tick)."""
        if self._rec is not None:
            self._guard(self._rec.poll)

    def parameter_event(self, msg: ParameterEvent, k: int) -> None:
        """The event goes in the bag at the stamp of sample ``k`` (the change takes effect with
        the next sample computed). rclpy's bytes are only a fallback: they carry 8 bytes past
        the message and uninitialised padding, which strict CDR readers refuse. Called inside a
        parameter callback: a failure is deferred (:meth:`take_deferred`)."""
        with self._lock:
            self._write_parameter_event(msg, k)

    def _write_parameter_event(self, msg: ParameterEvent, k: int) -> None:
        rec = self._rec
        if rec is None:
            return
        stamp = msg.stamp.sec * 1_000_000_000 + msg.stamp.nanosec
        try:
            try:
                rec.parameter_event(
                    k,
                    changed={p.name: parameter_value(p.value) for p in msg.changed_parameters},
                    new={p.name: parameter_value(p.value) for p in msg.new_parameters},
                    deleted=[p.name for p in msg.deleted_parameters],
                    event_stamp_ns=stamp,
                )
            except ParameterError:  # a type our CDR writer does not cover
                rec.parameter_event_bytes(k, bytes(serialize_message(msg)))
        except RecordingError as exc:
            self._deferred = str(exc)
