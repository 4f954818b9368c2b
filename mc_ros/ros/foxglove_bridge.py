"""sim_node's Foxglove server: the node's topics, parameters and services in the Foxglove app.

With ``-p foxglove:=true`` sim_node serves the Foxglove WebSocket protocol
(:class:`mc_ros.bag.foxglove.FoxgloveServer`) on ``foxglove_address:foxglove_port``
(127.0.0.1:8765 by default; another address only when set, and logged):

* every topic the node publishes, under its resolved DDS name, with the bytes published on
  DDS and the message's stamp as log time (the sample stamp; the header stamp of
  /diagnostics);
* the Parameters panel: the node's parameters, set through the node's own set-parameters path,
  one request per parameter as rclpy's SetParameters service does -- the same gate as
  ``ros2 param set``: a refused value changes nothing and its reason goes to the client as a
  status message; an accepted one shows on DDS and in the recording's /parameter_events.
  Changes made over DDS reach the subscribed clients too;
* the node's ``~/reset`` and ``~/pause`` services (given to :func:`start`), whose own
  callbacks answer.

Requests from Foxglove arrive on the SDK's threads; they are run on the node's executor (a
guard condition), so they never race the tick. A request the executor does not take within
:data:`REQUEST_TIMEOUT_S` is refused with a reason. Publishing never blocks a tick: the SDK
keeps a bounded backlog per client and drops a slow client's oldest messages.

The hooks in the node: :func:`start` after the publishers and services exist,
:meth:`FoxgloveBridge.publish_batch` after each batch went out on DDS,
:meth:`FoxgloveBridge.publish_diagnostics` after each /diagnostics status (from
:class:`~mc_ros.ros.diagnostics.NodeDiagnostics`, which also shows
:meth:`FoxgloveBridge.diagnostics_values`), and :meth:`FoxgloveBridge.close` at shutdown.
Only the node's public rclpy API is used (parameters, guard conditions, logger, names).
"""

from __future__ import annotations

import math
import queue
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import CancelledError, Future
from concurrent.futures import TimeoutError as FutureTimeout
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import CallbackGroup
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.service import Service

from mc_ros.bag import StreamBatch
from mc_ros.bag.foxglove import FoxgloveError, FoxgloveServer, ServiceSpec, is_loopback
from mc_ros.core.params import ParameterError

__all__ = [
    "FoxgloveBridge",
    "FoxgloveError",
    "start",
    "msgtype_of",
    "REQUEST_TIMEOUT_S",
    "SERVICES",
]

#: Seconds a Foxglove request waits for the node's executor before it is refused.
REQUEST_TIMEOUT_S = 5.0
#: The node's services offered to Foxglove (private names, resolved under the node).
SERVICES = ("reset", "pause")
#: The key of the /diagnostics publisher in the node's publishers.
DIAGNOSTICS = "/diagnostics"
#: Seconds of the node's output each client's backlog holds before its oldest are dropped.
BACKLOG_S = 2.0


def msgtype_of(cls: Any) -> str:
    """``pkg/msg/Type`` (or ``pkg/srv/Type``) of a generated ROS message or service class."""
    package, kind = cls.__module__.split(".")[:2]
    return f"{package}/{kind}/{cls.__name__}"


class _Executor:
    """Runs functions on the node's executor: callers on other threads wait for the result."""

    def __init__(self, node: Node, callback_group: CallbackGroup | None = None):
        self._jobs: queue.SimpleQueue = queue.SimpleQueue()
        self._closed = False
        self._guard = node.create_guard_condition(self._drain, callback_group)
        self._node = node

    def _drain(self) -> None:
        while True:
            try:
                fn, future = self._jobs.get_nowait()
            except queue.Empty:
                return
            if not future.set_running_or_notify_cancel():
                continue
            try:
                future.set_result(fn())
            except BaseException as exc:  # noqa: BLE001 - handed to the waiting thread
                future.set_exception(exc)

    def run(self, fn: Callable[[], Any], what: str) -> Any:
        if self._closed:
            raise RuntimeError("the node is shutting down")
        future: Future = Future()
        self._jobs.put((fn, future))
        self._guard.trigger()
        try:
            return future.result(timeout=REQUEST_TIMEOUT_S)
        except FutureTimeout:
            future.cancel()
            raise RuntimeError(
                f"{what}: the node did not take the request within {REQUEST_TIMEOUT_S:g} s"
            ) from None
        except CancelledError:
            raise RuntimeError(f"{what}: the node is shutting down") from None

    def close(self) -> None:
        self._closed = True
        while True:
            try:
                _, future = self._jobs.get_nowait()
            except queue.Empty:
                break
            future.cancel()
        try:
            self._node.destroy_guard_condition(self._guard)
        except Exception:  # noqa: BLE001 - the node may be gone already
            pass


