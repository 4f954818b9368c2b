"""Recording format: our writer against independent readers, round trips, truncation, errors."""

import errno
import os
import shutil
import time
import types
from pathlib import Path

import numpy as np
import pytest
import yaml

from mc_ros.bag import (
    BagError,
    BagWriter,
    RecordingError,
    cdr,
    mc_ros_metadata,
    message_definition,
    read_bag,
    write_samples,
)
from mc_ros.bag.msgdefs import SEPARATOR
from mc_ros.bag.streams import stamp_function, stream_qos

T0 = 1_700_000_000_123_456_789


def fake_samples(n, k0=1, seed=0):
    rng = np.random.default_rng(seed)
    k = np.arange(k0, k0 + n, dtype=np.int64)
    return types.SimpleNamespace(
        t=k * 0.005,
        k=k,
        n_m=rng.integers(0, 100, n).astype(float),
        n_c=rng.integers(0, 4, n).astype(float),
        x_c=rng.normal(0, 1e-8, n),
        y=rng.normal(0, 1e-8, n),
        traction=rng.normal(-1e-12, 1e-13, n),
        substrate_displacement=rng.normal(-1e-9, 1e-10, n),
        events=[],
    )


@pytest.fixture
def bag(tmp_path):
    s = fake_samples(2000)
    path = tmp_path / "session"
    write_samples(
        str(path),
        s,
        sample_period=0.005,
        params={"N_c": 4.0, "v_u": 1e-6},
        seed=7,
        model="stochastic",
        t0_ns=T0,
        namespace="/fa1",
    )
    return path, s


# -- CDR ------------------------------------------------------------------------------------


@pytest.mark.parametrize("frame", ["substrate", "", "a", "abcdefgh", "ü-frame"])
def test_cdr_matches_rclpy(frame):
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import deserialize_message, serialize_message
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64

    for v in (0.0, -1.5e-12, 3.25, np.finfo(float).max):
        assert cdr.float64(v) == serialize_message(Float64(data=float(v)))
        assert cdr.float64_batch([v, v])[1] == serialize_message(Float64(data=float(v)))
    m = WrenchStamped()
    stamp = 1_700_000_001_999_999_999
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp, 10**9)
    m.header.frame_id = frame
    m.wrench.force.x = -2.5e-12
    ours = cdr.wrench_stamped_batch([stamp], frame, [-2.5e-12])[0]
    ref = serialize_message(m)
    # equal except for the alignment padding after frame_id, which rmw leaves uninitialised
    n = 4 + 12 + len(frame.encode()) + 1
    pad = (-(n - 4)) % 8
    assert len(ours) == len(ref) and ours[:n] == ref[:n] and ours[n + pad :] == ref[n + pad :]
    assert ours[n : n + pad] == b"\0" * pad
    assert deserialize_message(ours, WrenchStamped) == m
    back = cdr.decode_wrench_stamped([serialize_message(m)] * 3)
    assert back["frame_id"] == [frame] * 3 and back["stamp_ns"][0] == stamp
    assert back["force_x"][2] == -2.5e-12
    c = Clock()
    c.clock.sec, c.clock.nanosec = 12, 345
    assert cdr.clock(12 * 10**9 + 345) == serialize_message(c)


def test_stamps_exact_integer_spacing():
    f = stamp_function(T0, 200.0)
    s = np.array(f(1, 10_000), dtype=np.int64)
    assert s[0] == T0 + 5_000_000 and np.all(np.diff(s) == 5_000_000)
    f3 = stamp_function(0, 1 / 0.003)  # 333.33 Hz -> exactly 3 ms
    assert f3(10**9, 1) == [3 * 10**15]
    f7 = stamp_function(0, 7.0)  # 1e9/7 is not an integer: round(k 1e9 / 7)
    assert f7(1, 3) == [round(1e9 / 7), round(2e9 / 7), round(3e9 / 7)]


