"""The analysis input: a recorded session (bag directory or bare ``.mcap``) as numpy arrays.

rclpy-free. (Named ``inputs`` rather than ``recording`` so as not to be confused with the bag
layer, :mod:`mc_ros.bag`, which reads and writes the files.)

:func:`load_recording` reads with :func:`mc_ros.bag.read_bag` (ours or any ROS 2 MCAP
with the same topics and types: rosbag2, rosbags, ...), maps topics to the signal roles
(``n_m``, ``n_c``, ``x_c``, ``y``, ``traction``, ``substrate_displacement``), finds the
start parameters (``mc_ros`` metadata record, options, or the defaults; ``parameter_source``
says which) and the model-parameter changes from ``/parameter_events``.

Topic of a role, first match: ``topics={"traction": "/fa1/traction"}`` (``--topic``), the
``mc_ros`` record's topic map, the relative name if it is unambiguous (``x_c`` matches
``/fa1/x_c``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mc_ros.core.params import PARAM_SPECS, ParameterError, Params
from mc_ros.util.errors import McRosError

__all__ = [
    "Recording",
    "Signal",
    "Change",
    "load_recording",
    "recording_from_arrays",
    "resolve_bag_path",
    "ROLES",
    "REQUIRED_ROLES",
    "ROLE_TYPES",
    "RecordingInputError",
]

#: Signal roles analysed, in output order (substrate_displacement = traction / k_s is loaded
#: when present but not analysed separately).
ROLES = ("n_m", "n_c", "x_c", "y", "traction")
ALL_ROLES = ROLES + ("substrate_displacement",)
#: The classification needs x_c; the others are analysed when present.
REQUIRED_ROLES = ("x_c",)
ROLE_TYPES = {
    "n_m": "std_msgs/msg/Float64",
    "n_c": "std_msgs/msg/Float64",
    "x_c": "std_msgs/msg/Float64",
    "y": "std_msgs/msg/Float64",
    "substrate_displacement": "std_msgs/msg/Float64",
    "traction": "geometry_msgs/msg/WrenchStamped",
}
#: Topics sim_node records beside the streams; neither used nor "unknown".
KNOWN_EXTRA = ("/parameter_events", "/diagnostics", "/clock", "/rosout", "/tf", "/tf_static")


class RecordingInputError(McRosError, ValueError):
    """The input cannot be analysed (one line: path and cause)."""


@dataclass
class Signal:
    """One recorded signal: times [s from the start of the recording] and values (SI)."""

    role: str
    topic: str
    t: np.ndarray
    values: np.ndarray

    def __len__(self) -> int:
        return int(self.t.size)


@dataclass
class Change:
    """One model-parameter change taking effect at ``t`` [s from the start of the recording]."""

    t: float
    name: str
    value: float
    node: str = ""


@dataclass
class Recording:
    """A session as arrays. Build with :func:`load_recording` or :func:`recording_from_arrays`."""

    signals: dict[str, Signal]
    start_parameters: dict[str, float]  #: SI, every model parameter
    parameter_source: str  #: recording, recording+options, options, defaults, arrays
    changes: list[Change] = field(default_factory=list)
    path: str | None = None
    origin_ns: int = 0  #: log time [ns] of t = 0 (the start of the recording)
    model: str | None = None  #: "stochastic" / "meanfield" from the mc_ros record
    seed: int | None = None
    sample_period: float | None = None
    topics: dict[str, str] = field(default_factory=dict)  #: role -> topic used
    missing_roles: list[str] = field(default_factory=list)
    unknown_topics: list[str] = field(default_factory=list)
    ignored_changes: list[str] = field(default_factory=list)  #: why some events do not cut
    resets: list[float] = field(default_factory=list)  #: sim_node ~/reset times [s], sorted
    truncated: bool = False
    recovery: str = ""
    bytes_lost: int = 0
    messages: int = 0
    warnings: list[str] = field(default_factory=list)

    @property
    def duration(self) -> float:
        ends = [float(s.t[-1]) for s in self.signals.values() if len(s)]
        return max(ends) if ends else 0.0

    def arrays(self) -> dict[str, np.ndarray]:
        """``{"t": ..., role: values, ...}`` on the time base of x_c (others interpolated
        when their stamps differ)."""
        base = self.signals.get("x_c") or next(iter(self.signals.values()))
        out = {"t": base.t}
        for role, s in self.signals.items():
            if s.t.size == base.t.size and np.array_equal(s.t, base.t):
                out[role] = s.values
            elif s.t.size:
                out[role] = np.interp(base.t, s.t, s.values)
        return out

    def to_dataframe(self):
        """A pandas DataFrame of :meth:`arrays` indexed by t (needs pandas)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError(
                "to_dataframe needs pandas (pip install pandas); "
                "Recording.arrays() gives the same as numpy arrays"
            ) from None
        a = self.arrays()
        t = a.pop("t")
        return pd.DataFrame(a, index=pd.Index(t, name="t"))


