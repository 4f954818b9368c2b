"""sim_node with the compliant substrate: compliant_substrate is a BOOL parameter,
switching it and k_s live is applied from the next sample and recorded on /parameter_events
(as BOOL and DOUBLE), and bad values are refused with a reason."""

import pytest
from rosbags.highlevel import AnyReader
from sim_node_harness import NodeProcess
from std_msgs.msg import Float64

from mc_ros.bag.reader import read_bag
from mc_ros.util.cli import EXIT_INTERRUPTED  # noqa: E402

pytestmark = pytest.mark.ros


def test_switching_the_substrate_live_is_applied_and_recorded(ros_env, probe, tmp_path):
    node = NodeProcess(ros_env, ["-p", "record:=true", "-p", f"record_dir:={tmp_path}"])
    try:
        probe.subscribe("/n_c", Float64)
        probe.spin_until(lambda: probe.count("/n_c") >= 20, 30, "streams")
        assert probe.get_parameters("/sim_node", ["compliant_substrate"]) == [False]
        for name, value, fragment in (
            ("compliant_substrate", 1, "compliant_substrate"),
            ("k_s", -1.0, "k_s"),
            ("k_s", float("nan"), "k_s"),
            ("k_s", float("inf"), "k_s"),
        ):
            (r,) = probe.set_parameters("/sim_node", [(name, value)])
            assert not r.successful and fragment in r.reason, (name, value, r.reason)
        changes = [("compliant_substrate", True), ("k_s", 1.0e-4), ("compliant_substrate", False)]
        for name, value in changes:
            n = probe.count("/n_c")
            (r,) = probe.set_parameters("/sim_node", [(name, value)])
            assert r.successful, r.reason
            probe.spin_until(lambda n=n: probe.count("/n_c") >= n + 20, 10, "samples after it")
        node.wait_for_line(r"applied compliant_substrate = .* from sample k = \d+", 10)
    finally:
        assert node.stop() == EXIT_INTERRUPTED
    (bag,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/parameter_events"]
        events = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]
    got = [
        (p.name, p.value.type, {1: p.value.bool_value, 3: p.value.double_value}[p.value.type])
        for ev in events
        for p in ev.changed_parameters
    ]
    assert got == [
        ("compliant_substrate", 1, True),
        ("k_s", 3, 1.0e-4),
        ("compliant_substrate", 1, False),
    ]
    segs = read_bag(bag).parameter_segments()
    assert [s["parameters"].get("compliant_substrate") for s in segs] == [False, True, True, False]
