"""mc_analyze on real recordings: synthetic sessions (offline/session.py, the writer mc_simulate
uses), an independent writer (rosbags), stochastic recordings, bad input, report.

Paper points: an S point is steady; N_c = 4, v_u = 2 v0 = 1.23475 um/s is a sustained
oscillation with the mean-field limit cycle's frequency and amplitude (2 %); a session crossing
the Hopf line (N_c = 10, v_u 0.6 -> 1.2 um/s; Hopf at 0.703 um/s) gives two segments with
different classes, each agreeing with its prediction.
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mc_ros.bag.parameter_events import parameter_event_cdr, parameter_event_writer
from mc_ros.core.params import Params
from mc_ros.offline import mc_analyze as cli
from mc_ros.offline.analysis import analyze, load_recording
from mc_ros.offline.session import record_session

REPO = Path(__file__).resolve().parents[1]
V_LC = 1.23475e-6


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    d = tmp_path_factory.mktemp("bags")
    out = {}
    out["hopf"] = record_session(
        d / "hopf",
        Params(N_c=10, v_u=0.6e-6),
        [(10.0, {"v_u": 1.2e-6}), (19.0, {"record": False})],
        duration=20.0,
    ).path
    out["lc"] = record_session(d / "lc", Params(N_c=4, v_u=V_LC), duration=16.0).path
    out["s"] = record_session(d / "s", Params(N_c=4, v_u=8e-6), duration=8.0).path
    return out


def run_cli(*args):
    """(exit status, stdout, stderr) of mc_analyze in a child process."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    p = subprocess.run(
        [sys.executable, "-m", "mc_ros.offline.mc_analyze", *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        cwd=REPO,
        timeout=120,
    )
    return p.returncode, p.stdout, p.stderr


def cli_json(capsys, *args, ensemble=False):
    """The --json document (without the stochastic ensemble unless ``ensemble``)."""
    extra = [] if ensemble else ["--no-ensemble"]
    assert cli.main([*map(str, args), "--json", *extra]) == 0
    return json.loads(capsys.readouterr().out)


# -- mean-field recordings at the paper's points -----------------------------------------------


def test_s_point_is_steady(bags, capsys):
    doc = cli_json(capsys, bags["s"])
    (seg,) = doc["segments"]
    assert seg["predicted"]["phase"] == "S"
    assert seg["observed"]["class"] == "steady"
    assert seg["agrees"] is True
    assert doc["parameter_source"] == "recording"
    assert seg["parameters"]["v_u"] == 8e-6


def test_limit_cycle_point_matches_mean_field_cycle(bags, capsys):
    from mc_ros.core.dynamics import classify

    ref = classify(Params(N_c=4, v_u=V_LC))
    assert ref.cls == "limit_cycle"
    doc = cli_json(capsys, bags["lc"])
    (seg,) = doc["segments"]
    obs = seg["observed"]
    assert obs["class"] == "sustained_oscillation"
    x = obs["signals"]["x_c"]
    assert x["frequency_hz"] == pytest.approx(ref.frequency_hz, rel=0.02)
    assert x["amplitude"] == pytest.approx(ref.amplitude_x_c, rel=0.02)
    lc = seg["predicted"]["limit_cycle"]
    assert lc["frequency_hz"] == pytest.approx(ref.frequency_hz, rel=1e-6)  # rtol 1e-7
    assert seg["predicted"]["phase"] == "US" and seg["agrees"] is True
    # every signal oscillates at the cycle's frequency
    for role in ("n_m", "y", "traction"):
        assert obs["signals"][role]["frequency_hz"] == pytest.approx(ref.frequency_hz, rel=0.02)


