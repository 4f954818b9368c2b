"""Read rosbag2 MCAP bags (ours or anyone's) into numpy arrays. No rclpy needed.

:func:`read_bag` takes a bag directory (``metadata.yaml`` + ``.mcap``) or a bare ``.mcap`` file
and scans the MCAP data section record by record, so it needs neither the summary nor the
footer: a file cut short by a killed writer is read up to its last complete record, and the
:class:`Recovery` report says what was lost. Known types are decoded in bulk:

* ``std_msgs/msg/Float64``            -> ``TopicData.values``
* ``geometry_msgs/msg/WrenchStamped`` -> ``TopicData.fields`` (``force_x`` ..., ``stamp_ns``)
  and ``values`` = ``force_x``
* ``rosgraph_msgs/msg/Clock``         -> ``values`` = clock [ns]
* ``rcl_interfaces/msg/ParameterEvent`` -> :attr:`Bag.parameter_changes`

Any other type is decoded on demand from the schema in the file (:meth:`TopicData.messages`,
via mcap_ros2's dynamic decoder). Errors are :class:`~mc_ros.bag.writer.BagError` with one
line naming the path: missing path, empty file, not an MCAP file, a directory without a bag.
The files are located by :mod:`mc_ros.bag.paths` (``metadata.yaml`` or the directory's
``.mcap`` files), their records scanned by :mod:`mc_ros.bag.scan`; :mod:`mc_ros.bag.chunks`
reads the message bytes back for ``lazy_raw``; :mod:`mc_ros.bag.payloads` checks the payloads
of the types decoded in bulk against their CDR size first.

Length: a little over the house limit of ~400 lines since the formatting pass; what is left
is the read itself (the dataclasses it returns and the steps of :func:`read_bag`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mc_ros.bag import cdr
from mc_ros.bag.chunks import LazyDatas
from mc_ros.bag.parameter_events import PARAMETER_EVENT_TYPE, parameter_value
from mc_ros.bag.paths import bag_directory_for, resolve_bag_path
from mc_ros.bag.payloads import check_payloads, definition_for
from mc_ros.bag.scan import ScannedTopic, Scans, scan_files
from mc_ros.bag.writer import MC_ROS_METADATA, RESET_METADATA, BagError

__all__ = [
    "read_bag",
    "Bag",
    "TopicData",
    "ParameterChange",
    "Recovery",
    "Reset",
    "BagError",
    "resolve_bag_path",
    "bag_directory_for",
    "stamp_origin_ns",
    "LazyDatas",
]

PARAMETER_EVENT = PARAMETER_EVENT_TYPE
#: The types decoded in bulk by :mod:`mc_ros.bag.cdr` (their payload sizes checked first).
_BULK_TYPES = (cdr.FLOAT64, cdr.WRENCH_STAMPED, cdr.CLOCK)
_I64_MAX = (1 << 63) - 1


@dataclass
class ParameterChange:
    """One parameter set on a node, from a recorded ``/parameter_events`` message."""

    log_time_ns: int  #: when the change takes effect (the sample stamp, for sim_node)
    t: float  #: [s] from the start of the recording (see :attr:`Bag.origin_ns`)
    node: str
    name: str
    value: Any  #: None when deleted
    kind: str  #: "new", "changed" or "deleted"


@dataclass
class Recovery:
    """What could be read of the file(s)."""

    file_size: int
    bytes_read: int  #: offset reached in the data section (its end when data_end)
    complete: bool  #: every record of the data section read (a properly closed file)
    messages: int
    reason: str = ""
    last_log_time_ns: int | None = None
    data_end: bool = True  #: the data-end record was reached
    bytes_skipped: int = 0  #: damaged chunks skipped

    @property
    def bytes_lost(self) -> int:
        tail = 0 if self.data_end else self.file_size - self.bytes_read
        return tail + self.bytes_skipped

    def __str__(self) -> str:
        if self.complete:
            return f"complete: {self.messages} messages"
        what = []
        if self.bytes_skipped:
            what.append(f"{self.bytes_skipped} bytes of damaged chunks skipped")
        if not self.data_end:
            what.append(
                f"{self.file_size - self.bytes_read} bytes at the end unreadable, and "
                "whatever the writer had not yet flushed (sim_node and mc_simulate "
                "flush at least every second)"
            )
        return f"truncated ({self.reason}): recovered {self.messages} messages; " + "; ".join(what)


@dataclass
class TopicData:
    """All messages of one topic, in log-time order."""

    name: str
    msgtype: str
    log_time_ns: np.ndarray  #: int64 [ns]
    t: np.ndarray  #: [s] from :attr:`Bag.origin_ns`
    values: np.ndarray | None = None  #: Float64 data, WrenchStamped force.x, Clock [ns]
    fields: dict[str, Any] = field(default_factory=dict)
    #: CDR bytes, when read with ``keep_raw=True`` (a :class:`LazyDatas` with ``lazy_raw=True``)
    raw: Sequence[bytes] | None = None
    schema_text: str = ""
    _datas: Sequence[bytes] | None = field(default=None, repr=False)
    offered_qos_profiles: str = ""
    #: the channel's message encoding (``cdr`` for ROS 2); other encodings are not decoded
    message_encoding: str = ""

    def __len__(self) -> int:
        return len(self.log_time_ns)

    def messages(self) -> list[Any]:
        """Decode every message with the file's schema (mcap_ros2 dynamic decoder)."""
        datas = self.raw if self.raw is not None else self._datas
        if datas is None:
            raise BagError(f"{self.name}: raw messages not kept (read_bag(..., keep_raw=True))")
        dec = _decoder(self.msgtype, self.schema_text)
        return [dec(d) for d in datas]


