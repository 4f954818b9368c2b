"""sim_node with ``-p foxglove:=true``, seen by a real Foxglove client beside a DDS subscriber.

The client is the Foxglove app's protocol library (npm ``@foxglove/ws-protocol``, driven by
node: test/foxglove_client/client.js); payloads are decoded by rosbags (an independent CDR
decoder) and compared with what a DDS subscriber of the same node receives, byte for byte.
"""

from __future__ import annotations

import base64
import threading
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from foxglove_harness import (
    Drain,
    FoxgloveClient,
    data_of,
    decode,
    listening_sockets,
    raw_connect,
    raw_subscribe_all,
    rss_mb,
)
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from sim_node_harness import NodeProcess, diag_values
from std_msgs.msg import Float64
from std_srvs.srv import SetBool

from mc_ros.bag.msgdefs import message_definition
from mc_ros.util.cli import EXIT_INTERRUPTED

pytestmark = pytest.mark.ros

#: bool success, string message (the responses of std_srvs Trigger and SetBool)
RESPONSE = "mc_ros_test/msg/ServiceResponse"

FLOATS = ("/n_m", "/n_c", "/x_c", "/y", "/substrate_displacement")
TOPICS = {
    **{t: "std_msgs/msg/Float64" for t in FLOATS},
    "/traction": "geometry_msgs/msg/WrenchStamped",
}
TOPICS["/diagnostics"] = "diagnostic_msgs/msg/DiagnosticArray"


def start_node(ros_env, tmp_path, *extra: str) -> tuple[NodeProcess, int]:
    node = NodeProcess(
        ros_env,
        ["-p", "foxglove:=true", "-p", "foxglove_port:=0", "-p", "record:=true"]
        + ["-p", f"record_dir:={tmp_path}", *extra],
    )
    m = node.wait_for_match(r"serving Foxglove on ws://127\.0\.0\.1:(\d+)", timeout=60)
    return node, int(m.group(1))


def raw_dds(probe, topic: str, msg_type) -> list[bytes]:
    store: list[bytes] = []
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    probe.node.create_subscription(msg_type, topic, lambda b: store.append(bytes(b)), qos, raw=True)
    return store


def overlap(a: list[bytes], b: list[bytes]) -> int:
    """The longest stretch over which two receptions of one stream agree exactly, the one
    starting at an offset inside the other (each subscriber joined at its own sample)."""
    best = 0
    for x, y in ((a, b), (b, a)):
        for off in range(len(x)):
            n = min(len(x) - off, len(y))
            if n <= best:
                break
            if x[off : off + n] == y[:n]:
                best = n
    return best