def test_hopf_crossing_gives_two_agreeing_segments(bags, capsys):
    doc = cli_json(capsys, bags["hopf"])
    segs = doc["segments"]
    assert len(segs) == 2  # the record=false event does not cut
    assert segs[0]["start"] == 0.0
    assert segs[0]["end"] == pytest.approx(10.005) and segs[1]["start"] == segs[0]["end"]
    assert segs[1]["end"] == pytest.approx(20.0)
    assert segs[1]["changed"] == {"v_u": 1.2e-6}
    a, b = segs
    assert a["predicted"]["phase"] == "US" and b["predicted"]["phase"] == "SS"
    assert a["observed"]["class"] == "sustained_oscillation"
    assert b["observed"]["class"] in ("steady", "decaying_oscillation")
    assert a["observed"]["class"] != b["observed"]["class"]
    assert a["agrees"] is True and b["agrees"] is True
    # Hopf at 0.70295 um/s: below it on the unstable side, above it on the stable one
    assert a["predicted"]["hopf_distance_v_u"] == pytest.approx(0.6e-6 - 0.70295e-6, rel=1e-3)
    assert b["predicted"]["hopf_distance_v_u"] == pytest.approx(1.2e-6 - 0.70295e-6, rel=1e-3)
    assert a["observed"]["signals"]["x_c"]["frequency_hz"] == pytest.approx(
        a["predicted"]["limit_cycle"]["frequency_hz"], rel=0.02
    )
    assert any("record" in w for w in doc["warnings"])


