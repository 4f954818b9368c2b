"""sim_node under bad and extreme input.

Every value the ranges accept runs (slowly if need be; unless a molecule's events would recur
faster than the stochastic kernel can stream: refused naming the rate) and a degenerate one is
flagged on /diagnostics; a replaced non-finite value raises /diagnostics to WARN naming the
signal; the services answer within 1 s at every accepted real_time_factor and answer a burst of 200;
a second node with the same name is flagged; bad names, ranges, strings, start arguments and a
missing default preset are refused in one line that names what is wrong.

Two kinds of test: SimNode in the test process (:class:`sim_node_harness.InProcessNode`, its
own context, spun by the test: fast enough for hypothesis over the accepted range of every
parameter), and sim_node as a child process where a process is the point (exit status, log
lines, the graph, the latency a client sees). Every wait is on a condition with a deadline.
"""

from __future__ import annotations

import math
import os
import sys
import time

import numpy as np
import pytest
from conftest import REPO_ROOT, TEST_DIR
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sim_node_harness import ChildProcess, InProcessNode, NodeProcess
from std_srvs.srv import SetBool, Trigger  # noqa: E402

from mc_ros.core.params import PARAM_SPECS, Params  # noqa: E402
from mc_ros.ros.parameters import model_entries, unstreamable  # noqa: E402
from mc_ros.util.cli import EXIT_INTERRUPTED  # noqa: E402

pytestmark = pytest.mark.ros

WARN, ERROR = DiagnosticStatus.WARN, DiagnosticStatus.ERROR


def values_of(status) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


# =============================================================================================
# in-process nodes
# =============================================================================================
@pytest.fixture(scope="module")
def stochastic():
    live = InProcessNode()
    yield live
    live.close()


@pytest.fixture(scope="module")
def meanfield():
    live = InProcessNode({"model": "meanfield"})
    yield live
    live.close()


@pytest.fixture
def fresh():
    """A new in-process node per test: ``fresh(overrides)``."""
    nodes = []

    def make(overrides=None):
        nodes.append(InProcessNode(overrides))
        return nodes[-1]

    yield make
    for live in nodes:
        live.close()


#: the node's declarations of the model parameters (types and ranges as declared)
ENTRIES = model_entries(Params())


def accepted(name: str) -> st.SearchStrategy:
    """Every value the node accepts for a model parameter (its declared range; an open end
    of the paper's range stays open)."""
    entry, spec = ENTRIES[name], PARAM_SPECS[name]
    if "int_range" in entry:
        return st.integers(*entry["int_range"])
    if "fp_range" not in entry:  # a switch (compliant_substrate)
        return st.booleans()
    lo, hi = entry["fp_range"]
    return st.floats(
        min_value=lo,
        max_value=hi,
        exclude_min=not spec.min_inclusive,
        allow_nan=False,
        allow_infinity=False,
    )


def edges(name: str) -> list:
    """The ends of the accepted range (5e-324 for an open (0, ...))."""
    entry, spec = ENTRIES[name], PARAM_SPECS[name]
    if "int_range" in entry:
        return list(entry["int_range"])
    if "fp_range" not in entry:
        return [False, True]
    lo, hi = entry["fp_range"]
    return [lo if spec.min_inclusive else math.nextafter(lo, math.inf), hi]


def progressed(live: InProcessNode, k0: int, b0: int) -> bool:
    """Samples computed with the new value, or ticks that used their compute budget on it
    (running slowly), or a simulator failure."""
    v = live.values()
    return (
        int(v["samples"]) >= k0 + 3
        or int(v["budget_exceeded"]) >= b0 + 3
        or bool(v["simulation_error"])
    )


def run_value(live: InProcessNode, name: str, value) -> dict[str, str]:
    """Set ``name = value`` as the SetParameters service does, let the node run with it, set
    the start value back and ~/reset; the /diagnostics values seen while it ran."""
    start = live.node.get_parameter(name).value
    why = unstreamable(live.node.gate.model, live.node.gate.params.replace(**{name: value}))
    r = live.set(name, value)
    if why:  # beyond what the kernel can stream (sigma = 5e-324): refused, the stream goes on
        assert not r.successful and why in r.reason, r.reason
        k0 = int(live.values()["samples"])
        live.spin_until(lambda: int(live.values()["samples"]) >= k0 + 3, 30, "the stream")
        return live.values()
    assert r.successful, r.reason
    v = live.values()
    k0, b0 = int(v["samples"]), int(v["budget_exceeded"])
    live.spin_until(lambda: progressed(live, k0, b0), 30, f"{name} = {value!r} to run")
    seen = live.values()
    assert live.set(name, start).successful
    assert live.call(Trigger, "reset", Trigger.Request()).success
    assert live.values()["simulation_error"] == ""
    return seen


