"""The rclpy private API that mc_ros.ros.rclpy_private relies on, pinned to ros-jazzy-rclpy 7.1.6.

Each test fails loudly when an rclpy release changes what the module uses: the source of the
methods it overrides or whose behaviour it depends on (hashes below), their signatures, and the
behaviour itself, checked on real nodes. When one fails: read the new rclpy source, adapt
mc_ros/ros/rclpy_private.py (or drop the private use if a public API now does the job), then
update the pin here.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import inspect

import pytest
import rclpy
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_service import ParameterService

from mc_ros.ros.rclpy_private import (
    ExplainingNode,
    drop_parameter_events,
    on_parameter_event,
    start_overrides,
)

pytestmark = pytest.mark.ros

PINNED_RCLPY = "7.1.6"
#: sha256 (first 16 hex digits) of inspect.getsource of each rclpy method relied on
PINNED_SOURCES = {
    # overridden by ExplainingNode (signature and the "read-only" in its reason)
    "Node._apply_descriptor": "af8597751ff11f83",
    # call _apply_descriptor for every parameter, on set and on declare; publish the event on
    # _parameter_event_publisher; read _parameter_overrides on declare
    "Node._apply_descriptors": "064c94c11207bc10",
    "Node._set_parameters_atomically_common": "679b676ba246fec1",
    "Node._declare_parameter_common": "b0c4191ab7d90c44",
    "Node.declare_parameters": "322b8feb9be7d6f6",
    # fills _parameter_overrides and creates _parameter_event_publisher
    "Node.__init__": "e5804d2a0a6de69c",
    # public behaviour ParameterGate relies on: the pre-set callbacks run before rclpy's
    # undeclared-name check (which lets '' through), and a ParameterNotDeclaredException they
    # raise is the parameter service's reason
    "Node._set_parameters_atomically": "2395bfbd51b41134",
    "Node._check_undeclared_parameters": "6a71f313654786ac",
    "ParameterService._set_parameters_callback": "0a78fda3e2e529aa",
    "ParameterService._set_parameters_atomically_callback": "531b5cc44d81a592",
}
_OWNERS = {"Node": Node, "ParameterService": ParameterService}


def _source_hash(qualname: str) -> str:
    owner, name = qualname.split(".")
    src = inspect.getsource(getattr(_OWNERS[owner], name))
    return hashlib.sha256(src.encode()).hexdigest()[:16]


def test_pinned_rclpy_version():
    assert importlib.metadata.version("ros-jazzy-rclpy") == PINNED_RCLPY, (
        "rclpy is not the pinned release: check mc_ros/ros/rclpy_private.py against it"
    )


@pytest.mark.parametrize("name", sorted(PINNED_SOURCES))
def test_relied_on_rclpy_source_is_unchanged(name):
    assert _source_hash(name) == PINNED_SOURCES[name], (
        f"rclpy's {name} changed: mc_ros/ros/rclpy_private.py or ParameterGate relies on it "
        "(review, then update PINNED_SOURCES)"
    )


def test_apply_descriptor_signature():
    sig = inspect.signature(Node._apply_descriptor)
    assert list(sig.parameters) == ["self", "parameter", "descriptor", "check_read_only"]
    assert sig.parameters["descriptor"].default is None
    assert sig.parameters["check_read_only"].default is True
    # ExplainingNode overrides it with the same parameters
    ours = inspect.signature(ExplainingNode._apply_descriptor).parameters
    assert [(n, p.default) for n, p in ours.items()] == [
        (n, p.default) for n, p in sig.parameters.items()
    ]


@pytest.fixture
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=[])
    yield ctx
    rclpy.try_shutdown(context=ctx)


def _ranged(lo: float, hi: float, read_only: bool = False) -> ParameterDescriptor:
    return ParameterDescriptor(
        floating_point_range=[FloatingPointRange(from_value=lo, to_value=hi, step=0.0)],
        read_only=read_only,
    )


def test_explaining_node_words_every_descriptor_refusal(context):
    """rclpy runs _apply_descriptor for type, range and read-only checks, on set and on
    declare, and the overriding method's reason is what the caller gets."""
    seen: list[tuple[str, str]] = []

    def explain(p: Parameter, reason: str) -> str:
        seen.append((p.name, reason))
        return f"ours: {p.name}"

    node = ExplainingNode("rclpy_private_probe", context=context, start_parameter_services=False)
    try:
        node.declare_parameter("x", 1.0, _ranged(0.0, 2.0))
        node.declare_parameter("fixed", 1.0, _ranged(0.0, 2.0, read_only=True))
        node.explain_refusal = explain
        for param in (
            Parameter("x", value=5.0),  # out of range
            Parameter("x", value="text"),  # wrong type
            Parameter("fixed", value=1.5),  # read-only
        ):
            (r,) = node.set_parameters([param])
            assert not r.successful and r.reason == f"ours: {param.name}", r.reason
        assert "read-only" in seen[-1][1], seen  # ParameterGate.explain tells them apart so
        # a value within 1e-6 of an end passes rclpy's check (ParameterGate checks it exactly)
        assert node.set_parameters([Parameter("x", value=2.000001)])[0].successful
        # declaring goes through the same check
        with pytest.raises(Exception, match="ours: y"):
            node.declare_parameter("y", 5.0, _ranged(0.0, 2.0))
    finally:
        node.destroy_node()


