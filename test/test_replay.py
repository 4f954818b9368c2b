"""mc_replay: plans without ROS, then real processes (player -> subscriber) on the fixture.

Run as a script this file is the subscriber process of the tests::

    python test_replay.py sub OUT.pickle /topic=pkg/msg/Type[:best_effort|:keep_all] ...

It prints ``READY`` once subscribed, takes every message (raw CDR bytes) with its DDS
reception time (``received_timestamp``, system clock ns), and on SIGINT drains what is left,
writes ``{topic: [(received_ns, bytes), ...]}`` to OUT and exits 0. ``--slow S`` sleeps S after
each message (a lagging subscriber).
"""

from __future__ import annotations

import os
import pickle
import re
import shutil
import signal
import sys
import time
from pathlib import Path

import numpy as np

TEST_DIR = Path(__file__).resolve().parent
REPO = TEST_DIR.parent
FIXTURE = TEST_DIR / "data" / "sim_node_session"
STREAMS = ("/n_m", "/n_c", "/x_c", "/y", "/substrate_displacement", "/traction")


# =============================================================================================
# subscriber process (script mode; no pytest import)
# =============================================================================================
def _subscriber(argv: list[str]) -> int:
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions

    out = Path(argv[0])
    slow = 0.0
    specs = []
    rest = argv[1:]
    while rest:
        tok = rest.pop(0)
        if tok == "--slow":
            slow = float(rest.pop(0))
            continue
        specs.append(tok)
    stop = []
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(
        "replay_test_subscriber", enable_rosout=False, start_parameter_services=False
    )
    import importlib

    subs = []
    got: dict[str, list] = {}
    for spec in specs:
        topic, _, rest_ = spec.partition("=")
        msgtype, _, mode = rest_.partition(":")
        pkg, sub, name = msgtype.split("/")
        cls = getattr(importlib.import_module(f"{pkg}.{sub}"), name)
        if mode == "best_effort":
            qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        elif mode == "keep_all":
            qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
        else:
            qos = QoSProfile(depth=50000, reliability=ReliabilityPolicy.RELIABLE)
        s = node.create_subscription(cls, topic, lambda m: None, qos, raw=True)
        subs.append((topic, cls, s.handle.take_message))
        got[topic] = []
    print("READY", flush=True)

    def drain() -> int:
        n = 0
        for topic, cls, take in subs:
            lst = got[topic]
            while True:
                r = take(cls, True)
                if r is None:
                    break
                lst.append((int(r[1]["received_timestamp"]), bytes(r[0])))
                n += 1
                if slow:
                    time.sleep(slow)
                    break
        return n

    while not stop:
        if drain() == 0:
            time.sleep(0.0005)
    while drain():
        pass
    tmp = out.with_suffix(".tmp")
    tmp.write_bytes(pickle.dumps(got))
    tmp.replace(out)
    node.destroy_node()
    rclpy.try_shutdown()
    print("DONE", sum(len(v) for v in got.values()), flush=True)
    return 0


def _refused(argv: list[str]) -> int | None:
    """mc_replay ARGV with the plan's payload check off, so that a channel whose payloads the
    middleware refuses reaches the player; prints the CPU time used at the end."""
    import resource

    from mc_ros.ros.replay import plan
    from mc_ros.ros.replay.mc_replay import main

    plan.check_payloads = lambda *args, **kwargs: ""
    rc = main(argv)
    usage = resource.getrusage(resource.RUSAGE_SELF)
    print(f"CPU {usage.ru_utime + usage.ru_stime:.3f} s", flush=True)
    return rc


if __name__ == "__main__" and len(sys.argv) > 1 and sys.argv[1] == "sub":
    sys.exit(_subscriber(sys.argv[2:]))
if __name__ == "__main__" and len(sys.argv) > 1 and sys.argv[1] == "refused":
    sys.exit(_refused(sys.argv[2:]))

# =============================================================================================
# tests
# =============================================================================================
import pytest  # noqa: E402
from sim_node_harness import ChildProcess  # noqa: E402

