"""mc_ros.bag.foxglove without ROS: the server, its parameters, services and playback control,
seen by a real Foxglove client (npm ``@foxglove/ws-protocol`` driven by node); the keyboard's
decoding and the committed layout."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import pytest
from conftest import REPO_ROOT
from foxglove_harness import FoxgloveClient, data_of, decode, listening_sockets

from mc_ros.bag import cdr
from mc_ros.bag.foxglove import FoxgloveServer, PlaybackReply, ServiceSpec
from mc_ros.bag.msgdefs import message_definition, service_definitions


class Values:
    """A parameter source: N_c must be >= 1 (the reason names it)."""

    def __init__(self):
        self.values = {"v_u": 1.0e-6, "N_c": 4, "frame_id": "substrate", "record": False}
        self.calls: list[list[tuple[str, object]]] = []

    def get_parameters(self, names):
        return {n: self.values[n] for n in (names or self.values) if n in self.values}

    def set_parameters(self, values):
        self.calls.append(list(values))
        reasons = []
        for name, value in values:
            if name == "N_c" and value < 1:
                reasons.append(f"N_c = {value} (INTEGER) refused: allowed INTEGER in [1, 100000]")
            else:
                self.values[name] = value
                reasons.append("")
        return reasons


class Player:
    def __init__(self):
        self.requests: list[tuple[bool, float, int | None]] = []

    def playback_request(self, play, speed, seek_ns):
        self.requests.append((play, speed, seek_ns))
        return PlaybackReply(
            "playing" if play else "paused", seek_ns or 5, speed, seek_ns is not None
        )


def test_server_channels_parameters_services_playback():
    values, player = Values(), Player()
    calls = []

    def trigger(payload: bytes) -> bytes:
        calls.append(payload)
        return b"\x00\x01\x00\x00\x01\x00\x00\x00\x03\x00\x00\x00ok\x00"

    server = FoxgloveServer(
        {"/fa1/n_m": "std_msgs/msg/Float64", "/fa1/traction": "geometry_msgs/msg/WrenchStamped"},
        port=0,
        parameters=values,
        services=[ServiceSpec("/fa1/sim_node/reset", "std_srvs/srv/Trigger", trigger)],
        playback=player,
        time_range=(1_000, 9_000),
    )
    client = None
    try:
        assert listening_sockets(os.getpid()).count(("127.0.0.1", server.port)) == 1
        client = FoxgloveClient(server.url)
        info = client.wait_event("serverInfo")
        assert {"parameters", "services", "playbackControl", "time"} <= set(info["capabilities"])
        assert info["dataStartTime"] == {"sec": 0, "nsec": 1000}
        chans = client.wait_for(
            lambda c: [ch for e in c.of("advertise") for ch in e["channels"]], 20, "channels"
        )
        assert {c["topic"]: c["schema"] for c in chans} == {
            "/fa1/n_m": message_definition("std_msgs/msg/Float64"),
            "/fa1/traction": message_definition("geometry_msgs/msg/WrenchStamped"),
        }
        (svc,) = client.wait_event("advertiseServices")["services"]
        assert svc["type"] == "std_srvs/srv/Trigger"
        assert svc["response"]["schema"] == service_definitions("std_srvs/srv/Trigger")[1]
        client.send(op="subscribeAll")
        client.wait_for(lambda c: server.subscriptions == 2, 20, "two subscriptions")
        stamps = [10**18 + k * 5_000_000 for k in range(50)]
        datas = cdr.float64_batch([float(k) for k in range(50)])
        server.log_many("/fa1/n_m", datas, stamps)
        got = client.wait_for(
            lambda c: len(c.messages("/fa1/n_m")) == 50 and c.messages(), 20, "50"
        )
        assert [int(m["logTime"]) for m in got] == stamps
        assert [decode(data_of(m), "std_msgs/msg/Float64").data for m in got] == list(range(50))

        client.send(op="getParameters", names=[], id="g")
        params = client.wait_event("parameterValues", id="g")["parameters"]
        assert {"name": "v_u", "type": "float64", "value": 1e-6} in params
        assert {"name": "N_c", "value": 4} in params
        client.send(
            op="setParameters",
            parameters=[
                {"name": "v_u", "value": 2, "type": "float64"},
                {"name": "N_c", "value": -1},
            ],
            id="s",
        )
        reply = client.wait_event("parameterValues", id="s")["parameters"]
        assert reply == [
            {"name": "v_u", "type": "float64", "value": 2},
            {"name": "N_c", "value": 4},
        ]
        assert values.calls == [[("v_u", 2.0), ("N_c", -1)]]
        assert isinstance(values.values["v_u"], float)  # a whole double stays a double
        status = client.wait_event("status")
        assert status["message"] == "N_c = -1 (INTEGER) refused: allowed INTEGER in [1, 100000]"

        client.send(op="callService", name="/fa1/sim_node/reset", callId=9, data="AAEAAA==")
        resp = client.wait_event("serviceCallResponse", callId=9)
        assert calls == [b"\x00\x01\x00\x00"]
        out = decode(data_of(resp), "mc_ros_test/msg/ServiceResponse")
        assert out.success and out.message == "ok"

        client.send(
            op="playbackControl", command="pause", speed=0.5, seekTime="4000", requestId="p"
        )
        state = client.wait_event("playbackState", requestId="p")
        assert (state["status"], state["currentTime"], state["speed"], state["didSeek"]) == (
            "paused",
            "4000",
            0.5,
            True,
        )
        assert player.requests == [(False, 0.5, 4000)]
    finally:
        if client is not None:
            client.close()
        server.close()
        server.close()  # idempotent
    # the SDK's stop is asynchronous: the listening socket goes within moments, not at once
    deadline = time.monotonic() + 10.0
    while ("127.0.0.1", server.port) in listening_sockets(os.getpid()):
        assert time.monotonic() < deadline, "the server still listens 10 s after close()"
        time.sleep(0.05)


def test_log_never_blocks_on_a_client_that_does_not_read():
    """A client that subscribes and never reads: log() stays in microseconds while its
    backlog overflows, and the overflow is counted from the SDK's report."""
    import socket
    import time

    from foxglove_harness import raw_connect, raw_subscribe_all

    warnings: list[str] = []
    server = FoxgloveServer(
        {"/n_m": "std_msgs/msg/Float64"}, port=0, backlog=64, on_warning=warnings.append
    )
    s = raw_connect(server.port)
    try:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        raw_subscribe_all(s, 1)
        deadline = time.monotonic() + 20
        while server.subscriptions < 1:
            assert time.monotonic() < deadline, "no subscription"
            threading.Event().wait(0.01)
        payload = bytes(4) + bytes(1000)
        worst, k = 0.0, 0
        while server.overflow_reports == 0:
            assert time.monotonic() < deadline, "the backlog never overflowed"
            for _ in range(100):
                t0 = time.perf_counter()
                server.log("/n_m", payload, k)
                worst = max(worst, time.perf_counter() - t0)
                k += 1
            threading.Event().wait(0.001)
        assert worst < 0.05, f"a log() call took {worst * 1e3:.1f} ms"
        assert any("does not keep up" in w for w in warnings)
    finally:
        s.close()
        server.close()