def _number(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def _model_value(name: str, v: Any) -> Any:
    """A recorded model-parameter value: a bool for a switch (``compliant_substrate``), else a
    finite number; None if it is neither."""
    if PARAM_SPECS[name].boolean:
        return v if isinstance(v, bool) else None
    return _number(v)


def _start_params(
    recorded: Mapping[str, Any] | None, params: Params | None, overrides: Mapping[str, float] | None
) -> tuple[dict[str, float], str, list[str]]:
    warns: list[str] = []
    base = Params()
    source = "defaults"
    if recorded:
        good = {k: _model_value(k, v) for k, v in recorded.items() if k in PARAM_SPECS}
        good = {k: v for k, v in good.items() if v is not None}
        try:
            base = Params.from_mapping(good, ignore=())
            source = "recording"
        except ParameterError as exc:
            warns.append(f"recorded start parameters unusable ({exc}); using the defaults")
        missing = [k for k in PARAM_SPECS if k not in good]
        if source == "recording" and missing:
            warns.append(f"recorded start parameters lack {', '.join(missing)} (defaults used)")
    if params is not None:
        base = params
        source = "options" if source == "defaults" else "recording+options"
    if overrides:
        base = base.replace(**dict(overrides))
        source = (
            "options"
            if source == "defaults"
            else (source if source.endswith("options") else source + "+options")
        )
    return base.to_dict(), source, warns


def _resolve_role(bag, role: str, remap: Mapping[str, str], meta_topics: Mapping[str, str]):
    """(topic name or None, problem or None)."""
    if role in remap:
        name = remap[role]
        if name in bag.topics:
            return name, None
        if not name.startswith("/") and "/" + name in bag.topics:
            return "/" + name, None
        return None, f"{role}: topic {name!r} (from --topic) is not in the recording"
    cands = []
    if isinstance(meta_topics, Mapping) and isinstance(meta_topics.get(role), str):
        cands.append(meta_topics[role])
    for c in cands:
        if c in bag.topics:
            return c, None
    try:
        return bag.topic(role).name, None
    except KeyError:
        hits = [n for n in bag.topics if n.endswith("/" + role)]
        if len(hits) > 1:
            return None, (
                f"{role}: several candidate topics ({', '.join(hits)}); choose one "
                f"with --topic {role}=NAME"
            )
        return None, None


def resolve_bag_path(path: str | Path) -> tuple[Path, str | None]:
    """(path to read, note): ``x.mcap`` that does not exist but names a bag directory ``x``
    (what ``mc_simulate --out x.mcap`` writes) reads that directory."""
    from mc_ros.bag.reader import bag_directory_for

    return bag_directory_for(path, "reading")


def _first_sample_origin(meta: Mapping[str, Any], origin: int, warnings: list[str]) -> int:
    """The stamp [ns] of the sample before ``first_sample`` of the ``mc_ros`` record (a
    recording started mid-session), else ``origin``; values that give no int64 stamp are
    ignored with a warning."""
    from mc_ros.bag.reader import stamp_origin_ns

    rate = _number(meta.get("publish_rate"))
    first = meta.get("first_sample")
    so, _problem = stamp_origin_ns(meta)  # (the reader has warned about a bad one)
    if not (
        rate
        and isinstance(first, int)
        and not isinstance(first, bool)
        and first > 1
        and so is not None
    ):
        return origin
    from mc_ros.bag.streams import stamp_function

    try:
        stamp = stamp_function(so, rate)(first - 1, 1)[0]
    except (ValueError, ZeroDivisionError, OverflowError):
        stamp = -1
    if not 0 <= stamp < 1 << 63:
        warnings.append(
            f"mc_ros record: first_sample {first} at publish_rate {rate:g} Hz gives "
            "no time stamp; ignored"
        )
        return origin
    return stamp


def load_recording(
    path: str | Path,
    *,
    topics: Mapping[str, str] | None = None,
    params: Params | None = None,
    overrides: Mapping[str, float] | None = None,
    node: str | None = None,
) -> Recording:
    """Read a bag directory or ``.mcap`` file into a :class:`Recording`.

    ``topics``: role -> topic overrides. ``params``/``overrides``: start parameters replacing
    (``params``) or amending (``overrides``) the recorded ones. ``node``: take parameter
    changes from this node only (default: the ``node`` of the ``mc_ros`` record, else nodes
    named ``.../sim_node`` -- several: the one in the namespace of x_c's topic -- else the
    only node that changed model parameters). ``PATH.mcap`` that does not exist but names a
    bag directory ``PATH`` (``mc_simulate --out PATH.mcap``) reads that directory.
    Raises :class:`mc_ros.bag.BagError` (unreadable input) or
    :class:`RecordingInputError` (no x_c).
    """
    from mc_ros.bag import read_bag

    remap = dict(topics or {})
    for role in remap:
        if role not in ALL_ROLES:
            raise RecordingInputError(
                f"--topic {role}=...: unknown signal; known: {', '.join(ALL_ROLES)}"
            )
    path, note = resolve_bag_path(path)
    bag = read_bag(path)
    meta = bag.mc_ros or {}
    warnings = ([note] if note else []) + list(bag.warnings)
    start, source, w = _start_params(bag.parameters, params, overrides)
    warnings += w
    # time origin: the stamp of the sample before the first recorded one (sim_node records
    # started mid-session: mc_ros first_sample), else the reader's origin
    origin = _first_sample_origin(meta, int(bag.origin_ns), warnings)
    signals: dict[str, Signal] = {}
    used: dict[str, str] = {}
    missing: list[str] = []
    problems: list[str] = []
    for role in ALL_ROLES:
        name, problem = _resolve_role(bag, role, remap, meta.get("topics") or {})
        if problem:
            problems.append(problem)
        if name is None:
            if role != "substrate_displacement":
                missing.append(role)
            continue
        td = bag.topics[name]
        want = ROLE_TYPES[role]
        if td.msgtype != want:
            problems.append(f"{name} has type {td.msgtype}, expected {want} for {role}")
            if role != "substrate_displacement":
                missing.append(role)
            continue
        if td.values is None:
            if role != "substrate_displacement":
                missing.append(role)
            continue
        t = (td.log_time_ns - origin) / 1e9
        v = np.asarray(td.values, dtype=float)
        if role == "traction" and "stamp_ns" in td.fields and len(td.fields["stamp_ns"]) == t.size:
            pass  # log time = header stamp for our writers; log time is used throughout
        signals[role] = Signal(role, name, t, v)
        used[role] = name
    warnings += problems
    if "x_c" not in signals:
        have = ", ".join(bag.topics) or "none"
        why = problems + [w for w in bag.warnings if w.endswith("not decoded")]
        raise RecordingInputError(
            f"{bag.path}: required topic x_c (std_msgs/msg/Float64) missing"
            + (f" ({'; '.join(why)})" if why else "")
            + f"; topics in the recording: {have}; remap with --topic x_c=NAME"
        )
    if missing:
        warnings.append("missing topics (not analysed): " + ", ".join(missing))
    unknown = sorted(n for n in bag.topics if n not in used.values() and n not in KNOWN_EXTRA)
    if unknown:
        warnings.append("ignored topics (not analysed): " + ", ".join(unknown))
    if bag.truncated:
        ends = [float(sg.t[-1]) for sg in signals.values() if len(sg)]
        counted = (bag.rosbag2_metadata or {}).get("message_count")
        lost = ""
        if isinstance(counted, int) and counted > bag.message_count:
            lost = (
                f"; metadata.yaml had counted {counted} messages at its last update: "
                f"at least {counted - bag.message_count} lost"
            )
        warnings.append(
            f"truncated recording: data recovered up to t = "
            f"{max(ends) if ends else 0.0:.3f} s (every signal up to "
            f"{min(ends) if ends else 0.0:.3f} s){lost}"
        )
    # -- parameter changes ---------------------------------------------------------------------
    recorded_node = meta.get("node") if isinstance(meta.get("node"), str) else None
    changes, ignored = _changes(bag, origin, node or recorded_node, used.get("x_c"))
    resets = _resets(bag, origin, node)
    return Recording(
        signals=signals,
        start_parameters=start,
        parameter_source=source,
        changes=changes,
        path=str(bag.path),
        origin_ns=origin,
        model=meta.get("model") if isinstance(meta.get("model"), str) else None,
        seed=meta.get("seed") if isinstance(meta.get("seed"), int) else None,
        sample_period=_number(meta.get("sample_period")),
        topics=used,
        missing_roles=missing,
        unknown_topics=unknown,
        ignored_changes=ignored,
        resets=resets,
        truncated=bag.truncated,
        recovery=str(bag.recovery),
        bytes_lost=int(bag.recovery.bytes_lost),
        messages=int(bag.message_count),
        warnings=warnings,
    )


def _resets(bag, origin: int, node: str | None) -> list[float]:
    """Times [s] of the recorded ``~/reset`` calls (of ``node`` only, when given)."""
    want = None if not node else {node, "/" + node.lstrip("/")}
    return sorted(
        (r.log_time_ns - origin) / 1e9
        for r in bag.resets
        if want is None or not r.node or r.node in want
    )


def _changes(
    bag, origin: int, node: str | None, x_topic: str | None = None
) -> tuple[list[Change], list[str]]:
    ignored: list[str] = []
    model_events = [c for c in bag.parameter_changes if c.name in PARAM_SPECS]
    other = sorted({c.name for c in bag.parameter_changes if c.name not in PARAM_SPECS})
    if other:
        ignored.append(f"non-model parameters do not cut: {', '.join(other)}")
    nodes = sorted({c.node for c in model_events})
    if node:
        chosen = {node, "/" + node.lstrip("/")}
    else:
        sim = [n for n in nodes if n.rstrip("/").endswith("sim_node")]
        if len(sim) > 1 and x_topic:
            # several namespaced sim_nodes in one recording: the one publishing the x_c used
            ns = x_topic.rsplit("/", 1)[0]
            same = [n for n in sim if n.rstrip("/").rsplit("/", 1)[0] == ns]
            if same:
                sim = same
            else:
                ignored.append(
                    f"model-parameter events from several sim_nodes "
                    f"({', '.join(sim)}), none in the namespace of {x_topic}: "
                    "all cut; choose one with --node"
                )
        chosen = set(sim) if sim else (set(nodes) if len(nodes) == 1 else set())
        if not sim and len(nodes) > 1:
            ignored.append(
                f"model-parameter events from several nodes ({', '.join(nodes)}) "
                "and none is sim_node: choose one with --node"
            )
    out: list[Change] = []
    for c in model_events:
        if c.node not in chosen:
            continue
        if c.kind == "deleted":
            ignored.append(f"{c.name} deleted at t = {(c.log_time_ns - origin) / 1e9:.3f} s")
            continue
        v = _model_value(c.name, c.value)
        try:
            if v is None:
                raise ParameterError(
                    f"{c.name}: value {c.value!r} is not a "
                    + ("bool" if PARAM_SPECS[c.name].boolean else "number")
                )
            PARAM_SPECS[c.name].check(v)
        except ParameterError as exc:
            ignored.append(f"event at t = {(c.log_time_ns - origin) / 1e9:.3f} s ignored: {exc}")
            continue
        out.append(Change((c.log_time_ns - origin) / 1e9, c.name, v, c.node))
    skipped = sorted({c.node for c in model_events} - chosen)
    if skipped:
        ignored.append(f"parameter events of other nodes ignored: {', '.join(skipped)}")
    return out, ignored


def recording_from_arrays(
    t: np.ndarray,
    signals: Mapping[str, np.ndarray],
    *,
    params: Params | Mapping[str, float] | None = None,
    changes: Iterable[tuple[float, Mapping[str, float]]] = (),
    model: str | None = None,
    resets: Iterable[float] = (),
) -> Recording:
    """A :class:`Recording` from arrays (for notebooks): ``t`` [s], ``signals`` role ->
    values (at least ``x_c``), start ``params`` (default the defaults), ``changes``
    ``[(t_s, {name: value})]`` and ``resets`` (times [s] at which the simulation restarted)."""
    t = np.asarray(t, dtype=float)
    sig = {}
    for role, v in signals.items():
        if role not in ALL_ROLES:
            raise RecordingInputError(f"unknown signal {role!r}; known: {', '.join(ALL_ROLES)}")
        v = np.asarray(v, dtype=float)
        if v.shape != t.shape:
            raise RecordingInputError(
                f"{role}: {v.shape[0] if v.ndim else 0} values for {t.size} times"
            )
        sig[role] = Signal(role, role, t, v)
    if "x_c" not in sig:
        raise RecordingInputError("signals need at least x_c")
    if isinstance(params, Params):
        start = params.to_dict()
    elif params is not None:
        start = Params.from_mapping(dict(params), ignore=()).to_dict()
    else:
        start = Params().to_dict()
    ch = []
    for tc, values in changes:
        for name, value in values.items():
            if name not in PARAM_SPECS:
                raise ParameterError(f"unknown parameter {name!r}")
            ch.append(Change(float(tc), name, PARAM_SPECS[name].check(value)))
    missing = [r for r in ROLES if r not in sig]
    return Recording(
        signals=sig,
        start_parameters=start,
        parameter_source="arrays" if params is not None else "defaults",
        changes=sorted(ch, key=lambda c: c.t),
        model=model,
        resets=sorted(float(r) for r in resets),
        missing_roles=missing,
        topics={r: r for r in sig},
    )
