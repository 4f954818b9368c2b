"""sim_node under overload: nothing grows without a bound, nothing stops the services.

* The population analysis (sim_node's background prediction) refuses grids beyond its budget
  in one line ("exceeds the grid") instead of allocating until memory runs out (f_s = 1e12 N
  built a motor grid of 6e23 lattice blocks), keeps its operator cache bounded, and runs in a
  worker process with a time and a memory budget, the latest parameters winning.
* A molecule whose events recur faster than the stochastic kernel can stream (sigma = 1e-300:
  1e294 steps per second, the stream stopped) is refused with a reason, live and at start.
* The watchdog reports a stuck tick on /diagnostics (ERROR) while the parameter services, in
  their own callback group, keep answering.
* The short overload corpus (bench/bench_corpus.py --short) against one sim_node child process
  with a memory ceiling (RLIMIT_DATA and an RSS watchdog that kills the node's session).
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import pytest
from conftest import REPO_ROOT

from mc_ros.core.population import analyse
from mc_ros.core.population import operators as pop_operators
from mc_ros.core.population.background import BackgroundAnalysis
from mc_ros.ros.parameters import model_defaults
from mc_ros.ros.watchdog import Watchdog
from mc_ros.sim.stochastic import MAX_MOLECULE_RATE, too_fast

BASE = model_defaults("stochastic")


# --- the population analysis: bounded grids, cache, worker ------------------------------------
@pytest.mark.parametrize(
    "change, names",
    [
        ({"f_s": 1e12}, "f_s/kappa_m"),
        ({"kappa_m": 1e-300}, "f_s/kappa_m"),
        ({"sigma": 1e-300}, "v_u/omega_d0"),
        ({"f_d": 5e-324}, "v_u/omega_d0"),
    ],
)
def test_population_grid_beyond_its_budget_is_refused_at_once(change, names):
    t0 = time.monotonic()
    res = analyse(BASE.replace(**change))
    assert time.monotonic() - t0 < 5.0
    assert res["phase"] == "NFP" and res["fixed_point"] is None
    assert res["error"].startswith(names) and "exceeds the grid" in res["error"], res["error"]


def test_population_operator_cache_is_bounded(monkeypatch):
    """The block layout follows each velocity's boundary layer: one analysis makes dozens of
    keys; the least recently used go beyond CACHE_SIZE."""
    monkeypatch.setattr(pop_operators, "CACHE_SIZE", 8)
    pop_operators._CACHE.clear()
    made = []
    original = pop_operators._cached

    def counting(key, make):
        if key not in pop_operators._CACHE:
            made.append(key)
        return original(key, make)

    monkeypatch.setattr(pop_operators, "_cached", counting)
    res = analyse(BASE.replace(v_u=6e-7))
    assert res["fixed_point"] is not None
    assert len(made) > 8 and len(pop_operators._CACHE) == 8
    pop_operators._CACHE.clear()


def _wait_result(bg: BackgroundAnalysis, timeout: float) -> dict:
    deadline = time.monotonic() + timeout
    while bg.result() is None:
        assert time.monotonic() < deadline, "no result of the background analysis"
        time.sleep(0.05)
    res = bg.result()
    assert res is not None
    return res


@pytest.mark.slow
def test_background_analysis_time_budget_and_latest_wins():
    bg = BackgroundAnalysis(time_budget_s=0.3, superseded_grace_s=0.2)
    try:
        slow = BASE.replace(f_s=5e-11)  # a 1800-cell dense eigenvalue survey: seconds
        bg.submit(slow)
        res = _wait_result(bg, 60)
        assert "time budget" in res["error"] and res["phase"] == "NFP", res
        assert bg.values()["predicted_phase_population"] == "NFP"
        pid = bg.worker_pid()
        assert pid is None  # the worker was stopped with the analysis
        bg.time_budget_s = 120.0
        bg.submit(BASE.replace(f_s=5e-11))  # a new request (the same object is done)
        time.sleep(0.5)
        latest = BASE.replace(v_u=6e-7)
        bg.submit(latest)  # supersedes the running one: stopped after the grace
        res = _wait_result(bg, 120)
        assert "error" not in res, res
        assert res["fixed_point"] is not None
        assert bg.stopped >= 2
    finally:
        assert bg.close()
    assert bg.worker_pid() is None


@pytest.mark.slow
def test_background_analysis_memory_budget():
    bg = BackgroundAnalysis(memory_budget_bytes=64 << 20)  # below what numpy/scipy hold
    try:
        bg.submit(BASE)
        res = _wait_result(bg, 120)
        assert res["phase"] == "NFP" and res["fixed_point"] is None
        assert "memory budget" in res["error"] or "process ended" in res["error"], res
    finally:
        bg.close()


# --- the stochastic kernel's reach ----------------------------------------------------------------
def test_molecules_faster_than_the_kernel_can_stream_are_named():
    assert too_fast(BASE) == ""
    assert too_fast(BASE.replace(v_u=1.0)) == ""  # the top of v_u's range: 1.8e8 steps/s
    why = too_fast(BASE.replace(sigma=1e-300))
    assert "v_u / sigma" in why and "sigma = 1e-300" in why and f"{MAX_MOLECULE_RATE:g}" in why
    assert "v_u / sigma = inf" in too_fast(BASE.replace(sigma=5e-324))
    assert "omega_a" in too_fast(BASE.replace(omega_a=1e13, omega_d0=1e13))
    assert too_fast(BASE.replace(k_on=1e10, k_off=1e10)) == ""  # runs slowly (test_node)
    assert "k_on" in too_fast(BASE.replace(k_on=1e300, k_off=1e300))
    assert too_fast(BASE.replace(k_off=0.0)) == ""
    assert too_fast(BASE.replace(omega_a=1.7e308)) == ""  # binds at once, unbinds at omega_d0


# --- the watchdog ---------------------------------------------------------------------------------
def test_watchdog_reports_a_stuck_callback_while_it_lasts():
    reports: list[str] = []
    dog = Watchdog(reports.append, stuck_after=0.2, period=0.05)
    dog.start()
    try:
        with dog.busy("the tick"):
            deadline = time.monotonic() + 10
            while not reports and time.monotonic() < deadline:
                time.sleep(0.02)
            assert reports and "the tick has not returned for" in reports[0], reports
        assert dog.stuck() == ""
        assert dog.stalls().startswith("the tick took ")
        assert dog.stalls() == ""
        n = len(reports)
        with dog.busy("~/reset"):
            pass
        time.sleep(0.2)
        assert len(reports) == n and dog.stalls() == ""
    finally:
        dog.stop()


# --- sim_node -------------------------------------------------------------------------------------
@pytest.mark.ros
def test_unstreamable_sigma_is_refused_live_and_the_stream_goes_on():
    from sim_node_harness import InProcessNode

    live = InProcessNode()
    try:
        live.spin_until(lambda: int(live.values()["samples"]) > 5, 30, "the stream")
        r = live.set("sigma", 1e-300)
        assert not r.successful
        assert r.reason.startswith("sigma = 1e-300 refused: a motor steps at v_u / sigma"), r.reason
        assert live.node.get_parameter("sigma").value == BASE.sigma
        k0 = int(live.values()["samples"])
        live.spin_until(lambda: int(live.values()["samples"]) > k0 + 20, 30, "the stream")
        assert live.set("sigma", 1e-12).successful  # 5e5 steps/s: runs (slowly)
        assert live.set("sigma", BASE.sigma).successful
    finally:
        live.close()


@pytest.mark.ros
def test_unstreamable_start_value_ends_the_node_with_one_line(ros_env):
    from sim_node_harness import NodeProcess

    node = NodeProcess(ros_env, ["-p", "sigma:=1e-300"])
    rc = node.wait(timeout=60)
    out = node.output()
    assert rc == 2, out
    assert "sim_node: error: initial parameters refused: a motor steps at v_u / sigma" in out, out
    assert "Traceback" not in out


@pytest.mark.ros
def test_stuck_tick_is_reported_and_the_parameter_services_answer():
    """A tick that blocks for seconds (a simulator call that does not return): the watchdog
    publishes ERROR naming it, get_parameters and set_parameters answer meanwhile, and the
    next regular /diagnostics says how long it took."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from mc_ros.ros.node import EXECUTOR_THREADS, SimNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=[])
    node = SimNode(context=ctx, namespace="/overload_stuck")
    node.watchdog.stuck_after = 1.0
    release = threading.Event()
    advance = node._sim.advance_samples

    def blocking(n, budget_s=None):  # one call blocks until released
        if not release.is_set():
            release.wait(20)
        return advance(n, budget_s=budget_s)

    ex = MultiThreadedExecutor(num_threads=EXECUTOR_THREADS, context=ctx)
    ex.add_node(node)
    spinning = threading.Event()
    spinning.set()

    def spin():
        while spinning.is_set():
            ex.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    cctx = rclpy.Context()
    rclpy.init(context=cctx, args=[])
    client = rclpy.create_node("overload_client", context=cctx)
    cex = SingleThreadedExecutor(context=cctx)
    cex.add_node(client)
    statuses: list = []
    client.create_subscription(
        DiagnosticArray,
        "/diagnostics",
        lambda m: (
            statuses.append(m.status[0])
            if m.status and m.status[0].hardware_id == "/overload_stuck/sim_node"
            else None
        ),
        10,
    )
    get = client.create_client(GetParameters, "/overload_stuck/sim_node/get_parameters")
    setp = client.create_client(SetParameters, "/overload_stuck/sim_node/set_parameters")

    def spin_until(cond, timeout, what):
        deadline = time.monotonic() + timeout
        while not cond():
            assert time.monotonic() < deadline, f"timed out waiting for {what}"
            cex.spin_once(timeout_sec=0.05)

    try:
        spin_until(lambda: len(statuses) >= 2, 30, "/diagnostics")
        spin_until(get.service_is_ready, 20, "get_parameters")
        node._sim.advance_samples = blocking
        spin_until(
            lambda: any(s.level == DiagnosticStatus.ERROR for s in statuses), 20, "stuck ERROR"
        )
        err = [s for s in statuses if s.level == DiagnosticStatus.ERROR][-1]
        assert err.message.startswith("stuck: the tick has not returned for"), err.message
        for _ in range(3):  # the parameter services answer while the tick is stuck
            t0 = time.monotonic()
            fut = get.call_async(GetParameters.Request(names=["v_u"]))
            spin_until(fut.done, 5, "get_parameters while stuck")
            assert time.monotonic() - t0 < 1.0
            assert fut.result().values[0].double_value == BASE.v_u
        t0 = time.monotonic()
        fut = setp.call_async(
            SetParameters.Request(parameters=[Parameter("v_u", value=6e-7).to_parameter_msg()])
        )
        spin_until(fut.done, 5, "set_parameters while stuck")
        assert time.monotonic() - t0 < 1.0 and fut.result().results[0].successful
        release.set()
        n = len(statuses)
        spin_until(lambda: any("the tick took" in s.message for s in statuses[n:]), 20, "the stall")
        last = [s for s in statuses[n:] if "the tick took" in s.message][-1]
        assert last.level == DiagnosticStatus.ERROR
        assert {kv.key: kv.value for kv in last.values}["stuck"].startswith("the tick took")
    finally:
        release.set()
        spinning.clear()
        spinner.join(10)
        ex.shutdown(timeout_sec=10)
        node.shutdown()
        node.destroy_node()
        client.destroy_node()
        rclpy.try_shutdown(context=ctx)
        rclpy.try_shutdown(context=cctx)


