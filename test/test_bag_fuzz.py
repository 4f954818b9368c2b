"""Damaged bags fed to the reader and the tools: one line and exit 2, or a partial
result with a warning, within 10 s; never a traceback or a hang.

The corpus is made from the committed fixture ``test/data/sim_node_session`` (copied, never
modified): cut at random offsets (seeded), bytes flipped inside chunks, the header zeroed, empty
and non-MCAP files, ``/dev/zero``, garbage ``metadata.yaml``, a garbage ``mc_ros`` record, and
wrong schemas (payloads of another type under a type's name). In this process every case goes
through ``read_bag``, the analysis input (``load_recording``) and mc_replay's plan
(``build_plan``); then a selection runs through the console scripts as subprocesses, three at
a time, each under a 2 GiB address-space limit (a reader that reads ``/dev/zero`` to its end
fails at once instead of eating the machine's memory).

"Within 10 s" is checked on CPU time (user + system), not wall time: the machine is shared, and
a hang of the kinds seen (reading an endless device, a publish retried in a loop) burns CPU.
A wall-clock guard of 60 s kills a subprocess that hangs asleep.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import struct
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from mc_ros.bag import BagError, BagWriter, read_bag
from mc_ros.bag.mcap_io import MAGIC, OP_CHUNK
from mc_ros.bag.writer import MC_ROS_METADATA

TEST_DIR = Path(__file__).resolve().parent
FIXTURE = TEST_DIR / "data" / "sim_node_session"
CPU_LIMIT_S = 10.0
WALL_GUARD_S = 60.0
ADDRESS_SPACE = 2 << 30


# -- the corpus ----------------------------------------------------------------------------


def _chunks(data: bytes) -> list[tuple[int, int]]:
    """(offset, length) of the top-level chunk records of an MCAP file."""
    out, pos = [], len(MAGIC)
    while pos + 9 <= len(data):
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == OP_CHUNK:
            out.append((pos, 9 + length))
        pos += 9 + length
    return out


def _bag_dir(
    root: Path, name: str, mcap: bytes | None = None, metadata_yaml: bytes | None = None
) -> Path:
    """A copy of the fixture directory, its .mcap and/or metadata.yaml replaced."""
    d = root / name
    shutil.copytree(FIXTURE, d)
    if mcap is not None:
        next(d.glob("*.mcap")).write_bytes(mcap)
    if metadata_yaml is not None:
        (d / "metadata.yaml").write_bytes(metadata_yaml)
    return d


def _file(root: Path, name: str, data: bytes) -> Path:
    f = root / name
    f.write_bytes(data)
    return f


def _rewritten(
    root: Path,
    name: str,
    mc_ros: dict | None = None,
    swap: dict | None = None,
    schema_text: dict | None = None,
) -> Path:
    """The fixture written again with BagWriter: its mc_ros record updated with ``mc_ros``
    (values as given, JSON text), topic payloads replaced by another topic's (``swap``:
    topic -> topic whose bytes it carries), schema texts replaced (``schema_text``)."""
    src = read_bag(FIXTURE, keep_raw=True)
    record = {
        k: v if isinstance(v, str) else json.dumps(v)
        for k, v in src.metadata[MC_ROS_METADATA].items()
    }
    record.update(mc_ros or {})
    swap, schema_text = swap or {}, schema_text or {}
    with BagWriter(root / name, metadata=record) as w:
        for t, td in src.topics.items():
            definition = schema_text.get(t, td.schema_text)
            w.add_topic(t, td.msgtype, definition=definition)
            raw = src[swap.get(t, t)].raw
            assert raw is not None  # keep_raw=True
            datas = list(raw)
            n = min(len(datas), len(td))
            w.write_many(t, datas[:n], td.log_time_ns[:n].tolist())
    return root / name


def corpus(root: Path) -> dict[str, Path]:
    """Every damaged input, by name (the reader must cope with each)."""
    mcap = next(FIXTURE.glob("*.mcap")).read_bytes()
    rng = np.random.default_rng(13)
    cases: dict[str, Path] = {}
    for cut in sorted(rng.integers(1, len(mcap), 24).tolist()) + [8, 9, 40, 200]:
        cases[f"cut_{cut}"] = _file(root, f"cut_{cut}.mcap", mcap[:cut])
    chunks = _chunks(mcap)
    for k in range(12):
        at, length = chunks[int(rng.integers(len(chunks)))]
        bad = bytearray(mcap)
        for i in rng.integers(at + 9, at + length, int(rng.integers(1, 8))).tolist():
            bad[i] ^= int(rng.integers(1, 256))
        cases[f"flip_{k}"] = _bag_dir(root, f"flip_{k}", mcap=bytes(bad))
    cases["zeroed_magic"] = _file(root, "zeroed_magic.mcap", b"\0" * 8 + mcap[8:])
    cases["zeroed_header"] = _file(root, "zeroed_header.mcap", b"\0" * 256 + mcap[256:])
    first_chunk = chunks[0][0]
    cases["zeroed_header_record"] = _file(
        root, "zeroed_header_record.mcap", MAGIC + b"\0" * (first_chunk - 8) + mcap[first_chunk:]
    )
    cases["empty"] = _file(root, "empty.mcap", b"")
    cases["text"] = _file(root, "text.mcap", b"hello, not a bag\n")
    cases["random"] = _file(root, "random.mcap", rng.bytes(5000))
    cases["magic_then_garbage"] = _file(root, "magic_garbage.mcap", MAGIC + rng.bytes(5000))
    cases["dev_zero"] = Path("/dev/zero")
    cases["dev_null"] = Path("/dev/null")
    for name, text in {
        "yaml_not_utf8": b"\xff\xfe\x00garbage\x80\x81",
        "yaml_binary": rng.bytes(300),
        "yaml_invalid": b"rosbag2_bagfile_information: [unclosed\n",
        "yaml_list": b"- 1\n- 2\n",
        "yaml_no_files": b"rosbag2_bagfile_information: {storage_identifier: mcap}\n",
        "yaml_files_not_a_list": b"rosbag2_bagfile_information: {storage_identifier: mcap, "
        b"relative_file_paths: 5}\n",
        "yaml_deep": b"[" * 5000 + b"]" * 5000,
        "yaml_empty": b"",
    }.items():
        cases[name] = _bag_dir(root, name, metadata_yaml=text)
    for name, record in {
        "origin_1e30": {"stamp_origin_ns": "1e30"},
        "origin_int_1e30": {"stamp_origin_ns": str(10**30)},
        "origin_nan": {"stamp_origin_ns": "NaN"},
        "origin_negative": {"stamp_origin_ns": "-5"},
        "origin_text": {"stamp_origin_ns": "soon"},
        "first_sample_huge": {"first_sample": str(10**30)},
        "rate_tiny": {"first_sample": "5", "publish_rate": "1e-300"},
        "node_number": {"node": "5"},
        "parameters_garbage": {"parameters": '{"N_c": "many", "v_u": -1, "k_s": 1e400}'},
        "topics_garbage": {"topics": "[1, 2]", "sample_period": "-3"},
    }.items():
        cases[name] = _rewritten(root, name, mc_ros=record)
    cases["schema_float64_carries_wrench"] = _rewritten(root, "swap_a", swap={"/x_c": "/traction"})
    cases["schema_wrench_carries_float64"] = _rewritten(root, "swap_b", swap={"/traction": "/y"})
    cases["schema_text_garbage"] = _rewritten(
        root,
        "schema_garbage",
        schema_text={
            "/x_c": "this is ] not [ a definition\n",
            "/parameter_events": "float64 data\n",
        },
    )
    return cases


@pytest.fixture(scope="module")
def damaged(tmp_path_factory):
    return corpus(tmp_path_factory.mktemp("damaged"))


# -- in this process ---------------------------------------------------------------------


def _one_line(exc: BaseException) -> str:
    text = str(exc)
    assert text and "\n" not in text, repr(text)
    return text


def _outcome(fn, what: str) -> tuple[str, object]:
    """("error", message) for a one-line error of the tools' kinds, ("ok", result); anything
    else (another exception) fails the test, naming the case."""
    from mc_ros.offline.analysis.inputs import RecordingInputError
    from mc_ros.ros.replay.plan import ReplayError

    t0 = time.process_time()
    try:
        result = fn()
    except (BagError, RecordingInputError, ReplayError) as exc:
        result = ("error", _one_line(exc))
    else:
        result = ("ok", result)
    used = time.process_time() - t0
    assert used < CPU_LIMIT_S, f"{what}: {used:.1f} s of CPU"
    return result


def test_reader_plan_and_analysis_input_on_every_damaged_bag(damaged):
    from mc_ros.offline.analysis import load_recording
    from mc_ros.ros.replay.plan import build_plan

    complete = read_bag(FIXTURE).message_count
    for name, path in damaged.items():
        if path.parent == Path("/dev"):
            continue  # an endless device: in subprocesses only (test_tools_...)
        kind, bag = _outcome(lambda p=path: read_bag(p), f"{name}: read_bag")
        if kind == "ok":
            # a partial result says so; a complete one is the whole fixture
            assert bag.warnings or bag.message_count == complete, name
        kind, rec = _outcome(lambda p=path: load_recording(p), f"{name}: load_recording")
        if kind == "ok":
            assert rec.warnings or rec.messages == complete, name
        kind, plan = _outcome(lambda p=path: build_plan(p), f"{name}: build_plan")
        if kind == "ok":
            assert plan.warnings or plan.skipped or len(plan) == complete, name


def test_wrong_schemas_are_named_not_decoded(damaged):
    from mc_ros.offline.analysis import load_recording
    from mc_ros.ros.replay.plan import build_plan

    bag = read_bag(damaged["schema_float64_carries_wrench"])
    assert bag["/x_c"].values is None
    assert any(
        w.startswith("/x_c: ") and "do not fit std_msgs/msg/Float64" in w for w in bag.warnings
    )
    with pytest.raises(Exception, match="do not fit std_msgs/msg/Float64"):
        load_recording(damaged["schema_float64_carries_wrench"])
    plan = build_plan(damaged["schema_wrench_carries_float64"])
    assert "/traction" not in [t.name for t in plan.tracks]
    assert any(
        s.startswith("/traction [geometry_msgs/msg/WrenchStamped]: payloads do not match")
        for s in plan.skipped
    )


# -- the console scripts, as subprocesses --------------------------------------------------


def _limits() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE, ADDRESS_SPACE))


def run_tool(argv: list[str], env: dict) -> tuple[int, str, float, float]:
    """(exit status, stderr + stdout, CPU seconds, wall seconds) of ``python ARGV``; killed
    after :data:`WALL_GUARD_S` (status -9)."""
    with tempfile.TemporaryFile() as out:
        t0 = time.monotonic()
        p = subprocess.Popen(
            [sys.executable, *argv],
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=env,
            preexec_fn=_limits,
        )
        timer = threading.Timer(WALL_GUARD_S, p.kill)
        timer.start()
        try:
            _pid, status, usage = os.wait4(p.pid, 0)
        finally:
            timer.cancel()
        p.returncode = os.waitstatus_to_exitcode(status)
        wall = time.monotonic() - t0
        out.seek(0)
        text = out.read().decode("utf-8", "replace")
    return p.returncode, text, usage.ru_utime + usage.ru_stime, wall


#: Cases run through the console scripts (the rest are covered in this process).
CLI_CASES = (
    "dev_zero",
    "empty",
    "text",
    "zeroed_header",
    "cut_40",
    "flip_0",
    "yaml_not_utf8",
    "origin_1e30",
    "schema_float64_carries_wrench",
)


def _check_tool_outcome(tool: str, name: str, rc: int, text: str, cpu: float) -> None:
    where = f"{tool} on {name} (exit {rc}, {cpu:.1f} s CPU):\n{text}"
    assert "Traceback" not in text, where
    assert cpu < CPU_LIMIT_S and rc != -9, where
    assert rc in (0, 2), where
    if rc == 2:
        assert len([ln for ln in text.splitlines() if ln.strip()]) == 1, where
        assert text.startswith(f"{tool}: error: "), where
    else:
        assert "warning" in text or "not played" in text or "recovered" in text, where


def _run_cases(tool_argv, env, names, damaged):
    with ThreadPoolExecutor(max_workers=3) as pool:
        runs = {name: pool.submit(run_tool, tool_argv(damaged[name]), env) for name in names}
        return {name: f.result() for name, f in runs.items()}


def test_mc_analyze_on_damaged_bags(damaged, ros_env):
    results = _run_cases(
        lambda p: ["-m", "mc_ros.offline.mc_analyze", str(p), "--no-predict"],
        ros_env,
        CLI_CASES,
        damaged,
    )
    for name, (rc, text, cpu, _wall) in results.items():
        _check_tool_outcome("mc_analyze", name, rc, text, cpu)
    assert results["dev_zero"][0] == 2 and "not an MCAP file" in results["dev_zero"][1]
    assert "mc_repair" in results["cut_40"][1] or results["cut_40"][0] == 2


@pytest.mark.ros
def test_mc_replay_on_damaged_bags(damaged, ros_env):
    results = _run_cases(
        lambda p: ["-m", "mc_ros.ros.replay", str(p), "--rate", "1000", "-q"],
        ros_env,
        CLI_CASES,
        damaged,
    )
    for name, (rc, text, cpu, _wall) in results.items():
        text = "\n".join(
            ln
            for ln in text.splitlines()  # its progress and loop lines
            if "start_ns=" not in ln and "[done]" not in ln
        )
        _check_tool_outcome("mc_replay", name, rc, text, cpu)
    assert "not played: /x_c" in results["schema_float64_carries_wrench"][1]
