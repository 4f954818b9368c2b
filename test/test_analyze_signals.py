"""offline/analysis on arrays: statistics, the classification rule, segmentation, JSON schema.

No recordings here (test_analyze.py reads real files); everything runs on numpy arrays through
the notebook API (recording_from_arrays / analyze / signal_stats).
"""

import json
import math

import numpy as np
import pytest

from mc_ros.core.params import Params
from mc_ros.offline.analysis import (
    CLASSES,
    Rule,
    analyze,
    recording_from_arrays,
    segment_bounds,
    signal_stats,
)
from mc_ros.offline.analysis.signals import PUBLIC_KEYS

DT = 0.005
P = Params()  # N_c = 4, v_u = 2 v0


def grid(T):
    return np.arange(1, int(round(T / DT)) + 1) * DT


def run(t, x, **kw):
    """Class and x_c stats of arrays holding only x_c (no prediction: fast)."""
    a = analyze(
        recording_from_arrays(t, {"x_c": x}, params=P),
        predict_=False,
        rule=Rule(transient=0.0),
        **kw,
    )
    s = a.segments[0]
    return s.observed_class, s.stats["x_c"], s


def test_sinusoid_frequency_amplitude_and_stats():
    t = grid(30.0)
    x = -20e-9 + 5e-9 * np.sin(2 * np.pi * 3.3 * t) + 1e-10 * t
    st = signal_stats(t, x)
    assert st.frequency_hz == pytest.approx(3.3, rel=1e-3)
    assert st.amplitude == pytest.approx(5e-9, rel=3e-3)  # sampled peaks: 60 per cycle
    assert st.mean == pytest.approx(-20e-9 + 1.5e-9, rel=1e-3)
    assert st.std == pytest.approx(float(np.std(x)), rel=1e-9)
    assert st.drift_per_s == pytest.approx(1e-10, rel=0.1)
    assert st.prominence > 0.95
    assert st.decay_time_s is None or st.decay_time_s > 30  # does not decay
    assert set(st.public()) == set(PUBLIC_KEYS)
    cls, _, _ = run(t, x)
    assert cls == "sustained_oscillation"


def test_constant_is_steady_and_json_is_finite():
    t = grid(10.0)
    cls, st, seg = run(t, np.full(t.size, -2.5e-8))
    assert cls == "steady"
    assert st.std < 1e-20 and st.amplitude < 1e-20
    json.dumps(seg.to_json(), allow_nan=False)


def test_white_noise_is_noisy_steady():
    rng = np.random.default_rng(1)
    t = grid(30.0)
    for _ in range(3):
        cls, st, _ = run(t, -2e-8 + 1e-9 * rng.normal(size=t.size))
        assert cls == "noisy_steady"
        assert st.decay_time_s < 0.05


def test_decaying_sinusoid():
    t = grid(10.0)
    x = -2e-8 + 5e-9 * np.exp(-0.4 * t) * np.sin(2 * np.pi * 6 * t)
    cls, st, seg = run(t, x)
    assert cls == "decaying_oscillation"
    assert seg.evidence["amplitude_ratio"] < 0.75
    assert st.frequency_hz == pytest.approx(6.0, rel=0.02)