#: the settings every hypothesis test here starts from (each sets its max_examples)
HYPOTHESIS = settings(
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


# --- every accepted value runs --------------------------------------------------------
@pytest.mark.parametrize("name", list(PARAM_SPECS))
def test_stochastic_runs_the_ends_of_every_range(stochastic, name):
    for value in edges(name):
        seen = run_value(stochastic, name, value)
        assert seen["simulation_error"] == "", (name, value, seen["simulation_error"])


@pytest.mark.parametrize("name", list(PARAM_SPECS))
@settings(HYPOTHESIS, max_examples=6)
@given(data=st.data())
def test_stochastic_runs_every_accepted_value(stochastic, name, data):
    value = data.draw(accepted(name), label=name)
    seen = run_value(stochastic, name, value)
    assert seen["simulation_error"] == "", (name, value, seen["simulation_error"])


@pytest.mark.parametrize("name", list(PARAM_SPECS))
@settings(HYPOTHESIS, max_examples=4)
@given(data=st.data())
def test_meanfield_survives_every_accepted_value(meanfield, name, data):
    """The mean-field ODE cannot integrate every float64 extreme (solve_ivp refuses inf/NaN):
    the node runs the value, or reverts it, flags it on /diagnostics naming the parameter and
    goes on (documented in docs/node.md)."""
    value = data.draw(st.one_of(st.sampled_from(edges(name)), accepted(name)), label=name)
    seen = run_value(meanfield, name, value)
    error = seen["simulation_error"]
    assert error == "" or (f"{name} = " in error and "reverted" in error), error
    v = meanfield.values()
    k0 = int(v["samples"])
    meanfield.spin_until(lambda: int(meanfield.values()["samples"]) > k0, 20, "the stream")


@settings(HYPOTHESIS, max_examples=5)
@given(factor=st.floats(0.001, 1000.0))
def test_every_accepted_real_time_factor_runs(stochastic, factor):
    r = stochastic.set("real_time_factor", factor)
    assert r.successful, r.reason
    stochastic.spin_until(
        lambda: stochastic.values()["real_time_factor"] == f"{factor:g}", 10, "the factor applied"
    )
    status = stochastic.next_status()
    assert status.level != ERROR, status.message
    assert values_of(status)["real_time_factor"] == f"{factor:g}"
    assert stochastic.set("real_time_factor", 1.0).successful


@settings(HYPOTHESIS, max_examples=8)
@given(
    seed=st.integers(0, 2**32 - 1),
    frame_id=st.text(st.characters(blacklist_categories=("Cc", "Cs")), max_size=40),
)
def test_every_accepted_seed_and_frame_id_runs(stochastic, seed, frame_id):
    assert stochastic.set("seed", seed).successful
    assert stochastic.set("frame_id", frame_id).successful
    resp = stochastic.call(Trigger, "reset", Trigger.Request())
    assert resp.success and f"seed {seed}" in resp.message
    k0 = int(stochastic.values()["samples"])
    stochastic.spin_until(lambda: int(stochastic.values()["samples"]) >= k0 + 3, 20, "samples")
    assert stochastic.node.get_parameter("frame_id").value == frame_id


@settings(HYPOTHESIS, max_examples=3)
@given(
    publish_rate=st.one_of(st.sampled_from([1.0, 10000.0]), st.floats(1.0, 10000.0)),
    tick_rate=st.one_of(st.sampled_from([1.0, 100.0]), st.floats(1.0, 100.0)),
)
def test_every_accepted_publish_and_tick_rate_runs(fresh, publish_rate, tick_rate):
    live = fresh({"publish_rate": publish_rate, "tick_rate": tick_rate})
    live.spin_until(lambda: int(live.values()["samples"]) >= 1, 30, "the first sample")
    assert live.values()["simulation_error"] == ""


def test_degenerate_parameters_are_flagged(fresh):
    live = fresh()
    assert "degenerate" not in live.next_status().message
    assert live.set("kappa_c", 1e-320).successful  # kappa_c l0 / f is subnormal
    live.spin_until(lambda: live.values()["degenerate_parameters"], 10, "the change applied")
    assert "kappa_c" in live.values()["degenerate_parameters"]
    status = live.next_status()
    assert status.level == WARN and "degenerate parameters: kappa_c" in status.message, status
    assert live.set("kappa_c", 3.144e-5).successful
    live.spin_until(lambda: live.values()["degenerate_parameters"] == "", 10, "sane again")
    assert "degenerate" not in live.next_status().message
    assert live.set("omega_d0", 5e-324).successful  # the linear analysis divides by zero
    live.spin_until(lambda: live.values()["degenerate_parameters"], 10, "the change applied")
    assert "linear analysis" in live.next_status().message


# --- a replaced non-finite value raises WARN naming the signal ------------------------
def test_replaced_non_finite_values_warn_naming_the_signal(fresh):
    live = fresh({"k_s": 5e-324})  # substrate_displacement = traction / k_s overflows

    def warned():
        return [
            s
            for s in (m.status[0] for m in live.diagnostics)
            if "non-finite values replaced by 0" in s.message
        ]

    live.spin_until(warned, 20, "the non-finite WARN")
    status = warned()[-1]
    assert status.level == WARN, status
    assert "substrate_displacement" in status.message.split("replaced by 0")[1], status.message
    v = live.values()
    assert (
        v["non_finite_signals"].startswith("substrate_displacement=")
        and int(v["non_finite_replaced"]) > 0
    ), v


# --- names and exact ranges -----------------------------------------------------------
def test_unknown_and_empty_names_are_refused_naming_them(stochastic):
    for name in ("", "foo"):
        req = SetParameters.Request(parameters=[Parameter(name, value=1.0).to_parameter_msg()])
        (r,) = stochastic.call(SetParameters, "set_parameters", req).results
        assert not r.successful
        assert f"unknown parameter {name!r}" in r.reason and "\n" not in r.reason, r.reason
    names = stochastic.call(
        ListParameters, "list_parameters", ListParameters.Request()
    ).result.names
    assert "" not in names and "foo" not in names


def test_ranges_are_checked_exactly(stochastic, fresh):
    for name, value in (
        ("real_time_factor", 1000.0001),
        ("real_time_factor", 0.0009999999),
        ("real_time_factor", math.nextafter(1000.0, math.inf)),
        ("v_u", 1.0000001),
        ("v_b", math.nextafter(1.0, 2.0)),
    ):
        r = stochastic.set(name, value)
        assert not r.successful, (name, value)
        assert name in r.reason and "allowed" in r.reason, r.reason
    for value in (1000.0, 0.001):
        assert stochastic.set("real_time_factor", value).successful
    assert stochastic.set("real_time_factor", 1.0).successful
    from mc_ros.core.params import ParameterError

    with pytest.raises(ParameterError, match="real_time_factor"):
        fresh({"real_time_factor": 1000.0001})


# --- control characters ---------------------------------------------------------------
def test_control_characters_are_refused(stochastic, fresh):
    for name in ("frame_id", "record_dir"):
        before = stochastic.node.get_parameter(name).value
        for value in ("a\x01b", "a\nb", "tab\there", "del\x7f", "c1\x85"):
            r = stochastic.set(name, value)
            assert not r.successful, (name, value)
            assert name in r.reason and "control character" in r.reason, r.reason
            assert "\n" not in r.reason
        assert stochastic.node.get_parameter(name).value == before
    from mc_ros.core.params import ParameterError

    with pytest.raises(ParameterError, match="frame_id .*control character"):
        fresh({"frame_id": "a\x07b"})


# =============================================================================================
# sim_node processes
# =============================================================================================
@pytest.fixture
def start(ros_env):
    procs: list[ChildProcess] = []

    def spawn(*ros_args, argv=None, **kwargs):
        procs.append(NodeProcess(ros_env, list(ros_args), argv=argv, **kwargs))
        return procs[-1]

    yield spawn
    for p in reversed(procs):
        if p.proc.poll() is None:
            p.stop()


def one_line_exit_2(node: ChildProcess, *needles: str) -> str:
    assert node.wait(timeout=60) == 2, node.output()
    out = node.output().strip()
    assert "Traceback" not in out and len(out.splitlines()) == 1, out
    assert out.startswith("sim_node: ") and all(n in out for n in needles), out
    return out


# --- start arguments ------------------------------------------------------------------
def test_missing_params_file_is_one_line_exit_2(start, tmp_path):
    missing = tmp_path / "missing.yaml"
    one_line_exit_2(start("--params-file", str(missing)), "--params-file", str(missing))


# --- the default preset cannot be found ----------------------------------------------
def test_missing_default_preset_is_said_and_exits(start, ros_env):
    code = (
        "import sys; import mc_ros.ros.parameters as p; "
        "p.DEFAULT_STOCHASTIC_PRESET = 'mc_ros_no_such_preset'; "
        "from mc_ros.ros.node import main; sys.exit(main(sys.argv))"
    )
    env = dict(ros_env, PYTHONPATH=os.pathsep.join([str(REPO_ROOT), ros_env.get("PYTHONPATH", "")]))
    node = start(argv=[sys.executable, "-c", code], env=env)
    one_line_exit_2(node, "default", "'mc_ros_no_such_preset'")


# --- two nodes with the same name (and an unknown parameter at start) --------------
def test_same_name_twice_is_warned_and_unknown_start_parameter(start, probe):
    probe.subscribe("/diagnostics", DiagnosticArray, depth=50)
    a = start()
    a.wait_for_line("predicted phase", timeout=60)
    b = start("-p", "foo:=1.0")
    b.wait_for_line(r"WARN.*ignoring unknown parameter\(s\) given at start: 'foo'", timeout=60)
    for node in (a, b):
        node.wait_for_line(r"WARN.*2 nodes named /sim_node on the graph", timeout=30)

    def flagged():
        return [
            m.status[0]
            for _, m in probe.received.get("/diagnostics", [])
            if m.status and "2 nodes named /sim_node" in m.status[0].message
        ]

    probe.spin_until(flagged, 20, "the duplicate on /diagnostics")
    status = flagged()[-1]
    assert status.level == WARN and values_of(status)["duplicate_nodes"] == "1"
    assert b.stop() == EXIT_INTERRUPTED
    a.wait_for_line(r"no other node named /sim_node on the graph", timeout=30)


# --- a burst of 200 service requests --------------------------------------------------
def test_service_burst_of_200_is_answered(start, probe):
    node = start()
    node.wait_for_line("predicted phase", timeout=60)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    reset = probe.node.create_client(Trigger, "/sim_node/reset", qos_profile=qos)
    pause = probe.node.create_client(SetBool, "/sim_node/pause", qos_profile=qos)
    probe.spin_until(
        lambda: reset.service_is_ready() and pause.service_is_ready(), 30, "the services"
    )
    futures = []
    for i in range(100):
        futures.append(reset.call_async(Trigger.Request()))
        futures.append(pause.call_async(SetBool.Request(data=bool(i % 2))))
    probe.spin_until(lambda: all(f.done() for f in futures), 60, "200 answers")
    assert all(f.result().success for f in futures)
    assert node.proc.poll() is None


# --- services answer within 1 s at every accepted real_time_factor --------------------
#: few events per sample and 10 000 samples per simulated second: the kernel returns huge
#: batches within its compute budget, and the output is what takes the time
CHEAP = ("publish_rate:=10000.0", "N_m:=1", "N_c:=1", "omega_a:=0.001", "k_on:=0.001")


def test_services_answer_within_1_s_at_every_factor(start, probe, ros_env, tmp_path):
    args = [a for kv in CHEAP for a in ("-p", kv)]
    node = start(*args, "-p", "record:=true", "-p", f"record_dir:={tmp_path}")
    node.wait_for_line("recording to", timeout=60)
    streams = ChildProcess([sys.executable, str(TEST_DIR / "ros_probe.py"), "streams"], ros_env)
    try:
        streams.wait_for_match("READY", timeout=60)
        get = probe.node.create_client(GetParameters, "/sim_node/get_parameters")
        put = probe.node.create_client(SetParameters, "/sim_node/set_parameters")
        probe.spin_until(
            lambda: get.service_is_ready() and put.service_is_ready(), 30, "the parameter services"
        )

        def timed(client, request) -> float:
            t = time.monotonic()
            probe.wait_future(client.call_async(request), 30)
            return time.monotonic() - t

        report = []
        for factor in (1000.0, 0.001, 1.0, 1000.0, 31.6, 1.0):
            req = SetParameters.Request(
                parameters=[Parameter("real_time_factor", value=factor).to_parameter_msg()]
            )
            t_set = timed(put, req)
            calls = [timed(get, GetParameters.Request(names=["N_c"])) for _ in range(20)]
            report.append((factor, round(t_set, 3), round(float(np.percentile(calls, 95)), 3)))
        assert all(t_set < 1.0 and p95 < 1.0 for _, t_set, p95 in report), report
        assert node.proc.poll() is None
    finally:
        streams.stop()