@dataclass
class Reset:
    """One ``~/reset`` of sim_node (an ``mc_ros.reset`` metadata record): the simulation
    restarted at t = 0 from the sample stamped ``log_time_ns`` (sample index ``k``)."""

    log_time_ns: int
    k: int | None = None
    seed: int | None = None
    node: str = ""


@dataclass
class Bag:
    """A read bag. ``bag["/x_c"]`` or ``bag.topic("x_c")`` gives a :class:`TopicData`."""

    path: Path
    mcap_path: Path
    topics: dict[str, TopicData]
    parameter_changes: list[ParameterChange]
    mc_ros: dict[str, Any]  #: the ``mc_ros`` metadata record, JSON values decoded
    metadata: dict[str, dict[str, str]]  #: every MCAP metadata record, raw
    rosbag2_metadata: dict[str, Any] | None  #: metadata.yaml (or the ``rosbag2`` record)
    recovery: Recovery
    origin_ns: int  #: time origin of ``t``: ``stamp_origin_ns`` of mc_ros, else first log time
    profile: str = ""
    library: str = ""
    warnings: list[str] = field(default_factory=list)
    resets: list[Reset] = field(default_factory=list)  #: sim_node ``~/reset`` calls, in order

    @property
    def truncated(self) -> bool:
        return not self.recovery.complete

    @property
    def message_count(self) -> int:
        return sum(len(t) for t in self.topics.values())

    def __getitem__(self, name: str) -> TopicData:
        return self.topic(name)

    def __contains__(self, name: str) -> bool:
        try:
            self.topic(name)
            return True
        except KeyError:
            return False

    def topic(self, name: str) -> TopicData:
        """A topic by resolved name (``/fa1/x_c``), or by relative name if unambiguous."""
        if name in self.topics:
            return self.topics[name]
        if not name.startswith("/"):
            if "/" + name in self.topics:
                return self.topics["/" + name]
            hits = [t for n, t in self.topics.items() if n.endswith("/" + name)]
            if len(hits) == 1:
                return hits[0]
        raise KeyError(f"no topic {name!r} in {self.path}; topics: {', '.join(self.topics)}")

    @property
    def parameters(self) -> dict[str, float] | None:
        """Model parameters at the start (from the ``mc_ros`` record), SI."""
        p = self.mc_ros.get("parameters")
        return dict(p) if isinstance(p, dict) else None

    def params(self):
        """The start parameters as :class:`mc_ros.core.params.Params` (None if not recorded)."""
        p = self.parameters
        if p is None:
            return None
        from mc_ros.core.params import Params

        return Params.from_mapping(p, ignore=p.keys() - set(Params().to_dict()))

    def parameter_segments(self, names: set[str] | None = None) -> list[dict[str, Any]]:
        """Cut the recording where parameters in ``names`` change (default: model parameters).

        Returns ``[{"start_ns", "end_ns", "parameters"}]``; the first segment starts with the
        ``mc_ros`` start parameters, each later one at the log time of a change.
        """
        if names is None:
            from mc_ros.core.params import PARAM_SPECS

            names = set(PARAM_SPECS)
        start = self.origin_ns
        ends = [int(t.log_time_ns[-1]) for t in self.topics.values() if len(t)]
        end = max(ends) if ends else start
        current = dict(self.parameters or {})
        segments: list[dict[str, Any]] = [
            {"start_ns": start, "end_ns": end, "parameters": dict(current)}
        ]
        for ch in self.parameter_changes:
            if ch.name not in names or ch.kind == "deleted":
                continue
            if current.get(ch.name) == ch.value:
                continue
            current[ch.name] = ch.value
            if ch.log_time_ns <= segments[-1]["start_ns"]:
                segments[-1]["parameters"] = dict(current)
                continue
            segments[-1]["end_ns"] = ch.log_time_ns
            segments.append(
                {"start_ns": ch.log_time_ns, "end_ns": end, "parameters": dict(current)}
            )
        return segments

    def summary(self) -> str:
        lines = [f"{self.path}: {self.message_count} messages, {self.recovery}"]
        for t in self.topics.values():
            lines.append(f"  {t.name} [{t.msgtype}]: {len(t)}")
        return "\n".join(lines)