from mc_ros.bag import BagWriter, cdr, read_bag  # noqa: E402
from mc_ros.ros.replay import (  # noqa: E402
    ReplayError,
    build_plan,
    main,
    parse_offered_qos,
    parse_remaps,
    resolve_qos,
)
from mc_ros.util.cli import EXIT_INTERRUPTED  # noqa: E402

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def fixture_bag():
    return read_bag(FIXTURE, keep_raw=True)


class Proc(ChildProcess):
    """A Python child process (``python ARGV...``) with its output lines collected."""

    def __init__(self, argv, env):
        env = dict(env)
        env["PYTHONUNBUFFERED"] = "1"
        env["PYTHONPATH"] = os.pathsep.join(
            [str(REPO), str(TEST_DIR)]
            + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
        )
        super().__init__([sys.executable] + list(argv), env, REPO)

    def text(self) -> str:
        return self.output()

    def wait_for(self, pattern: str, timeout: float) -> re.Match:
        return self.wait_for_match(pattern, timeout)

    def stop(self, timeout: float = 10.0) -> int:
        return super().stop(timeout)


@pytest.fixture
def procs(ros_env):
    started: list[Proc] = []

    def spawn(argv):
        p = Proc(argv, ros_env)
        started.append(p)
        return p

    yield spawn
    for p in reversed(started):
        p.stop()
        p.proc.stdout.close()


def start_subscriber(procs, tmp_path, topics, *extra):
    out = tmp_path / f"received_{len(list(tmp_path.glob('received_*')))}.pickle"
    sub = procs([str(Path(__file__)), "sub", str(out)] + list(topics) + list(extra))
    sub.wait_for(r"^READY", 60)
    return sub, out


def finish_subscriber(sub, out) -> dict[str, list]:
    assert sub.stop() == 0, sub.text()
    return pickle.loads(out.read_bytes())


def run_player(procs, *args, timeout=60.0):
    player = procs(["-m", "mc_ros.ros.replay", *map(str, args)])
    rc = player.wait(timeout)
    assert rc == 0, player.text()
    return player


def start_ns(player, loop=1) -> int:
    return int(player.wait_for(rf"loop {loop} start_ns=(\d+)", 1).group(1))


def spec(bag, topic):
    return f"{topic}={bag.topics[topic].msgtype}"


# -- the fixture ------------------------------------------------------------------------------


def test_fixture_is_a_small_real_sim_node_session(fixture_bag):
    b = fixture_bag
    size = sum(f.stat().st_size for f in FIXTURE.iterdir())
    assert size < 1_000_000
    assert b.recovery.complete and not b.truncated
    assert b.mc_ros["node"] == "/sim_node" and b.mc_ros["publish_rate"] == 200.0
    assert set(STREAMS) | {"/parameter_events", "/diagnostics"} <= set(b.topics)
    n = len(b["/traction"])
    assert n >= 600 and all(len(b[t]) == n for t in STREAMS)
    assert np.all(np.diff(b["/traction"].log_time_ns) == 5_000_000)
    # crosses a parameter change, recorded as a /parameter_events message of /sim_node
    changes = [c for c in b.parameter_changes if c.name == "v_u"]
    assert len(changes) == 1 and changes[0].node == "/sim_node"
    t_first, t_last = b["/traction"].log_time_ns[[0, -1]]
    assert t_first < changes[0].log_time_ns < t_last
    assert len(b.parameter_segments()) == 2
    assert (TEST_DIR / "data" / "README.md").is_file()


# -- plans (no ROS graph) -------------------------------------------------------------------


def test_plan_merges_every_message_in_log_time_order(fixture_bag):
    plan = build_plan(FIXTURE)
    b = fixture_bag
    assert len(plan) == b.message_count
    assert np.all(np.diff(plan.log_times) >= 0)
    assert plan.t_start_ns == min(int(t.log_time_ns[0]) for t in b.topics.values())
    assert plan.loop_gap_ns == 5_000_000
    for k, tr in enumerate(plan.tracks):
        mine = [d for d, w in zip(plan.datas, plan.track_of) if w == k]
        assert mine == b[tr.name].raw
        assert tr.qos["history"] == "keep_all" and tr.qos["reliability"] == "reliable"


