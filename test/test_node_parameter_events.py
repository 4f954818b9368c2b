"""sim_node's recorded /parameter_events decode with an independent, strict CDR reader."""

import pytest
from rosbags.highlevel import AnyReader
from sim_node_harness import NodeProcess
from std_msgs.msg import Float64

from mc_ros.util.cli import EXIT_INTERRUPTED  # noqa: E402

pytestmark = pytest.mark.ros


def test_recorded_parameter_events_decode_with_rosbags(ros_env, probe, tmp_path):
    node = NodeProcess(ros_env, ["-p", "record:=true", "-p", f"record_dir:={tmp_path}"])
    try:
        probe.subscribe("/n_c", Float64)
        probe.spin_until(lambda: probe.count("/n_c") >= 20, 30, "streams")
        changes = [("v_u", 7.5e-7), ("N_c", 3), ("frame_id", "fa_1")]
        for name, value in changes:
            (r,) = probe.set_parameters("/sim_node", [(name, value)])
            assert r.successful, r.reason
        n = probe.count("/n_c")
        probe.spin_until(lambda: probe.count("/n_c") >= n + 20, 10, "samples after the changes")
    finally:
        assert node.stop() == EXIT_INTERRUPTED
    (bag,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/parameter_events"]
        events = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]
    got = []
    for ev in events:
        assert ev.node == "/sim_node"
        for p in ev.changed_parameters:
            v = p.value
            got.append(
                (
                    p.name,
                    {1: v.bool_value, 2: v.integer_value, 3: v.double_value, 4: v.string_value}[
                        v.type
                    ],
                )
            )
    assert got == changes
