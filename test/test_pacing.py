"""Steady-clock pacing (mc_ros.sim.pacing): due samples, catch-up cap, overruns, resync, pause."""

import pytest

from mc_ros.sim.pacing import Pacer


def test_follows_wall_time_times_factor():
    p = Pacer(200.0, 1.0)
    p.start(100.0)
    total = 0
    for i in range(1, 101):  # 100 ticks of 10 ms
        n = p.due(100.0 + i * 0.01)
        p.produced(n, 100.0 + i * 0.01)
        total += n
    assert total == 200 and p.overruns == 0 and p.lag_s(101.0) == 0
    assert p.achieved_factor(101.0) == pytest.approx(1.0, rel=0.02)
    p.set_factor(5.0, 101.0)
    n = p.due(101.1)
    assert n == 100  # 0.1 s wall x 5 x 200 Hz


def test_overrun_cap_and_resync():
    p = Pacer(1000.0, 1.0, max_catch_up=0.1, max_lag=1.0)
    p.start(0.0)
    n = p.due(0.5)  # a 0.5 s stall: only 0.1 s of samples at once
    assert n == 100 and p.overruns == 1
    p.produced(n, 0.5)
    assert p.lag_s(0.5) == pytest.approx(0.4)
    n = p.due(2.0)
    p.produced(n, 2.0)  # 1.8 s behind: give up and re-anchor, counted
    assert p.resyncs == 1 and p.lag_s(2.0) == 0 and p.lost_s > 1.0


def test_pause_resume_does_not_catch_up():
    p = Pacer(200.0)
    p.start(0.0)
    for i in range(1, 11):
        p.produced(p.due(i * 0.1), i * 0.1)
    assert p.k_done == 200
    p.pause(1.0)
    assert p.due(5.0) == 0
    p.resume(5.0)
    assert p.due(5.5) == 20 and p.k_done == 200  # capped: 0.1 s of samples per tick


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_factor(bad):
    with pytest.raises(ValueError, match="real_time_factor"):
        Pacer(200.0, bad)
