"""A Foxglove WebSocket server for ROS 2 CDR streams, without rclpy (``foxglove-sdk``).

:class:`FoxgloveServer` serves channels of ROS 2 messages the way the Foxglove app expects
them from a ROS 2 source: schema encoding ``ros2msg`` with the definition as rosbag2 writes it
(:func:`mc_ros.bag.msgdefs.message_definition`), message encoding ``cdr``, and the CDR bytes
as they go out on DDS (or as they were recorded); each message's log time is given by the
caller (sim_node: the sample stamp). Optional parts, each a small protocol the caller
implements:

* parameters (Foxglove's Parameters panel): a :class:`ParameterSource` lists, gets and sets
  plain Python values; a refused value is reported to the clients as a status message with
  the source's reason, and the value the source then holds is sent back;
* services: :class:`ServiceSpec` (name, ROS service type, handler bytes -> bytes, CDR);
* playback control (Foxglove's timeline: play, pause, seek, speed): a
  :class:`PlaybackSource` and the time range of the data.

Callbacks (parameters, services, playback) run on the SDK's threads, never on the caller's;
marshalling them where they belong is the caller's business (sim_node: its executor).

Slow clients never block :meth:`FoxgloveServer.log`: the SDK keeps a bounded outbox of
``backlog`` messages per client and drops the oldest data messages of a client that does not
keep up. The SDK does not count them; it reports an overflowing outbox in its log (at most once
every 30 s per process), and :attr:`FoxgloveServer.overflow_reports` counts those reports.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import foxglove
from foxglove import Channel, Context, Parameter, ParameterType, Schema
from foxglove.websocket import (
    Capability,
    PlaybackCommand,
    PlaybackControlRequest,
    PlaybackState,
    PlaybackStatus,
    ServerListener,
    StatusLevel,
)

from mc_ros.bag.msgdefs import message_definition, service_definitions
from mc_ros.util.errors import McRosError

__all__ = [
    "DEFAULT_ADDRESS",
    "DEFAULT_PORT",
    "DEFAULT_BACKLOG",
    "LOOPBACK_ADDRESSES",
    "FoxgloveError",
    "ParameterSource",
    "PlaybackSource",
    "PlaybackReply",
    "ServiceSpec",
    "FoxgloveServer",
    "to_foxglove_parameter",
    "from_foxglove_value",
    "is_loopback",
]

#: The default port of a Foxglove WebSocket server (the app's "Open connection" default).
DEFAULT_PORT = 8765
#: Servers bind loopback unless told otherwise.
DEFAULT_ADDRESS = "127.0.0.1"
#: Messages held per client before the oldest data messages are dropped (the SDK's default).
DEFAULT_BACKLOG = 1024
LOOPBACK_ADDRESSES = frozenset({"127.0.0.1", "localhost", "::1"})


class FoxgloveError(McRosError, RuntimeError):
    """The server cannot start (port taken, bad address); one line for the user."""


def is_loopback(address: str) -> bool:
    """``address`` reaches this machine only (127.0.0.0/8, ::1, localhost)."""
    return address in LOOPBACK_ADDRESSES or address.startswith("127.")


class ParameterSource(Protocol):
    """What the Parameters panel reads and writes (plain values: bool, int, float, str)."""

    def get_parameters(self, names: Sequence[str]) -> dict[str, Any]:
        """Current values of ``names`` (every parameter when empty); unknown names left out."""
        ...

    def set_parameters(self, values: Sequence[tuple[str, Any]]) -> list[str]:
        """Set each value as one request; the reason of each refusal (``""``: accepted)."""
        ...


@dataclass(frozen=True)
class PlaybackReply:
    """The player's state after a playback request: ``status`` is ``playing``, ``paused`` or
    ``ended``; ``current_ns`` the playback position (absolute, ns of recorded time)."""

    status: str
    current_ns: int
    speed: float
    did_seek: bool = False


class PlaybackSource(Protocol):
    """What the timeline steers."""

    def playback_request(self, play: bool, speed: float, seek_ns: int | None) -> PlaybackReply:
        """Play (``play``) or pause, at ``speed``, after seeking to ``seek_ns`` if given."""
        ...


@dataclass(frozen=True)
class ServiceSpec:
    """A service advertised to the clients: ``name`` (resolved, e.g. ``/sim_node/reset``),
    ``srvtype`` (``std_srvs/srv/Trigger``), ``handler``: CDR request -> CDR response (an
    exception is sent to the client as the call's failure)."""

    name: str
    srvtype: str
    handler: Callable[[bytes], bytes]


_STATUS = {
    "playing": PlaybackStatus.Playing,
    "paused": PlaybackStatus.Paused,
    "ended": PlaybackStatus.Ended,
}
_LEVEL = {"info": StatusLevel.Info, "warning": StatusLevel.Warning, "error": StatusLevel.Error}


def to_foxglove_parameter(name: str, value: Any) -> Parameter:
    """A Foxglove parameter of a plain value; floats keep their type (``1.0`` stays a double)."""
    if isinstance(value, float):
        return Parameter(name, value=value, type=ParameterType.Float64)
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, float) for v in value):
        return Parameter(name, value=list(value), type=ParameterType.Float64Array)
    if isinstance(value, tuple):
        value = list(value)
    return Parameter(name, value=value)