def test_keys_decode_and_apply():
    from mc_ros.ros.replay.controls import Transport
    from mc_ros.ros.replay.keyboard import KeyboardControls, decode_keys

    assert decode_keys(b" \x1b[C\x1b[A\x1b[Bx\x1bOC") == (
        ["pause", "step", "faster", "slower", "step"],
        b"",
    )
    assert decode_keys(b"\x1b[") == ([], b"\x1b[")  # the rest of the sequence comes later
    tr = Transport(1.0)
    with open(os.devnull) as devnull:
        keys = KeyboardControls(tr, stream=devnull)
        assert keys.start() is False  # no effect when stdin is not a terminal
    for action in ["slower"] * 12:
        keys.apply(action)
    assert tr.rate == pytest.approx(0.1)
    keys.apply("faster")
    assert tr.rate == pytest.approx(0.2)
    keys.apply("step")
    assert tr.take()[2] == 0  # steps only while paused
    keys.apply("pause")
    keys.apply("step")
    paused, _, steps, seek = tr.take()
    assert (paused, steps, seek) == (True, 1, None)


def test_layout_file_is_the_generators_output():
    from mc_ros.bag.foxglove_layout import DEFAULT_PATH, layout_json

    assert DEFAULT_PATH == Path(REPO_ROOT, "config", "foxglove", "mc_ros_layout.json")
    committed = DEFAULT_PATH.read_text()
    assert committed == layout_json(), (
        "config/foxglove/mc_ros_layout.json is stale: python -m mc_ros.bag.foxglove_layout"
    )
    for needle in (
        '"/traction.wrench.force.x"',
        '"/n_m.data"',
        '"/n_c.data"',
        '"/x_c.data"',
        '"/y.data"',
        '"panelType": "Parameters"',
        '"serviceName": "/sim_node/reset"',
        '"topicToRender": "/diagnostics"',
    ):
        assert needle in committed, needle
    assert '"/fa1/traction.wrench.force.x"' in layout_json("/fa1")
    assert '"/fa1/sim_node/reset"' in layout_json("/fa1")


def test_service_definitions():
    assert service_definitions("std_srvs/srv/SetBool")[0].startswith("bool data")
    assert service_definitions("std_srvs/srv/Trigger")[0] == ""