def test_plan_topics_offset_remap(fixture_bag):
    plan = build_plan(
        FIXTURE,
        topics=["traction", "/x_c"],
        remaps=parse_remaps(["x_c:=/fa1/x_c"]),
        start_offset=1.0,
    )
    assert [(t.name, t.out_name) for t in plan.tracks] == [
        ("/x_c", "/fa1/x_c"),
        ("/traction", "/traction"),
    ]
    t0 = int(fixture_bag["/traction"].log_time_ns[0])
    assert (
        plan.t_start_ns
        == min(
            int(fixture_bag[t].log_time_ns[0])
            for t in fixture_bag.topics
            if len(fixture_bag[t]) and t in ("/x_c", "/traction")
        )
        + 10**9
    )
    assert plan.log_times[0] >= t0 + 10**9
    assert plan.tracks[1].count == int(
        np.sum(fixture_bag["/traction"].log_time_ns >= plan.t_start_ns)
    )
    with pytest.raises(ReplayError, match="none of the --topics"):
        build_plan(FIXTURE, topics=["/nope"])
    with pytest.raises(ReplayError, match="nothing to play"):
        build_plan(FIXTURE, start_offset=100.0)
    with pytest.raises(ReplayError, match="FROM:=TO"):
        parse_remaps(["/x_c"])
    with pytest.raises(ReplayError, match="would carry both"):
        build_plan(FIXTURE, remaps=parse_remaps(["/x_c:=/t", "/traction:=/t"]))


def test_plan_skips_a_channel_that_is_not_cdr(tmp_path):
    # the reader says which encoding each channel has; the plan skips by it, not by a warning
    from mcap.writer import Writer

    path = tmp_path / "mixed.mcap"
    with path.open("wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        sid = w.register_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data")
        cdr_ch = w.register_channel("/a", "cdr", sid)
        json_ch = w.register_channel("/j", "json", w.register_schema("J", "jsonschema", b"{}"))
        for i in range(3):
            w.add_message(
                cdr_ch, log_time=i * 10**6, data=cdr.float64(float(i)), publish_time=i * 10**6
            )
            w.add_message(json_ch, log_time=i * 10**6 + 1, data=b"{}", publish_time=i * 10**6)
        w.finish()
    bag = read_bag(path)
    assert (bag["/a"].message_encoding, bag["/j"].message_encoding) == ("cdr", "json")
    assert "/j: message encoding 'json' not decoded" in bag.warnings
    plan = build_plan(path)
    assert [t.name for t in plan.tracks] == ["/a"] and len(plan) == 3
    assert plan.skipped == ["/j [J]: not CDR encoded"]


def _swapped_bag(path: Path) -> Path:
    """/x_c declared std_msgs/msg/Float64 but carrying WrenchStamped bytes; /y is fine."""
    with BagWriter(path) as w:
        w.add_topic("/x_c", cdr.FLOAT64)
        w.add_topic("/y", cdr.FLOAT64)
        for i in range(50):
            t = 10**9 + i * 10**7
            w.write("/x_c", cdr.wrench_stamped(t, "substrate"), t)
            w.write("/y", cdr.float64(i), t)
    return path


def test_plan_skips_a_channel_whose_payloads_do_not_fit_its_type(tmp_path):
    plan = build_plan(_swapped_bag(tmp_path / "swapped"))
    assert [t.name for t in plan.tracks] == ["/y"] and len(plan) == 50
    assert plan.skipped == [
        "/x_c [std_msgs/msg/Float64]: payloads do not match the type: 50 of "
        "50 payloads do not fit std_msgs/msg/Float64 (76 bytes; the 12 "
        "bytes of std_msgs/msg/Float64)"
    ]
    with pytest.raises(ReplayError, match="nothing to play.*payloads do not match"):
        build_plan(tmp_path / "swapped", topics=["/x_c"])


