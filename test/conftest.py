"""Test-session ROS 2 isolation for mc_ros.

Imported by pytest before any test module, so everything below is in the
process environment before anything calls ``rclpy.init()`` and is inherited by
every child process a test starts:

* ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: DDS discovery never leaves
  loopback.
* ``ROS_DOMAIN_ID``: a fresh random id in 0..101 for each pytest session, so
  concurrent test runs on one machine never see each other's nodes.
* ``FASTDDS_DEFAULT_PROFILES_FILE`` / ``FASTRTPS_DEFAULT_PROFILES_FILE``:
  ``test/fastdds_fast_discovery.xml`` (short lease: a stopped or killed peer
  leaves the graph in ~2 s instead of ~20 s; more initial announcements).

Child processes: start them with ``sys.executable`` (the venv's python; the
ROS wheels' bootstrapper has already set LD_LIBRARY_PATH in this environment)
and ``env=ros_env``.  Stop them with SIGINT and wait; the ``ros_procs``
fixture does that for you and escalates only if a child hangs.  Never
SIGKILL a ROS process unless you must: it leaves /dev/shm/fastrtps_* behind.

Markers (registered in pytest.ini) are set in each test file: ``pytestmark = pytest.mark.ros``
for a whole file, ``@pytest.mark.ros`` / ``@pytest.mark.slow`` for one test, ``pytest.param(...,
marks=pytest.mark.slow)`` for one parametrization. ``ros``: the test starts rclpy nodes or ROS
child processes; collection fails if such a test lacks it (:func:`ros_reason`). ``slow``: more
than ~10 s (call or setup) on the reference machine (2 cores, shared), from ``pytest
--durations``. ``make test-fast`` runs ``-m "not ros and not slow"`` (CONTRIBUTING.md).
"""

import ast
import functools
import os
import random
import signal
import subprocess
import sys
from pathlib import Path

import pytest

TEST_DIR = Path(__file__).resolve().parent
REPO_ROOT = TEST_DIR.parent
FASTDDS_PROFILE = TEST_DIR / "fastdds_fast_discovery.xml"

# 0..101 keeps every RTPS port (7400 + 250 * domain + ...) below the Linux
# ephemeral port range.
ROS_DOMAIN_ID = random.SystemRandom().randint(0, 101)

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_DOMAIN_ID"] = str(ROS_DOMAIN_ID)
os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = str(FASTDDS_PROFILE)
os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(FASTDDS_PROFILE)
# Deprecated in Jazzy and conflicting with the range above if a parent set it.
os.environ.pop("ROS_LOCALHOST_ONLY", None)


#: Fixtures that start rclpy nodes or ROS child processes: a test using one needs ``ros``.
ROS_FIXTURES = frozenset({"ros_procs", "probe"})
#: Imported modules that make nodes or ROS processes (rclpy.serialization alone makes none).
ROS_IMPORTS = ("rclpy", "sim_node_harness", "ros_probe")
ROS_IMPORTS_WITHOUT_NODES = ("rclpy.serialization",)


def _runs_ros_module(seq):
    """``[..., "-m", "mc_ros.ros...", ...]``: an argv that runs a ROS program."""
    texts = [e.value if isinstance(e, ast.Constant) else None for e in seq]
    return any(
        a == "-m" and isinstance(b, str) and (b == "mc_ros.ros" or b.startswith("mc_ros.ros."))
        for a, b in zip(texts, texts[1:])
    )


def _names_ros(node):
    """Whether ``node`` (a module's top-level statement or a function) itself imports what
    makes ROS nodes (:data:`ROS_IMPORTS`) or runs a ROS program (an argv ``-m mc_ros.ros...``,
    a path ``.../ros_probe.py``)."""
    for sub in ast.walk(node):
        if isinstance(sub, (ast.List, ast.Tuple)) and _runs_ros_module(sub.elts):
            return True
        if isinstance(sub, ast.Call) and _runs_ros_module(sub.args):
            return True
        if isinstance(sub, ast.Constant) and isinstance(sub.value, str):
            if sub.value.endswith("ros_probe.py"):
                return True
            continue
        if isinstance(sub, ast.Import):
            modules = [a.name for a in sub.names]
        elif isinstance(sub, ast.ImportFrom) and not sub.level:
            modules = [sub.module or ""]
        else:
            continue
        for module in modules:
            without = any(
                module == m or module.startswith(m + ".") for m in ROS_IMPORTS_WITHOUT_NODES
            )
            if module.split(".")[0] in ROS_IMPORTS and not without:
                return True
    return False


@functools.cache
def _ros_names_of_module(path):
    """(whether the module is ROS at its top level, the names of its functions that are):
    a function is ROS if it imports or names ROS itself or calls (by name) a function of the
    module that is -- tests, helpers and fixtures alike."""
    tree = ast.parse(Path(path).read_text(), str(path))
    funcs = {n.name: n for n in tree.body if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))}
    top = any(
        _names_ros(n)
        for n in tree.body
        if not isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))
    )
    calls = {
        name: {
            c.func.id
            for c in ast.walk(f)
            if isinstance(c, ast.Call) and isinstance(c.func, ast.Name) and c.func.id in funcs
        }
        for name, f in funcs.items()
    }
    ros = {name for name, f in funcs.items() if _names_ros(f)}
    grown = True
    while grown:
        more = {name for name, called in calls.items() if called & ros} - ros
        ros |= more
        grown = bool(more)
    return top, frozenset(ros)