@pytest.mark.slow
def test_streams_parameters_services_through_foxglove(ros_env, probe, tmp_path):
    node, port = start_node(ros_env, tmp_path)
    client = None
    try:
        # -- security: only loopback is listened on ------------------------------------------
        socks = listening_sockets(node.proc.pid)
        assert ("127.0.0.1", port) in socks, socks
        assert all(addr.startswith("127.") or addr == "::1" for addr, _ in socks), socks

        dds = {t: raw_dds(probe, t, Float64) for t in FLOATS}
        dds["/traction"] = raw_dds(probe, "/traction", WrenchStamped)
        client = FoxgloveClient(f"ws://127.0.0.1:{port}")
        info = client.wait_event("serverInfo")
        assert {"parameters", "parametersSubscribe", "services"} <= set(info["capabilities"])
        channels = client.wait_for(
            lambda c: (
                [ch for e in c.of("advertise") for ch in e["channels"]]
                if len([ch for e in c.of("advertise") for ch in e["channels"]]) >= len(TOPICS)
                else None
            ),
            30,
            "every channel advertised",
        )
        assert {ch["topic"]: ch["schemaName"] for ch in channels} == TOPICS
        for ch in channels:
            assert ch["encoding"] == "cdr" and ch["schemaEncoding"] == "ros2msg"
            assert ch["schema"] == message_definition(ch["schemaName"])
        client.send(op="subscribeAll")
        # the DDS subscriber is spun all along (its history must not overflow meanwhile)
        try:
            probe.spin_until(
                lambda: (
                    all(len(client.messages(t)) >= 300 for t in TOPICS if t != "/diagnostics")
                    and client.messages("/diagnostics")
                    and all(len(v) >= 300 for v in dds.values())
                ),
                120,
                "300 messages on every stream, on DDS and through Foxglove",
            )
        except AssertionError as exc:
            fox = {t: len(client.messages(t)) for t in TOPICS}
            raise AssertionError(
                f"{exc}; Foxglove {fox}, DDS { ({t: len(v) for t, v in dds.items()}) }"
            ) from None

        # -- the same bytes as on DDS, decoded by rosbags; log time = stamp -------------------
        for t in FLOATS:
            fox = [data_of(m) for m in client.messages(t)]
            n = overlap(fox, list(dds[t]))
            assert n >= 200 and n >= min(len(fox), len(dds[t])) - 250, (t, n, len(fox))
            values = [decode(d, "std_msgs/msg/Float64").data for d in fox]
            assert np.all(np.isfinite(values))
        by_stamp = {}
        for m in client.messages("/traction"):
            msg = decode(data_of(m), "geometry_msgs/msg/WrenchStamped")
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            assert int(m["logTime"]) == stamp
            by_stamp[stamp] = data_of(m)
        dds_traction = {}
        for d in dds["/traction"]:
            msg = decode(d, "geometry_msgs/msg/WrenchStamped")
            dds_traction[msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec] = d
        common = sorted(set(by_stamp) & set(dds_traction))
        assert len(common) >= 200
        assert all(by_stamp[s] == dds_traction[s] for s in common)
        (diag, *_) = client.messages("/diagnostics")
        d = decode(data_of(diag), "diagnostic_msgs/msg/DiagnosticArray")
        assert d.status[0].hardware_id == "/sim_node"
        assert int(diag["logTime"]) == d.header.stamp.sec * 1_000_000_000 + d.header.stamp.nanosec
        values = {kv.key: kv.value for kv in d.status[0].values}
        assert values["foxglove_url"] == f"ws://127.0.0.1:{port}"

        # -- parameters: list, set through the node's gate, refusals, DDS <-> Foxglove -------
        client.send(op="getParameters", names=[], id="all")
        listed = client.wait_event("parameterValues", id="all")["parameters"]
        names = {p["name"] for p in listed}
        assert {"v_u", "N_c", "real_time_factor", "foxglove", "foxglove_port"} <= names
        client.send(op="subscribeParameterUpdates", names=["v_u", "N_c", "N_m"])
        client.send(
            op="setParameters",
            parameters=[{"name": "v_u", "value": 2.5e-6, "type": "float64"}],
            id="set-v_u",
        )
        (p,) = client.wait_event("parameterValues", id="set-v_u")["parameters"]
        assert p == {"name": "v_u", "type": "float64", "value": 2.5e-6}
        assert probe.get_parameters("/sim_node", ["v_u"]) == [2.5e-6]
        client.send(op="setParameters", parameters=[{"name": "N_c", "value": -1}], id="set-N_c")
        (p,) = client.wait_event("parameterValues", id="set-N_c")["parameters"]
        assert p == {"name": "N_c", "value": 4}
        status = client.wait_event("status")
        assert status["level"] == 1 and status["message"].startswith("N_c = -1 (INTEGER) refused")
        assert "allowed INTEGER in [1, 100000]" in status["message"]
        assert probe.get_parameters("/sim_node", ["N_c"]) == [4]
        (r,) = probe.set_parameters("/sim_node", [("N_m", 90)])
        assert r.successful
        client.wait_for(
            lambda c: any(
                p == {"name": "N_m", "value": 90}
                for e in c.of("parameterValues")
                for p in e["parameters"]
            ),
            10,
            "the DDS change of N_m reaching Foxglove",
        )

        # -- services: the node's own callbacks answer --------------------------------------
        diags = []
        probe.node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)
        req = bytes(serialize_message(SetBool.Request(data=True)))
        client.send(op="callService", name="/sim_node/pause", callId=1, data=_b64(req))
        resp = client.wait_event("serviceCallResponse", callId=1)
        out = decode(data_of(resp), RESPONSE)
        assert out.success and out.message.startswith("paused after sample k = ")
        probe.spin_until(lambda: diags and diag_values(diags[-1])["paused"] == "true", 10, "paused")
        req = bytes(serialize_message(SetBool.Request(data=False)))
        client.send(op="callService", name="/sim_node/pause", callId=2, data=_b64(req))
        out = decode(data_of(client.wait_event("serviceCallResponse", callId=2)), RESPONSE)
        assert out.success and out.message.startswith("resumed from sample k = ")
        # an empty Trigger request, as a client that writes only the CDR header sends it
        client.send(
            op="callService", name="/sim_node/reset", callId=3, data=_b64(b"\x00\x01\x00\x00")
        )
        out = decode(data_of(client.wait_event("serviceCallResponse", callId=3)), RESPONSE)
        assert out.success and out.message.startswith("reset with seed 0")
    finally:
        if client is not None:
            client.close()
        assert node.stop() == EXIT_INTERRUPTED  # SIGINT: the clean stop, then 130

    # -- the change made through Foxglove is in the recording's /parameter_events -------------
    (bag,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/parameter_events"]
        events = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]
    changed = [(p.name, p.value) for ev in events for p in ev.changed_parameters]
    assert ("v_u", 2.5e-6) in [(n, v.double_value) for n, v in changed if v.type == 3]
    assert "N_c" not in [n for n, _ in changed]