def test_plan_reads_a_bag_with_a_bad_metadata_yaml_or_mc_ros_record(tmp_path, fixture_bag):
    d = tmp_path / "not_utf8"
    shutil.copytree(FIXTURE, d)
    (d / "metadata.yaml").write_bytes(b"\xff\xfe not yaml \x80")
    plan = build_plan(d)
    assert len(plan) == fixture_bag.message_count
    assert any("metadata.yaml: not UTF-8" in w for w in plan.warnings)
    record = {k: v for k, v in fixture_bag.metadata["mc_ros"].items()}
    record["stamp_origin_ns"] = "1e30"
    with BagWriter(tmp_path / "origin", metadata=record) as w:
        w.add_topic("/x_c", cdr.FLOAT64)
        td = fixture_bag["/x_c"]
        w.write_many("/x_c", list(td.raw), td.log_time_ns.tolist())
    plan = build_plan(tmp_path / "origin")
    assert len(plan) == len(fixture_bag["/x_c"])
    assert any("stamp_origin_ns 1e+30 is not a time stamp" in w for w in plan.warnings)


def test_mc_simulate_out_name_with_mcap_suffix(tmp_path):
    # `mc_simulate --out x.mcap` writes the bag directory x: `mc_replay x.mcap` plays it
    shutil.copytree(FIXTURE, tmp_path / "x")
    plan = build_plan(tmp_path / "x.mcap")
    assert len(plan) == read_bag(FIXTURE).message_count
    assert any("playing the bag directory" in w for w in plan.warnings)


def test_qos_from_recorded_profiles():
    rec = parse_offered_qos(read_bag(FIXTURE)["/traction"].offered_qos_profiles)
    assert rec[0]["depth"] == 200
    assert resolve_qos(rec) == {
        "reliability": "reliable",
        "durability": "volatile",
        "depth": 200,
        "deadline_ns": None,
        "lifespan_ns": None,
        "history": "keep_all",
    }
    best = resolve_qos([{"reliability": "best_effort", "depth": 1, "history": "keep_last"}])
    assert (best["reliability"], best["history"], best["depth"]) == ("best_effort", "keep_last", 1)
    latched = resolve_qos([{"reliability": 1, "durability": 1, "depth": 1, "history": 1}])
    assert (latched["durability"], latched["history"]) == ("transient_local", "keep_last")
    mixed = resolve_qos([{"reliability": "reliable"}, {"reliability": "best_effort"}])
    assert mixed["reliability"] == "best_effort"
    assert resolve_qos([])["history"] == "keep_all"  # rosbags-style: no profile recorded
    fin = resolve_qos(
        [{"deadline": {"sec": 1, "nsec": 5}, "lifespan": {"sec": 9223372036, "nsec": 854775807}}]
    )
    assert fin["deadline_ns"] == 1_000_000_005 and fin["lifespan_ns"] is None
    over = resolve_qos(rec, {"reliability": "best_effort", "history": "keep_last", "depth": 5})
    assert (over["reliability"], over["history"], over["depth"]) == ("best_effort", "keep_last", 5)
    with pytest.raises(ReplayError, match="unknown policy"):
        resolve_qos(rec, {"reliablity": "best_effort"})


# -- bad input: one clear line, exit status 2 -------------------------------------------------


def _write_unknown_type_mcap(path: Path):
    from mcap.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        sid = w.register_schema("no_such_pkg/msg/Thing", "ros2msg", b"float64 data\n")
        cid = w.register_channel("/thing", "cdr", sid)
        for i in range(10):
            w.add_message(cid, log_time=i * 10**7, data=cdr.float64(i), publish_time=i * 10**7)
        w.finish()