def test_message_definition_has_nested_types():
    text = message_definition("geometry_msgs/msg/WrenchStamped")
    assert text.startswith(
        Path(__import__("sys").prefix, "share/geometry_msgs/msg/WrenchStamped.msg").read_text()
    )
    for dep in (
        "geometry_msgs/Wrench",
        "geometry_msgs/Vector3",
        "std_msgs/Header",
        "builtin_interfaces/Time",
    ):
        assert f"{SEPARATOR}MSG: {dep}\n" in text
    assert text.count(SEPARATOR) == 4


# -- our bag through independent readers ------------------------------------------------------


def test_layout_and_metadata(bag):
    path, s = bag
    files = sorted(p.name for p in path.iterdir())
    assert files == ["metadata.yaml", "session_0.mcap"]
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["message_count"] == 6 * len(s.k)
    assert meta["relative_file_paths"] == ["session_0.mcap"]
    assert meta["starting_time"]["nanoseconds_since_epoch"] == T0 + 5_000_000
    assert meta["duration"]["nanoseconds"] == (len(s.k) - 1) * 5_000_000
    names = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert set(names) == {
        "/fa1/" + n for n in ("n_m", "n_c", "x_c", "y", "substrate_displacement", "traction")
    }
    tm = names["/fa1/traction"]["topic_metadata"]
    assert tm["type"] == "geometry_msgs/msg/WrenchStamped"
    assert tm["serialization_format"] == "cdr"
    assert tm["type_description_hash"].startswith("RIHS01_")
    assert tm["offered_qos_profiles"][0]["reliability"] == "reliable"
    assert tm["offered_qos_profiles"][0]["depth"] == stream_qos(200.0)["depth"]

    from mcap.reader import make_reader

    with open(path / "session_0.mcap", "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        assert header.profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == 6 * len(s.k)
        assert all(sc.encoding == "ros2msg" for sc in summary.schemas.values())
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr"
            assert yaml.safe_load(ch.metadata["offered_qos_profiles"])[0]["history"] == "keep_last"
            assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
        md = {m.name: m.metadata for m in reader.iter_metadata()}
        # indexed (seeking) reading with a time window uses chunk and message indexes
        st = stamp_function(T0, 200.0)(1, len(s.k))
        got = [
            m.log_time
            for _, _, m in reader.iter_messages(
                topics=["/fa1/x_c"], start_time=st[100], ending_before=st[200]
            )
        ]
        assert got == st[100:200]
    from mcap.stream_reader import StreamReader

    with open(path / "session_0.mcap", "rb") as f:  # every CRC checked, every record parsed
        records = list(StreamReader(f, validate_crcs=True).records)
    assert type(records[-1]).__name__ == "Footer"
    assert set(md) == {"mc_ros", "rosbag2"}
    assert yaml.safe_load(md["rosbag2"]["serialized_metadata"])["message_count"] == 6 * len(s.k)
    assert md["mc_ros"]["seed"] == "7" and md["mc_ros"]["model"] == "stochastic"


def test_rosbags_reads_our_bag_unchanged(bag):
    from rosbags.highlevel import AnyReader

    path, s = bag
    got: dict[str, list] = {}
    with AnyReader([path]) as reader:
        assert reader.message_count == 6 * len(s.k)
        for conn in reader.connections:
            assert conn.ext.offered_qos_profiles[0].depth == stream_qos(200.0)["depth"]
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            got.setdefault(conn.topic, []).append((t, msg))
    assert len(got) == 6 and all(len(v) == len(s.k) for v in got.values())
    stamps = [t for t, _ in got["/fa1/x_c"]]
    assert stamps == stamp_function(T0, 200.0)(1, len(s.k))
    np.testing.assert_array_equal([m.data for _, m in got["/fa1/x_c"]], s.x_c)
    np.testing.assert_array_equal([m.data for _, m in got["/fa1/n_m"]], s.n_m)
    tr = got["/fa1/traction"]
    np.testing.assert_array_equal([m.wrench.force.x for _, m in tr], s.traction)
    assert all(m.header.frame_id == "substrate" for _, m in tr)
    assert [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in tr] == stamps


def test_mcap_ros2_decodes_our_bag(bag):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path, s = bag
    with open(path / "session_0.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        fx = [m.wrench.force.x for _, _, _, m in reader.iter_decoded_messages("/fa1/traction")]
    np.testing.assert_array_equal(fx, s.traction)


def test_round_trip_own_reader(bag):
    path, s = bag
    b = read_bag(path)
    assert b.recovery.complete and not b.truncated and not b.warnings
    for name in ("n_m", "n_c", "x_c", "y", "substrate_displacement"):
        td = b.topic(name)
        assert td.name == "/fa1/" + name and td.msgtype == "std_msgs/msg/Float64"
        np.testing.assert_array_equal(td.values, getattr(s, name))
    tr = b["/fa1/traction"]
    np.testing.assert_array_equal(tr.values, s.traction)
    np.testing.assert_array_equal(tr.fields["stamp_ns"], tr.log_time_ns)
    assert np.all(np.diff(tr.log_time_ns) == 5_000_000)
    np.testing.assert_allclose(tr.t, s.k * 0.005, rtol=0, atol=1e-12)
    assert b.mc_ros["parameters"] == {"N_c": 4.0, "v_u": 1e-6}
    assert b.mc_ros["seed"] == 7 and b.mc_ros["stamp_origin_ns"] == T0
    assert b.rosbag2_metadata["message_count"] == 6 * len(s.k)
    # bare .mcap works too
    b2 = read_bag(path / "session_0.mcap")
    np.testing.assert_array_equal(b2["x_c"].values, s.x_c)


def test_parameter_events_and_segments(tmp_path):
    from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterType, ParameterValue

    def event(name, value, kind="changed"):
        ev = ParameterEvent(node="/sim_node")
        pv = ParameterValue()
        if isinstance(value, bool):
            pv.type, pv.bool_value = ParameterType.PARAMETER_BOOL, value
        elif isinstance(value, int):
            pv.type, pv.integer_value = ParameterType.PARAMETER_INTEGER, value
        else:
            pv.type, pv.double_value = ParameterType.PARAMETER_DOUBLE, value
        getattr(ev, f"{kind}_parameters").append(Parameter(name=name, value=pv))
        from rclpy.serialization import serialize_message

        return bytes(serialize_message(ev))

    meta = mc_ros_metadata({"N_c": 4.0, "v_u": 1e-6}, seed=1, model="meanfield", stamp_origin_ns=0)
    with BagWriter(tmp_path / "b", metadata=meta) as w:
        w.add_topic("/x_c", cdr.FLOAT64)
        w.add_topic("/parameter_events", "rcl_interfaces/msg/ParameterEvent")
        f = stamp_function(0, 100.0)
        st = f(1, 300)
        w.write_many("/x_c", cdr.float64_batch(np.arange(300.0)), st)
        w.write("/parameter_events", event("v_u", 2e-6), st[100])
        w.write("/parameter_events", event("record", True), st[150])
        w.write("/parameter_events", event("N_c", 8), st[200])
    b = read_bag(tmp_path / "b")
    ch = [(c.name, c.value, c.log_time_ns) for c in b.parameter_changes]
    assert ch == [("v_u", 2e-6, st[100]), ("record", True, st[150]), ("N_c", 8, st[200])]
    seg = b.parameter_segments()
    assert [s["start_ns"] for s in seg] == [0, st[100], st[200]]
    assert seg[1]["parameters"] == {"N_c": 4.0, "v_u": 2e-6}
    assert seg[2]["parameters"]["N_c"] == 8


# -- independent writer -> our reader ---------------------------------------------------------


def test_reads_bag_written_by_rosbags(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    Float64 = ts.types["std_msgs/msg/Float64"]
    path = tmp_path / "foreign"
    x = np.sin(2 * np.pi * 7.0 * np.arange(500) / 200.0)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/x_c", "std_msgs/msg/Float64", typestore=ts)
        for i, v in enumerate(x):
            w.write(
                conn,
                10**9 + i * 5_000_000,
                ts.serialize_cdr(Float64(data=float(v)), "std_msgs/msg/Float64"),
            )
    b = read_bag(path)
    np.testing.assert_array_equal(b["x_c"].values, x)
    assert b.recovery.complete and b.mc_ros == {}
    assert b["x_c"].t[1] == pytest.approx(0.005)


# -- truncation / crash -------------------------------------------------------------------------


def _crashed_copy(tmp_path, n_flushed, n_unflushed):
    """State of the disk after a SIGKILL: what was flushed, without summary/footer."""
    path = tmp_path / "live"
    w = BagWriter(path, metadata=mc_ros_metadata({"N_c": 4.0}), flush_interval=3600)
    w.add_topic("/x_c", cdr.FLOAT64)
    f = stamp_function(0, 200.0)
    w.write_many("/x_c", cdr.float64_batch(np.arange(n_flushed, dtype=float)), f(1, n_flushed))
    w.flush()
    w.write_many("/x_c", cdr.float64_batch(np.zeros(n_unflushed)), f(n_flushed + 1, n_unflushed))
    crashed = tmp_path / "crashed"
    shutil.copytree(path, crashed)
    w.close()
    return crashed


def test_crash_leaves_recoverable_bag(tmp_path):
    crashed = _crashed_copy(tmp_path, 1000, 300)
    b = read_bag(crashed)
    assert b.truncated and not b.recovery.complete
    np.testing.assert_array_equal(b["x_c"].values, np.arange(1000.0))
    assert b.mc_ros["parameters"] == {"N_c": 4.0}
    assert "truncated" in str(b.recovery) and b.warnings
    meta = yaml.safe_load((crashed / "metadata.yaml").read_text())
    assert meta["rosbag2_bagfile_information"]["message_count"] == 1000


def _ramp_bag_bytes(tmp_path, chunk_size: int) -> bytes:
    """The .mcap bytes of a bag of 3000 x_c samples 0, 1, 2, ... in chunks of ``chunk_size``."""
    path = tmp_path / "b"
    with BagWriter(path, flush_interval=3600, chunk_size=chunk_size) as w:
        w.add_topic("/x_c", cdr.FLOAT64)
        w.write_many(
            "/x_c", cdr.float64_batch(np.arange(3000.0)), stamp_function(0, 200.0)(1, 3000)
        )
    return (path / "b_0.mcap").read_bytes()


def test_cut_anywhere_recovers_prefix(tmp_path):
    data = _ramp_bag_bytes(tmp_path, 2000)
    rng = np.random.default_rng(1)
    previous = -1
    for cut in sorted(rng.integers(len(data) // 8, len(data), 12)):
        f = tmp_path / f"cut{cut}.mcap"
        f.write_bytes(data[:cut])
        b = read_bag(f)
        v = b["x_c"].values
        np.testing.assert_array_equal(v, np.arange(len(v), dtype=float))
        assert len(v) >= previous
        if len(v) < 3000:  # cut in the data section (else in the summary: all data there)
            assert b.truncated and b.recovery.bytes_lost > 0
        else:
            assert any("footer" in w for w in b.warnings)
        previous = len(v)
    assert previous > 2000


def test_clear_errors(tmp_path):
    with pytest.raises(BagError, match="no such file"):
        read_bag(tmp_path / "missing")
    (tmp_path / "empty.mcap").write_bytes(b"")
    with pytest.raises(BagError, match="is empty"):
        read_bag(tmp_path / "empty.mcap")
    (tmp_path / "text.mcap").write_text("hello world, not a bag\n")
    with pytest.raises(BagError, match="not an MCAP file"):
        read_bag(tmp_path / "text.mcap")
    (tmp_path / "dir").mkdir()
    with pytest.raises(BagError, match="not a bag"):
        read_bag(tmp_path / "dir")
    with BagWriter(tmp_path / "early", flush_interval=3600) as w:
        w.add_topic("/x_c", cdr.FLOAT64)
        w.write_many("/x_c", cdr.float64_batch(np.arange(100.0)), list(range(1, 101)))
    head = (tmp_path / "early" / "early_0.mcap").read_bytes()[:60]
    (tmp_path / "head.mcap").write_bytes(head)
    with pytest.raises(BagError, match="before any channel"):
        read_bag(tmp_path / "head.mcap")
    (tmp_path / "short.mcap").write_bytes(b"\x89MCA")
    with pytest.raises(BagError, match="truncated"):
        read_bag(tmp_path / "short.mcap")
    for exc in (BagError,):
        try:
            read_bag(tmp_path / "text.mcap")
        except exc as e:
            assert "\n" not in str(e)


def test_writer_errors(tmp_path):
    (tmp_path / "exists").mkdir()
    with pytest.raises(RecordingError, match="exists"):
        BagWriter(tmp_path / "exists")
    (tmp_path / "file").write_text("x")
    with pytest.raises(RecordingError, match="cannot create bag"):
        BagWriter(tmp_path / "file" / "bag")


def test_disk_full_is_a_clear_error(tmp_path):
    w = BagWriter(tmp_path / "b", flush_interval=3600)
    w.add_topic("/x_c", cdr.FLOAT64)

    def full(*_a, **_k):
        raise OSError(errno.ENOSPC, "No space left on device")

    w._stream.write = full
    w._stream.flush = full
    w.write("/x_c", cdr.float64(1.0), 1)  # buffered in the open chunk
    with pytest.raises(RecordingError, match="No space left"):
        w.flush()
    assert w.broken
    with pytest.raises(RecordingError, match="No space left"):
        w.write("/x_c", cdr.float64(1.0), 2)
    with pytest.raises(RecordingError):
        w.close()
    w.close()  # second close is a no-op


@pytest.mark.parametrize("name", ["plain_bag", "with space: and #hash", "-dash"])
def test_metadata_yaml_text_matches_bag_metadata(tmp_path, name):
    w = BagWriter(tmp_path / name, flush_interval=3600)
    assert yaml.safe_load(w.metadata_yaml()) == {"rosbag2_bagfile_information": w.bag_metadata()}
    w.add_topic("/x_c", cdr.FLOAT64)
    w.add_topic("/traction", cdr.WRENCH_STAMPED, [stream_qos(1000.0)])
    w.write_many("/x_c", cdr.float64_batch([1.0, 2.0]), [10, 20])
    w.flush()
    on_disk = yaml.safe_load((tmp_path / name / "metadata.yaml").read_text())
    assert on_disk == {"rosbag2_bagfile_information": w.bag_metadata()}
    assert (
        on_disk["rosbag2_bagfile_information"]["topics_with_message_count"][0]["message_count"] == 2
    )
    w.close()
    from rosbags.highlevel import AnyReader

    with AnyReader([tmp_path / name]) as r:
        assert r.message_count == 2


def test_damaged_chunk_is_skipped_and_reported(tmp_path):
    data = bytearray(_ramp_bag_bytes(tmp_path, 4000))
    for where, first in ((len(data) // 2, False), (200, True)):  # a middle chunk, the first one
        bad = bytearray(data)
        bad[where : where + 64] = b"\xff" * 64
        f = tmp_path / f"bad{where}.mcap"
        f.write_bytes(bytes(bad))
        b = read_bag(f)
        assert b.truncated and "bad chunk" in str(b.recovery) and b.recovery.bytes_lost > 0
        v = b["x_c"].values  # the channel definition is also in the summary
        assert 2000 < len(v) < 3000
        assert set(v.tolist()) <= set(np.arange(3000.0).tolist())
        assert (v[0] == 0.0) != first


def _same_lazy_and_eager(path):
    eager, lazy = read_bag(path, keep_raw=True), read_bag(path, lazy_raw=True)
    assert set(lazy.topics) == set(eager.topics) and lazy.warnings == eager.warnings
    for name, td in eager.topics.items():
        raw = lazy[name].raw
        assert len(raw) == len(td.raw) and list(raw) == td.raw, name
        if len(raw):
            assert raw[len(raw) - 1] == td.raw[-1]
            order = np.arange(len(raw))[::-1]
            assert list(raw.take(order)) == [td.raw[i] for i in order]
        np.testing.assert_array_equal(lazy[name].log_time_ns, td.log_time_ns)
    assert lazy.parameter_changes == eager.parameter_changes
    return eager


def test_lazy_raw_reads_the_same_bytes(tmp_path, bag):
    """read_bag(lazy_raw=True) (mc_replay's reader: bytes read from the file when needed) gives
    every message's bytes as the eager reader does: our bag, a chunked bag cut short, a bag with
    a damaged chunk, an unchunked MCAP (records outside chunks), the committed sim_node one."""
    _same_lazy_and_eager(bag[0])
    _same_lazy_and_eager(Path(__file__).parent / "data" / "sim_node_session")
    crashed = _crashed_copy(tmp_path, 1000, 300)
    assert len(_same_lazy_and_eager(crashed)["x_c"]) == 1000
    data = bytearray(_ramp_bag_bytes(tmp_path, 4000))
    data[len(data) // 2 : len(data) // 2 + 64] = b"\xff" * 64
    (tmp_path / "bad.mcap").write_bytes(bytes(data))
    assert 2000 < len(_same_lazy_and_eager(tmp_path / "bad.mcap")["x_c"]) < 3000
    from mcap.writer import Writer

    flat = tmp_path / "flat.mcap"
    with open(flat, "wb") as f:
        w = Writer(f, use_chunking=False)
        w.start(profile="ros2")
        sid = w.register_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data")
        cid = w.register_channel("/x_c", "cdr", sid)
        for i in range(50):
            w.add_message(
                cid, log_time=i * 5_000_000, data=cdr.float64(float(i)), publish_time=i * 5_000_000
            )
        w.finish()
    assert len(_same_lazy_and_eager(flat)["x_c"]) == 50


# -- bad inputs ------------------------------------------------------------------

FIXTURE = Path(__file__).parent / "data" / "sim_node_session"


def _read_in_child(path: str, timeout: float = 30.0):
    """read_bag(path) in a child process limited to 2 GiB of address space (a reader that
    reads an endless device to its end fails at once): (exit status, output)."""
    import resource
    import subprocess
    import sys

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))

    code = (
        "import sys\nfrom mc_ros.bag import BagError, read_bag\n"
        "try:\n    b = read_bag(sys.argv[1])\nexcept BagError as e:\n"
        "    print('BagError:', e)\nelse:\n    print('messages:', b.message_count)\n"
    )
    try:
        p = subprocess.run(
            [sys.executable, "-c", code, path],
            capture_output=True,
            text=True,
            timeout=timeout,
            preexec_fn=limit,
        )
    except subprocess.TimeoutExpired:
        return None, f"no answer within {timeout:g} s"
    return p.returncode, p.stdout + p.stderr


def test_endless_device_is_refused_by_its_magic_without_reading_it():
    t0 = time.monotonic()
    rc, out = _read_in_child("/dev/zero")
    assert rc == 0 and out.strip() == (
        "BagError: '/dev/zero' is not an MCAP file (bad magic) (not a regular file)"
    ), out
    assert time.monotonic() - t0 < 20
    rc, out = _read_in_child("/dev/null")
    assert rc == 0 and "is empty" in out, out


def test_pipe_is_read_when_it_starts_with_the_magic_else_refused(tmp_path):
    import threading

    fifo = tmp_path / "stream.mcap"
    os.mkfifo(fifo)
    rc, out = _read_in_child(str(fifo))  # no writer: must not block in open()
    assert rc == 0 and "is not a regular file and sent no MCAP data" in out, out
    data = next(FIXTURE.glob("*.mcap")).read_bytes()
    for payload, expect in ((data, "ok"), (b"\0" * 100, "bad magic")):
        writer = threading.Thread(target=fifo.write_bytes, args=(payload,))
        writer.start()
        if expect == "ok":
            b = read_bag(fifo, lazy_raw=True)  # a pipe cannot be read twice: bytes kept
            assert b.message_count == read_bag(FIXTURE).message_count
            assert b["/traction"].raw[5] == read_bag(FIXTURE, keep_raw=True)["/traction"].raw[5]
        else:
            with pytest.raises(BagError, match="bad magic"):
                read_bag(fifo)
        writer.join(10)


def test_metadata_yaml_not_utf8_falls_back_to_the_mcap(tmp_path):
    d = tmp_path / "bag"
    shutil.copytree(FIXTURE, d)
    (d / "metadata.yaml").write_bytes(b"rosbag2_bagfile_information:\n  \xff\xfe\x80 bad\n")
    b = read_bag(d)
    assert b.message_count == read_bag(FIXTURE).message_count
    assert b.rosbag2_metadata is not None  # (from the rosbag2 record in the .mcap)
    assert any(
        "metadata.yaml: not UTF-8 text" in w and "using the .mcap files" in w for w in b.warnings
    ), b.warnings
    from mc_ros.offline.analysis import load_recording

    rec = load_recording(d)
    assert any("not UTF-8" in w for w in rec.warnings)


def _with_mc_ros(tmp_path, name, **record):
    """A small bag whose mc_ros record has ``record`` (str values, as stored)."""
    path = tmp_path / name
    with BagWriter(path, metadata=mc_ros_metadata({"N_c": 4.0}, **record)) as w:
        w.add_topic("/x_c", cdr.FLOAT64)
        f = stamp_function(T0, 200.0)
        w.write_many("/x_c", cdr.float64_batch(np.arange(400.0)), f(1, 400))
    return path


@pytest.mark.parametrize("value", ["1e30", str(10**30), "-5", "NaN", "Infinity", "soon", "true"])
def test_stamp_origin_that_is_no_time_stamp_is_ignored_with_a_warning(tmp_path, value):
    path = _with_mc_ros(
        tmp_path, "b", stamp_origin_ns=value, first_sample="3", publish_rate="200.0"
    )
    b = read_bag(path)
    first = int(b["x_c"].log_time_ns[0])
    assert b.origin_ns == first and b["x_c"].t[0] == 0.0
    assert any("stamp_origin_ns" in w and "ignored" in w for w in b.warnings), b.warnings
    from mc_ros.offline.analysis import load_recording

    rec = load_recording(path)
    assert rec.origin_ns == first and rec.signals["x_c"].t[0] == 0.0
    good = read_bag(_with_mc_ros(tmp_path, "good", stamp_origin_ns=str(T0)))
    assert good.origin_ns == T0 and not good.warnings


def test_first_sample_that_gives_no_stamp_is_ignored_with_a_warning(tmp_path):
    from mc_ros.offline.analysis import load_recording

    for name, record in {
        "huge": {"first_sample": str(10**30), "publish_rate": "200.0"},
        "slow": {"first_sample": "5", "publish_rate": "1e-300"},
    }.items():
        path = _with_mc_ros(tmp_path, name, stamp_origin_ns=str(T0), **record)
        rec = load_recording(path)
        assert rec.origin_ns == T0, name
        assert any("first_sample" in w and "ignored" in w for w in rec.warnings), rec.warnings


def test_damaged_message_records_are_skipped_and_reported(tmp_path):
    from mcap.writer import Writer

    flat = tmp_path / "flat.mcap"
    with open(flat, "wb") as f:
        w = Writer(f, use_chunking=False)
        w.start(profile="ros2")
        cid = w.register_channel(
            "/x_c",
            "cdr",
            w.register_schema(cdr.FLOAT64, "ros2msg", message_definition(cdr.FLOAT64).encode()),
        )
        for i in range(20):
            w.add_message(
                cid,
                log_time=(i + 1) * 5_000_000,
                data=cdr.float64(float(i)),
                publish_time=(i + 1) * 5_000_000,
            )
        w.finish()
    data = bytearray(flat.read_bytes())
    stamp = (6 * 5_000_000).to_bytes(8, "little")  # message 5: its log time beyond int64
    at = data.index(stamp)
    data[at : at + 8] = b"\xff" * 8
    (tmp_path / "bad.mcap").write_bytes(bytes(data))
    b = read_bag(tmp_path / "bad.mcap")
    assert b["x_c"].values.tolist() == [float(i) for i in range(20) if i != 5]
    assert b.truncated and "1 damaged message records skipped" in str(b.recovery)


def test_payloads_of_another_type_are_not_decoded(tmp_path):
    from mc_ros.offline.analysis import RecordingInputError, load_recording

    path = tmp_path / "swapped"
    with BagWriter(path) as w:
        w.add_topic("/x_c", cdr.FLOAT64)  # carrying WrenchStamped bytes
        w.add_topic("/y", cdr.FLOAT64)
        w.add_topic("/traction", cdr.WRENCH_STAMPED)  # carrying Float64 bytes
        for i in range(50):
            t = T0 + i * 5_000_000
            w.write("/x_c", cdr.wrench_stamped(t, "substrate"), t)
            w.write("/y", cdr.float64(i), t)
            w.write("/traction", cdr.float64(i), t)
    b = read_bag(path)
    assert b["/x_c"].values is None and b["/traction"].values is None
    assert b["/y"].values.tolist() == list(map(float, range(50)))
    assert (
        "/x_c: 50 of 50 payloads do not fit std_msgs/msg/Float64 (76 bytes; the 12 bytes "
        "of std_msgs/msg/Float64); not decoded"
    ) in b.warnings, b.warnings
    assert any(w.startswith("/traction: 50 of 50 payloads do not fit") for w in b.warnings)
    with pytest.raises(RecordingInputError, match="x_c.*payloads do not fit"):
        load_recording(path)


def test_payload_layouts_match_rclpy_serialization():
    """The CDR sizes the payload check expects: exact for fixed-size types, a lower bound for
    the others (every string and sequence empty), against rclpy's serializer."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from rcl_interfaces.msg import ParameterEvent
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu, JointState
    from std_msgs.msg import Float64, String

    from mc_ros.bag.payloads import layout

    for cls, msgtype, fixed in (
        (Float64, cdr.FLOAT64, True),
        (Clock, cdr.CLOCK, True),
        (WrenchStamped, cdr.WRENCH_STAMPED, False),
        (ParameterEvent, "rcl_interfaces/msg/ParameterEvent", False),
        (DiagnosticArray, "diagnostic_msgs/msg/DiagnosticArray", False),
        (String, "std_msgs/msg/String", False),
        (Imu, "sensor_msgs/msg/Imu", False),
        (JointState, "sensor_msgs/msg/JointState", False),
    ):
        lay = layout(msgtype, message_definition(msgtype))
        size = len(serialize_message(cls()))
        assert lay is not None and lay.fixed == fixed, msgtype
        assert (lay.min_size == size) if fixed else (lay.min_size <= size), (msgtype, lay, size)
    assert layout(cdr.FLOAT64, "this is ] not [ a definition") is None
