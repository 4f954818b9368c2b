"""Two ROS processes find each other on loopback, with the session's isolation.

The subscriber and the publisher are both child processes (nothing here calls
rclpy in the pytest process).  No fixed sleeps: every wait is on a line from
the child, with a deadline.
"""

import os
import selectors
import signal
import subprocess
import time
import uuid
import xml.etree.ElementTree as ET

import pytest
from conftest import FASTDDS_PROFILE, TEST_DIR

pytestmark = pytest.mark.ros

PROBE = str(TEST_DIR / "ros_probe.py")


def read_line(proc, deadline, expect):
    """Next stdout line of ``proc`` starting with ``expect`` before ``deadline``."""
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    try:
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                pytest.fail(f"timed out waiting for {expect!r} from {proc.args[-3:]}")
            if not sel.select(timeout=left):
                continue
            line = proc.stdout.readline()
            if not line:
                pytest.fail(f"{proc.args[-3:]} exited ({proc.wait()}) before {expect!r}")
            if line.startswith(expect):
                return line.split()
    finally:
        sel.close()


def test_session_isolation_env():
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert 0 <= int(os.environ["ROS_DOMAIN_ID"]) <= 101
    for var in ("FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE"):
        assert os.environ[var] == str(FASTDDS_PROFILE)
    root = ET.parse(FASTDDS_PROFILE).getroot()
    ns = "{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}"
    assert root.find(f'.//{ns}participant[@is_default_profile="true"]') is not None


def test_ros_env_fixture(ros_env):
    import sys

    assert sys.prefix in ros_env["AMENT_PREFIX_PATH"].split(os.pathsep)
    assert ros_env["ROS_DOMAIN_ID"] == os.environ["ROS_DOMAIN_ID"]


def test_subscriber_in_other_process_receives(ros_procs):
    topic = "mc_ros_probe_" + uuid.uuid4().hex[:8]
    pipes = dict(stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    sub = ros_procs([PROBE, "sub", topic, "5"], **pipes)
    read_line(sub, time.monotonic() + 30, "READY")
    pub = ros_procs([PROBE, "pub", topic], **pipes)
    read_line(pub, time.monotonic() + 30, "READY")

    # Discovery plus 5 messages at 50 Hz: ~0.3 s here; generous deadline for slow CI.
    _, count, seconds = read_line(sub, time.monotonic() + 20, "RECEIVED")
    assert int(count) >= 5

    # The short lease from the Fast DDS profile is in force: a publisher that
    # stops announcing (SIGSTOP, so it still exits cleanly afterwards) drops
    # out of the graph in ~2 s; Fast DDS's default lease would take 20 s.
    pub.send_signal(signal.SIGSTOP)
    try:
        _, gone_after = read_line(sub, time.monotonic() + 12, "GONE")
    finally:
        pub.send_signal(signal.SIGCONT)
    assert float(gone_after) < 12

    assert sub.wait(timeout=10) == 0
    stderr = sub.stderr.read()
    assert "XMLPARSER" not in stderr and "XMLPROFILE" not in stderr, stderr