@pytest.mark.ros
@pytest.mark.slow
def test_short_overload_corpus_in_one_node_with_a_memory_ceiling(ros_env):
    """bench_corpus --short: 38 live changes (the values that were expensive or refused
    slowly) against one sim_node whose session is killed above 1 GiB RSS (and capped by
    RLIMIT_DATA): no process above the ceiling, no traceback, every call answered and the
    stream back after each revert. The timing criteria are looser than the bench's (1 s,
    90 %): on the shared 2-core machine the load average reaches 20-27 from other jobs, and
    then any process's CPU share, not the node, sets the rates (bench_corpus.py checks the
    strict ones). The node of a34f51e fails it: killed at 1.2 GB after f_s = 1e12."""
    proc = subprocess.run(
        [
            sys.executable,
            str(REPO_ROOT / "bench" / "bench_corpus.py"),
            "--short",
            "--watch",
            "1.5",
            "--settle",
            "1.5",
            "--rss-limit",
            "1024",
            "--data-limit",
            "3072",
            "--call-limit",
            "5",
            "--rate-fraction",
            "0.25",
        ],
        env=ros_env,
        cwd=str(REPO_ROOT),
        capture_output=True,
        text=True,
        timeout=900,
    )
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-4000:]
    assert "corpus PASS" in out and "tracebacks 0" in out, out[-4000:]
