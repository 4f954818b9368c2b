#!/usr/bin/env python3
"""Re-make the recorded-session fixture ``test/data/sim_node_session/`` from a live sim_node.

    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=<free id> \\
        .venv/bin/python test/data/make_fixture.py [--seconds 4] [--out DIR]

What it does (see test/data/README.md):

1. starts ``python -m mc_ros.ros.node`` (stochastic model, 200 Hz, real_time_factor 1, seed 7)
   with ``record:=true record_dir:=<tmp>`` in a child process;
2. waits for "recording to ...", then for half of ``--seconds`` of wall time;
3. sets ``v_u`` to twice its value through the node's ``/sim_node/set_parameters`` service
   (SetParameters), so the recording crosses a parameter change (a ``/parameter_events``
   message);
4. waits for the other half, stops the node with SIGINT (the bag is finished properly) and
   copies the bag directory to ``--out`` (default ``test/data/sim_node_session``), replacing it.

Needs ROS (rclpy) and the package importable (run from the repository root, or with the package
installed). Every process touching ROS must run with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=4.0, help="recorded wall time [s]")
    ap.add_argument("--out", type=Path, default=HERE / "sim_node_session")
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] != "LOCALHOST":
        print(
            "make_fixture: refusing to run without ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST",
            file=sys.stderr,
        )
        return 2

    tmp = Path(tempfile.mkdtemp(prefix="mc_ros_fixture_"))
    env = dict(os.environ, PYTHONUNBUFFERED="1", RCUTILS_LOGGING_BUFFERED_STREAM="0")
    env["PYTHONPATH"] = os.pathsep.join(
        [str(REPO)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    )
    argv_node = [
        sys.executable,
        "-m",
        "mc_ros.ros.node",
        "--ros-args",
        "-p",
        "record:=true",
        "-p",
        f"record_dir:={tmp}",
        "-p",
        f"seed:={args.seed}",
        "-p",
        "model:=stochastic",
        "-p",
        "publish_rate:=200.0",
    ]
    proc = subprocess.Popen(
        argv_node,
        env=env,
        cwd=str(REPO),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines: list[str] = []
    cond = threading.Condition()

    def reader():
        for line in proc.stdout:
            with cond:
                lines.append(line.rstrip("\n"))
                cond.notify_all()
        with cond:
            cond.notify_all()

    threading.Thread(target=reader, daemon=True).start()

    def wait_line(pattern: str, timeout: float) -> str:
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        with cond:
            while True:
                for line in lines:
                    if rx.search(line):
                        return line
                if proc.poll() is not None:
                    raise RuntimeError("sim_node exited:\n" + "\n".join(lines[-40:]))
                if time.monotonic() > deadline:
                    raise RuntimeError(
                        f"timed out waiting for {pattern!r}:\n" + "\n".join(lines[-40:])
                    )
                cond.wait(0.2)

    import rclpy
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.parameter import Parameter, parameter_value_to_python

    rclpy.init()
    node = rclpy.create_node("mc_ros_make_fixture")
    try:
        wait_line(r"recording to ", 60)
        t_rec = time.monotonic()
        get = node.create_client(GetParameters, "/sim_node/get_parameters")
        setp = node.create_client(SetParameters, "/sim_node/set_parameters")

        def call(client, request, what):
            deadline = time.monotonic() + 20
            while not client.service_is_ready():
                if time.monotonic() > deadline:
                    raise RuntimeError(f"{what}: service not ready")
                rclpy.spin_once(node, timeout_sec=0.05)
            fut = client.call_async(request)
            while not fut.done():
                if time.monotonic() > deadline:
                    raise RuntimeError(f"{what}: no response")
                rclpy.spin_once(node, timeout_sec=0.05)
            return fut.result()

        res = call(get, GetParameters.Request(names=["v_u"]), "get v_u")
        v_u = float(parameter_value_to_python(res.values[0]))
        while time.monotonic() < t_rec + args.seconds / 2:
            rclpy.spin_once(node, timeout_sec=0.05)
        req = SetParameters.Request(
            parameters=[Parameter("v_u", value=2.0 * v_u).to_parameter_msg()]
        )
        res = call(setp, req, "set v_u")
        if not res.results[0].successful:
            raise RuntimeError(f"set v_u refused: {res.results[0].reason}")
        print(
            f"make_fixture: v_u {v_u:g} -> {2 * v_u:g} m/s at {time.monotonic() - t_rec:.2f} s",
            flush=True,
        )
        while time.monotonic() < t_rec + args.seconds:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.terminate()
            proc.wait(timeout=10)
    wait_line(r"recording finished", 1)
    bags = [p for p in tmp.iterdir() if (p / "metadata.yaml").is_file()]
    if len(bags) != 1:
        raise RuntimeError(f"expected one bag in {tmp}, found {bags}")
    if args.out.exists():
        shutil.rmtree(args.out)
    shutil.copytree(bags[0], args.out)
    shutil.rmtree(tmp)

    sys.path.insert(0, str(REPO))
    from mc_ros.bag import read_bag

    bag = read_bag(args.out)
    print(bag.summary())
    for ch in bag.parameter_changes:
        print(f"  parameter change at t = {ch.t:.3f} s: {ch.node} {ch.name} = {ch.value}")
    size = sum(f.stat().st_size for f in args.out.iterdir())
    print(f"make_fixture: wrote {args.out} ({size} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
