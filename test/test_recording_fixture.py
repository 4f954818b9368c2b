"""The reader (mc_ros.read_bag) on the committed sim_node recording
(test/data/sim_node_session), checked against an independent reader (rosbags): every topic,
every log time, every byte, every decoded value, the parameter event and the mc_ros record."""

from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from mc_ros.bag import read_bag

FIXTURE = Path(__file__).resolve().parent / "data" / "sim_node_session"


@pytest.fixture(scope="module")
def both():
    ours = read_bag(FIXTURE, keep_raw=True)
    ref: dict[str, list] = {}
    with AnyReader([FIXTURE]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for c, t, raw in reader.messages():
            msg = reader.deserialize(raw, c.msgtype)  # every topic, /parameter_events too
            ref.setdefault(c.topic, []).append((t, raw, msg))
    return ours, ref, types


def test_topics_counts_times_and_bytes(both):
    ours, ref, types = both
    assert ours.recovery.complete and not ours.truncated and not ours.warnings
    assert set(ours.topics) == set(ref) == set(types)
    assert ours.message_count == sum(len(v) for v in ref.values())
    for name, msgs in ref.items():
        td = ours[name]
        assert td.msgtype == types[name]
        np.testing.assert_array_equal(td.log_time_ns, [t for t, _, _ in msgs])
        assert td.raw == [bytes(raw) for _, raw, _ in msgs], name


def test_decoded_values_match(both):
    ours, ref, _ = both
    for name in ("/n_m", "/n_c", "/x_c", "/y", "/substrate_displacement"):
        np.testing.assert_array_equal(ours[name].values, [m.data for _, _, m in ref[name]])
    tr = ours["/traction"]
    np.testing.assert_array_equal(tr.values, [m.wrench.force.x for _, _, m in ref["/traction"]])
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, _, m in ref["/traction"]]
    np.testing.assert_array_equal(tr.fields["stamp_ns"], stamps)
    # sim_node logs each sample at its header stamp
    np.testing.assert_array_equal(tr.log_time_ns, stamps)
    assert set(tr.fields["frame_id"]) == {m.header.frame_id for _, _, m in ref["/traction"]}


def test_parameter_event_and_metadata_record(both):
    ours, ref, _ = both
    ((t, _, ev),) = ref["/parameter_events"]
    (ch,) = ours.parameter_changes
    assert (ch.log_time_ns, ch.node, ch.kind) == (t, ev.node, "changed")
    (p,) = ev.changed_parameters
    # make_fixture.py doubles v_u of sim_node's default (the stochastic_cycles preset)
    from mc_ros.core.params import load_params

    v_u = load_params("stochastic_cycles")[0].v_u
    assert (ch.name, ch.value) == (p.name, p.value.double_value) == ("v_u", 2 * v_u)
    assert ours.mc_ros["node"] == "/sim_node" and ours.mc_ros["model"] == "stochastic"
    assert ours.parameters["v_u"] == v_u
