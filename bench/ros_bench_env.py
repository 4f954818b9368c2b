"""The environment the ROS benches run their processes in (imported by bench_*.py scripts).

Loopback-only DDS discovery, a random ROS_DOMAIN_ID (so that parallel runs never see each
other), and this repository first on PYTHONPATH. :func:`adopt` gives the bench process itself
the same discovery settings, for its own rclpy node.
"""

from __future__ import annotations

import os
import random
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _prepended(entry: str, value: str) -> str:
    return os.pathsep.join([entry] + [p for p in value.split(os.pathsep) if p])


def loopback_env() -> dict[str, str]:
    """A copy of ``os.environ`` for ROS child processes of a bench."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(0, 101)))
    env["PYTHONPATH"] = _prepended(str(REPO), env.get("PYTHONPATH", ""))
    return env


class BenchClient:
    """A bench's own rclpy node in a context of its own, spun by a single-threaded executor
    (``rclpy``, ``ctx``, ``node``, ``ex``); :meth:`close` ends all three. Call after
    :func:`adopt`, so the node uses the bench's discovery settings."""

    def __init__(self, name: str):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, args=[])
        self.node = rclpy.create_node(name, context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)

    def close(self) -> None:
        self.ex.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)


def adopt(env: dict[str, str]) -> None:
    """This process uses ``env``'s discovery settings and imports this repository."""
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID")})
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    sys.path.insert(0, str(REPO))