def _b64(data: bytes) -> str:
    return base64.b64encode(data).decode()


@pytest.mark.slow
def test_slow_vanished_and_many_clients_never_cost_a_sample(ros_env, probe, tmp_path):
    """200 Hz with Foxglove on: a real client subscribed to everything, 9 raw clients that keep
    up, one that stops reading, one that vanishes mid-stream, then 1000 connect-subscribe-vanish
    cycles: no sample missing on DDS or in the bag, the slow client's overflow counted, and no
    growth in memory."""
    node, port = start_node(ros_env, tmp_path)
    clients, raws = [], []
    try:
        stamps: list[int] = []
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)

        def on_traction(msg):
            stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)

        probe.node.create_subscription(WrenchStamped, "/traction", on_traction, qos)
        diags = []
        probe.node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)
        real = FoxgloveClient(f"ws://127.0.0.1:{port}")
        clients.append(real)
        real.wait_for(
            lambda c: len([ch for e in c.of("advertise") for ch in e["channels"]]) >= 7,
            30,
            "channels",
        )
        real.send(op="subscribeAll")
        for _ in range(9):
            s = raw_connect(port)
            raw_subscribe_all(s, 7)
            Drain(s).start()
            raws.append(s)
        slow = raw_connect(port)
        slow.setsockopt(__import__("socket").SOL_SOCKET, __import__("socket").SO_RCVBUF, 4096)
        raw_subscribe_all(slow, 7)  # and never reads
        raws.append(slow)
        gone = raw_connect(port)
        raw_subscribe_all(gone, 7)
        probe.spin_until(lambda: len(stamps) >= 400, 30, "the stream")
        gone.close()  # vanishes without a close frame
        real.wait_for(lambda c: len(c.messages("/traction")) >= 400, 30, "the real client's stream")
        probe.spin_until(
            lambda: diags and diag_values(diags[-1]).get("foxglove_clients") == "11",
            30,
            "11 clients subscribed",
        )
        probe.spin_until(
            lambda: diags and int(diag_values(diags[-1])["foxglove_backlog_overflows"]) >= 1,
            120,
            "the slow client's backlog overflowing",
        )
        rss0 = rss_mb(node.proc.pid)
        cycles = {"done": 0, "error": None}

        def connect_and_vanish():  # in a thread: this process's DDS subscriber keeps spinning
            try:
                for _ in range(1000):
                    s = raw_connect(port)
                    raw_subscribe_all(s, 7)
                    s.close()
                    cycles["done"] += 1
            except Exception as exc:  # noqa: BLE001 - reported below
                cycles["error"] = exc

        worker = threading.Thread(target=connect_and_vanish, daemon=True)
        worker.start()
        probe.spin_until(lambda: not worker.is_alive(), 300, "1000 connect/vanish cycles")
        assert cycles["error"] is None and cycles["done"] == 1000, cycles
        t_end = time.monotonic() + 3
        probe.spin_until(lambda: time.monotonic() > t_end, 10, "settling")
        growth = rss_mb(node.proc.pid) - rss0
        print(f"RSS {rss0:.1f} MB, growth over 1000 connect/vanish cycles {growth:+.1f} MB")
        assert growth < 25, f"RSS grew {growth:.1f} MB over 1000 connect/vanish cycles"
        n = len(stamps)
        probe.spin_until(lambda: len(stamps) >= n + 200, 30, "the stream after the cycles")
    finally:
        for s in raws:
            s.close()
        for c in clients:
            c.close()
        assert node.stop() == EXIT_INTERRUPTED  # SIGINT: the clean stop, then 130
    dt = np.diff(np.array(stamps, dtype=np.int64))
    assert dt.min() == dt.max() == 5_000_000, "samples missing or out of order on DDS"
    (bag,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/traction"]
        bag_stamps = [t for _, t, _ in reader.messages(conns)]
    dt = np.diff(np.array(bag_stamps, dtype=np.int64))
    assert dt.min() == dt.max() == 5_000_000, "samples missing in the recording"


@pytest.mark.slow
def test_a_taken_port_ends_the_node_at_start_with_one_line(ros_env):
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        node = NodeProcess(ros_env, ["-p", "foxglove:=true", "-p", f"foxglove_port:={port}"])
        assert node.wait(timeout=120) == 2
    out = node.output()
    assert "Traceback" not in out, out
    assert (
        f"sim_node: error: foxglove_address/foxglove_port: cannot serve Foxglove on "
        f"127.0.0.1:{port}: Failed to bind port: Address already in use" in out
    ), out