def test_noise_driven_damped_oscillation_vs_coherent():
    """Noise-driven damped oscillations (damping >> f / 5) lose coherence within 5 periods
    -> not sustained; a 7 Hz cycle in white noise stays coherent."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(2)
    t = grid(30.0)
    w = 2 * np.pi * 7
    r = math.exp(-4.0 * DT)  # damping rate 4 /s: coherence exp(-4 * 4 / 7) ~ 0.1
    x = lfilter([1.0], [1, -2 * r * math.cos(w * DT), r * r], rng.normal(size=t.size))
    cls, st, _ = run(t, 1.0 + 0.01 * x)
    assert cls in ("decaying_oscillation", "noisy_steady")
    assert st.coherence is None or st.coherence < 0.4
    y = 1.0 + 0.01 * (np.sin(w * t) + rng.normal(size=t.size))
    cls, st, _ = run(t, y)
    assert cls == "sustained_oscillation" and st.coherence > 0.8


def test_runaway_by_drift_and_by_force_balance():
    t = grid(10.0)
    x = -1e-6 * t - 2e-8 + 1e-9 * np.sin(2 * np.pi * 5 * t)
    cls, _, seg = run(t, x)
    assert cls == "runaway" and "drifts" in seg.evidence["reason"]
    # force balance: clutches carry nothing while the motors pull
    n = t.size
    sig = {
        "x_c": -2e-8 + 1e-10 * np.sin(t),
        "traction": np.full(n, -1e-15),
        "n_m": np.full(n, 2.0),
        "y": np.full(n, 1.6e-8),
    }
    a = analyze(recording_from_arrays(t, sig, params=P), predict_=False)
    assert a.segments[0].observed_class == "runaway"
    assert a.segments[0].evidence["clutch_force_fraction"] < 0.01


def test_snr_needed_for_sustained_oscillation():
    """The documented robustness: a cycle (100+ periods analysed) is classified sustained,
    with its frequency within 1 %, at a power SNR (oscillation variance / noise variance in
    x_c) of 0.3 and more; pure noise of the same variance is not."""
    rng = np.random.default_rng(3)
    t = grid(25.0)
    sig = np.sin(2 * np.pi * 7.04 * t) ** 3  # non-sinusoidal, like the limit cycle
    sig = sig / sig.std()
    for snr in (0.3, 1.0):
        for _ in range(4):
            noise = rng.normal(size=t.size) / math.sqrt(snr)
            cls, st, _ = run(t, -5.0 + sig + noise)
            assert cls == "sustained_oscillation", (snr, st)
            assert st.frequency_hz == pytest.approx(7.04, rel=0.01)
    for _ in range(4):
        cls, _, _ = run(t, -5.0 + rng.normal(size=t.size) / math.sqrt(0.3))
        assert cls == "noisy_steady"


def test_gaps_are_resampled_and_nan_dropped():
    t = grid(20.0)
    x = 3.0 + np.sin(2 * np.pi * 4 * t)
    keep = (t < 8) | (t > 9)  # a paused node: one second missing
    x2 = x.copy()
    x2[5] = np.nan
    st = signal_stats(t[keep], x2[keep])
    assert st.frequency_hz == pytest.approx(4.0, rel=0.01)
    assert math.isfinite(st.mean)


def test_segmentation_rules():
    t = grid(30.0)
    x = np.full(t.size, -2e-8)
    changes = [
        (0.0, {"v_u": 1.0e-6}),  # before the first sample: start parameters
        (10.0, {"v_u": 1.2e-6, "N_c": 10}),  # two at once: one cut
        (15.0, {"N_c": 10}),  # same value again: no cut
        (20.0, {"v_u": 1.5e-6}),
    ]
    rec = recording_from_arrays(t, {"x_c": x}, params=P, changes=changes)
    segs = segment_bounds(rec)
    assert [(s["start"], s["end"]) for s in segs] == [(0.0, 10.0), (10.0, 20.0), (20.0, 30.0)]
    assert segs[0]["parameters"]["v_u"] == 1.0e-6
    assert segs[1]["parameters"]["N_c"] == 10 and segs[1]["changed"] == {"v_u": 1.2e-6, "N_c": 10.0}
    a = analyze(rec, predict_=False)
    assert len(a.segments) == 3
    # samples at the change time belong to the new segment
    assert all(s.data == {} for s in a.segments)


def test_json_schema_exact_keys():
    t = grid(12.0)
    x = -6e-8 + 1.4e-8 * np.sin(2 * np.pi * 7 * t)
    rec = recording_from_arrays(t, {"x_c": x, "n_m": 1.7 + 0 * t}, params=P)
    doc = analyze(rec, limit_cycle=False, ensemble=False).to_json()
    json.dumps(doc, allow_nan=False)
    assert list(doc)[0] == "segments"
    seg = doc["segments"][0]
    for k in ("start", "end", "parameters", "observed", "predicted", "agrees"):
        assert k in seg
    assert set(seg["observed"]["signals"]) == {"n_m", "n_c", "x_c", "y", "traction"}
    assert set(seg["observed"]["signals"]["x_c"]) == set(PUBLIC_KEYS)
    assert seg["observed"]["signals"]["n_c"] is None  # not recorded
    assert seg["observed"]["class"] in CLASSES
    pred = seg["predicted"]
    for k in ("phase", "hopf_distance_v_u", "oscillation_frequency_hz", "limit_cycle"):
        assert k in pred
    assert pred["phase"] == "US"
    # 1.23475 um/s lies below this N_c's Hopf v_u (1.4528 um/s): negative distance
    assert pred["hopf_distance_v_u"] == pytest.approx(1.23475e-6 - 1.452819e-6, rel=1e-4)
    assert isinstance(seg["agrees"], bool)


def test_wild_stamp_does_not_allocate_a_huge_grid():
    """Memory is bounded by the data: one sample stamped ~30000 years later (a corrupt log
    time) would make a uniform grid of 2e14 points; the longest gap-free stretch is analysed."""
    t = np.append(grid(10.0), 1e12)
    x = np.append(3.0 + np.sin(2 * np.pi * 4 * grid(10.0)), 3.0)
    st = signal_stats(t, x)
    assert st.frequency_hz == pytest.approx(4.0, rel=0.01)
    assert st.amplitude == pytest.approx(1.0, rel=0.01)
    # a pause of 3 s in 10 s is still resampled (the grid stays within 4 x the samples)
    keep = (t < 4) | (t > 7)
    assert signal_stats(t[keep][:-1], x[keep][:-1]).frequency_hz == pytest.approx(4.0, rel=0.01)


def test_reset_cuts_a_segment():
    t = grid(30.0)
    x = -6e-8 + 1.4e-8 * np.sin(2 * np.pi * 7 * t)
    rec = recording_from_arrays(
        t,
        {"x_c": x},
        params=P,
        resets=[10.0, 20.0],
        changes=[(20.0, {"N_c": 6.0}), (25.0, {"N_c": 6.0})],
    )
    segs = analyze(rec, predict_=False, limit_cycle=False).to_json()["segments"]
    assert [(s["start"], s["reset"], s["changed"]) for s in segs] == [
        (0.0, False, {}),
        (10.0, True, {}),
        (20.0, True, {"N_c": 6.0}),
    ]
    assert segs[1]["parameters"] == segs[0]["parameters"]
    assert segs[1]["analysed_from"] > 10.0  # its own transient
    # a reset at the start amends the first segment
    rec0 = recording_from_arrays(t, {"x_c": x}, params=P, resets=[0.0])
    (seg,) = analyze(rec0, predict_=False, limit_cycle=False).to_json()["segments"]
    assert seg["reset"] is True


def _red_noise(n, tau, rng):
    from mc_ros.core.stats import red_noise

    return red_noise(n, tau, 1 / 200.0, rng)


def test_few_noisy_cycles_are_not_called_sustained():
    """Red noise over 10 s: the cycle-dependent coherence requirement (Rule.coherence_cycles)
    removes false 'sustained' calls the plain 0.4 threshold makes, and keeps a real one."""
    from mc_ros.offline.analysis import Rule

    rng = np.random.default_rng(2024)
    t = grid(10.0)
    base, now = Rule(coherence_cycles=0.0), Rule()
    calls = {"base": 0, "now": 0}
    for _ in range(60):
        rec = recording_from_arrays(
            t, {"x_c": -6e-8 + 1e-8 * _red_noise(t.size, 0.2, rng)}, params=P
        )
        c_base = analyze(rec, rule=base, predict_=False).segments[0]
        c_now = analyze(rec, rule=now, predict_=False).segments[0]
        calls["base"] += c_base.observed_class == "sustained_oscillation"
        calls["now"] += c_now.observed_class == "sustained_oscillation"
        if c_now.observed_class == "sustained_oscillation":
            assert c_base.observed_class == "sustained_oscillation"  # only ever stricter
        if c_base.observed_class == "sustained_oscillation" != c_now.observed_class:
            assert c_now.observed_class == "noisy_steady"
            assert "too few to tell" in c_now.evidence["reason"]
            cyc = c_now.evidence["cycles"]
            assert c_now.evidence["coherence_needed"] == pytest.approx(3.5 / math.sqrt(cyc))
    assert calls["now"] < calls["base"], calls
    # a real 7 Hz oscillation at SNR 1 in the same length is still found
    x = np.sqrt(2.0) * np.sin(2 * np.pi * 7 * t) + _red_noise(t.size, 0.02, rng)
    rec = recording_from_arrays(t, {"x_c": -6e-8 + 1e-8 * x}, params=P)
    assert analyze(rec, predict_=False).segments[0].observed_class == "sustained_oscillation"


def test_too_few_cycles_for_the_coherence_is_not_called_decaying():
    """Under ~11 periods the coherence over 5 periods cannot be measured: a noisy peak is then
    noisy_steady ("too few to tell"), a clean undamped one sustained, never 'decaying'."""
    t = grid(6.0)  # 1.75 Hz: ~7 cycles after the transient (1.8 s)
    rng = np.random.default_rng(5)
    noisy = -6e-8 + 1e-8 * (np.sin(2 * np.pi * 1.75 * t) + 0.7 * rng.standard_normal(t.size))
    seg = analyze(recording_from_arrays(t, {"x_c": noisy}, params=P), predict_=False).segments[0]
    assert seg.stats["x_c"].coherence is None
    assert seg.observed_class == "noisy_steady" and "too few" in seg.evidence["reason"]
    clean = -6e-8 + 1e-8 * np.sin(2 * np.pi * 1.75 * t)
    seg = analyze(recording_from_arrays(t, {"x_c": clean}, params=P), predict_=False).segments[0]
    assert seg.stats["x_c"].clean and seg.stats["x_c"].coherence is None
    assert seg.observed_class == "sustained_oscillation"


def test_inconclusive_segment_neither_agrees_nor_disagrees():
    """A short noisy oscillation at a point the mean field predicts a limit cycle for: too few
    cycles to tell, so `agrees` is null with an 'inconclusive' note (not a false 'false')."""
    t = grid(6.0)
    rng = np.random.default_rng(5)
    x = -6e-8 + 1e-8 * (np.sin(2 * np.pi * 1.75 * t) + 0.7 * rng.standard_normal(t.size))
    seg = analyze(
        recording_from_arrays(t, {"x_c": x}, params=P), limit_cycle=False, ensemble=False
    ).segments[0]
    assert seg.predicted["phase"] == "US" and seg.observed_class == "noisy_steady"
    assert seg.evidence["inconclusive"] is True
    assert seg.agrees is None and seg.agreement["note"].startswith("inconclusive")