def ros_reason(item):
    """Why ``item`` starts rclpy nodes or ROS processes (so needs the ``ros`` marker), or None.

    Cheap and static: the fixtures it uses (:data:`ROS_FIXTURES`, or a fixture of its module
    that is ROS), and what its module and its function import or run (:func:`_names_ros`,
    followed through the module's own functions it calls)."""
    used = set(getattr(item, "fixturenames", ()))
    if used & ROS_FIXTURES:
        return f"uses the fixture {sorted(used & ROS_FIXTURES)[0]}"
    if not str(item.path).endswith(".py"):
        return None
    top, ros_funcs = _ros_names_of_module(str(item.path))
    if top:
        return f"{item.path.name} imports or runs ROS at module level"
    func = getattr(item, "originalname", None) or item.name.split("[")[0]
    if func in ros_funcs:
        return f"{func} imports or runs ROS (itself or through a function it calls)"
    if used & ros_funcs:
        return f"uses the fixture {sorted(used & ros_funcs)[0]}, which imports or runs ROS"
    return None


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Fail the collection if a test that starts ROS lacks the ``ros`` marker (before ``-m``
    deselects anything, so ``make test-fast`` cannot run it by mistake)."""
    missing = []
    for item in items:
        if item.get_closest_marker("ros") is None:
            reason = ros_reason(item)
            if reason:
                missing.append(f"  {item.nodeid}: {reason}")
    if missing:
        raise pytest.UsageError(
            "tests that start ROS without the `ros` marker (add `pytestmark = pytest.mark.ros`"
            " to the file or `@pytest.mark.ros` to the test):\n" + "\n".join(missing)
        )


def pytest_report_header(config):
    return (
        f"ROS_DOMAIN_ID={ROS_DOMAIN_ID} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST "
        f"fastdds profile={FASTDDS_PROFILE.name}"
    )


def _prepend_path(value, entry):
    parts = [p for p in (value or "").split(os.pathsep) if p and p != entry]
    return os.pathsep.join([entry] + parts)


@pytest.fixture
def ros_env():
    """Environment dict for ROS child processes (a fresh copy per test).

    A copy of ``os.environ`` (so it carries the session's domain id,
    LOCALHOST range and Fast DDS profile) with ``sys.prefix`` on
    ``AMENT_PREFIX_PATH``: the venv's ``share/ament_index`` is where the ROS
    wheels register their packages.  Tests may add more prefixes (e.g. a colcon
    install dir) in front.
    """
    env = dict(os.environ)
    env["AMENT_PREFIX_PATH"] = _prepend_path(env.get("AMENT_PREFIX_PATH"), sys.prefix)
    return env


def run_module(*args, check=True, timeout=300):
    """``python -m ARGS...`` with this interpreter, output captured; asserts exit status 0
    (with its stderr) unless ``check=False``."""
    proc = subprocess.run(
        [sys.executable, "-m", *args], capture_output=True, text=True, timeout=timeout
    )
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def stop_process(proc, timeout=10.0):
    """Stop a child the way ROS expects: SIGINT, wait; escalate only if it hangs."""
    if proc.poll() is not None:
        return proc.returncode
    for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        try:
            proc.send_signal(sig)
        except ProcessLookupError:
            break
        try:
            return proc.wait(timeout=wait)
        except subprocess.TimeoutExpired:
            continue
    return proc.wait()


@pytest.fixture
def probe():
    """An rclpy node in the test process (``sim_node_harness.Probe``), closed at teardown."""
    from sim_node_harness import Probe

    p = Probe()
    yield p
    p.close()


@pytest.fixture
def ros_procs(ros_env):
    """Start child processes that are always stopped cleanly at teardown.

    ``proc = ros_procs(['-m', 'mc_ros.something', ...])`` or
    ``ros_procs([path_to_script_py, ...])`` runs ``sys.executable`` with those
    arguments; an argv whose first item is an absolute path to an executable
    that is not a ``.py`` file (e.g. an installed console script) runs as is.
    Keyword arguments go to ``subprocess.Popen`` (default ``env=ros_env``,
    text mode).
    """
    procs = []

    def spawn(args, **kwargs):
        argv = list(args)
        direct = (
            argv
            and os.path.isabs(argv[0])
            and not argv[0].endswith(".py")
            and os.access(argv[0], os.X_OK)
        )
        if not direct:
            argv = [sys.executable] + argv
        kwargs.setdefault("env", ros_env)
        kwargs.setdefault("text", True)
        proc = subprocess.Popen(argv, **kwargs)
        procs.append(proc)
        return proc

    yield spawn
    for proc in reversed(procs):
        stop_process(proc)
        for stream in (proc.stdout, proc.stderr, proc.stdin):
            if stream is not None:
                stream.close()
