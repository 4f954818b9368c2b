"""mc_analyze reads a recorded compliant_substrate switch: the start value from the
mc_ros record, a live switch on /parameter_events cuts a segment, and the prediction of each
segment uses the substrate."""

import numpy as np

from mc_ros.core.params import Params
from mc_ros.offline.analysis import analyze, load_recording
from mc_ros.offline.schedule import parse_schedule_text
from mc_ros.offline.session import record_session


def test_a_recorded_switch_cuts_a_segment_and_reaches_the_prediction(tmp_path):
    p = Params(N_c=10, v_u=Params().v0, k_s=1e-5)
    schedule = parse_schedule_text(["2:compliant_substrate=true"])
    assert schedule == [(2.0, {"compliant_substrate": True})]
    res = record_session(tmp_path / "bag", p, schedule, duration=4.0, model="meanfield")
    assert res.params_final.compliant_substrate is True
    rec = load_recording(res.path)
    assert rec.start_parameters["compliant_substrate"] is False
    assert [(c.name, c.value) for c in rec.changes] == [("compliant_substrate", True)]
    a = analyze(rec, limit_cycle=False, ensemble=False)
    assert len(a.segments) == 2
    first, second = a.segments
    assert first.parameters["compliant_substrate"] is False
    assert second.parameters["compliant_substrate"] is True
    assert second.changed == {"compliant_substrate": True}
    assert first.predicted is not None and second.predicted is not None
    assert np.isclose(second.start, 2.0 + 0.005, atol=0.006)
