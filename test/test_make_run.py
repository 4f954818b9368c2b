"""README's run command: `make run` starts sim_node on its default and another process sees
the streams (the traction of the stochastic default, config/stochastic_cycles.yaml)."""

import math
import os
import shutil
import signal
import subprocess

import pytest
from conftest import REPO_ROOT
from geometry_msgs.msg import WrenchStamped
from sim_node_harness import Probe
from std_msgs.msg import Float64

pytestmark = pytest.mark.ros

VENV_NODE = REPO_ROOT / ".venv" / "bin" / "sim_node"


@pytest.mark.skipif(
    not VENV_NODE.exists() or shutil.which("make") is None,
    reason="make run needs the repository's .venv (made by make test)",
)
def test_make_run_streams_the_default_stochastic_node(ros_env):
    proc = subprocess.Popen(
        ["make", "--no-print-directory", "run"],
        cwd=str(REPO_ROOT),
        env=ros_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    probe = Probe("make_run_probe")
    try:
        probe.subscribe("/traction", WrenchStamped)
        probe.subscribe("/n_c", Float64)
        probe.spin_until(
            lambda: probe.count("/traction") >= 200 and probe.count("/n_c") >= 200,
            timeout=60,
            what="200 traction and n_c samples from make run",
        )
        forces = [m.wrench.force.x for _, m in probe.received["/traction"]]
        assert all(math.isfinite(f) and f <= 0 for f in forces)  # retrograde pull: <= 0 N
        assert max(m.data for _, m in probe.received["/n_c"]) <= 4  # the default's N_c
    finally:
        probe.close()
        try:  # Ctrl-C as a terminal sends it: to the whole process group (make and the node)
            os.killpg(proc.pid, signal.SIGINT)
        except ProcessLookupError:
            pass
        out, _ = proc.communicate(timeout=30)
    assert "SIGINT: shutting down" in out, out