class _NodeParameters:
    """The node's parameters for the Parameters panel (a ``ParameterSource``)."""

    def __init__(self, node: Node, executor: _Executor):
        self.node = node
        self.executor = executor
        #: a Foxglove request is being applied (the SDK sends its result to the clients)
        self.setting = False

    def _values(self, names: Sequence[str]) -> dict[str, Any]:
        known = self.node.get_parameters_by_prefix("")  # (only its names are used)
        wanted = [n for n in (names or sorted(known)) if n in known]
        return {p.name: _plain(p.value) for p in self.node.get_parameters(wanted)}

    def get_parameters(self, names: Sequence[str]) -> dict[str, Any]:
        return self.executor.run(lambda: self._values(names), "get parameters")

    def _set(self, values: Sequence[tuple[str, Any]]) -> list[str]:
        reasons = []
        for name, value in values:  # one request each, as rclpy's SetParameters service does
            try:
                param = Parameter(name, value=value)
            except TypeError as exc:
                reasons.append(f"{name}: a value of this type cannot be set ({exc})")
                continue
            self.setting = True
            try:
                result = self.node.set_parameters_atomically([param])
            except ParameterNotDeclaredException as exc:
                result = SetParametersResult(successful=False, reason=str(exc))
            finally:
                self.setting = False
            reasons.append("" if result.successful else (result.reason or "refused"))
        return reasons

    def set_parameters(self, values: Sequence[tuple[str, Any]]) -> list[str]:
        try:
            return self.executor.run(lambda: self._set(values), "set parameters")
        except RuntimeError as exc:
            return [str(exc)] * len(values)


def _plain(value: Any) -> Any:
    """A parameter value as bool/int/float/str or a list of them (arrays from rclpy)."""
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    try:
        return list(value)
    except TypeError:
        return str(value)


