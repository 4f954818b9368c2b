"""Helpers for the sim_node tests (not a test module).

* :class:`ChildProcess` -- a child process, its merged stdout/stderr collected by a thread so
  the child never blocks on a full pipe, ``wait_for_match``; :class:`NodeProcess` -- sim_node
  in one (installed entry point when there is one next to ``sys.executable``, else
  ``python -m mc_ros.ros.node``), ``wait_for_line``.
* :class:`Probe` -- an rclpy node in the test process (own context) with subscriptions that
  record every message with its arrival time, parameter and service clients, and
  ``spin_until(condition, timeout)``: every wait is on a condition with a deadline.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

from conftest import REPO_ROOT, stop_process


def sim_node_argv() -> list[str]:
    exe = Path(sys.executable).parent / "sim_node"
    if exe.is_file() and os.access(exe, os.X_OK):
        return [str(exe)]
    return [sys.executable, "-m", "mc_ros.ros.node"]


class ChildProcess:
    """A child process whose merged stdout/stderr lines a thread collects (so the child never
    blocks on a full pipe); ``wait_for_match`` waits on them with a deadline."""

    name = "child process"  #: used in failure messages

    def __init__(self, argv: list[str], env: dict, cwd: Path | None = None):
        self.argv = list(argv)
        self.proc = subprocess.Popen(
            self.argv,
            env=env,
            cwd=str(cwd or REPO_ROOT),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        self.lines: list[str] = []
        self._cond = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        stdout = self.proc.stdout
        assert stdout is not None  # stdout=PIPE
        for line in stdout:
            with self._cond:
                self.lines.append(line.rstrip("\n"))
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def output(self) -> str:
        with self._cond:
            return "\n".join(self.lines)

    def output_unlocked(self) -> str:
        return "\n".join(self.lines[-60:])

    def wait_for_match(self, pattern: str, timeout: float = 30.0, start: int = 0) -> re.Match:
        """The first match of ``pattern`` in an output line (from line ``start`` on)."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                for line in self.lines[start:]:
                    m = rx.search(line)
                    if m:
                        return m
                if self.proc.poll() is not None and not self._reader.is_alive():
                    raise AssertionError(
                        f"{self.name} exited ({self.proc.returncode}) before "
                        f"{pattern!r}:\n{self.output_unlocked()}"
                    )
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(
                        f"timed out waiting for {pattern!r}:\n{self.output_unlocked()}"
                    )
                self._cond.wait(timeout=min(left, 0.2))

    def wait(self, timeout: float) -> int:
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"still running after {timeout} s:\n{self.output()}") from None
        self._reader.join(timeout=5)
        return rc

    def stop(self, timeout: float = 20.0) -> int:
        rc = stop_process(self.proc, timeout=timeout)
        self._reader.join(timeout=5)
        return rc

    def kill(self) -> int:
        self.proc.kill()
        rc = self.proc.wait(timeout=10)
        self._reader.join(timeout=5)
        return rc


