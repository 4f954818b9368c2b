"""sim_node in real processes: topics, rate, stamps, live parameters, services, recording.

sim_node runs as a child process (its installed entry point when there is one, else
``python -m mc_ros.ros.node``); the subscriber and the parameter/service clients are an rclpy node
in the test process. Every wait is on a condition with a deadline (no fixed sleeps).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import REPO_ROOT
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sim_node_harness import NodeProcess, diag_values
from std_msgs.msg import Float64  # noqa: E402

from mc_ros.bag import read_bag  # noqa: E402
from mc_ros.util.cli import EXIT_INTERRUPTED  # noqa: E402

pytestmark = pytest.mark.ros

FLOAT_TOPICS = ("n_m", "n_c", "x_c", "y", "substrate_displacement")
PERIOD_NS = 5_000_000  # publish_rate 200 Hz


@pytest.fixture
def start_node(ros_env):
    nodes: list[NodeProcess] = []

    def start(*ros_args, **kwargs):
        n = NodeProcess(ros_env, list(ros_args), **kwargs)
        nodes.append(n)
        return n

    yield start
    for n in nodes:
        if n.proc.poll() is None:
            n.stop()


def subscribe_all(probe, ns=""):
    for name in FLOAT_TOPICS:
        probe.subscribe(f"{ns}/{name}", Float64)
    probe.subscribe(f"{ns}/traction", WrenchStamped)
    probe.subscribe("/diagnostics", DiagnosticArray, depth=10)


def stamps_of(probe, topic):
    return np.array(
        [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in probe.received[topic]],
        dtype=np.int64,
    )


def values_of(probe, topic):
    return np.array([m.data for _, m in probe.received[topic]])


def diag_values_of(status) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def diags(probe, node="/sim_node"):
    return [
        diag_values(m)
        for _, m in probe.received.get("/diagnostics", [])
        if m.status and m.status[0].hardware_id == node
    ]


def locate(sub: np.ndarray, full: np.ndarray) -> int:
    """Offset of ``sub`` as a contiguous run in ``full`` (asserting it is one)."""
    nz = np.flatnonzero(sub != 0)
    i0 = int(nz[len(nz) // 2]) if len(nz) else 0
    for cand in np.flatnonzero(full == sub[i0]) - i0:
        if cand >= 0 and np.array_equal(full[cand : cand + len(sub)], sub):
            return int(cand)
    raise AssertionError("received samples are not a contiguous run of the recording")


def one_bag(directory: Path) -> Path:
    bags = [p for p in directory.iterdir() if (p / "metadata.yaml").exists()]
    assert len(bags) == 1, bags
    return bags[0]


def test_streams_rate_stamps_and_recording(probe, start_node, tmp_path):
    node = start_node("-p", "record:=true", "-p", f"record_dir:={tmp_path}")
    subscribe_all(probe)
    node.wait_for_line("recording to")
    probe.spin_until(
        lambda: all(probe.count(f"/{t}") for t in FLOAT_TOPICS + ("traction",)) and diags(probe),
        30,
        "first message on every topic",
    )

    types = probe.topic_types()
    for t in FLOAT_TOPICS:
        assert types[f"/{t}"] == ["std_msgs/msg/Float64"]
    assert types["/traction"] == ["geometry_msgs/msg/WrenchStamped"]
    assert types["/diagnostics"] == ["diagnostic_msgs/msg/DiagnosticArray"]
    assert "/clock" not in types  # real_time_factor 1

    # rate over 3 s of wall time
    start = probe.count("/traction")
    probe.spin_until(lambda: probe.count("/traction") >= start + 601, 20, "600 samples")
    arrivals = [t for t, _ in probe.received["/traction"][start : start + 601]]
    rate = 600 / (arrivals[-1] - arrivals[0])
    assert abs(rate - 200.0) < 0.05 * 200.0, rate

    N_m, N_c, k_s = probe.get_parameters("/sim_node", ["N_m", "N_c", "k_s"])
    for sub in list(probe.node.subscriptions):  # freeze what was received
        probe.node.destroy_subscription(sub)
    stamps = stamps_of(probe, "/traction")
    assert np.all(np.diff(stamps) == PERIOD_NS)  # exactly evenly spaced, nothing lost
    assert all(m.header.frame_id == "substrate" for _, m in probe.received["/traction"])

    assert isinstance(N_m, int) and isinstance(N_c, int) and isinstance(k_s, float)
    n_m, n_c = values_of(probe, "/n_m"), values_of(probe, "/n_c")
    for name in FLOAT_TOPICS:
        assert np.all(np.isfinite(values_of(probe, f"/{name}"))), name
    assert np.all((n_m >= 0) & (n_m <= N_m) & (n_m == np.round(n_m)))
    assert np.all((n_c >= 0) & (n_c <= N_c) & (n_c == np.round(n_c)))
    assert np.all(np.abs(values_of(probe, "/x_c")) < 1e-5)
    fx = np.array([m.wrench.force.x for _, m in probe.received["/traction"]])
    assert np.all(np.isfinite(fx)) and np.all(np.abs(fx) < 1e-9) and np.any(fx != 0)

    d = diags(probe)[-1]
    assert d["overruns"] == "0", d
    for key in (
        "real_time_factor",
        "predicted_phase",
        "predicted_frequency_hz",
        "overruns",
        "recording_path",
    ):
        assert key in d, key
    assert d["real_time_factor"] == "1" and d["predicted_phase"] in ("S", "SS", "US", "U")
    assert d["recording_path"].startswith(str(tmp_path)) and int(d["overruns"]) >= 0

    assert node.stop() == EXIT_INTERRUPTED  # SIGINT: the clean stop, then 130
    out = node.output()
    assert "recording finished" in out, out
    bag_dir = one_bag(tmp_path)
    bag = read_bag(bag_dir)
    assert bag.recovery.complete and not bag.warnings, bag.warnings
    rec = bag["traction"]
    assert np.all(np.diff(rec.log_time_ns) == PERIOD_NS)
    np.testing.assert_array_equal(rec.fields["stamp_ns"], rec.log_time_ns)
    np.testing.assert_allclose(
        bag["substrate_displacement"].values, rec.values / k_s, rtol=1e-12, atol=0
    )
    # the recording holds exactly what was published
    idx = np.searchsorted(rec.log_time_ns, stamps)
    np.testing.assert_array_equal(rec.log_time_ns[idx], stamps)
    np.testing.assert_array_equal(rec.values[idx], fx)
    for name in FLOAT_TOPICS:
        got = values_of(probe, f"/{name}")
        full = bag[name].values
        if np.any(got != 0):
            off = locate(got, full)
            assert off >= 0
    assert bag.mc_ros["model"] == "stochastic" and bag.mc_ros["publish_rate"] == 200.0
    assert bag.mc_ros["parameters"]["N_c"] == N_c
    from mc_ros import __version__
    from mc_ros.core.params import PARAM_SPECS

    assert set(bag.mc_ros["parameters"]) == set(PARAM_SPECS)  # the full parameter set
    assert bag.mc_ros["seed"] == 0 and bag.mc_ros["package_version"] == __version__
    assert bag.mc_ros["topics"]["traction"] == "/traction"

    from rosbags.highlevel import AnyReader

    count = 0
    independent: dict[str, list] = {}
    with AnyReader([bag_dir]) as reader:
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/traction":
                assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == t
                independent.setdefault("traction", []).append(msg.wrench.force.x)
            elif conn.topic.lstrip("/") in FLOAT_TOPICS:
                independent.setdefault(conn.topic.lstrip("/"), []).append(msg.data)
            count += 1
    assert count == bag.message_count
    # rosbags decodes the same samples as our reader, hence the same as were published
    np.testing.assert_array_equal(np.array(independent["traction"])[idx], fx)
    for name in FLOAT_TOPICS:
        np.testing.assert_array_equal(independent[name], bag[name].values)


@pytest.mark.slow
def test_live_parameters_refusals_services(probe, start_node, tmp_path):
    node = start_node("-p", "record:=true", "-p", f"record_dir:={tmp_path}")
    subscribe_all(probe)
    probe.subscribe("/clock", Clock, depth=10, reliable=False)
    probe.spin_until(
        lambda: probe.count("/n_c") >= 20 and probe.count("/traction") >= 20, 30, "streams"
    )
    (n_c_start,) = probe.get_parameters("/sim_node", ["N_c"])

    # --- N_c lowered: takes effect at the next tick, is logged, n_c follows
    res = probe.set_parameters("/sim_node", [("N_c", 1)])
    assert res[0].successful, res[0].reason
    line = node.wait_for_line(r"applied N_c = 1 ")
    i = probe.count("/n_c")
    probe.spin_until(lambda: probe.count("/n_c") >= i + 60, 10, "n_c after the change")
    assert np.all(values_of(probe, "/n_c")[-30:] <= 1), line

    # --- raised again: n_c follows up
    res = probe.set_parameters("/sim_node", [("N_c", 12), ("v_u", 2e-6)])
    assert all(r.successful for r in res), [r.reason for r in res]
    node.wait_for_line(r"applied N_c = 12 .*v_u = 2e-06 m/s|applied v_u = 2e-06 m/s.*N_c = 12")
    probe.spin_until(lambda: values_of(probe, "/n_c").max() > 1, 20, "n_c to rise above 1")

    # --- bad updates: refused with a reason naming the parameter and the allowed range
    before = probe.count("/traction")
    bad = [
        ("N_c", 0),
        ("N_c", 10**7),
        ("N_c", 2.5),
        ("v_u", math.nan),
        ("v_u", math.inf),
        ("v_u", "fast"),
        ("v_u", -1e-6),
        ("omega_a", 0.0),
        ("publish_rate", 500.0),
        ("real_time_factor", 0.0),
        ("model", "meanfield"),
    ]
    for name, value in bad:
        (r,) = probe.set_parameters("/sim_node", [(name, value)])
        assert not r.successful, (name, value)
        assert name in r.reason and ("allowed" in r.reason or "range" in r.reason), r.reason
        assert "\n" not in r.reason
    assert probe.get_parameters("/sim_node", ["N_c", "v_u", "publish_rate"]) == [12, 2e-6, 200.0]
    probe.spin_until(lambda: probe.count("/traction") >= before + 100, 10, "publishing goes on")

    # --- real_time_factor != 1: /clock with the simulated time
    (r,) = probe.set_parameters("/sim_node", [("real_time_factor", 2.0)])
    assert r.successful, r.reason
    probe.spin_until(lambda: probe.count("/clock") >= 30, 15, "/clock")
    clocks = [m.clock.sec * 10**9 + m.clock.nanosec for _, m in probe.received["/clock"]]
    assert np.all(np.diff(clocks) > 0)
    (r,) = probe.set_parameters("/sim_node", [("real_time_factor", 1.0)])
    assert r.successful
    # stamps now run ahead of ROS time, so /clock goes on (use_sim_time stays consistent)
    n_clock = probe.count("/clock")
    probe.spin_until(lambda: probe.count("/clock") >= n_clock + 30, 15, "/clock after factor 1")

    # --- predicted phase follows the live parameters (linear analysis of N_c = 12, v_u = 2e-6)
    from mc_ros.core.model import analyse
    from mc_ros.core.params import PARAM_SPECS, Params

    names = list(PARAM_SPECS)
    live = dict(zip(names, probe.get_parameters("/sim_node", names)))
    expected = analyse(Params.from_mapping(live)).phase
    n_diag = len(diags(probe))
    probe.spin_until(lambda: len(diags(probe)) > n_diag + 1, 5, "diagnostics")
    assert diags(probe)[-1]["predicted_phase"] == expected

    # --- ~/reset: restarts the simulation with the current seed, stamps continue
    from std_srvs.srv import SetBool, Trigger

    (r,) = probe.set_parameters("/sim_node", [("seed", 123)])
    assert r.successful
    node.wait_for_line(r"seed = 123 \(used by the next ~/reset\)")
    n_diag = len(diags(probe))
    probe.spin_until(lambda: len(diags(probe)) > n_diag, 5, "diagnostics")
    sim_t_before = float(diags(probe)[-1]["simulated_time_s"])
    resp = probe.call(Trigger, "/sim_node/reset", Trigger.Request())
    assert resp.success and "seed 123" in resp.message
    k_reset = int(resp.message.split("sample k = ")[1].split()[0])
    n_diag = len(diags(probe))
    probe.spin_until(lambda: len(diags(probe)) > n_diag, 5, "diagnostics after reset")
    assert float(diags(probe)[-1]["simulated_time_s"]) < min(sim_t_before, 1.5)

    # --- ~/pause: nothing is published while paused; stamps continue after resume
    resp = probe.call(SetBool, "/sim_node/pause", SetBool.Request(data=True))
    assert resp.success
    probe.spin_until(lambda: diags(probe)[-1]["paused"] == "true", 5, "paused diagnostics")
    paused_count = probe.count("/traction")
    n_diag = len(diags(probe))
    probe.spin_until(lambda: len(diags(probe)) > n_diag, 5, "next diagnostics while paused")
    assert probe.count("/traction") == paused_count
    resp = probe.call(SetBool, "/sim_node/pause", SetBool.Request(data=False))
    assert resp.success
    probe.spin_until(lambda: probe.count("/traction") >= paused_count + 50, 10, "resumed")
    stamps = stamps_of(probe, "/traction")
    assert np.all(np.diff(stamps) == PERIOD_NS)  # across N_c, rtf, reset, pause

    assert node.stop() == EXIT_INTERRUPTED
    bag = read_bag(one_bag(tmp_path))
    assert bag.recovery.complete
    changes = [(c.name, c.value) for c in bag.parameter_changes]
    assert changes == [
        ("N_c", 1),
        ("N_c", 12),
        ("v_u", 2e-6),
        ("real_time_factor", 2.0),
        ("real_time_factor", 1.0),
        ("seed", 123),
    ], changes
    t_nc = bag["n_c"].log_time_ns
    c1, c12 = bag.parameter_changes[0].log_time_ns, bag.parameter_changes[1].log_time_ns
    assert c1 in set(t_nc.tolist()) and c12 in set(t_nc.tolist())
    seg = bag["n_c"].values[(t_nc >= c1) & (t_nc < c12)]
    assert len(seg) >= 30 and np.all(seg <= 1)
    assert np.all(bag["n_c"].values[t_nc < c1] <= n_c_start)
    segs = bag.parameter_segments()
    assert [s["parameters"]["N_c"] for s in segs] == [n_c_start, 1, 12]
    assert np.all(np.diff(bag["traction"].log_time_ns) == PERIOD_NS)
    for name in FLOAT_TOPICS + ("traction",):  # N_c = 1 and the rest: never NaN/inf
        assert np.all(np.isfinite(bag[name].values)), name
    assert "/clock" in bag.topics and len(bag["/clock"]) >= 30
    # from the reset on, the node streams exactly the kernel's realisation for seed 123 with the
    # live parameters (pause and tick batching change nothing)
    from mc_ros.sim import StochasticSimulator

    after = bag["traction"].log_time_ns >= bag.mc_ros["stamp_origin_ns"] + k_reset * PERIOD_NS
    assert after.sum() >= 100
    offline = StochasticSimulator(Params.from_mapping(live), seed=123, sample_period=0.005)
    ref = offline.advance_samples(int(after.sum()))
    np.testing.assert_array_equal(bag["traction"].values[after], ref.traction)
    np.testing.assert_array_equal(bag["n_c"].values[after], ref.n_c)
    # the reset is in the recording (an mc_ros.reset metadata record) and cuts the analysis
    (reset,) = bag.resets
    assert (reset.k, reset.seed, reset.node) == (k_reset, 123, "/sim_node")
    assert reset.log_time_ns == bag["traction"].log_time_ns[after][0]
    from mc_ros.offline.analysis import analyze, load_recording

    rec = load_recording(one_bag(tmp_path))
    assert rec.resets == [pytest.approx((reset.log_time_ns - rec.origin_ns) / 1e9)]
    segs = analyze(rec, predict_=False).to_json()["segments"]
    assert [s["reset"] for s in segs].count(True) == 1
    from rosbags.highlevel import AnyReader  # an independent reader still reads the file

    with AnyReader([one_bag(tmp_path)]) as reader:
        assert sum(1 for _ in reader.messages()) == bag.message_count
    clock = bag["/clock"]
    np.testing.assert_array_equal(clock.values, clock.log_time_ns)  # the simulated time
    assert set(clock.values.tolist()) <= set(bag["traction"].log_time_ns.tolist())


def zero_crossing_frequency(x: np.ndarray, dt: float) -> float:
    x = x - x.mean()
    up = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    frac = -x[up] / (x[up + 1] - x[up])
    t = (up + frac) * dt
    return (len(t) - 1) / (t[-1] - t[0])


def test_meanfield_preset_namespace_recording_errors(probe, start_node, tmp_path):
    not_a_dir = tmp_path / "file"
    not_a_dir.write_text("x")
    preset = REPO_ROOT / "config" / "meanfield_limit_cycle.yaml"
    node = start_node(
        "--params-file",
        str(preset),
        "-r",
        "__ns:=/fa1",
        "-p",
        "record:=true",
        "-p",
        f"record_dir:={not_a_dir}",
    )
    subscribe_all(probe, ns="/fa1")
    # unwritable directory: clear error on the log and /diagnostics, record back to false
    node.wait_for_line(r"recording stopped: .*file")
    probe.spin_until(
        lambda: probe.count("/fa1/x_c") > 10 and diags(probe, "/fa1/sim_node"),
        30,
        "streams under /fa1",
    )
    types = probe.topic_types()
    assert "/fa1/x_c" in types and "/x_c" not in types and "/fa1/traction" in types
    assert probe.get_parameters("/fa1/sim_node", ["record", "model", "N_c", "v_u"]) == [
        False,
        "meanfield",
        4,
        1.23475e-6,
    ]
    probe.spin_until(
        lambda: diags(probe, "/fa1/sim_node")[-1]["recording_error"],
        5,
        "recording error on /diagnostics",
    )
    d = diags(probe, "/fa1/sim_node")[-1]
    assert d["predicted_phase"] == "US" and abs(float(d["predicted_frequency_hz"]) - 7.07) < 0.1

    # recording into a good directory, live
    res = probe.set_parameters("/fa1/sim_node", [("record_dir", str(tmp_path)), ("record", True)])
    assert all(r.successful for r in res)
    node.wait_for_line("recording to")

    start = probe.count("/fa1/x_c")
    probe.spin_until(lambda: probe.count("/fa1/x_c") >= start + 700, 30, "3.5 s of x_c")
    x = values_of(probe, "/fa1/x_c")[start:]
    f = zero_crossing_frequency(x, 0.005)
    assert abs(f - 7.0) < 0.35, f  # the paper's ~7 Hz limit cycle
    assert np.ptp(x) > 1e-8
    stamps = stamps_of(probe, "/fa1/traction")
    assert np.all(np.diff(stamps) == PERIOD_NS)

    node.proc.send_signal(__import__("signal").SIGTERM)  # SIGTERM also finishes the file
    assert node.proc.wait(timeout=20) == 0
    bag_dir = one_bag(tmp_path)
    bag = read_bag(bag_dir)
    assert bag.recovery.complete
    assert "/fa1/x_c" in bag.topics and bag.mc_ros["model"] == "meanfield"
    assert bag.mc_ros["topics"]["x_c"] == "/fa1/x_c"
    assert bag.mc_ros["parameters"]["v_u"] == 1.23475e-6
    assert abs(zero_crossing_frequency(bag["x_c"].values, 0.005) - 7.0) < 0.35
    from rosbags.highlevel import AnyReader

    with AnyReader([bag_dir]) as reader:
        assert {c.topic for c in reader.connections} >= {"/fa1/x_c", "/fa1/traction"}


def test_cannot_keep_up_is_said_on_diagnostics_and_log(probe, start_node):
    # 200 Hz at 1000 x real time is 200 000 samples per wall second: no machine keeps up
    node = start_node("-p", "real_time_factor:=1000.0")
    probe.subscribe("/diagnostics", DiagnosticArray, depth=10)

    def warned():
        return [
            m.status[0]
            for _, m in probe.received.get("/diagnostics", [])
            if m.status
            and m.status[0].hardware_id == "/sim_node"
            and "cannot keep up" in m.status[0].message
        ]

    probe.spin_until(lambda: warned(), 40, "a 'cannot keep up' status on /diagnostics")
    status = warned()[-1]
    assert status.level == DiagnosticStatus.WARN, status
    d = {kv.key: kv.value for kv in status.values}
    assert d["real_time_factor"] == "1000"
    assert 0 < float(d["achieved_real_time_factor"]) < 0.9 * 1000, d
    assert int(d["overruns"]) > 0, d
    node.wait_for_line(r"WARN.*cannot keep up: achieved real_time_factor", timeout=10)
    assert node.stop() == EXIT_INTERRUPTED


def test_sigkill_leaves_recoverable_bag(start_node, ros_env, tmp_path):
    env = dict(ros_env, FASTDDS_BUILTIN_TRANSPORTS="UDPv4")  # no shared memory left behind
    node = start_node("-p", "record:=true", "-p", f"record_dir:={tmp_path}", env=env)
    node.wait_for_line("recording to", timeout=30)
    bag_dir = one_bag(tmp_path)
    deadline = time.monotonic() + 30
    while True:  # wait until ~2 s are flushed (the writer rewrites metadata.yaml each second)
        meta = yaml.safe_load((bag_dir / "metadata.yaml").read_text())
        if meta["rosbag2_bagfile_information"]["message_count"] >= 6 * 400:
            break
        assert time.monotonic() < deadline, "recording did not progress"
        time.sleep(0.1)
    node.kill()
    bag = read_bag(bag_dir)
    assert bag.truncated and "truncated" in str(bag.recovery)
    n = len(bag["traction"])
    assert n >= 400
    assert np.all(np.diff(bag["traction"].log_time_ns) == PERIOD_NS)
    for name in FLOAT_TOPICS:
        assert len(bag[name]) == n and np.all(np.isfinite(bag[name].values))
    assert bag.mc_ros["model"] == "stochastic"


@pytest.mark.parametrize(
    "args, needle",
    [(["-p", "N_c:=0"], "N_c"), (["-p", "model:=quantum"], "model"), (["-p", "v_u:=fast"], "v_u")],
)
def test_bad_startup_parameters_exit_2(start_node, args, needle):
    node = start_node(*args)
    assert node.proc.wait(timeout=30) == 2
    node._reader.join(timeout=5)
    out = node.output()
    lines = [ln for ln in out.splitlines() if ln.startswith("sim_node:")]
    assert len(lines) == 1 and needle in lines[0], out


@pytest.mark.parametrize(
    "model, extreme",
    [
        # the ODE crawls: minutes per sample
        pytest.param("meanfield", {"Gamma": 1e-30}, marks=pytest.mark.slow),
        ("stochastic", {"k_on": 1e10, "k_off": 1e10}),  # ~1e11 events per simulated second
    ],
)
def test_extreme_parameters_slow_the_stream_never_freeze_the_node(
    probe, start_node, tmp_path, model, extreme
):
    from mc_ros.core.params import Params, load_params

    sane = Params() if model == "meanfield" else load_params("stochastic_cycles")[0]
    args = ["-p", f"model:={model}", "-p", "record:=true", "-p", f"record_dir:={tmp_path}"]
    for name, value in extreme.items():
        args += ["-p", f"{name}:={value!r}"]
    node = start_node(*args)
    subscribe_all(probe)

    def budget_warnings():
        return [
            m.status[0]
            for _, m in probe.received.get("/diagnostics", [])
            if m.status and "compute budget" in m.status[0].message
        ]

    probe.spin_until(lambda: budget_warnings(), 40, "the compute-budget WARN on /diagnostics")
    status = budget_warnings()[0]
    assert status.level == DiagnosticStatus.WARN
    assert int(diag_values_of(status)["budget_exceeded"]) > 0
    node.wait_for_line(r"WARN.*compute budget", timeout=10)
    # the node still answers (a frozen tick would leave this call unanswered)
    res = probe.set_parameters("/sim_node", [(n, getattr(sane, n)) for n in extreme])
    assert all(r.successful for r in res), [r.reason for r in res]
    i = probe.count("/n_m")
    probe.spin_until(lambda: probe.count("/n_m") >= i + 200, 30, "the stream at sane values")
    assert node.stop() == EXIT_INTERRUPTED
    bag = read_bag(one_bag(tmp_path))
    k = np.round((bag["n_m"].log_time_ns - bag["n_m"].log_time_ns[0]) / PERIOD_NS)
    np.testing.assert_array_equal(k, np.arange(len(k)))  # nothing lost, nothing doubled
    assert len(k) >= 200
