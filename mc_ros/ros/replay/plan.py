"""What mc_replay publishes when: the bag read into a :class:`Plan` (no ROS needed).

:func:`build_plan` reads the bag (``read_bag(..., lazy_raw=True)``: the message bytes stay in the
file until published), selects and remaps the topics and merges every message into one schedule
in log-time order (ties in channel order). Each topic's QoS is resolved from the recorded
``offered_qos_profiles`` (:func:`resolve_qos`, adapted like ``ros2 bag play`` when a topic had
several publishers; reliable volatile topics get ``keep_all``), then overridden per topic by
``--qos-profile-overrides-path`` (:func:`load_qos_overrides`). See docs/replay.md.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mc_ros.bag.chunks import LazyDatas
from mc_ros.bag.payloads import check_payloads, definition_for
from mc_ros.bag.streams import resolve_topic
from mc_ros.util.errors import McRosError

__all__ = [
    "ReplayError",
    "Track",
    "Plan",
    "build_plan",
    "resolve_qos",
    "parse_offered_qos",
    "parse_remaps",
    "load_qos_overrides",
    "qos_text",
    "CLOCK_TOPIC",
]

CLOCK_TOPIC = "/clock"
_INFINITE_SEC = 9223372036

_HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
_RELIABILITY = {
    0: "system_default",
    1: "reliable",
    2: "best_effort",
    3: "unknown",
    4: "best_available",
}
_DURABILITY = {
    0: "system_default",
    1: "transient_local",
    2: "volatile",
    3: "unknown",
    4: "best_available",
}
_LIVELINESS = {
    0: "system_default",
    1: "automatic",
    3: "manual_by_topic",
    4: "unknown",
    5: "best_available",
}


class ReplayError(McRosError):
    """Nothing can be played; the message is one line for the user (exit status 2)."""


# =============================================================================================
# QoS
# =============================================================================================
def _policy(value: Any, table: dict[int, str], default: str) -> str:
    if value is None:
        return default
    if isinstance(value, bool):
        return default
    if isinstance(value, int):
        return table.get(value, default)
    text = str(value).strip().lower()
    if text.isdigit():
        return table.get(int(text), default)
    return text or default


def _duration_ns(value: Any) -> int | None:
    """{sec, nsec} (or nanoseconds) -> ns; None for infinite / unspecified."""
    if value is None:
        return None
    try:
        if isinstance(value, dict):
            sec = int(value.get("sec", 0) or 0)
            nsec = int(value.get("nsec", value.get("nanosec", 0)) or 0)
        else:
            sec, nsec = divmod(int(value), 1_000_000_000)
    except (TypeError, ValueError, OverflowError):  # garbage in the recorded profile
        return None
    ns = sec * 1_000_000_000 + nsec
    if sec >= _INFINITE_SEC or ns <= 0 or sec < 0 or ns >= 1 << 63:
        return None
    return ns


def parse_offered_qos(text: Any) -> list[dict[str, Any]]:
    """The recorded ``offered_qos_profiles`` (YAML text or list) as a list of dicts."""
    if text is None or text == "":
        return []
    if isinstance(text, str):
        try:
            doc = yaml.safe_load(text)
        except yaml.YAMLError:
            return []
    else:
        doc = text
    if isinstance(doc, dict):
        doc = [doc]
    if not isinstance(doc, list):
        return []
    return [p for p in doc if isinstance(p, dict)]


def resolve_qos(
    offered: list[dict[str, Any]], override: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The QoS the player offers for one topic (a plain dict; see the module docstring).

    Like rosbag2's ``adapt_offer_to_recorded_offers``: reliable only if every recorded
    publisher was reliable, transient_local only if every one was; deadline / lifespan kept
    when all publishers agreed on a finite value. Then: reliable + volatile -> keep_all (block,
    never drop); otherwise keep_last with the recorded depth (default 10). ``override`` (from
    ``--qos-profile-overrides-path``) replaces any policy it names.
    """
    rel = [_policy(p.get("reliability"), _RELIABILITY, "reliable") for p in offered]
    dur = [_policy(p.get("durability"), _DURABILITY, "volatile") for p in offered]
    depths = []
    for p in offered:
        try:
            d = int(p.get("depth", 0) or 0)
        except (TypeError, ValueError, OverflowError):
            d = 0
        if 0 < d < 1 << 31:
            depths.append(d)
    qos: dict[str, Any] = {
        "reliability": "best_effort"
        if rel and any(r == "best_effort" for r in rel)
        else "reliable",
        "durability": "transient_local"
        if dur and all(d == "transient_local" for d in dur)
        else "volatile",
        "depth": max(depths) if depths else 10,
        "deadline_ns": None,
        "lifespan_ns": None,
    }
    for key in ("deadline", "lifespan"):
        vals = {_duration_ns(p.get(key)) for p in offered}
        if len(vals) == 1:
            qos[key + "_ns"] = vals.pop()
    qos["history"] = (
        "keep_all"
        if qos["reliability"] == "reliable" and qos["durability"] == "volatile"
        else "keep_last"
    )
    if override:
        for key, value in override.items():
            k = str(key).lower()
            if k == "reliability":
                qos["reliability"] = _policy(value, _RELIABILITY, qos["reliability"])
            elif k == "durability":
                qos["durability"] = _policy(value, _DURABILITY, qos["durability"])
            elif k == "history":
                qos["history"] = _policy(value, _HISTORY, qos["history"])
            elif k == "depth":
                try:
                    qos["depth"] = int(value)
                except (TypeError, ValueError, OverflowError):
                    raise ReplayError(f"QoS override: depth {value!r} is not an integer") from None
            elif k in ("deadline", "lifespan"):
                qos[k + "_ns"] = _duration_ns(value)
            elif k in (
                "liveliness",
                "liveliness_lease_duration",
                "avoid_ros_namespace_conventions",
            ):
                pass  # the player always asserts liveliness automatically
            else:
                raise ReplayError(
                    f"QoS override: unknown policy {key!r} (known: reliability, "
                    "durability, history, depth, deadline, lifespan)"
                )
        for k, allowed in (
            ("reliability", ("reliable", "best_effort")),
            ("durability", ("volatile", "transient_local")),
            ("history", ("keep_last", "keep_all")),
        ):
            if qos[k] not in allowed:
                raise ReplayError(f"QoS override: {k} {qos[k]!r} not one of {', '.join(allowed)}")
        if qos["depth"] < 1:
            raise ReplayError(f"QoS override: depth {qos['depth']} must be >= 1")
    return qos


