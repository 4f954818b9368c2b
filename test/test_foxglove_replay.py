"""mc_replay's controls: Foxglove's timeline (``--foxglove``) and the keyboard on a terminal.

The Foxglove client is the app's protocol library (npm ``@foxglove/ws-protocol``, driven by
node); the bag is read back independently with the ``mcap`` package. The keyboard test runs
mc_replay on a pseudo-terminal (python's ``pty``) and reads its progress line there.
"""

from __future__ import annotations

import os
import pty
import re
import select
import subprocess
import sys
import termios
import time

import pytest
from conftest import REPO_ROOT, stop_process
from foxglove_harness import FoxgloveClient, data_of, listening_sockets
from mcap.reader import make_reader
from sim_node_harness import ChildProcess

from mc_ros.util.cli import EXIT_INTERRUPTED

pytestmark = pytest.mark.ros

BAG = REPO_ROOT / "test" / "data" / "sim_node_session"


def bag_messages() -> dict[str, list[tuple[int, bytes]]]:
    """topic -> [(log time, bytes)] in file order, read with the mcap package."""
    (path,) = BAG.glob("*.mcap")
    out: dict[str, list[tuple[int, bytes]]] = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=True):
            out.setdefault(channel.topic, []).append((message.log_time, bytes(message.data)))
    return out


def replay(ros_env, *args: str) -> ChildProcess:
    env = dict(ros_env, PYTHONUNBUFFERED="1")
    return ChildProcess([sys.executable, "-m", "mc_ros.ros.replay", str(BAG), *args], env)


@pytest.mark.slow
def test_foxglove_seek_play_at_2x_pause(ros_env):
    recorded = bag_messages()
    t_first = min(v[0][0] for v in recorded.values())
    t_last = max(v[-1][0] for v in recorded.values())
    proc = replay(ros_env, "--foxglove", "0", "--start-paused", "-q")
    client = None
    try:
        port = int(proc.wait_for_match(r"serving Foxglove on ws://127\.0\.0\.1:(\d+)", 60).group(1))
        assert all(a.startswith("127.") for a, _ in listening_sockets(proc.proc.pid))
        client = FoxgloveClient(f"ws://127.0.0.1:{port}")
        info = client.wait_event("serverInfo")
        assert "playbackControl" in info["capabilities"]
        start, end = info["dataStartTime"], info["dataEndTime"]
        assert start["sec"] * 10**9 + start["nsec"] == t_first
        assert end["sec"] * 10**9 + end["nsec"] == t_last
        client.wait_for(
            lambda c: len([ch for e in c.of("advertise") for ch in e["channels"]]) == len(recorded),
            30,
            "every recorded topic advertised",
        )
        client.send(op="subscribeAll")
        client.wait_event("subscribed")
        time.sleep(0.3)  # paused: nothing may arrive
        assert client.messages() == []
        middle = (t_first + t_last) // 2
        client.send(
            op="playbackControl", command="play", speed=2.0, seekTime=str(middle), requestId="a"
        )
        state = client.wait_event("playbackState", requestId="a")
        assert state["status"] == "playing" and state["didSeek"] and state["speed"] == 2.0
        assert int(state["currentTime"]) == middle
        t0 = time.monotonic()
        client.wait_for(lambda c: len(c.messages("/traction")) >= 200, 20, "1 s of the bag")
        client.send(op="playbackControl", command="pause", speed=2.0, requestId="b")
        state = client.wait_event("playbackState", requestId="b")
        wall = time.monotonic() - t0
        assert state["status"] == "paused"
        paused_at = int(state["currentTime"])
        time.sleep(0.5)
        got = client.messages()
        time.sleep(0.5)
        assert len(client.messages()) == len(got), "messages after the pause"
    finally:
        if client is not None:
            client.close()
        assert proc.stop() == EXIT_INTERRUPTED  # SIGINT: the clean stop, then 130
    # the messages of [middle, paused_at], in order, with their recorded stamps and bytes
    for topic, msgs in recorded.items():
        want = [(t, d) for t, d in msgs if middle <= t <= paused_at]
        have = [(int(m["logTime"]), data_of(m)) for m in got if m["topic"] == topic]
        assert have == want, topic
    times = [int(m["logTime"]) for m in got]
    assert times == sorted(times)
    span = (paused_at - middle) / 1e9
    assert span >= 0.9
    assert 1.4 < span / wall < 2.6, f"{span:.2f} s of the bag in {wall:.2f} s"