def _json_or_str(value: str) -> Any:
    try:
        return json.loads(value)
    except (ValueError, TypeError, RecursionError):
        return value


def _decoder(msgtype: str, schema_text: str):
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    schema = Schema(id=1, name=msgtype, encoding="ros2msg", data=schema_text.encode())
    dec = DecoderFactory().decoder_for("cdr", schema)
    if dec is None:
        raise BagError(f"cannot decode {msgtype}")
    return dec


def _iter_changes(msgs, times, origin) -> Iterator[ParameterChange]:
    for m, t in zip(msgs, times):
        t = int(t)
        for kind, lst in (
            ("new", m.new_parameters),
            ("changed", m.changed_parameters),
            ("deleted", m.deleted_parameters),
        ):
            for p in lst:
                value = None if kind == "deleted" else parameter_value(p.value)
                yield ParameterChange(t, (t - origin) / 1e9, m.node, p.name, value, kind)


def read_bag(
    path: str | Path,
    topics: list[str] | None = None,
    *,
    keep_raw: bool = False,
    lazy_raw: bool = False,
) -> Bag:
    """Read a bag directory or a ``.mcap`` file into a :class:`Bag` (see module doc).

    ``topics``: restrict to these resolved names (parameter events are always read).
    ``keep_raw``: keep every message's CDR bytes in ``TopicData.raw``.
    ``lazy_raw``: ``TopicData.raw`` is a :class:`LazyDatas` that reads each message's bytes from
    the file when indexed (for long bags: ~24 bytes of memory per message), and the streamed
    types are not decoded (``values`` None; parameter events are).
    """
    bag_path, files, meta_yaml, warnings = resolve_bag_path(path)
    scans = scan_files(files, lazy=lazy_raw)
    warnings.extend(scans.warnings)
    metadata = scans.metadata()
    mc_ros = {k: _json_or_str(v) for k, v in metadata.get(MC_ROS_METADATA, {}).items()}
    if meta_yaml is None and "rosbag2" in metadata:
        try:
            meta_yaml = yaml.safe_load(metadata["rosbag2"].get("serialized_metadata", ""))
        except (yaml.YAMLError, RecursionError):
            meta_yaml = None
        if not isinstance(meta_yaml, dict):
            meta_yaml = None
    origin = _origin(mc_ros, scans, warnings)
    out_topics: dict[str, TopicData] = {}
    changes: list[ParameterChange] = []
    for topic, st in scans.topics(warnings).items():
        out_topics[topic] = _topic_data(
            st, origin, keep_raw or lazy_raw, lazy_raw, changes, warnings
        )
    ends = [int(td.log_time_ns.max()) for td in out_topics.values() if len(td)]
    if topics is not None:
        wanted = set(topics)
        out_topics = {k: v for k, v in out_topics.items() if k in wanted or k.lstrip("/") in wanted}
    if not keep_raw:
        for td in out_topics.values():
            if td.msgtype in (cdr.FLOAT64, cdr.WRENCH_STAMPED, cdr.CLOCK):
                td._datas = None
    changes.sort(key=lambda c: c.log_time_ns)
    recovery = Recovery(
        file_size=scans.file_size,
        bytes_read=scans.bytes_read,
        complete=scans.complete,
        messages=scans.messages,
        reason="; ".join(scans.reasons),
        last_log_time_ns=max(ends) if ends else None,
        data_end=scans.data_end,
        bytes_skipped=scans.bytes_skipped,
    )
    resets = _resets(scans.resets(), warnings)
    if not recovery.complete:
        warnings.append(str(recovery))
    first = scans.scans[0]
    return Bag(
        path=bag_path,
        mcap_path=files[0],
        topics=out_topics,
        parameter_changes=changes,
        mc_ros=mc_ros,
        metadata=metadata,
        rosbag2_metadata=meta_yaml,
        recovery=recovery,
        origin_ns=origin,
        profile=first.profile,
        library=first.library,
        warnings=warnings,
        resets=resets,
    )