def qos_text(q: dict[str, Any]) -> str:
    hist = "keep_all" if q["history"] == "keep_all" else f"keep_last {q['depth']}"
    extra = "" if q["durability"] == "volatile" else f" {q['durability']}"
    return f"{q['reliability']} {hist}{extra}"


def load_qos_overrides(path: str | None) -> dict[str, dict[str, Any]]:
    if not path:
        return {}
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise ReplayError(f"--qos-profile-overrides-path {path!r}: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise ReplayError(
            f"--qos-profile-overrides-path {path!r}: not YAML ({exc})".replace("\n", " ")
        ) from None
    if doc is None:
        return {}
    if not isinstance(doc, dict) or not all(isinstance(v, dict) for v in doc.values()):
        raise ReplayError(
            f"--qos-profile-overrides-path {path!r}: expected a mapping "
            "topic -> {reliability, durability, history, depth, ...}"
        )
    return {_absolute(str(k)): v for k, v in doc.items()}


# =============================================================================================
# the plan: what is published when (no ROS needed)
# =============================================================================================
def _absolute(name: str) -> str:
    """``x_c`` -> ``/x_c`` (a recorded or remapped topic name, resolved in the root
    namespace)."""
    return resolve_topic("/", name.strip())


def parse_remaps(rules: Sequence[str]) -> dict[str, str]:
    """``["/x_c:=/fa1/x_c", ...]`` -> {"/x_c": "/fa1/x_c"} (names made absolute)."""
    out: dict[str, str] = {}
    for rule in rules:
        if ":=" not in rule:
            raise ReplayError(f"--remap {rule!r}: expected FROM:=TO (e.g. /x_c:=/fa1/x_c)")
        src, dst = rule.split(":=", 1)
        if not src.strip() or not dst.strip():
            raise ReplayError(f"--remap {rule!r}: expected FROM:=TO (e.g. /x_c:=/fa1/x_c)")
        out[_absolute(src)] = _absolute(dst)
    return out