def test_table_output(bags, capsys):
    assert cli.main([str(bags["hopf"]), "--no-ensemble"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert lines[0].startswith(str(bags["hopf"]))
    assert "sustained_oscillation" in out and "US" in out and "SS" in out
    assert sum(1 for ln in lines if ln[:1].isdigit()) == 2


def test_options_override_start_parameters(bags, capsys):
    doc = cli_json(capsys, bags["s"], "-p", "N_c=30", "--no-limit-cycle")
    assert doc["parameter_source"] == "recording+options"
    assert doc["segments"][0]["parameters"]["N_c"] == 30


# -- an independent writer -------------------------------------------------------------------


def write_rosbags(path, *, namespace="/fa1", f=3.3, amp=5e-9, rate=100.0, T=20.0, x_topic=None):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    F64 = ts.types["std_msgs/msg/Float64"]
    Str = ts.types["std_msgs/msg/String"]
    t0 = 1_700_000_000_000_000_000
    n = int(T * rate)
    t = np.arange(1, n + 1) / rate
    x = -2.0e-8 + amp * np.sin(2 * np.pi * f * t)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        cx = w.add_connection(x_topic or f"{namespace}/x_c", F64.__msgtype__, typestore=ts)
        cn = w.add_connection(f"{namespace}/n_c", F64.__msgtype__, typestore=ts)
        cs = w.add_connection("/chatter", Str.__msgtype__, typestore=ts)
        for i in range(n):
            stamp = t0 + int(round(t[i] * 1e9))
            w.write(cx, stamp, ts.serialize_cdr(F64(data=float(x[i])), F64.__msgtype__))
            w.write(cn, stamp, ts.serialize_cdr(F64(data=3.5), F64.__msgtype__))
            if i % 50 == 0:
                w.write(cs, stamp, ts.serialize_cdr(Str(data="hi"), Str.__msgtype__))
    return t, x


def test_rosbags_sinusoid(tmp_path, capsys):
    write_rosbags(tmp_path / "rb")
    doc = cli_json(capsys, tmp_path / "rb", "--no-limit-cycle")
    (seg,) = doc["segments"]
    x = seg["observed"]["signals"]["x_c"]
    assert x["frequency_hz"] == pytest.approx(3.3, rel=0.005)
    assert x["amplitude"] == pytest.approx(5e-9, rel=0.01)
    assert x["mean"] == pytest.approx(-2e-8, rel=0.01)
    assert seg["observed"]["class"] == "sustained_oscillation"
    assert doc["parameter_source"] == "defaults"
    assert doc["recording"]["unknown_topics"] == ["/chatter"]
    assert set(doc["recording"]["missing_topics"]) == {"n_m", "y", "traction"}
    assert doc["recording"]["topics"]["x_c"] == "/fa1/x_c"
    assert seg["start"] == 0.0 and seg["end"] == pytest.approx(19.99)
    assert any("missing topics" in w and "traction" in w for w in doc["warnings"])
    assert any("ignored topics" in w and "/chatter" in w for w in doc["warnings"])


def test_topic_remap_and_bare_mcap(tmp_path, capsys):
    write_rosbags(tmp_path / "rb", x_topic="/sensor/clutch_extension", f=2.0)
    mcap = next((tmp_path / "rb").glob("*.mcap"))
    assert cli.main([str(mcap)]) == 2
    err = capsys.readouterr().err
    assert "x_c" in err and "missing" in err and len(err.strip().splitlines()) == 1
    doc = cli_json(capsys, mcap, "--topic", "x_c=/sensor/clutch_extension", "--no-predict")
    assert doc["segments"][0]["observed"]["signals"]["x_c"]["frequency_hz"] == pytest.approx(
        2.0, rel=0.005
    )
    assert doc["segments"][0]["predicted"] is None


# -- stochastic recordings ---------------------------------------------------------------------


@pytest.mark.parametrize("seed", [1, 2])
def test_stochastic_classification_is_robust(tmp_path, seed):
    """At the paper's points the stochastic kernel (N_m = 100) is noise-dominated: the same
    class for every seed, noisy_steady, agreeing at an S point and (honestly) disagreeing at
    the US limit-cycle point, where the note says the stochastic model does not follow."""
    s = record_session(
        tmp_path / "s", Params(N_c=30, v_u=0.1e-6), duration=25.0, model="stochastic", seed=seed
    ).path
    us = record_session(
        tmp_path / "us", Params(N_c=4, v_u=V_LC), duration=25.0, model="stochastic", seed=seed
    ).path
    a = analyze(s, ensemble=False).segments[0]
    assert a.observed_class == "noisy_steady" and a.agrees is True
    b = analyze(us, ensemble=False).segments[0]
    assert b.observed_class == "noisy_steady"
    assert b.predicted["limit_cycle"] is not None and b.agrees is False
    assert "stochastic model" in b.agreement["note"]


def test_limit_cycle_in_stochastic_noise(bags):
    """The mean-field cycle with the stochastic kernel's own x_c fluctuations added at a power
    SNR of 0.5: still sustained, frequency within 1 % and amplitude within 25 % of the cycle."""
    from mc_ros.offline.analysis import recording_from_arrays
    from mc_ros.sim import StochasticSimulator

    rec = load_recording(bags["lc"])
    t, x = rec.signals["x_c"].t, rec.signals["x_c"].values
    noise = StochasticSimulator(Params(N_c=4, v_u=V_LC), seed=4).advance(t[-1]).x_c
    noise = noise[: t.size] - noise.mean()
    sig = x[t > 3]
    noise *= np.sqrt(np.var(sig) / 0.5) / np.std(noise)
    r = recording_from_arrays(
        t, {"x_c": x + noise}, params=Params(N_c=4, v_u=V_LC), model="stochastic"
    )
    seg = analyze(r, ensemble=False).segments[0]
    assert seg.observed_class == "sustained_oscillation" and seg.agrees is True
    lc = seg.predicted["limit_cycle"]
    assert seg.stats["x_c"].frequency_hz == pytest.approx(lc["frequency_hz"], rel=0.01)
    assert seg.stats["x_c"].amplitude == pytest.approx(lc["amplitude_x_c"], rel=0.25)


@pytest.mark.slow
def test_report_stochastic_beside_mean_field(tmp_path):
    bag = record_session(
        tmp_path / "st",
        Params(N_c=4, v_u=V_LC),
        [(8.0, {"v_u": 8e-6})],
        duration=14.0,
        model="stochastic",
        seed=3,
    ).path
    code, out, err = run_cli(bag, "--report", tmp_path / "rep", "--no-ensemble")
    assert code == 0, err
    rep = tmp_path / "rep"
    md = (rep / "report.md").read_text()
    for name in (
        "timeseries.png",
        "phase_diagram.png",
        "segment_0_portrait.png",
        "segment_0_spectrum.png",
        "segment_0_comparison.png",
        "segment_1_comparison.png",
        "analysis.json",
    ):
        assert (rep / name).stat().st_size > 1000 or name.endswith(".json")
        assert name in md
    # the stochastic recording beside the mean-field prediction of each segment (US: the
    # limit cycle, then S: the fixed point)
    assert "- model: stochastic;" in md
    predicted = [line for line in md.splitlines() if line.startswith("Predicted:")]
    assert len(predicted) == 2
    assert predicted[0].startswith("Predicted: phase **US**, mean-field limit_cycle;")
    assert predicted[1].startswith("Predicted: phase **S**, mean-field steady;")
    doc = json.loads((rep / "analysis.json").read_text())
    assert len(doc["segments"]) == 2 and doc["recording"]["model"] == "stochastic"
    assert "report:" in out and "stochastic" in out


@pytest.mark.slow
def test_sim_node_recording_table_and_report(tmp_path, capsys):
    """The committed sim_node recording (test/data/sim_node_session, one v_u change): two
    segments cut at the recorded event, the table and the report."""
    from mc_ros.bag import read_bag

    fixture = REPO / "test" / "data" / "sim_node_session"
    b = read_bag(fixture)
    (ev,) = [c for c in b.parameter_changes if c.name == "v_u"]
    assert cli.main([str(fixture), "--report", str(tmp_path / "rep")]) == 0
    out = capsys.readouterr().out
    assert "report:" in out and "stochastic" in out
    doc = json.loads((tmp_path / "rep" / "analysis.json").read_text())
    segs = doc["segments"]
    assert len(segs) == 2 and segs[1]["changed"] == {"v_u": ev.value}
    origin = doc["recording"]["time_origin_ns"]
    assert segs[1]["start"] == pytest.approx((ev.log_time_ns - origin) / 1e9, abs=1e-9)
    # t = 0 is the sample before the first recorded one: the first sample is at one period
    assert min(b["/x_c"].log_time_ns) - origin == 5_000_000
    assert all(s["observed"]["class"] is not None for s in segs)
    assert (tmp_path / "rep" / "report.md").read_text().count("![") >= 8


# -- bad and odd input -------------------------------------------------------------------------


def one_line_exit_2(*args):
    code, out, err = run_cli(*args)
    assert code == 2, (code, out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mc_analyze: error:"), err
    return lines[0]


def test_bad_inputs_one_line_exit_2(tmp_path):
    assert "no such file" in one_line_exit_2(tmp_path / "nope")
    (tmp_path / "empty.mcap").write_bytes(b"")
    assert "empty" in one_line_exit_2(tmp_path / "empty.mcap")
    (tmp_path / "text.mcap").write_text("not a bag\n" * 10)
    assert "not an MCAP" in one_line_exit_2(tmp_path / "text.mcap")
    (tmp_path / "dir").mkdir()
    assert "not a bag" in one_line_exit_2(tmp_path / "dir")
    (tmp_path / "junk.mcap").write_bytes(b"\x89MCAP0\r\n" + os.urandom(5000))
    one_line_exit_2(tmp_path / "junk.mcap")
    one_line_exit_2(tmp_path / "dir", "--transient", "soon")


def test_missing_x_c_is_named(tmp_path):
    from mc_ros.bag import BagWriter, cdr

    with BagWriter(tmp_path / "b") as w:
        w.add_topic("/n_m", cdr.FLOAT64)
        for k in range(1, 100):
            w.write("/n_m", cdr.float64(1.0), k * 5_000_000)
    line = one_line_exit_2(tmp_path / "b")
    assert "x_c" in line and "/n_m" in line


def test_truncated_recording(bags, tmp_path, capsys):
    src = next(Path(bags["hopf"]).glob("*.mcap"))
    data = src.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.7)])
    assert cli.main([str(cut), "--json", "--no-limit-cycle", "--no-ensemble"]) == 0
    cap = capsys.readouterr()
    doc = json.loads(cap.out)
    assert "truncated" in cap.err
    rec = doc["recording"]
    assert rec["truncated"] is True and rec["bytes_lost"] > 0
    assert "recovered" in rec["recovery"]
    assert 5.0 < rec["duration_s"] < 20.0
    assert any(
        w.startswith("truncated recording: data recovered up to t = ") for w in doc["warnings"]
    )
    assert doc["segments"][0]["observed"]["class"] == "sustained_oscillation"


