"""Convergence of the stochastic kernel in its accuracy setting ``max_step``.

The only approximation of the scheme is that the extension-dependent rates are held constant
for at most ``max_step`` (docs/kernel.md). Halving it must leave the stationary means and the
oscillation (load-and-fail cycle) frequency unchanged within their statistical error.
Errors are batch-means standard errors of one long run per setting; the bound is 4 combined
standard errors. Parameters in SI units.
"""

import numpy as np
import pytest

from mc_ros.core.params import Params
from mc_ros.core.stats import cycle_frequency
from mc_ros.sim import DEFAULT_MAX_STEP, StochasticSimulator

T1 = Params()

CASES = {
    # load-and-fail cycles (docs/kernel.md): slow motor kinetics, N_c = 4, v_u = 0.5 um/s
    "cycles": (T1.replace(N_c=4.0, v_u=0.5e-6, omega_a=5.0, omega_d0=5.0), 240.0, 24),
    # the benchmark point: Table 1 with N_c = 10, v_u = v0
    "table1": (T1.replace(N_c=10.0, v_u=T1.v0), 60.0, 20),
}


def _batch_stats(sim, duration, n_batches):
    sim.advance(5.0)
    s = sim.advance(duration)
    m = len(s.t) // n_batches
    rows = []
    for b in range(n_batches):
        sl = slice(b * m, (b + 1) * m)
        tr = s.traction[sl]
        rows.append(
            [
                s.n_m[sl].mean(),
                s.n_c[sl].mean(),
                s.y[sl].mean(),
                tr.mean(),
                cycle_frequency(tr, sim.sample_period),
            ]
        )
    rows = np.array(rows)
    return rows.mean(axis=0), rows.std(axis=0, ddof=1) / np.sqrt(n_batches)


@pytest.mark.parametrize("case", sorted(CASES))
def test_halving_max_step_changes_nothing_measurable(case):
    p, duration, n_batches = CASES[case]
    results = {}
    for max_step in (DEFAULT_MAX_STEP, DEFAULT_MAX_STEP / 2):
        sim = StochasticSimulator(p, seed=2024, max_step=max_step)
        results[max_step] = _batch_stats(sim, duration, n_batches)
    (m1, se1), (m2, se2) = results.values()
    names = ["n_m", "n_c", "y", "traction", "cycle frequency"]
    for i, name in enumerate(names):
        tol = 4.0 * np.hypot(se1[i], se2[i])
        assert abs(m1[i] - m2[i]) <= tol, (
            f"{case}: {name} {m1[i]:.6g} (max_step {DEFAULT_MAX_STEP:g} s) vs {m2[i]:.6g} "
            f"(max_step {DEFAULT_MAX_STEP / 2:g} s), tolerance {tol:.3g}"
        )
    if case == "cycles":
        # the cycles are there to be measured: about 0.4 Hz, a clear sawtooth
        assert 0.2 < m1[4] < 1.0
