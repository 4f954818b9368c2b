"""The stream conventions of sim_node, shared by the node and every recorder.

Topics (relative to the node namespace): ``n_m``, ``n_c``, ``x_c``, ``y``,
``substrate_displacement`` as ``std_msgs/msg/Float64`` and ``traction`` as
``geometry_msgs/msg/WrenchStamped`` (``force.x`` = traction [N], ``header.frame_id``).
Sample k (k >= 1, simulated time k / publish_rate) is stamped
``t0 + round(k * 1e9 / publish_rate)`` ns, computed in exact integer arithmetic (half up), on the
header and as the MCAP log time, so stamps are exactly evenly spaced.

Names: :func:`resolve_topic` is the one place a relative name is resolved in a namespace (the
node's topics, its fully qualified name, the player's remaps). Recording a session as sim_node
does is :class:`mc_ros.bag.recorder.SessionRecorder`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from fractions import Fraction
from typing import Any

import numpy as np

from mc_ros.bag.msgdefs import qos_profile_dict

__all__ = [
    "FLOAT64_TOPICS",
    "TRACTION_TOPIC",
    "SAMPLE_TOPICS",
    "NODE_NAME",
    "stamp_function",
    "sample_stamps",
    "stream_qos_depth",
    "stream_qos",
    "resolve_topic",
    "node_name",
]

#: The node's default name (``ros2 run mc_ros sim_node``).
NODE_NAME = "sim_node"

#: Float64 topics, each named as the ``Samples`` attribute it carries.
FLOAT64_TOPICS = ("n_m", "n_c", "x_c", "y", "substrate_displacement")
TRACTION_TOPIC = "traction"
SAMPLE_TOPICS = FLOAT64_TOPICS + (TRACTION_TOPIC,)
#: Seconds of samples a stream publisher keeps for a lagging reliable subscriber.
QOS_HISTORY_S = 1.0


def stamp_function(t0_ns: int, publish_rate: float) -> Callable[[int, int], list[int]]:
    """``f(k0, n)`` -> stamps [ns] of samples k0 .. k0+n-1: t0 + round(k 1e9 / publish_rate).

    The rate is taken as the nearest fraction with denominator <= 1e6 (200.0 -> 200/1,
    1/0.003 -> 1000/3), and rounding is exact integer arithmetic, half up.
    """
    if not (publish_rate > 0 and math.isfinite(publish_rate)):
        raise ValueError(f"publish_rate = {publish_rate!r}: must be a positive number of Hz")
    fr = Fraction(publish_rate).limit_denominator(1_000_000)
    p, q = fr.numerator, fr.denominator
    num2 = 2 * 10**9 * q
    p2 = 2 * p
    t0 = int(t0_ns)

    def stamps(k0: int, n: int) -> list[int]:
        return [t0 + (k * num2 + p) // p2 for k in range(int(k0), int(k0) + int(n))]

    return stamps


def sample_stamps(t0_ns: int, publish_rate: float, k: Sequence[int] | np.ndarray) -> list[int]:
    """Stamps [ns] of the samples with global indices ``k``."""
    f = stamp_function(t0_ns, publish_rate)
    return [f(int(kk), 1)[0] for kk in k]


def stream_qos_depth(publish_rate: float) -> int:
    """History depth of the sample streams: one second of samples, at least 10 (<= 100000)."""
    return int(min(100_000, max(10, math.ceil(publish_rate * QOS_HISTORY_S))))


def stream_qos(publish_rate: float) -> dict[str, Any]:
    """Offered QoS of the sample streams (reliable, volatile, keep_last one second)."""
    return qos_profile_dict(depth=stream_qos_depth(publish_rate))


def resolve_topic(namespace: str, name: str) -> str:
    """Resolved name of a relative topic in ``namespace`` (``/fa1`` + ``x_c`` -> ``/fa1/x_c``;
    ``/`` or ``""`` + ``x_c`` -> ``/x_c``); an absolute name is returned as it is."""
    if name.startswith("/"):
        return name
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    return f"{ns}/{name}"


def node_name(namespace: str, name: str = NODE_NAME) -> str:
    """Fully qualified name of a node in ``namespace`` (``/fa1`` -> ``/fa1/sim_node``)."""
    return resolve_topic(namespace, name)