def from_foxglove_value(p: Parameter) -> Any:
    """The plain value a client sent (a double sent as a whole number stays a float)."""
    value = p.get_value()
    if p.type == ParameterType.Float64 and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


# ---- the SDK's log: counted reports of overflowing outboxes ---------------------------------
_OVERFLOW_TEXT = "outbox for client"
_log_lock = threading.Lock()
_log_handler: _SdkLogHandler | None = None


class _SdkLogHandler(logging.Handler):
    """Counts the SDK's "outbox for client ... full" reports; passes warnings on."""

    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.servers: list[FoxgloveServer] = []

    def emit(self, record: logging.LogRecord) -> None:
        try:
            text = record.getMessage()
        except Exception:  # noqa: BLE001 - a log record must never break the server
            return
        for server in list(self.servers):
            server._sdk_log(record.levelno, text)


def _install_log_handler() -> _SdkLogHandler:
    global _log_handler
    with _log_lock:
        if _log_handler is None:
            _log_handler = _SdkLogHandler()
            sdk = logging.getLogger("foxglove")
            sdk.addHandler(_log_handler)
            sdk.setLevel(logging.INFO)
            sdk.propagate = False  # the SDK's INFO lines ("Registered client ...") stay quiet
            foxglove.set_log_level("INFO")  # forward the SDK's log to Python's logging
        return _log_handler


