"""mc_replay: play a recorded session (rosbag2 MCAP bag) back onto ROS 2 topics.

Three parts (docs/replay.md):

* :mod:`~mc_ros.ros.replay.plan`: the bag read into a :class:`Plan` -- topics, QoS, remaps and
  the merged schedule (no ROS needed; :func:`build_plan` is the documented API);
* :mod:`~mc_ros.ros.replay.player`: :class:`Player` publishes a plan (rclpy, imported only once
  playing starts);
* :mod:`~mc_ros.ros.replay.mc_replay`: the command line (``mc_replay``, ``python -m
  mc_ros.ros.replay``).
"""

from mc_ros.ros.replay.mc_replay import main, make_parser
from mc_ros.ros.replay.plan import (
    Plan,
    ReplayError,
    Track,
    build_plan,
    load_qos_overrides,
    parse_offered_qos,
    parse_remaps,
    qos_text,
    resolve_qos,
)
from mc_ros.ros.replay.player import Player

__all__ = [
    "main",
    "make_parser",
    "build_plan",
    "Plan",
    "Track",
    "resolve_qos",
    "parse_offered_qos",
    "parse_remaps",
    "load_qos_overrides",
    "qos_text",
    "ReplayError",
    "Player",
]

if __name__ == "__main__":  # ``python -m mc_ros.ros.replay``
    import sys

    sys.exit(main())
