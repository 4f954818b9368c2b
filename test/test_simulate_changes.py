"""mc_simulate --change: parameter changes mid-run, recorded as sim_node records them."""

import json

import numpy as np
import pytest
from conftest import run_module as run
from rosbags.highlevel import AnyReader


def test_change_across_the_hopf_line_is_recorded_and_analysed(tmp_path):
    bag = tmp_path / "session"
    run(
        "mc_ros.offline.mc_simulate",
        "--model",
        "meanfield",
        "N_c=10",
        "v_u=6e-7",
        "--duration",
        "16",
        "--change",
        "8:v_u=1.2e-6",
        "--out",
        str(bag) + ".mcap",
    )
    # an independent reader sees the parameter event with the new value, at t = 8 s
    with AnyReader([bag]) as reader:
        pe = [c for c in reader.connections if c.topic == "/parameter_events"]
        assert pe
        msgs = [
            (t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages(connections=pe)
        ]
        x = [c for c in reader.connections if c.topic == "/x_c"]
        t_x = np.array([t for _, t, _ in reader.messages(connections=x)])
    assert len(msgs) == 1
    t_ev, ev = msgs[0]
    assert ev.node == "/sim_node"
    assert [(p.name, p.value.double_value) for p in ev.changed_parameters] == [("v_u", 1.2e-6)]
    assert (t_ev - t_x[0]) * 1e-9 == pytest.approx(8.0, abs=0.01)
    # and the analysis cuts there: limit cycle before (US), steady after (SS)
    out = json.loads(run("mc_ros.offline.mc_analyze", str(bag), "--json").stdout)
    segs = out["segments"]
    assert [s["observed"]["class"] for s in segs] == ["sustained_oscillation", "steady"]
    assert [s["predicted"]["phase"] for s in segs] == ["US", "SS"]
    assert all(s["agrees"] for s in segs)


@pytest.mark.slow
def test_change_in_npz_output_and_bad_changes(tmp_path):
    out = tmp_path / "run.npz"
    proc = run(
        "mc_ros.offline.mc_simulate", "--duration", "4", "--change", "2:N_c=2", "--out", str(out)
    )
    assert "N_c = 2" in proc.stdout
    d = np.load(out)
    late = d["t"] > 2.5
    assert d["n_c"][late].max() <= 2  # the clutches beyond N_c = 2 are gone
    for change, fragment in (
        ("9:v_u=1e-6", "outside"),
        ("1:foo=1", "foo"),
        ("1:N_c=-1", "N_c"),
        ("x:v_u=1", "not a number"),
    ):
        proc = run("mc_ros.offline.mc_simulate", "--duration", "4", "--change", change, check=False)
        assert proc.returncode == 2 and fragment in proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1