def test_start_overrides_are_what_declare_uses(context):
    node = Node(
        "rclpy_private_probe",
        context=context,
        start_parameter_services=False,
        parameter_overrides=[Parameter("k_s", value=1), Parameter("foo", value=2.0)],
    )
    try:
        start = start_overrides(node)
        assert {n: p.value for n, p in start.items()} == {"k_s": 1, "foo": 2.0}
        assert all(isinstance(p, Parameter) for p in start.values())
        # an INTEGER start value for a DOUBLE parameter is refused by rclpy's declare: the
        # gate declares the double itself with ignore_override
        with pytest.raises(Exception, match="k_s"):
            node.declare_parameter("k_s", 0.5)
        assert node.declare_parameter("k_s", 1.0, ignore_override=True).value == 1.0
    finally:
        node.destroy_node()


def test_parameter_event_hook_sees_each_published_event(context):
    node = Node("rclpy_private_probe", context=context, start_parameter_services=False)
    try:
        node.declare_parameter("x", 1.0)
        events = []
        assert on_parameter_event(node, events.append)
        node.set_parameters([Parameter("x", value=2.0)])
        (ev,) = events
        assert [(p.name, p.value.double_value) for p in ev.changed_parameters] == [("x", 2.0)]
        assert ev.node == "/rclpy_private_probe" and (ev.stamp.sec or ev.stamp.nanosec)
        drop_parameter_events(node)
        assert not on_parameter_event(node, events.append)
        assert "/parameter_events" not in dict(
            node.get_publisher_names_and_types_by_node(node.get_name(), node.get_namespace())
        )
    finally:
        node.destroy_node()


def test_pre_set_callback_sees_unknown_names_first(context):
    """ParameterGate refuses unknown names (``''`` included) from its pre-set callback: rclpy
    calls it before its own undeclared-name check, and the exception it raises leaves
    set_parameters as is (the parameter service answers with its message)."""
    from mc_ros.ros.parameters import UnknownParameterError

    node = Node("rclpy_private_probe", context=context, start_parameter_services=False)
    try:
        node.declare_parameter("x", 1.0)

        def pre_set(params: list[Parameter]) -> list[Parameter]:
            unknown = [p.name for p in params if not node.has_parameter(p.name)]
            if unknown:
                raise UnknownParameterError(unknown, ["x"])
            return params

        node.add_pre_set_parameters_callback(pre_set)
        for name in ("", "foo"):
            with pytest.raises(UnknownParameterError, match=f"unknown parameter {name!r}"):
                node.set_parameters([Parameter(name, value=1.0)])
        assert not node.has_parameter("")
    finally:
        node.destroy_node()