@pytest.mark.parametrize(
    "case",
    [
        "missing",
        "not_mcap",
        "empty_dir",
        "unknown_type",
        "cut_before_channel",
        "no_messages",
        "bad_rate",
        "bad_offset",
        "bad_remap",
        "bad_topics",
        "bad_qos_file",
    ],
)
def test_bad_input_exits_2_with_one_clear_line(case, tmp_path, capsys):
    mcap = next(FIXTURE.glob("*.mcap"))
    args: list[str]
    expect = {
        "missing": "no such file",
        "not_mcap": "not an MCAP file",
        "empty_dir": "not a bag",
        "unknown_type": "no_such_pkg/msg/Thing is not installed",
        "cut_before_channel": "truncated",
        "no_messages": "no messages",
        "bad_rate": "must be a positive number",
        "bad_offset": "is not a number",
        "bad_remap": "FROM:=TO",
        "bad_topics": "none of the --topics",
        "bad_qos_file": "unknown policy",
    }[case]
    if case == "missing":
        args = [str(tmp_path / "nope")]
    elif case == "not_mcap":
        (tmp_path / "x.mcap").write_text("hello, not a bag\n")
        args = [str(tmp_path / "x.mcap")]
    elif case == "empty_dir":
        (tmp_path / "d").mkdir()
        args = [str(tmp_path / "d")]
    elif case == "unknown_type":
        _write_unknown_type_mcap(tmp_path / "u.mcap")
        args = [str(tmp_path / "u.mcap")]
    elif case == "cut_before_channel":
        (tmp_path / "c.mcap").write_bytes(mcap.read_bytes()[:40])
        args = [str(tmp_path / "c.mcap")]
    elif case == "no_messages":
        with BagWriter(tmp_path / "e") as w:
            w.add_topic("/x_c", cdr.FLOAT64)
        args = [str(tmp_path / "e")]
    elif case == "bad_rate":
        args = [str(FIXTURE), "--rate", "0"]
    elif case == "bad_offset":
        args = [str(FIXTURE), "--start-offset", "soon"]
    elif case == "bad_remap":
        args = [str(FIXTURE), "--remap", "/x_c=/y"]
    elif case == "bad_topics":
        args = [str(FIXTURE), "--topics", "/nothing_like_it"]
    else:
        (tmp_path / "q.yaml").write_text("/x_c: {reliablity: best_effort}\n")
        args = [str(FIXTURE), "--qos-profile-overrides-path", str(tmp_path / "q.yaml")]
    try:
        rc = main(args)
    except SystemExit as exc:  # argparse
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == 2, err
    assert expect in err
    assert "Traceback" not in err
    ours = [line for line in err.splitlines() if line.startswith("mc_replay:")]
    assert 1 <= len(ours) <= 2, err  # (argparse adds its usage lines before its error)


def test_unknown_type_is_skipped_the_rest_plays(tmp_path):
    from mcap.writer import Writer

    from mc_ros.bag.msgdefs import message_definition

    path = tmp_path / "mixed.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        bad = w.register_channel(
            "/thing",
            "cdr",
            w.register_schema("no_such_pkg/msg/Thing", "ros2msg", b"float64 data\n"),
        )
        good = w.register_channel(
            "/x_c",
            "cdr",
            w.register_schema(cdr.FLOAT64, "ros2msg", message_definition(cdr.FLOAT64).encode()),
        )
        for i in range(10):
            for cid in (bad, good):
                w.add_message(cid, log_time=i * 10**7, data=cdr.float64(i), publish_time=i * 10**7)
        w.finish()
    plan = build_plan(path)
    assert [t.name for t in plan.tracks] == ["/x_c"] and len(plan) == 10
    assert any("no_such_pkg/msg/Thing is not installed" in s for s in plan.skipped)
    assert plan.tracks[0].qos["history"] == "keep_all"  # no recorded QoS: reliable volatile