class _Listener(ServerListener):
    """The SDK's server listener: parameters and playback go to the sources."""

    def __init__(self, server: FoxgloveServer):
        self.server = server

    # -- subscriptions: only counted ---------------------------------------------------------
    def on_subscribe(self, client: Any, channel: Any) -> None:
        with self.server._lock:
            self.server._subscriptions[(client.id, channel.id)] = channel.topic

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        with self.server._lock:
            self.server._subscriptions.pop((client.id, channel.id), None)

    # -- parameters ---------------------------------------------------------------------------
    def on_get_parameters(
        self, client: Any, param_names: list[str], request_id: str | None = None
    ) -> list[Parameter]:
        source = self.server.parameters
        if source is None:
            return []
        try:
            values = source.get_parameters(list(param_names))
        except Exception as exc:  # noqa: BLE001 - the client is told, the server goes on
            self.server.status(f"parameters not read: {exc}", "error")
            return []
        return [to_foxglove_parameter(n, v) for n, v in values.items()]

    def on_set_parameters(
        self, client: Any, parameters: list[Parameter], request_id: str | None = None
    ) -> list[Parameter]:
        source = self.server.parameters
        if source is None:
            return []
        requested = [(p.name, from_foxglove_value(p)) for p in parameters]
        try:
            reasons = source.set_parameters(requested)
            for (name, _), reason in zip(requested, reasons):
                if reason:  # the reason as the source gives it (it names the parameter)
                    text = reason if name in reason else f"{name}: {reason}"
                    self.server.status(text, "warning")
            values = source.get_parameters([n for n, _ in requested])
        except Exception as exc:  # noqa: BLE001 - the client is told, the server goes on
            self.server.status(f"parameters not set: {exc}", "error")
            return []
        return [to_foxglove_parameter(n, v) for n, v in values.items()]

    def on_parameters_subscribe(self, param_names: list[str]) -> None:
        with self.server._lock:
            self.server._parameter_subscriptions.update(param_names)

    def on_parameters_unsubscribe(self, param_names: list[str]) -> None:
        with self.server._lock:
            self.server._parameter_subscriptions.difference_update(param_names)

    # -- playback -----------------------------------------------------------------------------
    def on_playback_control_request(self, request: PlaybackControlRequest) -> PlaybackState | None:
        source = self.server.playback
        if source is None:
            return None
        reply = source.playback_request(  # (the player's state; it never raises)
            request.playback_command == PlaybackCommand.Play,
            float(request.playback_speed),
            None if request.seek_time is None else int(request.seek_time),
        )
        return _playback_state(reply, request.request_id)


def _playback_state(reply: PlaybackReply, request_id: str | None) -> PlaybackState:
    return PlaybackState(
        status=_STATUS[reply.status],
        current_time=int(reply.current_ns),
        playback_speed=float(reply.speed),
        did_seek=bool(reply.did_seek),
        request_id=request_id,
    )