def _chunk_records(data: bytes) -> list[tuple[int, int]]:
    """(offset, length) of every MCAP Chunk record (opcode 0x06), by walking the records."""
    import struct

    off, out = 8, []
    while off + 9 <= len(data):
        op, length = data[off], struct.unpack_from("<Q", data, off + 1)[0]
        if op == 0x06:
            out.append((off, length))
        if op == 0x0F:  # footer
            break
        off += 9 + length
    return out


def test_corrupt_chunk_in_the_middle(tmp_path, capsys):
    """A damaged chunk: the reader keeps the rest and says so (independent of how many chunks
    a fast writer produced: the live fixture has one chunk per second of wall time)."""
    src = next((REPO / "test" / "data" / "sim_node_session").glob("*.mcap"))
    data = bytearray(src.read_bytes())
    chunks = _chunk_records(bytes(data))
    assert len(chunks) >= 3
    off, length = chunks[len(chunks) // 2]
    start = off + 9 + length // 2  # inside the compressed records of that chunk
    data[start : start + 64] = b"\xff" * 64
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    assert cli.main([str(src), "--json", "--no-limit-cycle", "--no-predict"]) == 0
    total = json.loads(capsys.readouterr().out)["recording"]["messages"]
    assert cli.main([str(bad), "--json", "--no-limit-cycle", "--no-ensemble"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["recording"]["truncated"] is True
    assert 0 < doc["recording"]["messages"] < total
    assert "bad chunk" in doc["recording"]["recovery"]


# -- the session writer --------------------------------------------------------------------------


def test_session_bag_matches_sim_node_layout(bags):
    from mc_ros.bag import read_bag

    b = read_bag(bags["hopf"])
    assert set(b.topics) == {
        "/n_m",
        "/n_c",
        "/x_c",
        "/y",
        "/substrate_displacement",
        "/traction",
        "/parameter_events",
    }
    assert b["/traction"].msgtype == "geometry_msgs/msg/WrenchStamped"
    assert b.mc_ros["node"] == "/sim_node" and b.mc_ros["model"] == "meanfield"
    assert b.mc_ros["first_sample"] == 1 and b.mc_ros["publish_rate"] == 200.0
    ch = b.parameter_changes
    assert [(c.node, c.name, c.value, c.log_time_ns) for c in ch] == [
        ("/sim_node", "v_u", 1.2e-6, 10_005_000_000),
        ("/sim_node", "record", False, 19_005_000_000),
    ]
    np.testing.assert_array_equal(b["/x_c"].log_time_ns, np.arange(1, 4001) * 5_000_000)
    # rosbags (independent reader) opens it
    from rosbags.rosbag2 import Reader

    with Reader(bags["hopf"]) as r:
        assert r.message_count == 6 * 4000 + 2


def test_parameter_event_cdr_matches_rclpy():
    from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterValue
    from rclpy.serialization import deserialize_message, serialize_message

    m = ParameterEvent(node="/fa1/sim_node")
    m.stamp.sec, m.stamp.nanosec = 12, 5000
    m.changed_parameters = [
        Parameter(name="v_u", value=ParameterValue(type=3, double_value=1.2e-6)),
        Parameter(name="N_c", value=ParameterValue(type=2, integer_value=10)),
        Parameter(name="record", value=ParameterValue(type=1, bool_value=True)),
        Parameter(name="frame_id", value=ParameterValue(type=4, string_value="abc")),
    ]
    changed = {"v_u": 1.2e-6, "N_c": 10, "record": True, "frame_id": "abc"}
    ours = parameter_event_cdr(12_000_005_000, "/fa1/sim_node", changed=changed)
    assert deserialize_message(ours, ParameterEvent) == m
    ref = bytes(serialize_message(m))
    # Byte for byte equal except alignment padding, which rmw leaves uninitialised (so it
    # varies run to run), and rmw's trailing bytes past the payload.
    padding = set(parameter_event_writer(12_000_005_000, "/fa1/sim_node", changed).padding)
    assert len(padding) > 0 and len(ref) >= len(ours)
    differ = [i for i in range(len(ours)) if ours[i] != ref[i] and i not in padding]
    assert differ == [], f"non-padding bytes differ at {differ}"
    assert all(ours[i] == 0 for i in padding)


def test_no_rclpy_in_offline_modules():
    code = (
        "import sys; import mc_ros.offline.mc_analyze, mc_ros.offline.analysis.report; "
        "import mc_ros.offline.session; "
        "from mc_ros import analyze, recording_from_arrays; import numpy as np; "
        "t = np.arange(1, 401) * 0.005; "
        "analyze(recording_from_arrays(t, {'x_c': np.sin(t)}), predict_=False); "
        "assert 'rclpy' not in sys.modules, 'rclpy imported'"
    )
    subprocess.run(
        [sys.executable, "-c", code],
        check=True,
        cwd=REPO,
        timeout=60,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"),
    )


# -- review additions ----------------------------------------------------------------------------


def test_mc_simulate_out_name_with_mcap_suffix(bags, tmp_path, capsys):
    """`mc_simulate --out x.mcap` writes the bag directory x: `mc_analyze x.mcap` reads it."""
    shutil.copytree(bags["s"], tmp_path / "x")
    doc = cli_json(capsys, tmp_path / "x.mcap", "--no-limit-cycle")
    assert doc["segments"][0]["observed"]["class"] == "steady"
    assert any("reading the bag directory" in w for w in doc["warnings"])
    assert cli.main([str(tmp_path / "y.mcap")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_namespaced_sim_nodes_cut_only_at_their_own_events(tmp_path, capsys):
    """A recording of /fa1/sim_node and /fa2/sim_node (no mc_ros record): the x_c analysed
    (--topic x_c=/fa1/x_c) is cut at /fa1/sim_node's change only."""
    from mc_ros.bag import BagWriter, cdr

    with BagWriter(tmp_path / "two") as w:
        for ns in ("/fa1", "/fa2"):
            w.add_topic(f"{ns}/x_c", cdr.FLOAT64)
        w.add_topic("/parameter_events", "rcl_interfaces/msg/ParameterEvent")
        for k in range(1, 2001):
            x = -2e-8 + 5e-9 * np.sin(2 * np.pi * 3 * k * 0.005)
            for ns in ("/fa1", "/fa2"):
                w.write(f"{ns}/x_c", cdr.float64(x), k * 5_000_000)
            if k == 600:
                w.write(
                    "/parameter_events",
                    parameter_event_cdr(k * 5_000_000, "/fa2/sim_node", changed={"v_u": 2e-6}),
                    k * 5_000_000,
                )
            if k == 1000:
                w.write(
                    "/parameter_events",
                    parameter_event_cdr(k * 5_000_000, "/fa1/sim_node", changed={"v_u": 1e-6}),
                    k * 5_000_000,
                )
    for ns, cut in (("/fa1", 5.0), ("/fa2", 3.0)):
        doc = cli_json(capsys, tmp_path / "two", "--topic", f"x_c={ns}/x_c", "--no-predict")
        assert [s["start"] for s in doc["segments"]] == [0.0, pytest.approx(cut, abs=0.01)], ns


def test_json_into_a_closed_pipe_no_traceback(bags):
    """`mc_analyze BAG --json | head -1`: the reader goes away; no traceback."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mc_ros.offline.mc_analyze",
            str(bags["hopf"]),
            "--json",
            "--no-limit-cycle",
            "--no-ensemble",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
        cwd=REPO,
    )
    p.stdout.close()
    _, err = p.communicate(timeout=120)
    assert b"Traceback" not in err and b"BrokenPipe" not in err, err.decode()