class NodeProcess(ChildProcess):
    name = "sim_node"

    def __init__(
        self,
        ros_env: dict,
        ros_args: list[str],
        argv: list[str] | None = None,
        env: dict | None = None,
        cwd: Path | None = None,
    ):
        env = dict(ros_env if env is None else env)
        env["PYTHONUNBUFFERED"] = "1"
        env.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "0")
        if argv is None:
            argv = sim_node_argv()
            env["PYTHONPATH"] = os.pathsep.join(
                [str(REPO_ROOT)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
            )
        super().__init__(list(argv) + ["--ros-args"] + list(ros_args), env, cwd)

    def wait_for_line(self, pattern: str, timeout: float = 30.0, start: int = 0) -> str:
        return self.wait_for_match(pattern, timeout, start).string


class Probe:
    """rclpy in the test process, in its own context."""

    def __init__(self, name: str = "mc_ros_test_probe"):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received: dict[str, list] = {}

    def subscribe(self, topic: str, msg_type, depth: int = 1000, reliable: bool = True):
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        qos = QoSProfile(
            depth=depth,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        )
        store = self.received.setdefault(topic, [])

        def cb(msg, store=store):
            store.append((time.monotonic(), msg))

        return self.node.create_subscription(msg_type, topic, cb, qos)

    def count(self, topic: str) -> int:
        return len(self.received.get(topic, []))

    def spin_until(self, condition, timeout: float, what: str = "condition") -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.05)

    def wait_future(self, future, timeout: float, what: str = "service response"):
        self.spin_until(future.done, timeout, what)
        return future.result()

    def call(self, srv_type, name: str, request, timeout: float = 20.0):
        client = self.node.create_client(srv_type, name)
        try:
            self.spin_until(lambda: client.service_is_ready(), timeout, f"service {name}")
            return self.wait_future(client.call_async(request), timeout, f"{name} response")
        finally:
            self.node.destroy_client(client)

    def set_parameters(self, node_name: str, params: list, timeout: float = 20.0):
        """SetParameters on ``node_name``; ``params`` = [(name, value)] with python values."""
        from rcl_interfaces.msg import Parameter as ParameterMsg
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        msgs = []
        for name, value in params:
            if isinstance(value, ParameterMsg):
                msgs.append(value)
            else:
                msgs.append(Parameter(name, value=value).to_parameter_msg())
        req = SetParameters.Request(parameters=msgs)
        return self.call(SetParameters, f"{node_name}/set_parameters", req, timeout).results

    def get_parameters(self, node_name: str, names: list[str], timeout: float = 20.0):
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        req = GetParameters.Request(names=names)
        res = self.call(GetParameters, f"{node_name}/get_parameters", req, timeout)
        return [parameter_value_to_python(v) for v in res.values]

    def topic_types(self) -> dict[str, list[str]]:
        return dict(self.node.get_topic_names_and_types())

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def diag_values(msg) -> dict[str, str]:
    return {kv.key: kv.value for kv in msg.status[0].values}


class InProcessNode:
    """sim_node's :class:`~mc_ros.ros.node.SimNode` in the test process, in its own context,
    spun by the test (``spin_until``): parameters are set through the node's own callbacks
    (``node.set_parameters``, as the parameter services do), a client node in the same context
    calls its services (``call("reset", ...)`` for ``<namespace>/sim_node/reset``) and
    subscribes to /diagnostics (this node's statuses only). Each instance has its own
    namespace, so that nodes of a test session never share a name. An exception in a callback
    of the node propagates out of ``spin_until``, as it would end the process."""

    _count = 0

    def __init__(self, overrides: dict | None = None):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter

        from mc_ros.ros.node import SimNode

        self.rclpy = rclpy
        InProcessNode._count += 1
        self.namespace = f"/in_process_{os.getpid()}_{InProcessNode._count}"
        self.context = rclpy.Context()
        rclpy.init(context=self.context, args=[])
        try:
            self.node = SimNode(
                context=self.context,
                namespace=self.namespace,
                parameter_overrides=[Parameter(k, value=v) for k, v in (overrides or {}).items()],
            )
        except BaseException:
            rclpy.try_shutdown(context=self.context)
            raise
        self.client = rclpy.create_node("mc_ros_test_client", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.client)
        self.diagnostics: list = []
        self._clients: dict = {}
        fqn = self.node.get_fully_qualified_name()

        def on_diagnostics(msg):
            if msg.status and msg.status[0].hardware_id == fqn:
                self.diagnostics.append(msg)

        self.client.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)

    def values(self) -> dict[str, str]:
        """The node's /diagnostics values now."""
        return self.node.diagnostics_values()

    def spin_until(self, condition, timeout: float, what: str = "condition") -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.02)

    def set(self, name: str, value):
        """Set one parameter as the SetParameters service does; the result."""
        from rclpy.parameter import Parameter

        return self.node.set_parameters([Parameter(name, value=value)])[0]

    def call(self, srv_type, service: str, request, timeout: float = 20.0):
        """Call the node's service ``service`` (``reset``, ``set_parameters``, ...)."""
        name = f"{self.node.get_fully_qualified_name()}/{service}"
        client = self._clients.get(name)
        if client is None:
            client = self._clients[name] = self.client.create_client(srv_type, name)
            self.spin_until(client.service_is_ready, timeout, f"service {name}")
        future = client.call_async(request)
        self.spin_until(future.done, timeout, f"{name} response")
        return future.result()

    def next_status(self, timeout: float = 10.0):
        """The next /diagnostics status the node publishes."""
        n = len(self.diagnostics)
        self.spin_until(lambda: len(self.diagnostics) > n, timeout, "/diagnostics")
        return self.diagnostics[-1].status[0]

    def close(self) -> None:
        self.executor.shutdown()
        self.node.shutdown()
        self.node.destroy_node()
        self.client.destroy_node()
        self.rclpy.try_shutdown(context=self.context)