def _screen(fd: int, timeout: float, until) -> str:
    """Read the terminal until ``until(text)`` holds; the text read."""
    text = ""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready, _, _ = select.select([fd], [], [], 0.1)
        if ready:
            try:
                text += os.read(fd, 65536).decode(errors="replace")
            except OSError:
                break
            if until(text):
                return text
    raise AssertionError(f"terminal never showed what was expected:\n{text[-2000:]}")


def _status(text: str) -> str:
    """The progress line as it stands (the last one written in place)."""
    lines = [p for p in re.split(r"[\r\n]", text) if "msgs" in p]
    return lines[-1] if lines else ""


def _published(text: str) -> int:
    m = re.search(r"(\d+) msgs", _status(text))
    return int(m.group(1)) if m else -1


@pytest.mark.slow
def test_keyboard_space_right_arrow_up_on_a_terminal(ros_env):
    master, slave = pty.openpty()
    env = dict(ros_env, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "mc_ros.ros.replay", str(BAG), "--start-paused", "-q"],
        stdin=slave,
        stdout=slave,
        stderr=slave,
        env=env,
        cwd=REPO_ROOT,
        close_fds=True,
    )
    os.close(slave)
    try:
        text = _screen(master, 60, lambda t: "[paused]" in _status(t))
        assert "keys: space pause/resume" in text
        assert _published(text) == 0
        os.write(master, b"\x1b[C")  # right arrow: one message
        text += _screen(master, 10, lambda t: _published(text + t) == 1)
        os.write(master, b"\x1b[C\x1b[C")
        text += _screen(master, 10, lambda t: _published(text + t) == 3)
        assert "[paused]" in _status(text)
        os.write(master, b"\x1b[A")  # up: rate 1.1
        text += _screen(master, 10, lambda t: "rate 1.1" in _status(text + t))
        os.write(master, b" ")  # space: play
        text += _screen(master, 10, lambda t: "[playing]" in _status(text + t))
        text += _screen(master, 10, lambda t: _published(text + t) > 100)
        os.write(master, b" ")  # space: pause again
        text += _screen(master, 10, lambda t: "[paused]" in _status(text + t))
        n = _published(text)
        text += _screen(master, 5, lambda t: t.count("[paused]") >= 3)
        assert _published(text) == n, "messages published while paused"
        attrs = termios.tcgetattr(master)
        assert attrs[3] & termios.ECHO == 0  # the terminal is in key mode while playing
    finally:
        rc = stop_process(proc)
        tail = ""
        try:
            while select.select([master], [], [], 0.2)[0]:
                tail += os.read(master, 65536).decode(errors="replace")
        except OSError:
            pass
        os.close(master)
    # paused when stopped: SIGINT, the clean stop, then 130
    assert rc == (0 if "finished: published" in tail else EXIT_INTERRUPTED), tail
    assert "interrupted: published" in tail or "finished: published" in tail


def test_a_taken_foxglove_port_is_one_line_and_exit_2(capsys):
    """Before ROS starts: one line ``mc_replay: error: ...``, status 2, nothing played."""
    import socket

    from mc_ros.ros.replay import main

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        rc = main([str(BAG), "--foxglove", str(port), "-q"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert len(err.splitlines()) == 1 and err.startswith(
        f"mc_replay: error: cannot serve Foxglove on 127.0.0.1:{port}: "
        "Failed to bind port: Address already in use"
    ), err


@pytest.mark.parametrize(
    "args",
    [
        ["--foxglove", str(BAG), "--topics", "/nothing_like_it"],
        [str(BAG), "--foxglove", "--topics", "/nothing_like_it"],
        ["--foxglove", "--topics", "/nothing_like_it", str(BAG)],
    ],
    ids=["option-then-path", "path-then-option", "path-last"],
)
def test_the_bag_path_before_or_after_foxglove(args, capsys):
    """``--foxglove`` without a port takes the default, wherever PATH stands; the bag is read
    (here refused for its --topics, before any server or ROS starts)."""
    from mc_ros.ros.replay import main

    rc = main(args)
    err = capsys.readouterr().err
    assert rc == 2 and "none of the --topics" in err, err


def test_foxglove_port_out_of_range_is_a_usage_error(capsys):
    from mc_ros.ros.replay import main

    assert main([str(BAG), "--foxglove", "65536"]) == 2
    assert "PORT must be <= 65535, got 65536" in capsys.readouterr().err
