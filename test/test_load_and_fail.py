"""Load-and-fail cycles: the slip detector, the class, and the two theories beside
the paper's (the population theory, the stochastic ensemble).

The rates of docs/analysis.md are measured by bench/bench_load_and_fail.py over many seeds;
these tests check the same things on a few. The population theory's keys are checked against
the real theory (the registry's ``population``, mc_ros.core.population).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mc_ros.core.params import Params, load_params
from mc_ros.core.stats import red_noise
from mc_ros.offline import mc_analyze as cli
from mc_ros.offline.analysis import Rule, analyze, recording_from_arrays
from mc_ros.offline.analysis.ensemble import ensemble_seeds
from mc_ros.offline.analysis.slips import SLIP_KEYS, detect_slips
from mc_ros.offline.session import record_session

REPO = Path(__file__).resolve().parents[1]
DT = 0.005
ROLES = ("n_m", "n_c", "x_c", "y", "traction")

DEFAULT = load_params("stochastic_cycles")[0]


def kernel(p: Params, seed: int, seconds: float = 20.0):
    from mc_ros.sim import StochasticSimulator

    s = StochasticSimulator(p, seed=seed, sample_period=DT).advance(seconds)
    return s.t, {r: getattr(s, r) for r in ROLES}


def one_segment(t, sig, p, **kw):
    kw.setdefault("ensemble", False)
    return analyze(recording_from_arrays(t, sig, params=p, model="stochastic"), **kw).segments[0]


@pytest.fixture(scope="module")
def default_doc(tmp_path_factory):
    """The default node's 20 s session, analysed by mc_analyze with the ensemble (as a user
    would: sim_node -p record:=true for 20 s, then mc_analyze --json)."""
    d = tmp_path_factory.mktemp("default")
    bag = record_session(d / "bag", DEFAULT, duration=20.0, model="stochastic", seed=11).path
    out = subprocess.run(
        [sys.executable, "-m", "mc_ros.offline.mc_analyze", str(bag), "--json"],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=300,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"),
    )
    assert out.returncode == 0, out.stderr
    return bag, json.loads(out.stdout)


# -- the default node ----------------------------------------------------------------------------


def test_default_node_reads_load_and_fail(default_doc):
    _, doc = default_doc
    (seg,) = doc["segments"]
    obs = seg["observed"]
    assert obs["class"] == "load_and_fail"
    slips = obs["slips"]
    assert set(slips) == set(SLIP_KEYS)
    assert slips["count"] >= 10 and slips["count"] == len(slips["times"])
    assert 0.5 < slips["frequency_hz"] < 3.0
    assert 10e-12 < slips["mean_drop"] < slips["mean_peak"] < 60e-12  # magnitudes [N]
    assert 5e-12 < slips["loading_rate"] < 60e-12  # [N/s]
    assert 0 < slips["period_cv"] < 2
    times = np.array(slips["times"])
    assert np.all(np.diff(times) > 0)
    assert seg["analysed_from"] <= times[0] and times[-1] <= seg["end"]
    assert "load and fail" in obs["evidence"]["reason"]


def test_default_node_mean_field_says_runaway_and_why_it_does_not_apply(default_doc):
    _, doc = default_doc
    (seg,) = doc["segments"]
    pred = seg["predicted"]
    assert pred["fixed_point_exists"] is False and pred["mean_field_class"] == "runaway"
    assert pred["expected_classes"] == ["runaway"]
    assert seg["agrees"] is False
    note = seg["agreement"]["note"]
    assert "no fixed point" in note and "NFP" in note and "does not apply" in note


def test_default_node_agrees_with_the_stochastic_ensemble(default_doc):
    _, doc = default_doc
    (seg,) = doc["segments"]
    ens = seg["predicted_stochastic"]
    assert ens["runs"] >= 4 and ens["runs_finished"] == ens["runs"] and ens["complete"]
    assert ens["duration_s"] == pytest.approx(20.0, abs=DT)
    assert ens["seeds"] == ensemble_seeds(
        seg["parameters"], seg["start"], seg["end"], ens["runs"], recording_seed=11
    )
    assert 11 not in ens["seeds"]
    for q in ("n_m", "n_c", "traction", "slip_frequency_hz"):
        lo, hi = ens[q]["range"]
        assert lo <= ens[q]["mean"] <= hi and ens[q]["n"] == ens["runs"]
    assert ens["classes"].get("load_and_fail", 0) >= ens["runs"] - 1
    assert seg["agrees_stochastic"] is True
    agr = seg["agreement_stochastic"]
    assert agr["class"] is True and agr["frequency"] is True
    assert set(agr["quantities"]) == {"n_m", "n_c", "traction", "slip_frequency_hz"}
    assert agr["note"].startswith("agrees: load_and_fail in")
    assert doc["ensemble"]["enabled"] and doc["ensemble"]["wall_time_s"] <= 10.0 + 2.0


def _finite(o):
    """JSON numbers as mc_analyze writes them: non-finite -> None."""
    if isinstance(o, dict):
        return {k: _finite(v) for k, v in o.items()}
    if isinstance(o, list):
        return [_finite(v) for v in o]
    if isinstance(o, float) and not np.isfinite(o):
        return None
    return o


def test_predicted_population_is_what_mc_stability_prints(default_doc):
    """predicted_population is the document of `mc_stability --theory population --json` at
    the segment's parameters (the node's default here)."""
    _, doc = default_doc
    (seg,) = doc["segments"]
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "mc_ros.offline.mc_stability",
            "--theory",
            "population",
            "--params-file",
            "stochastic_cycles",
            "--json",
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    # plus the linear-noise prediction for the analysed duration (``noise``)
    pop = {k: v for k, v in seg["predicted_population"].items() if k not in ("noise", "noise_note")}
    assert pop == _finite(json.loads(out.stdout))
    noise = seg["predicted_population"]["noise"]
    assert noise["duration_s"] == pytest.approx(seg["end"] - seg["analysed_from"])
    assert noise["readouts"]["traction"]["se_of_mean"] > 0
    assert seg["predicted_population"]["theory"] == "population"
    assert seg["predicted_population"]["coefficients"] is None


def test_default_node_agrees_with_the_population_theory(default_doc):
    _, doc = default_doc
    (seg,) = doc["segments"]
    pop = seg["predicted_population"]
    assert pop["phase"] in ("S", "SS")
    agr = seg["agreement_population"]
    assert seg["agrees_population"] is True, agr["note"]
    assert agr["class"] is True and set(agr["means"]) == {"traction", "n_m", "n_c"}
    tr = agr["means"]["traction"]
    assert tr["predicted"] == pop["fixed_point"]["traction"] and tr["ok"]
    assert "noise-driven" in agr["note"] and "no limit cycle" in agr["note"]


# -- the detector ----------------------------------------------------------------------------------


def test_slips_coincide_with_ruptures_in_n_c():
    """The detector never sees n_c: each slip's drop coincides with a fall of n_c (a clutch
    rupture; a frictional slippage has none, rarely), and every collapse of the clutch count
    (>= 3 to <= 1 within 0.1 s) is a slip."""
    confirmed = total = collapses = caught = 0
    for seed in (21, 22):
        t, sig = kernel(DEFAULT, seed)
        seg = one_segment(t, sig, DEFAULT)
        assert seg.observed_class == "load_and_fail"
        sl = seg.slips
        m = t >= seg.analysed_from
        tt, nc = t[m], sig["n_c"][m]
        falls = tt[1:][np.diff(nc) < 0]
        for a, b in zip(sl.times - sl.fall_times - DT, sl.times):
            confirmed += bool(np.any((falls >= a - 1e-9) & (falls <= b + DT + 1e-9)))
        total += sl.count
        w = int(round(0.1 / DT))
        for i in np.flatnonzero((nc[1:] <= 1) & (nc[:-1] > 1)) + 1:
            if np.max(nc[max(0, i - w) : i]) >= 3:
                collapses += 1
                caught += bool(np.any(np.abs(sl.times - tt[i]) <= 0.1 + DT))
    assert confirmed >= 0.9 * total
    assert caught == collapses


def sawtooth(rng, seconds=20.0, regular=False, noise_ratio=20.0):
    """(t, traction [N], true slip times, which of them are slips by the definition: drops of
    >= 0.2 of the load's 5-95 % range): loading ramps ended by drops of 40-100 % of the load
    (80 % when regular), white noise of std mean drop / noise_ratio."""
    n = int(round(seconds / DT))
    t = np.arange(1, n + 1) * DT
    load, true, drops, L, k = np.zeros(n), [], [], 5e-12, 0
    while k < n:
        m = max(2, int(round((0.7 if regular else rng.gamma(4.0, 0.175)) / DT)))
        ramp = L + (20e-12 if regular else rng.uniform(14e-12, 26e-12)) * DT * np.arange(1, m + 1)
        load[k : k + m] = ramp[: n - k]
        k += m
        frac = 0.8 if regular else rng.uniform(0.4, 1.0)
        L = ramp[-1] * (1 - frac)
        if k < n:
            true.append(t[k])
            drops.append(ramp[-1] * frac)
    v = -(load + 0.7 * 0.7 * 20e-12 / noise_ratio * rng.standard_normal(n))
    lo, hi = np.percentile(load, [5.0, 95.0])
    return t, v, np.array(true), np.array(drops) >= 0.2 * (hi - lo)


def test_synthetic_sawtooth_slips_are_found_where_they_are():
    rng = np.random.default_rng(3)
    rule = Rule()
    for _ in range(3):
        t, v, true, big = sawtooth(rng)
        sl = detect_slips(t, v, rule)
        j = np.clip(np.searchsorted(true, sl.times), 1, true.size - 1)
        err = np.minimum(np.abs(true[j - 1] - sl.times), np.abs(true[j] - sl.times))
        assert np.mean(err <= DT + 1e-9) >= 0.95  # precision: at a true slip, to one sample
        k = np.clip(np.searchsorted(sl.times, true), 1, sl.times.size - 1)
        miss = np.minimum(np.abs(sl.times[k - 1] - true), np.abs(sl.times[k] - true))
        assert np.mean(miss[big] <= DT + 1e-9) >= 0.95  # recall of the slips by definition
        assert np.mean(miss <= DT + 1e-9) >= 0.85  # and of every drop
        assert sl.loading_rate == pytest.approx(20e-12, rel=0.15)


def test_regular_sawtooth_is_load_and_fail_not_sustained_oscillation():
    """A regular sawtooth has a sharp spectral peak; before the load-and-fail step it was a
    sustained oscillation. Now it is load and fail, with its period."""
    t, v, true, _ = sawtooth(np.random.default_rng(4), regular=True)
    sig = {"x_c": v / (2 * DEFAULT.kappa_c), "traction": v}
    rec = recording_from_arrays(t, sig, params=DEFAULT)
    seg = analyze(rec, predict_=False).segments[0]
    assert seg.observed_class == "load_and_fail"
    assert seg.slips.frequency_hz == pytest.approx(1 / 0.7, rel=0.1)
    assert seg.slips.period_cv < 0.05
    before = analyze(rec, predict_=False, rule=Rule(min_slips=10**9)).segments[0]
    assert before.observed_class == "sustained_oscillation"


def test_slip_times_are_seconds_from_the_start_of_the_recording():
    """Two segments (a v_u change at 10 s): the second segment's slips lie after its start,
    in the recording's time; traction missing: kappa_c n_c x_c stands in for it."""
    t, sig = kernel(DEFAULT, 31, 20.0)
    rec = recording_from_arrays(t, sig, params=DEFAULT, changes=[(10.0, {"k_s": 2e-3})])
    a = analyze(rec, predict_=False)
    s0, s1 = a.segments
    assert s1.slips.count and s1.slips.times[0] >= s1.analysed_from >= 10.0
    assert s0.slips.times[-1] < 10.0
    no_tr = recording_from_arrays(
        t, {r: v for r, v in sig.items() if r != "traction"}, params=DEFAULT
    )
    seg = analyze(no_tr, predict_=False).segments[0]
    assert seg.slips.signal == "kappa_c n_c x_c" and seg.observed_class == "load_and_fail"
    only_x = recording_from_arrays(t, {"x_c": sig["x_c"]}, params=DEFAULT)
    doc = analyze(only_x, predict_=False).to_json()
    assert doc["segments"][0]["observed"]["slips"] is None


# -- where there are none ------------------------------------------------------------------------


def test_no_load_and_fail_in_red_noise():
    rng = np.random.default_rng(5)
    t = np.arange(1, 4001) * DT
    for tau in (0.05, 0.2, 0.5):
        for _ in range(3):
            e = red_noise(t.size, tau, DT, rng)
            rec = recording_from_arrays(
                t, {"x_c": -6e-8 + 1e-8 * e, "traction": -2e-11 + 5e-12 * e}, params=Params()
            )
            seg = analyze(rec, predict_=False).segments[0]
            assert seg.observed_class != "load_and_fail"
            assert seg.slips.count == 0


def test_no_load_and_fail_in_table_1_sessions_nor_on_the_mean_field_cycle():
    from mc_ros.sim import MeanFieldSimulator

    p = Params(N_c=10, v_u=Params().v0)
    for seed in (41, 42):
        assert one_segment(*kernel(p, seed), p, predict_=False).observed_class != "load_and_fail"
    lc = load_params("meanfield_limit_cycle")[0]
    s = MeanFieldSimulator(lc, sample_period=DT).advance(20.0)
    rec = recording_from_arrays(
        s.t, {r: getattr(s, r) for r in ROLES}, params=lc, model="meanfield"
    )
    seg = analyze(rec, limit_cycle=False, ensemble=False).segments[0]
    assert seg.observed_class == "sustained_oscillation" and seg.slips.count == 0


# -- the ensemble ----------------------------------------------------------------------------------


def test_ensemble_is_the_same_analysis_of_kernel_runs():
    """predicted_stochastic reproduces: the runs are StochasticSimulator at the segment's
    seeds, analysed as recordings (recording_from_arrays + analyze) with its transient."""
    t, sig = kernel(DEFAULT, 51, 8.0)
    seg = one_segment(t, sig, DEFAULT, ensemble=True, ensemble_runs=4, ensemble_budget_s=60.0)
    ens = seg.predicted_stochastic
    assert ens["runs_finished"] == 4 and len(set(ens["seeds"])) == 4
    rule = Rule(transient=seg.transient_s)
    again = [
        one_segment(*kernel(DEFAULT, s, ens["duration_s"]), DEFAULT, predict_=False, rule=rule)
        for s in ens["seeds"]
    ]
    assert ens["n_m"]["mean"] == pytest.approx(
        np.mean([a.stats["n_m"].mean for a in again]), rel=1e-12
    )
    assert ens["slip_frequency_hz"]["mean"] == pytest.approx(
        np.mean([a.slips.frequency_hz for a in again]), rel=1e-12
    )
    assert sum(ens["classes"].values()) == 4
    assert ens["classes"].get("load_and_fail", 0) == sum(
        a.observed_class == "load_and_fail" for a in again
    )


def test_ensemble_budget_runs_out_and_says_so(capsys, tmp_path):
    bag = record_session(tmp_path / "b", DEFAULT, duration=6.0, model="stochastic", seed=2).path
    assert cli.main([str(bag), "--json", "--ensemble-budget", "0"]) == 0
    doc = json.loads(capsys.readouterr().out)
    (seg,) = doc["segments"]
    ens = seg["predicted_stochastic"]
    assert ens["runs_finished"] == 0 and ens["complete"] is False
    assert "budget ran out" in ens["note"]
    assert seg["agrees_stochastic"] is None and "budget" in seg["agreement_stochastic"]["note"]
    assert doc["ensemble"]["complete"] is False
    assert any("budget" in w for w in doc["warnings"])
    assert cli.main([str(bag), "--json", "--no-ensemble"]) == 0
    seg = json.loads(capsys.readouterr().out)["segments"][0]
    assert seg["predicted_stochastic"] is None and seg["agrees_stochastic"] is None
    assert "--no-ensemble" in seg["agreement_stochastic"]["note"]
    assert seg["observed"]["class"] == "load_and_fail"


def test_bad_ensemble_options_one_line_exit_2(tmp_path, capsys):
    for args in (["--ensemble-budget", "-1"], ["--ensemble-runs", "2"]):
        assert cli.main([str(tmp_path / "nope"), *args]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("mc_analyze: error:")


# -- table and report ------------------------------------------------------------------------------


def test_table_and_report_show_the_three_theories(default_doc, tmp_path, capsys):
    bag, _ = default_doc
    assert cli.main([str(bag), "--report", str(tmp_path / "rep"), "--ensemble-runs", "4"]) == 0
    out = capsys.readouterr().out
    assert "load_and_fail" in out and "slips [Hz]" in out and "pop. phase" in out
    assert "ens. agrees" in out and "stochastic ensemble: 4 runs per segment" in out
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "population phase" in md and "ensemble classes" in md
    assert "![traction](segment_0_traction.png)" in md
    assert (tmp_path / "rep" / "segment_0_traction.png").stat().st_size > 1000
    lines = md.splitlines()
    assert any(ln.startswith("Predicted: phase **U**, mean-field runaway;") for ln in lines)
    assert any(ln.startswith("Population theory:") for ln in lines)
    assert any(ln.startswith("Stochastic ensemble: 4 of 4 runs") for ln in lines)
    assert any(ln.startswith("Slips: ") and "Hz" in ln for ln in lines)
    assert "population boundaries not drawn" not in md