class FoxgloveBridge:
    """sim_node's Foxglove server (see the module docstring); made by :func:`start`."""

    def __init__(
        self,
        node: Node,
        publishers: Mapping[str, Publisher],
        services: Sequence[Service],
        address: str,
        port: int,
        backlog: int,
        callback_group: CallbackGroup | None = None,
    ):
        self.node = node
        self._executor = _Executor(node, callback_group)
        #: the node's key of a publisher (``n_m``, ``/diagnostics``) -> resolved topic
        self._topic = {key: pub.topic_name for key, pub in publishers.items()}
        channels = {pub.topic_name: msgtype_of(pub.msg_type) for pub in publishers.values()}
        fqn = node.get_fully_qualified_name()
        specs = [
            ServiceSpec(srv.service_name, msgtype_of(srv.srv_type), self._service_handler(srv))
            for srv in services
        ]
        self._parameters = _NodeParameters(node, self._executor)
        self.server = FoxgloveServer(
            channels,
            name=fqn,
            address=address,
            port=port,
            parameters=self._parameters,
            services=specs,
            backlog=backlog,
            on_warning=lambda text: node.get_logger().warning(text),
        )
        self.messages = 0
        node.add_post_set_parameters_callback(self._parameters_changed)

    # -- data ---------------------------------------------------------------------------------
    def publish_batch(self, batch: StreamBatch) -> None:
        """A batch of samples as published on DDS (``StreamBatch``: stamps, datas per key)."""
        stamps = batch.stamps
        log_many = self.server.log_many
        for key, datas in batch.datas.items():
            log_many(self._topic[key], datas, stamps)
        self.messages += len(stamps) * len(batch.datas)

    def publish_diagnostics(self, data: bytes, stamp_ns: int) -> None:
        """A /diagnostics status as published on DDS (CDR), at its header stamp [ns]."""
        self.server.log(self._topic[DIAGNOSTICS], data, stamp_ns)
        self.messages += 1

    # -- parameters ---------------------------------------------------------------------------
    def _parameters_changed(self, params: list[Parameter]) -> None:
        """Accepted changes made over DDS (or by the node itself) to the subscribed clients;
        the SDK sends those of a Foxglove request itself."""
        if self._parameters.setting:
            return
        try:
            self.server.publish_parameters({p.name: _plain(p.value) for p in params})
        except Exception as exc:  # noqa: BLE001 - Foxglove is a view; the node goes on
            self.node.get_logger().warning(f"Foxglove: parameter update not sent: {exc}")

    # -- services -----------------------------------------------------------------------------
    def _service_handler(self, srv: Service) -> Callable[[bytes], bytes]:
        srv_type: Any = srv.srv_type  # a generated service class (Request, Response)
        name = srv.service_name

        def handler(payload: bytes) -> bytes:
            try:
                request = deserialize_message(payload, srv_type.Request)
            except Exception:  # noqa: BLE001 - an empty request (Trigger) sent as a bare header
                if srv_type.Request.get_fields_and_field_types():
                    raise ValueError(f"{name}: the request cannot be decoded") from None
                request = srv_type.Request()

            def call() -> bytes:
                response = srv.callback(request, srv_type.Response())
                return bytes(serialize_message(response))

            return self._executor.run(call, name)

        return handler

    # -- state --------------------------------------------------------------------------------
    def diagnostics_values(self) -> dict[str, str]:
        s = self.server
        return {
            "foxglove_url": s.url,
            "foxglove_clients": str(s.clients),
            "foxglove_backlog_overflows": str(s.overflow_reports),
        }

    def close(self) -> None:
        """Stop serving (idempotent): waiting requests are refused, clients disconnected."""
        self._executor.close()
        self.server.close()


def _backlog(publishers: Mapping[str, Publisher], publish_rate: float) -> int:
    """:data:`BACKLOG_S` of the node's messages (every stream at ``publish_rate``), >= 1024."""
    return int(max(1024, math.ceil(len(publishers) * publish_rate * BACKLOG_S)))


def start(
    node: Node,
    publishers: Mapping[str, Publisher],
    *,
    services: Sequence[Service],
    publish_rate: float,
    callback_group: CallbackGroup | None = None,
) -> FoxgloveBridge | None:
    """The node's Foxglove server when its parameter ``foxglove`` is true, else None.

    ``publishers``: the node's key of each publisher (``n_m`` ... ``traction`` as in its
    batches, ``/diagnostics``) -> the rclpy publisher; ``services``: the services offered to
    the clients (sim_node: ``~/reset``, ``~/pause``); ``publish_rate`` [Hz]: sizes each
    client's backlog; ``callback_group``: where the clients' requests run on the node's
    executor (sim_node: the group of its tick, so a request never runs beside a tick). When
    the server cannot start (the port is taken, an address that is not
    this machine's) a :class:`ParameterError` says so, which ends sim_node at start with one
    line and exit status 2."""
    if not bool(node.get_parameter("foxglove").value):
        return None
    address = str(node.get_parameter("foxglove_address").value).strip()
    port = int(node.get_parameter("foxglove_port").value)
    log = node.get_logger()
    try:
        bridge = FoxgloveBridge(
            node,
            publishers,
            services,
            address,
            port,
            _backlog(publishers, publish_rate),
            callback_group,
        )
    except FoxgloveError as exc:  # at start: one line, exit status 2, as a bad parameter
        raise ParameterError(f"foxglove_address/foxglove_port: {exc}") from None
    where = bridge.server.url
    if is_loopback(address):
        log.info(f"serving Foxglove on {where} (Foxglove app: Open connection, {where})")
    else:
        log.warning(
            f"serving Foxglove on {where}: foxglove_address {address!r} is not loopback, so "
            "other machines may connect, read every stream and set parameters"
        )
    return bridge