@dataclass
class Track:
    """One played topic."""

    name: str  #: as recorded
    out_name: str  #: published on (after remapping)
    msgtype: str
    qos: dict[str, Any]
    count: int
    msg_class: Any = None
    recorded_hash: str = ""


@dataclass
class Plan:
    """Every message to publish, merged in log-time order."""

    path: Path
    tracks: list[Track]
    log_times: np.ndarray  #: int64 [ns], non-decreasing
    track_of: np.ndarray  #: int32 index into tracks, per message
    datas: Sequence[bytes]  #: message bytes in play order (LazyDatas: read from the file)
    t_start_ns: int  #: recorded time the schedule counts from (first message + offset)
    t_end_ns: int  #: last log time
    loop_gap_ns: int  #: recorded time between the last message and the next loop's first
    skipped: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    recovery: Any = None

    @property
    def duration_ns(self) -> int:
        return int(self.t_end_ns - self.t_start_ns)

    def __len__(self) -> int:
        return len(self.datas)


def _message_class(msgtype: str):
    """Import the installed class for ``pkg/msg/Type`` (or ``pkg/Type``)."""
    parts = msgtype.split("/")
    if len(parts) == 3:
        pkg, sub, name = parts
    elif len(parts) == 2:
        (pkg, name), sub = parts, "msg"
    else:
        raise ImportError(f"type name {msgtype!r} not understood")
    module = importlib.import_module(f"{pkg}.{sub}")
    return getattr(module, name)


def _recorded_hashes(meta: dict | None) -> dict[str, str]:
    out: dict[str, str] = {}
    try:
        for entry in (meta or {}).get("topics_with_message_count", []) or []:
            tm = entry.get("topic_metadata", {})
            h = tm.get("type_description_hash", "")
            if tm.get("name") and h:
                out[tm["name"]] = str(h)
    except (AttributeError, TypeError):
        pass
    return out


def build_plan(
    path: str | Path,
    *,
    topics: Sequence[str] | None = None,
    remaps: dict[str, str] | None = None,
    start_offset: float = 0.0,
    qos_overrides: dict[str, dict[str, Any]] | None = None,
    exclude: Sequence[str] = (),
    import_types: bool = True,
) -> Plan:
    """Read the bag and work out what to publish (raises :class:`ReplayError` / BagError)."""
    from mc_ros.bag import read_bag  # here: argument errors are reported before mcap loads
    from mc_ros.bag.reader import bag_directory_for

    path, note = bag_directory_for(path, "playing")  # x.mcap -> bag directory x
    bag = read_bag(path, lazy_raw=True)  # message bytes stay in the file until published
    remaps = dict(remaps or {})
    overrides = dict(qos_overrides or {})
    warnings = ([note] if note else []) + list(bag.warnings)
    skipped: list[str] = []
    names = _selected(bag, topics, warnings)
    excluded = {_absolute(t) for t in exclude}
    candidates = []
    for n in names:
        td = bag.topics[n]
        reason, cls = _unplayable(td, n in excluded, import_types)
        if reason:
            skipped.append(reason)
        else:
            candidates.append((n, td, cls))
    if not candidates:
        if not any(len(bag.topics[n]) for n in names):
            what = "the selected topics have" if topics else "the bag has"
            raise ReplayError(f"{bag.path}: {what} no messages; nothing to play")
        raise ReplayError(f"{bag.path}: nothing to play ({'; '.join(skipped)})")
    # the schedule counts from the first message that can be played (+ the offset)
    t_first = min(int(td.log_time_ns[0]) for _, td, _ in candidates)
    t_start = t_first + int(round(start_offset * 1e9))
    hashes = _recorded_hashes(bag.rosbag2_metadata)
    tracks: list[Track] = []
    per_track: list[tuple[np.ndarray, Any]] = []
    for n, td, cls in candidates:
        idx = np.flatnonzero(td.log_time_ns >= t_start)
        if not len(idx):
            skipped.append(f"{n}: no message after --start-offset {start_offset:g} s")
            continue
        out = remaps.get(n, n)
        qos = resolve_qos(
            parse_offered_qos(td.offered_qos_profiles), overrides.get(out, overrides.get(n))
        )
        raw = td.raw  # read_bag(..., lazy_raw=True): a LazyDatas (not None: _unplayable)
        assert raw is not None
        datas: Any
        if len(idx) == len(raw):
            datas = raw
        elif isinstance(raw, LazyDatas):
            datas = raw.take(idx)
        else:
            datas = [raw[int(i)] for i in idx]
        tracks.append(
            Track(
                name=n,
                out_name=out,
                msgtype=td.msgtype,
                qos=qos,
                count=len(idx),
                msg_class=cls,
                recorded_hash=hashes.get(n, ""),
            )
        )
        per_track.append((td.log_time_ns[idx], datas))
    for src in remaps:
        if src not in bag.topics:
            warnings.append(f"--remap {src}:={remaps[src]}: {src} is not in the bag")
    _check_outputs(tracks)
    if not tracks:
        reasons = "; ".join(skipped) or "no topic selected"
        raise ReplayError(f"{bag.path}: nothing to play ({reasons})")
    times, which, datas_sorted = _merge(per_track)
    diffs = np.diff(times)
    pos = diffs[diffs > 0]
    gap = int(np.median(pos)) if len(pos) else 0
    return Plan(
        path=bag.path,
        tracks=tracks,
        log_times=times,
        track_of=which,
        datas=datas_sorted,
        t_start_ns=int(t_start),
        t_end_ns=int(times[-1]),
        loop_gap_ns=gap,
        skipped=skipped,
        warnings=warnings,
        recovery=bag.recovery,
    )