class FoxgloveServer:
    """A Foxglove WebSocket server of ROS 2 CDR channels (see the module docstring).

    ``channels``: resolved topic -> ROS message type (``/fa1/n_m`` -> ``std_msgs/msg/Float64``);
    ``address``/``port``: where to listen (port 0: any free port, see :attr:`port`);
    ``time_range``: (first, last) log time [ns] of the data played back (with ``playback``).
    """

    def __init__(
        self,
        channels: Mapping[str, str],
        *,
        name: str = "mc_ros",
        address: str = DEFAULT_ADDRESS,
        port: int = DEFAULT_PORT,
        parameters: ParameterSource | None = None,
        services: Iterable[ServiceSpec] = (),
        playback: PlaybackSource | None = None,
        time_range: tuple[int, int] | None = None,
        backlog: int = DEFAULT_BACKLOG,
        on_warning: Callable[[str], None] | None = None,
    ):
        self.parameters = parameters
        self.playback = playback
        self.address = address
        self.on_warning = on_warning
        self.overflow_reports = 0
        self._lock = threading.Lock()
        self._subscriptions: dict[tuple[int, int], str] = {}
        self._parameter_subscriptions: set[str] = set()
        self._closed = False
        self._context = Context()
        self._channels: dict[str, Channel] = {}
        for topic, msgtype in channels.items():
            schema = Schema(
                name=msgtype, encoding="ros2msg", data=message_definition(msgtype).encode()
            )
            self._channels[topic] = Channel(
                topic, schema=schema, message_encoding="cdr", context=self._context
            )
        self._logs = {topic: ch.base.log for topic, ch in self._channels.items()}
        capabilities = [Capability.Time]
        if parameters is not None:
            capabilities.append(Capability.Parameters)
        specs = list(services)
        if specs:
            capabilities.append(Capability.Services)
        if playback is not None:
            capabilities.append(Capability.PlaybackControl)
        handler = _install_log_handler()
        try:
            self._server = foxglove.start_server(
                name=name,
                host=address,
                port=int(port),
                capabilities=capabilities,
                server_listener=_Listener(self),
                supported_encodings=["cdr"],
                services=[_service(s) for s in specs],
                context=self._context,
                playback_time_range=time_range if playback is not None else None,
                message_backlog_size=int(backlog),
            )
        except Exception as exc:  # noqa: BLE001 - the SDK raises RuntimeError and others
            text = " ".join(str(exc).split()).removeprefix("FoxgloveError: ")
            raise FoxgloveError(f"cannot serve Foxglove on {address}:{port}: {text}") from None
        handler.servers.append(self)
        self.port = int(self._server.port)

    # -- data ---------------------------------------------------------------------------------
    @property
    def topics(self) -> list[str]:
        return list(self._channels)

    def log(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """One message on ``topic`` (never blocks; nothing is sent without a subscriber)."""
        self._logs[topic](data, int(log_time_ns))

    def log_many(self, topic: str, datas: Sequence[bytes], log_times_ns: Sequence[int]) -> None:
        """Messages on ``topic``, message i at ``log_times_ns[i]``."""
        log = self._logs[topic]
        for data, t in zip(datas, log_times_ns):
            log(data, t)

    def broadcast_time(self, time_ns: int) -> None:
        """The current time of the data (the timeline's position)."""
        self._server.broadcast_time(int(time_ns))

    def broadcast_playback(self, reply: PlaybackReply) -> None:
        """A change of playback not asked for by a client (the end reached, a key pressed)."""
        self._server.broadcast_playback_state(_playback_state(reply, None))

    # -- parameters and status ----------------------------------------------------------------
    def publish_parameters(self, values: Mapping[str, Any]) -> None:
        """Changed values to the clients subscribed to them."""
        if values:
            self._server.publish_parameter_values(
                [to_foxglove_parameter(n, v) for n, v in values.items()]
            )

    def status(self, message: str, level: str = "info") -> None:
        """A status message to every client (``info``, ``warning``, ``error``)."""
        self._server.publish_status(message, _LEVEL[level])

    # -- state --------------------------------------------------------------------------------
    @property
    def clients(self) -> int:
        """Clients subscribed to at least one channel."""
        with self._lock:
            return len({c for c, _ in self._subscriptions})

    @property
    def subscriptions(self) -> int:
        with self._lock:
            return len(self._subscriptions)

    @property
    def url(self) -> str:
        host = f"[{self.address}]" if ":" in self.address else self.address
        return f"ws://{host}:{self.port}"

    def _sdk_log(self, level: int, text: str) -> None:
        if _OVERFLOW_TEXT in text:
            self.overflow_reports += 1
            if self.on_warning is not None:
                self.on_warning(
                    f"Foxglove: {text}: the client does not keep up, its oldest messages are "
                    "dropped"
                )
        elif level >= logging.WARNING and self.on_warning is not None:
            self.on_warning(f"Foxglove: {text}")

    def close(self) -> None:
        """Stop the server (idempotent); the clients are disconnected."""
        if self._closed:
            return
        self._closed = True
        handler = _log_handler
        if handler is not None and self in handler.servers:
            handler.servers.remove(self)
        self._server.stop()
        for ch in self._channels.values():
            ch.close()


def _service(spec: ServiceSpec) -> foxglove.Service:
    request, response = service_definitions(spec.srvtype)
    base = spec.srvtype

    def message_schema(suffix: str, text: str) -> foxglove.MessageSchema:
        return foxglove.MessageSchema(
            encoding="cdr",
            schema=Schema(name=f"{base}_{suffix}", encoding="ros2msg", data=text.encode()),
        )

    handler = spec.handler

    def handle(req: foxglove.ServiceRequest) -> bytes:
        return handler(bytes(req.payload))

    return foxglove.Service(
        spec.name,
        schema=foxglove.ServiceSchema(
            spec.srvtype,
            request=message_schema("Request", request),
            response=message_schema("Response", response),
        ),
        handler=handle,
    )
