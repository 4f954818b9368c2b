"""The only place where mc_ros uses rclpy's private API (pinned: ros-jazzy-rclpy 7.1.6).

Everything else in sim_node goes through rclpy's public API (``declare_parameter``, the
pre-set / on-set / post-set parameter callbacks, ``set_parameters``). Three things have no
public equivalent:

* :class:`ExplainingNode` overrides ``Node._apply_descriptor`` -- rclpy's type, range and
  read-only check of a new value against its descriptor -- to put a reason naming the
  parameter and its allowed range in place of rclpy's ("Wrong parameter type, expected ...",
  "Trying to set a read-only parameter: ..."). rclpy runs this check before any on-set
  callback, so a callback never sees those values and cannot word the refusal itself.
* :func:`start_overrides` reads ``Node._parameter_overrides``, the start values of the command
  line, the params files and the ``parameter_overrides`` argument: a start value for a DOUBLE
  parameter written as an integer (``k_s: 1``) is then declared as the double, and a start
  value that names no parameter is warned about.
* :func:`on_parameter_event` hooks the publisher of rclpy's ``/parameter_events``
  (``Node._parameter_event_publisher``), so that each event the node publishes is also written
  to its recording, with the same content and stamp; mc_replay destroys that publisher at
  once (:func:`drop_parameter_events`), so that a played ``/parameter_events`` carries the
  recorded events only.

``test/test_rclpy_private.py`` pins each of them (signatures, source hashes, the behaviour
relied on) and fails loudly when an rclpy release changes one.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, ParameterEvent, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

__all__ = [
    "Explain",
    "ExplainingNode",
    "start_overrides",
    "on_parameter_event",
    "drop_parameter_events",
]

#: ``explain(parameter, rclpy_reason)``: the reason to answer instead of rclpy's, or None to
#: keep rclpy's.
Explain = Callable[[Parameter, str], "str | None"]


class ExplainingNode(Node):
    """A Node whose descriptor refusals are worded by :attr:`explain_refusal` (when set)."""

    #: set once the node's parameters are declared (rclpy declares ``use_sim_time`` in
    #: ``Node.__init__``, before any subclass state exists)
    explain_refusal: Explain | None = None

    def _apply_descriptor(
        self,
        parameter: Parameter,
        descriptor: ParameterDescriptor | None = None,
        check_read_only: bool = True,
    ) -> SetParametersResult:
        result = super()._apply_descriptor(parameter, descriptor, check_read_only)
        explain = self.explain_refusal
        if not result.successful and explain is not None:
            reason = explain(parameter, result.reason)
            if reason is not None:
                result.reason = reason
        return result


def start_overrides(node: Node) -> dict[str, Parameter]:
    """A copy of ``node``'s start values (name -> Parameter): the command line's ``-p``, the
    params files, the constructor's ``parameter_overrides``."""
    overrides = getattr(node, "_parameter_overrides", None)
    if not isinstance(overrides, dict):
        raise RuntimeError(
            "rclpy changed: Node._parameter_overrides is no longer a dict "
            "(see mc_ros/ros/rclpy_private.py)"
        )
    return dict(overrides)


def on_parameter_event(node: Node, listener: Callable[[ParameterEvent], Any]) -> bool:
    """Call ``listener(event)`` after each ``/parameter_events`` message ``node`` publishes;
    False when the node publishes none (``start_parameter_services`` ... events off)."""
    pub = getattr(node, "_parameter_event_publisher", None)
    if pub is None:
        return False
    original = pub.publish

    def publish(msg: ParameterEvent) -> None:
        original(msg)
        listener(msg)

    pub.publish = publish  # type: ignore[method-assign]
    return True


def drop_parameter_events(node: Node) -> None:
    """Destroy ``node``'s ``/parameter_events`` publisher (rclpy's). The node must set no
    parameter afterwards: rclpy would publish the event on the cleared publisher."""
    pub = getattr(node, "_parameter_event_publisher", None)
    if pub is not None:
        node.destroy_publisher(pub)
        node._parameter_event_publisher = None  # type: ignore[assignment]
