"""mc_repair: a bag cut short by a killed recorder, rewritten into one that
mcap's seeking reader and rosbags open, with what was recovered and lost said.

The killed recording is the committed fixture (``test/data/sim_node_session``, copied, never
modified) cut where a SIGKILL leaves it: no summary, no footer, ``metadata.yaml`` as of the
recorder's last flush (it counts more messages than the cut file holds).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from mc_ros.bag import BagWriter, cdr, mc_ros_metadata, read_bag
from mc_ros.bag.repair import repair_bag
from mc_ros.bag.writer import RESET_METADATA
from mc_ros.offline.mc_repair import main

FIXTURE = Path(__file__).resolve().parent / "data" / "sim_node_session"


def killed_copy(tmp_path: Path, fraction: float = 0.6) -> Path:
    """The fixture as a SIGKILL would leave it: its .mcap cut at ``fraction``."""
    d = tmp_path / "killed"
    shutil.copytree(FIXTURE, d)
    mcap = next(d.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: int(len(data) * fraction)])
    return d


def seeking_reader_messages(mcap: Path) -> list:
    """Every message through mcap's seeking reader (summary, chunk indexes) in log-time order."""
    from mcap.reader import make_reader

    with open(mcap, "rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None
        return [
            (c.topic, m.log_time, m.publish_time, m.data)
            for _, c, m in reader.iter_messages(log_time_order=True)
        ]


def same_content(a, b) -> None:
    """Two read bags hold the same topics, bytes, log times, records and parameter changes."""
    assert set(a.topics) == set(b.topics)
    for name, td in a.topics.items():
        assert list(b[name].raw) == list(td.raw), name
        np.testing.assert_array_equal(b[name].log_time_ns, td.log_time_ns)
        assert (b[name].msgtype, b[name].schema_text) == (td.msgtype, td.schema_text), name
        assert b[name].offered_qos_profiles == td.offered_qos_profiles, name
    assert b.mc_ros == a.mc_ros and b.origin_ns == a.origin_ns
    assert b.parameter_changes == a.parameter_changes and b.resets == a.resets


def test_killed_recording_is_rewritten_into_a_bag_every_reader_opens(tmp_path, capsys):
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader

    killed = killed_copy(tmp_path)
    with open(next(killed.glob("*.mcap")), "rb") as f, pytest.raises(McapError):
        make_reader(f).get_summary()  # what a killed recorder leaves: "File end magic is invalid"
    recovered = read_bag(killed, keep_raw=True)
    assert recovered.truncated
    out = tmp_path / "repaired"
    assert main([str(killed), str(out)]) == 0
    text = capsys.readouterr().out
    # what was recovered and what was lost, as mcap recover says it
    n = recovered.message_count
    assert f"mc_repair: recovered {n} messages on 8 topics" in text
    assert "metadata records: mc_ros" in text
    assert "lost: " in text and "bytes at the end unreadable" in text
    counted = yaml.safe_load((FIXTURE / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"
    ]["message_count"]
    assert (
        f"metadata.yaml had counted {counted} messages at its last update: at least "
        f"{counted - n} not recovered" in text
    )
    assert f"wrote {out} (metadata.yaml, repaired_0.mcap with summary and footer)" in text
    # a valid bag: summary, footer, metadata.yaml, the mc_ros record
    assert sorted(p.name for p in out.iterdir()) == ["metadata.yaml", "repaired_0.mcap"]
    msgs = seeking_reader_messages(out / "repaired_0.mcap")
    assert len(msgs) == n
    with Reader(out) as r:
        assert r.message_count == n
        assert sum(1 for _ in r.messages()) == n
        assert {c.topic for c in r.connections} == set(recovered.topics)
    meta = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == n and meta["relative_file_paths"] == ["repaired_0.mcap"]
    repaired = read_bag(out, keep_raw=True)
    assert repaired.recovery.complete and not repaired.warnings
    same_content(recovered, repaired)
    # publish times kept (ours equal the log times, as sim_node records)
    assert all(pub == log for _, log, pub, _ in msgs)


def test_bare_mcap_in_out_with_mcap_suffix_and_lz4(tmp_path, capsys):
    mcap = next(killed_copy(tmp_path, 0.3).glob("*.mcap"))
    assert main([str(mcap), str(tmp_path / "fixed.mcap"), "--compression", "lz4"]) == 0
    text = capsys.readouterr().out
    assert "a bag is a directory; writing the bag directory" in text
    out = tmp_path / "fixed"
    assert (out / "fixed_0.mcap").is_file() and (out / "metadata.yaml").is_file()
    assert len(seeking_reader_messages(out / "fixed_0.mcap")) == read_bag(mcap).message_count
    same_content(read_bag(mcap, keep_raw=True), read_bag(out, keep_raw=True))


def test_complete_bag_round_trips_and_nothing_is_lost(tmp_path):
    report = repair_bag(FIXTURE, tmp_path / "copy")
    assert "lost: nothing (the input was complete)" in report.lines()
    same_content(read_bag(FIXTURE, keep_raw=True), read_bag(tmp_path / "copy", keep_raw=True))


def test_resets_other_records_and_a_lost_mc_ros_record(tmp_path):
    path = tmp_path / "session"
    with BagWriter(path, metadata=mc_ros_metadata({"N_c": 4.0}, seed=3)) as w:
        w.add_topic("/x_c", cdr.FLOAT64)
        for i in range(100):
            w.write("/x_c", cdr.float64(i), 10**9 + i * 10**7)
        w.add_metadata(
            RESET_METADATA,
            {"log_time_ns": str(10**9 + 50 * 10**7), "k": "51", "seed": "4", "node": "/sim_node"},
        )
        w.add_metadata("lab", {"operator": "ada"})
    report = repair_bag(path, tmp_path / "out")
    assert report.metadata_records == ["mc_ros", f"{RESET_METADATA} x1", "lab"]
    a, b = read_bag(path, keep_raw=True), read_bag(tmp_path / "out", keep_raw=True)
    same_content(a, b)
    assert b.metadata["lab"] == {"operator": "ada"} and len(b.resets) == 1
    # a bag without an mc_ros record (ros2 bag record, rosbags): a minimal one, said so
    from mcap.writer import Writer

    bare = tmp_path / "bare.mcap"
    with open(bare, "wb") as f:
        mw = Writer(f)
        mw.start(profile="ros2", library="test")
        cid = mw.register_channel(
            "/x_c", "cdr", mw.register_schema(cdr.FLOAT64, "ros2msg", b"float64 data\n")
        )
        for i in range(10):
            mw.add_message(cid, log_time=i * 10**7, data=cdr.float64(i), publish_time=i * 10**7 + 1)
        mw.finish()
    report = repair_bag(bare, tmp_path / "bare_out")
    assert any("no mc_ros metadata record in the input" in n for n in report.notes)
    assert read_bag(tmp_path / "bare_out").mc_ros["format"] == "mc_ros.recording/1"
    pubs = [
        pub for _, _, pub, _ in seeking_reader_messages(tmp_path / "bare_out" / "bare_out_0.mcap")
    ]
    assert pubs == [i * 10**7 + 1 for i in range(10)]


def test_damaged_chunk_is_reported_lost_the_rest_kept(tmp_path):
    d = tmp_path / "damaged"
    shutil.copytree(FIXTURE, d)
    mcap = next(d.glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    at = data.index(b"zstd") + 200  # (inside the first chunk's compressed records)
    data[at : at + 32] = b"\xff" * 32
    mcap.write_bytes(bytes(data))
    report = repair_bag(d, tmp_path / "out")
    assert any("bad chunk at byte" in line for line in report.lost), report.lost
    assert 0 < report.messages < read_bag(FIXTURE).message_count
    assert len(seeking_reader_messages(tmp_path / "out" / "out_0.mcap")) == report.messages


@pytest.mark.parametrize(
    "case", ["missing", "not_mcap", "dev_zero", "cut_before_channel", "out_exists", "out_inside_in"]
)
def test_bad_input_or_output_exits_2_with_one_line(case, tmp_path, capsys):
    mcap = next(FIXTURE.glob("*.mcap"))
    src, out = tmp_path / "in.mcap", tmp_path / "out"
    expect = {
        "missing": "no such file",
        "not_mcap": "not an MCAP file",
        "dev_zero": "not an MCAP file",
        "cut_before_channel": "truncated",
        "out_exists": "exists already",
        "out_inside_in": "outside",
    }[case]
    if case == "not_mcap":
        src.write_text("hello\n")
    elif case == "dev_zero":
        src = Path("/dev/zero")
    elif case == "cut_before_channel":
        src.write_bytes(mcap.read_bytes()[:40])
    elif case == "out_exists":
        src.write_bytes(mcap.read_bytes())
        out.mkdir()
    elif case == "out_inside_in":
        src = killed_copy(tmp_path)
        out = src / "repaired"
    assert main([str(src), str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1, captured
    assert captured.err.startswith("mc_repair: error: ") and expect in captured.err
    if case != "out_exists":
        assert not out.exists()
    assert not list(tmp_path.glob(".out.repairing-*"))


def test_console_script_and_mc_analyze_points_to_it(tmp_path):
    killed = killed_copy(tmp_path)
    exe = Path(sys.executable).with_name("mc_repair")
    assert exe.is_file(), "mc_repair console script not installed (make venv)"
    p = subprocess.run(
        [str(exe), str(killed), str(tmp_path / "fixed")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0 and "recovered" in p.stdout, p.stdout + p.stderr
    err = subprocess.run(
        [sys.executable, "-m", "mc_ros.offline.mc_analyze", str(killed), "--no-predict"],
        capture_output=True,
        text=True,
        timeout=120,
    ).stderr
    assert f"`mc_repair {killed} OUT` rewrites what was recovered into a valid bag" in err, err


def test_a_writer_killed_with_sigkill(tmp_path):
    """A real SIGKILL: a process writing a bag (flushing every 0.2 s) killed mid-stream."""
    import signal
    import time

    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    code = (
        "import sys, time\nfrom mc_ros.bag import BagWriter, cdr\n"
        "w = BagWriter(sys.argv[1], flush_interval=0.2)\nw.add_topic('/x_c', cdr.FLOAT64)\n"
        "i = 0\nwhile True:\n    w.write('/x_c', cdr.float64(i), 10**9 + i * 5_000_000)\n"
        "    i += 1\n    if i == 300:\n        print('WRITING', flush=True)\n"
        "    time.sleep(0.001)\n"
    )
    bag = tmp_path / "live"
    p = subprocess.Popen([sys.executable, "-c", code, str(bag)], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "WRITING"
        time.sleep(0.5)
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait(10)
        p.stdout.close()
    with open(bag / "live_0.mcap", "rb") as f, pytest.raises(McapError):
        make_reader(f).get_summary()
    report = repair_bag(bag, tmp_path / "fixed")
    n = report.messages
    assert n >= 300 and any("bytes at the end unreadable" in line for line in report.lost)
    values = read_bag(tmp_path / "fixed")["/x_c"].values
    np.testing.assert_array_equal(values, np.arange(n, dtype=float))
    assert len(seeking_reader_messages(tmp_path / "fixed" / "fixed_0.mcap")) == n