def test_help(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for opt in (
        "--rate",
        "--loop",
        "--start-offset",
        "--topics",
        "--remap",
        "--delay",
        "--wait-for-subscribers",
        "--clock",
        "--qos-profile-overrides-path",
    ):
        assert opt in out


def test_path_after_greedy_options_is_found(tmp_path, capsys):
    # `mc_replay --topics /a /b PATH` works although --topics takes several values
    rc = main(["--topics", "/nothing_like_it", str(FIXTURE)])
    assert rc == 2 and "none of the --topics" in capsys.readouterr().err


# -- real processes ---------------------------------------------------------------------------


def on_wire(data: bytes) -> bytes:
    """What a raw subscriber takes for published CDR ``data``: DDS pads the serialized payload
    with zeros to a multiple of 4 bytes (rosbag2 records it so, too); nothing else changes."""
    return data + b"\0" * (-len(data) % 4)


def check_delivery(
    bag, got, topics, start, rate, t_start=None, p99_ms=20.0, rate_tol=0.02, out_names=None
):
    """Every message of ``topics``, byte-identical, in order, on schedule."""
    out_names = out_names or {}
    if t_start is None:
        t_start = min(int(bag[t].log_time_ns[0]) for t in bag.topics if len(bag[t]))
    errors_ms = []
    for topic in topics:
        td = bag[topic]
        rx = got[out_names.get(topic, topic)]
        keep = td.log_time_ns >= t_start
        want = [on_wire(d) for d, k in zip(td.raw, keep) if k]
        datas = [d for _, d in rx]
        assert len(datas) == len(want), f"{topic}: {len(datas)} of {len(want)} messages"
        assert datas == want, f"{topic}: bytes or order differ"
        arrival = np.array([t for t, _ in rx], dtype=np.int64)
        sched = start + (td.log_time_ns[keep] - t_start) / rate
        errors_ms.append(np.abs(arrival - sched) / 1e6)
        if len(want) >= 100:
            rec = (len(want) - 1) / ((td.log_time_ns[keep][-1] - td.log_time_ns[keep][0]) / 1e9)
            got_rate = (len(want) - 1) / ((arrival[-1] - arrival[0]) / 1e9)
            assert got_rate == pytest.approx(rec * rate, rel=rate_tol), topic
    err = np.concatenate(errors_ms)
    p99 = float(np.percentile(err, 99))
    assert p99 < p99_ms, f"p99 |arrival - scheduled| = {p99:.2f} ms"
    return p99


@pytest.mark.parametrize("rate", [pytest.param(1, marks=pytest.mark.slow), 5])
def test_replay_delivers_everything_byte_identical_on_schedule(rate, fixture_bag, procs, tmp_path):
    b = fixture_bag
    topics = list(b.topics)
    sub, out = start_subscriber(procs, tmp_path, [spec(b, t) for t in topics])
    player = run_player(procs, FIXTURE, "--rate", rate, "--wait-for-subscribers", 1)
    got = finish_subscriber(sub, out)
    p99 = check_delivery(b, got, topics, start_ns(player), rate)
    assert f"finished: published {b.message_count} messages" in player.text()
    print(f"rate {rate}: p99 |arrival - scheduled| = {p99:.2f} ms")
    # parameter events arrive as recorded: the same change of the same node
    from rcl_interfaces.msg import ParameterEvent
    from rclpy.serialization import deserialize_message

    ev = deserialize_message(got["/parameter_events"][0][1], ParameterEvent)
    assert ev.node == "/sim_node" and ev.changed_parameters[0].name == "v_u"


def test_topics_filter_remap_and_start_offset(fixture_bag, procs, tmp_path):
    b = fixture_bag
    listen = [
        spec(b, "/traction"),
        "/fa1/x_c=std_msgs/msg/Float64",
        spec(b, "/x_c"),
        spec(b, "/n_m"),
        spec(b, "/parameter_events"),
    ]
    sub, out = start_subscriber(procs, tmp_path, listen)
    player = run_player(
        procs,
        FIXTURE,
        "--rate",
        5,
        "--topics",
        "/traction",
        "/x_c",
        "/parameter_events",
        "--remap",
        "/x_c:=/fa1/x_c",
        "--start-offset",
        0.5,
        "--wait-for-subscribers",
        1,
    )
    got = finish_subscriber(sub, out)
    assert got["/x_c"] == [] and got["/n_m"] == []
    t_start = (
        min(int(b[t].log_time_ns[0]) for t in ("/traction", "/x_c", "/parameter_events"))
        + 500_000_000
    )
    check_delivery(
        b,
        got,
        ["/traction", "/x_c", "/parameter_events"],
        start_ns(player),
        5,
        t_start=t_start,
        out_names={"/x_c": "/fa1/x_c"},
    )
    assert "/fa1/x_c" in player.text() and "recorded as /x_c" in player.text()


def test_loop_repeats_and_ctrl_c_stops_cleanly(fixture_bag, procs, tmp_path):
    b = fixture_bag
    want = [on_wire(d) for d in b["/traction"].raw]
    sub, out = start_subscriber(procs, tmp_path, [spec(b, "/traction")])
    player = procs(
        [
            "-m",
            "mc_ros.ros.replay",
            str(FIXTURE),
            "--rate",
            "10",
            "--loop",
            "--topics",
            "/traction",
            "--wait-for-subscribers",
            "1",
        ]
    )
    player.wait_for(r"loop 3 start_ns=", 60)
    t_int = time.monotonic()
    player.proc.send_signal(signal.SIGINT)
    assert player.wait(10) == EXIT_INTERRUPTED  # the clean stop, then Ctrl-C's status
    assert time.monotonic() - t_int < 5
    assert "interrupted: published" in player.text()
    got = finish_subscriber(sub, out)
    datas = [d for _, d in got["/traction"]]
    assert len(datas) >= 2 * len(want)
    for k in range(len(datas)):
        assert datas[k] == want[k % len(want)], f"message {k}"
    # the loop seam keeps the recorded spacing: loop 2 starts one period after loop 1 ends
    s1, s2 = start_ns(player, 1), start_ns(player, 2)
    span = (b["/traction"].log_time_ns[-1] - b["/traction"].log_time_ns[0] + 5_000_000) / 10
    assert abs((s2 - s1) - span) < 5e6


def test_clock_follows_recorded_time_after_delay(fixture_bag, procs, tmp_path):
    b = fixture_bag
    sub, out = start_subscriber(
        procs, tmp_path, ["/clock=rosgraph_msgs/msg/Clock:best_effort", spec(b, "/traction")]
    )
    rate = 2.0
    player = run_player(
        procs,
        FIXTURE,
        "--rate",
        rate,
        "--clock",
        100,
        "--delay",
        1.0,
        "--topics",
        "/traction",
        "--wait-for-subscribers",
        1,
        "--progress-period",
        0.5,
    )
    got = finish_subscriber(sub, out)
    start = start_ns(player)
    check_delivery(b, got, ["/traction"], start, rate)
    clk = np.array([cdr.decode_clock([d])[0] for _, d in got["/clock"]], dtype=np.int64)
    recv = np.array([t for t, _ in got["/clock"]], dtype=np.int64)
    t0, t1 = int(b["/traction"].log_time_ns[0]), int(b["/traction"].log_time_ns[-1])
    assert np.all(np.diff(clk) >= 0)
    # during the delay the clock stands at the first recorded time
    before = recv < start - 50_000_000
    assert before.sum() >= 20 and np.all(clk[before] == t0)
    # then it runs at rate x wall time: clock = t0 + (arrival - start) * rate
    during = (recv > start + 50_000_000) & (clk < t1)
    assert during.sum() >= 0.8 * 100 * (t1 - t0) / 1e9 / rate
    expect = t0 + (recv[during] - start) * rate
    assert np.percentile(np.abs(clk[during] - expect), 99) < 20e6 * rate
    assert clk[-1] == t1
    # the progress line: elapsed / total recorded seconds
    total = (t1 - t0) / 1e9
    prog = re.findall(r"\[playing\]\s+([\d.]+) / ([\d.]+) s", player.text())
    assert prog and all(float(b) == pytest.approx(total, abs=1e-3) for _, b in prog)
    assert all(0 <= float(a) <= total for a, _ in prog)
    assert re.search(rf"\[done\]\s+{total:.3f} / {total:.3f} s \(100.0 %\)", player.text())


def test_bag_written_by_rosbags_replays_the_same_way(procs, tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    F64, Str = ts.types["std_msgs/msg/Float64"], ts.types["std_msgs/msg/String"]
    path = tmp_path / "foreign"
    t0 = 1_600_000_000 * 10**9
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        a = w.add_connection("/a", "std_msgs/msg/Float64", typestore=ts)
        s = w.add_connection("/s", "std_msgs/msg/String", typestore=ts)
        for i in range(400):  # 200 Hz for 2 s, and a string at 10 Hz
            w.write(
                a,
                t0 + i * 5_000_000,
                ts.serialize_cdr(F64(data=np.sin(i / 10.0)), "std_msgs/msg/Float64"),
            )
            if i % 20 == 0:
                w.write(
                    s,
                    t0 + i * 5_000_000 + 1,
                    ts.serialize_cdr(Str(data=f"msg {i} " + "x" * i), "std_msgs/msg/String"),
                )
    b = read_bag(path, keep_raw=True)
    assert b.library.lower().find("mc_ros") < 0
    sub, out = start_subscriber(
        procs, tmp_path, ["/a=std_msgs/msg/Float64", "/s=std_msgs/msg/String"]
    )
    player = run_player(procs, path, "--rate", 2, "--wait-for-subscribers", 1)
    got = finish_subscriber(sub, out)
    check_delivery(b, got, ["/a", "/s"], start_ns(player), 2.0)


@pytest.mark.slow
def test_lagging_reliable_subscriber_blocks_never_drops(procs, tmp_path):
    # 20000 samples (100 s at 200 Hz) at rate 1000: far more than the DDS histories of the
    # writer and of a keep_all reader hold, for a reader that takes ~0.3 ms per message.
    n = 20000
    path = tmp_path / "long"
    with BagWriter(path) as w:
        w.add_topic("/n_m", cdr.FLOAT64)
        w.write_many(
            "/n_m",
            cdr.float64_batch(np.arange(n, dtype=float)),
            [10**9 + 5_000_000 * k for k in range(n)],
        )
    want = [on_wire(d) for d in cdr.float64_batch(np.arange(n, dtype=float))]
    sub, out = start_subscriber(
        procs, tmp_path, ["/n_m=std_msgs/msg/Float64:keep_all"], "--slow", "0.00005"
    )
    player = run_player(procs, path, "--rate", 1000, "--wait-for-subscribers", 1, timeout=120)
    got = finish_subscriber(sub, out)
    datas = [d for _, d in got["/n_m"]]
    assert len(datas) == n and datas == want
    text = player.text()
    print(text)
    assert "/n_m: a reliable subscriber is lagging; publishing blocks" in text
    assert re.search(r"blocked by lagging reliable subscribers \d+ times", text)


def test_truncated_bag_plays_what_can_be_recovered(fixture_bag, procs, tmp_path):
    mcap = next(FIXTURE.glob("*.mcap"))
    data = mcap.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    rec = read_bag(cut, keep_raw=True)
    assert rec.truncated and 0 < rec.message_count < fixture_bag.message_count
    sub, out = start_subscriber(procs, tmp_path, [spec(fixture_bag, "/traction")])
    player = run_player(procs, cut, "--rate", 10, "--wait-for-subscribers", 1, "--quiet")
    got = finish_subscriber(sub, out)
    assert [d for _, d in got["/traction"]] == [on_wire(d) for d in rec["/traction"].raw]
    text = player.text()
    assert "playing what could be recovered" in text and "bytes at the end" in text
    assert f"finished: published {rec.message_count} messages" in text


def test_refused_payloads_are_given_up_never_busy_waited(procs, tmp_path):
    """Payloads the middleware refuses (a Float64 topic carrying WrenchStamped bytes; the plan's
    check switched off to reach the player): the player gives the topic up, with a reason,
    instead of retrying in a loop saying a subscriber is lagging -- with no subscriber, and
    with one matched (then after a few tries, sleeping between them)."""
    bag = _swapped_bag(tmp_path / "swapped")
    for with_subscriber in (False, True):
        if with_subscriber:
            sub, out = start_subscriber(procs, tmp_path, ["/x_c=std_msgs/msg/Float64"])
        extra = ["--wait-for-subscribers", "1"] if with_subscriber else []
        player = procs([str(Path(__file__)), "refused", str(bag), "--rate", "5", *extra])
        rc = player.wait(30)
        text = player.text()
        assert rc == 0, text
        assert "/x_c: not played from here on: the middleware refuses its messages" in text
        assert "a reliable subscriber is" not in text, text
        assert "published 50 messages" in text and "not played (the middleware refuses" in text
        cpu = float(re.search(r"^CPU ([\d.]+) s", text, re.M).group(1))
        assert cpu < 5.0, text
        if with_subscriber:
            assert finish_subscriber(sub, out)["/x_c"] == []