def _selected(bag: Any, topics: Sequence[str] | None, warnings: list[str]) -> list[str]:
    """The recorded topic names ``--topics`` selects (all without it), in bag order."""
    names = list(bag.topics)
    if not topics:
        return names
    wanted = [_absolute(t) for t in topics]
    for t in wanted:
        if t not in bag.topics:
            warnings.append(f"--topics {t}: not in the bag (topics: {', '.join(names)})")
    names = [n for n in names if n in set(wanted)]
    if not names:
        raise ReplayError(
            f"{bag.path}: none of the --topics is in the bag (topics: "
            f"{', '.join(bag.topics) or 'none'})"
        )
    return names


def _unplayable(td: Any, excluded: bool, import_types: bool) -> tuple[str, Any]:
    """(why the topic cannot be played, "" if it can; its message class when imported)."""
    n = td.name
    if excluded:
        return f"{n}: excluded ({CLOCK_TOPIC} is published by --clock)", None
    if not len(td):
        return f"{n} [{td.msgtype}]: no messages", None
    if not td.msgtype:
        return f"{n}: no schema (unknown type)", None
    if td.raw is None or not td.raw:
        return f"{n} [{td.msgtype}]: message data not available", None
    if td.message_encoding != "cdr":
        return f"{n} [{td.msgtype}]: not CDR encoded", None
    problem = check_payloads(td.msgtype, definition_for(td.msgtype, td.schema_text), td.raw)
    if problem:  # the middleware would refuse every write of them
        return f"{n} [{td.msgtype}]: payloads do not match the type: {problem}", None
    if not import_types:
        return "", None
    try:
        return "", _message_class(td.msgtype)
    except (ImportError, AttributeError, ValueError) as exc:
        return f"{n}: message type {td.msgtype} is not installed ({exc})", None


def _check_outputs(tracks: list[Track]) -> None:
    """ReplayError when remapping puts two message types on one topic."""
    by_out: dict[str, str] = {}
    for tr in tracks:
        other = by_out.get(tr.out_name)
        if other is not None and other != tr.msgtype:
            raise ReplayError(f"--remap: {tr.out_name} would carry both {other} and {tr.msgtype}")
        by_out[tr.out_name] = tr.msgtype


def _merge(per_track: list[tuple[np.ndarray, Any]]) -> tuple[np.ndarray, np.ndarray, Any]:
    """Every track's (log times, bytes) merged in log-time order (ties in track order):
    (log times [ns], track index per message, bytes)."""
    from mc_ros.bag.reader import LazyDatas

    times = np.concatenate([t for t, _ in per_track]).astype(np.int64, copy=False)
    which = np.concatenate(
        [np.full(len(t), i, dtype=np.int32) for i, (t, _) in enumerate(per_track)]
    )
    order = np.argsort(times, kind="stable")
    return times[order], which[order], LazyDatas.concat([d for _, d in per_track]).take(order)
