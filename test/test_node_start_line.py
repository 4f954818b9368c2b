"""sim_node's start lines name both theories' predictions for the start parameters.

The first line comes at once with the paper's linear analysis (the population model is still
computing off the tick, and the stream does not wait for it); the next line gives the
population model's phase and traction beside the paper's. Both are checked against the two
analyses run here on the default parameters.
"""

from __future__ import annotations

import re

import pytest
from sim_node_harness import NodeProcess

from mc_ros.core.params import load_params
from mc_ros.core.theory import get_theory
from mc_ros.ros.parameters import DEFAULT_STOCHASTIC_PRESET
from mc_ros.util.cli import EXIT_INTERRUPTED  # noqa: E402

pytestmark = pytest.mark.ros


def test_start_lines_name_the_paper_and_the_population_prediction(ros_env):
    p = load_params(DEFAULT_STOCHASTIC_PRESET)[0]
    paper = get_theory("meanfield").analyse(p).phase
    pop = get_theory("population").analyse(p)
    assert pop.fixed_point is not None
    traction = f"{pop.fixed_point['traction']:.6g}"
    node = NodeProcess(ros_env, [])
    try:
        first = node.wait_for_line(r"stochastic model at .*predicted phase", timeout=60)
        assert f"predicted phase {paper} (paper's mean field)" in first, first
        assert re.search(r"population theory: (computing|phase )", first), first
        line = node.wait_for_line(r"start parameters: population theory: phase", timeout=60)
        assert f"phase {pop.phase}, traction {traction} N" in line, (line, pop.phase)
        assert f"paper's mean field: predicted phase {paper}" in line, line
        # on the default the two theories differ: no fixed point in the paper's ODE, a stable
        # state of about -21 pN in the population model
        assert paper == "U" and -25e-12 < float(traction) < -17e-12, (paper, traction)
        assert node.output().count("start parameters:") == 1
        assert node.stop() == EXIT_INTERRUPTED
    finally:
        if node.proc.poll() is None:
            node.stop()