def stamp_origin_ns(mc_ros: Mapping[str, Any]) -> tuple[int | None, str]:
    """(``stamp_origin_ns`` of the ``mc_ros`` record [ns], "") when it is a time stamp (an
    integer in [0, 2**63), what an MCAP log time can be), else (None, why it is ignored; ""
    when there is none)."""
    value = so = mc_ros.get("stamp_origin_ns")
    if so is None:
        return None, ""
    if isinstance(so, float) and math.isfinite(so) and so == int(so):
        so = int(so)
    if isinstance(so, int) and not isinstance(so, bool) and 0 <= so <= _I64_MAX:
        return so, ""
    text = repr(value) if len(repr(value)) <= 40 else repr(value)[:37] + "..."
    return None, (
        f"{MC_ROS_METADATA} record: stamp_origin_ns {text} is not a time stamp "
        "(an integer in [0, 2**63) ns); ignored: t counts from the first message"
    )


def _origin(mc_ros: dict[str, Any], scans: Scans, warnings: list[str]) -> int:
    """The time origin [ns] of ``t``: ``stamp_origin_ns`` of mc_ros, else the first log time."""
    so, problem = stamp_origin_ns(mc_ros)
    if problem:
        warnings.append(problem)
    if so is not None:
        return so
    first = scans.first_log_time()
    return 0 if first is None else first


def _topic_data(
    st: ScannedTopic,
    origin: int,
    keep: bool,
    lazy: bool,
    changes: list[ParameterChange],
    warnings: list[str],
) -> TopicData:
    """One topic's :class:`TopicData`, its known type decoded (parameter events into
    ``changes``); ``keep``: the bytes stay in ``raw``."""
    name, datas, log_times = st.msgtype, st.datas, st.log_time_ns
    td = TopicData(
        name=st.name,
        msgtype=name,
        log_time_ns=log_times,
        t=(log_times - origin) / 1e9,
        schema_text=st.schema_text,
        offered_qos_profiles=st.metadata.get("offered_qos_profiles", ""),
        message_encoding=st.message_encoding,
    )
    if st.message_encoding != "cdr":
        warnings.append(f"{st.name}: message encoding {st.message_encoding!r} not decoded")
    elif lazy and name != PARAMETER_EVENT:
        pass  # lazy: bytes stay in the file
    elif name in _BULK_TYPES and (
        problem := check_payloads(name, definition_for(name, st.schema_text), datas)
    ):
        warnings.append(f"{st.name}: {problem}; not decoded")
    else:
        try:
            if name == cdr.FLOAT64:
                td.values = cdr.decode_float64(datas)
            elif name == cdr.WRENCH_STAMPED:
                td.fields = cdr.decode_wrench_stamped(datas)
                td.values = np.asarray(td.fields["force_x"])
            elif name == cdr.CLOCK:
                td.values = cdr.decode_clock(datas)
            elif name == PARAMETER_EVENT and datas:
                dec = _decoder(name, st.schema_text)
                changes.extend(_iter_changes((dec(d) for d in datas), log_times, origin))
        except Exception as exc:  # noqa: BLE001 - report, keep the other topics
            warnings.append(f"{st.name}: could not decode {name}: {exc}")
    td._datas = datas
    if keep:
        td.raw = datas
    return td


def _resets(records: list[dict[str, str]], warnings: list[str]) -> list[Reset]:
    """The ``mc_ros.reset`` records as :class:`Reset`, in log-time order (bad ones noted)."""
    resets = []
    for md in records:
        r = _reset(md)
        if r is None:
            warnings.append(f"{RESET_METADATA} record without a valid log_time_ns ignored: {md}")
        else:
            resets.append(r)
    resets.sort(key=lambda r: r.log_time_ns)
    return resets


def _reset(md: dict[str, str]) -> Reset | None:
    def integer(key):
        v = _json_or_str(md.get(key, ""))
        ok = isinstance(v, int) and not isinstance(v, bool) and -_I64_MAX <= v <= _I64_MAX
        return v if ok else None

    t = integer("log_time_ns")
    if t is None:
        return None
    seed = integer("seed")
    return Reset(log_time_ns=t, k=integer("k"), seed=seed, node=str(md.get("node", "")))
