"""Message definitions, type hashes and QoS text, laid out as rosbag2 writes them.

* :func:`message_definition` returns the ``ros2msg`` schema text rosbag2 stores for a type: the
  top-level ``.msg`` file as is, then, depth first in sorted order, every nested type preceded by
  a line of 80 ``=`` and ``MSG: pkg/Type`` (the name as written in the referring file), each type
  once (rosbag2_cpp ``LocalMessageDefinitionSource::get_full_text``).
* :func:`type_description_hash` returns the ``RIHS01_...`` hash rosidl generated beside the
  ``.msg`` (``<Type>.json``), which rosbag2 Jazzy stores as ``type_description_hash``.
* :func:`qos_profiles_yaml` / :func:`qos_profile_dict`: ``offered_qos_profiles`` in the format of
  rosbag2 metadata version 9 (policy names as strings, unspecified durations as infinite, which
  is how a Fast DDS publisher reports them in the graph).

No rclpy needed: definitions are read from the ``share/`` directories of ``AMENT_PREFIX_PATH``
and ``sys.prefix`` (where the PyPI ROS wheels install them).
"""

from __future__ import annotations

import functools
import json
import os
import re
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

from mc_ros.util.errors import McRosError

__all__ = [
    "SEPARATOR",
    "message_definition",
    "service_definitions",
    "type_description_hash",
    "qos_profile_dict",
    "qos_profiles_yaml",
    "RMW_DURATION_INFINITE",
    "MessageDefinitionNotFound",
    "dump_yaml",
    "qos_from_rclpy",
]

#: The 80-character delimiter line rosbag2 writes between definitions.
SEPARATOR = "=" * 80 + "\n"

#: rmw's infinite duration (sec, nsec), as rosbag2 records unspecified deadline/lifespan/lease.
RMW_DURATION_INFINITE = {"sec": 9223372036, "nsec": 854775807}

_PRIMITIVES = frozenset(
    {
        "bool",
        "byte",
        "char",
        "float32",
        "float64",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "string",
        "wstring",
    }
)
# Same expressions as rosbag2_cpp's local_message_definition_source.cpp.
_PACKAGE_TYPENAME = re.compile(r"^([a-zA-Z0-9_]+)/(?:msg/|srv/)?([a-zA-Z0-9_]+)$")
_MSG_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")


class MessageDefinitionNotFound(McRosError, LookupError):
    """No ``.msg`` file for a type in any share directory."""


def _share_dirs() -> list[Path]:
    dirs: list[Path] = []
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / "share")
    dirs.append(Path(sys.prefix) / "share")
    seen: set[Path] = set()
    out = []
    for d in dirs:
        if d not in seen:
            seen.add(d)
            out.append(d)
    return out


def _split(msgtype: str) -> tuple[str, str]:
    m = _PACKAGE_TYPENAME.match(msgtype)
    if not m:
        raise MessageDefinitionNotFound(f"message type name {msgtype!r} not understood")
    return m.group(1), m.group(2)


@functools.cache
def _msg_file(msgtype: str, suffix: str = ".msg") -> Path:
    package, name = _split(msgtype)
    for share in _share_dirs():
        cand = share / package / "msg" / f"{name}{suffix}"
        if cand.is_file():
            return cand
    raise MessageDefinitionNotFound(
        f"no {name}{suffix} for {msgtype} under {', '.join(str(d) for d in _share_dirs())}"
    )


def _dependencies(text: str, package: str) -> list[str]:
    deps: set[str] = set()
    for m in _MSG_FIELD_TYPE.finditer(text):
        t = m.group(1)
        if t in _PRIMITIVES:
            continue
        deps.add(t if "/" in t else f"{package}/{t}")
    return sorted(deps)  # std::set<std::string> order


@functools.cache
def message_definition(msgtype: str) -> str:
    """The complete ``ros2msg`` definition of ``msgtype`` (e.g. ``std_msgs/msg/Float64``)."""
    seen: set[str] = set()

    def text_of(name: str, depth: int) -> str:
        if depth <= 0:
            raise RecursionError(f"definition of {msgtype} nests too deeply")
        package, _ = _split(name)
        spec = _msg_file(name).read_text()
        result = spec
        for dep in _dependencies(spec, package):
            if dep not in seen:
                seen.add(dep)
                result += "\n" + SEPARATOR + "MSG: " + dep + "\n" + text_of(dep, depth - 1)
        return result

    return text_of(msgtype, 50)


@functools.cache
def service_definitions(srvtype: str) -> tuple[str, str]:
    """The ``ros2msg`` definitions of the request and the response of ``srvtype`` (e.g.
    ``std_srvs/srv/SetBool``): each half of the ``.srv`` file, followed by the nested types as
    :func:`message_definition` lays them out (how a Foxglove service schema carries them)."""
    package, name = _split(srvtype)
    path = None
    for share in _share_dirs():
        cand = share / package / "srv" / f"{name}.srv"
        if cand.is_file():
            path = cand
            break
    if path is None:
        raise MessageDefinitionNotFound(
            f"no {name}.srv for {srvtype} under {', '.join(str(d) for d in _share_dirs())}"
        )
    text = path.read_text()
    request, _, response = _split_srv(text)

    def with_nested(spec: str) -> str:
        out = spec
        for dep in _dependencies(spec, package):
            out += "\n" + SEPARATOR + "MSG: " + dep + "\n" + message_definition(dep)
        return out

    return with_nested(request), with_nested(response)


def _split_srv(text: str) -> tuple[str, str, str]:
    """(request, "---", response) of a ``.srv`` text."""
    parts = re.split(r"^---[ \t]*\n?", text, maxsplit=1, flags=re.M)
    if len(parts) != 2:
        raise MessageDefinitionNotFound("a .srv file without its '---' line")
    return parts[0], "---", parts[1]


@functools.cache
def type_description_hash(msgtype: str) -> str:
    """The ``RIHS01_`` type hash rosidl generated for ``msgtype``, or ``""`` if unknown."""
    try:
        path = _msg_file(msgtype, ".json")
        doc = json.loads(path.read_text())
    except (MessageDefinitionNotFound, OSError, ValueError):
        return ""
    package, name = _split(msgtype)
    full = f"{package}/msg/{name}"
    for entry in doc.get("type_hashes", []):
        if entry.get("type_name") == full:
            return str(entry.get("hash_string", ""))
    return ""


def _duration(value: Any) -> dict[str, int]:
    """A QoS duration as {sec, nsec}; None / 0 (rmw 'unspecified') is reported as infinite."""
    if value is None:
        return dict(RMW_DURATION_INFINITE)
    if isinstance(value, Mapping):
        sec, nsec = int(value.get("sec", 0)), int(value.get("nsec", 0))
    else:  # rclpy Duration or nanoseconds
        ns = int(getattr(value, "nanoseconds", value))
        sec, nsec = divmod(ns, 1_000_000_000)
    if sec == 0 and nsec == 0:
        return dict(RMW_DURATION_INFINITE)
    return {"sec": sec, "nsec": nsec}


def qos_profile_dict(
    depth: int = 10,
    reliability: str = "reliable",
    durability: str = "volatile",
    history: str = "keep_last",
    liveliness: str = "automatic",
    deadline: Any = None,
    lifespan: Any = None,
    liveliness_lease_duration: Any = None,
    avoid_ros_namespace_conventions: bool = False,
) -> dict[str, Any]:
    """One offered QoS profile in rosbag2 metadata-version-9 form."""
    return {
        "history": history,
        "depth": int(depth),
        "reliability": reliability,
        "durability": durability,
        "deadline": _duration(deadline),
        "lifespan": _duration(lifespan),
        "liveliness": liveliness,
        "liveliness_lease_duration": _duration(liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions),
    }


def qos_from_rclpy(profile: Any) -> dict[str, Any]:
    """Convert an ``rclpy.qos.QoSProfile`` to :func:`qos_profile_dict` form (rclpy optional)."""

    def name(policy: Any, default: str) -> str:
        text = getattr(policy, "name", str(policy)).lower()
        if text in ("system_default", "best_available", "unknown"):
            return default  # what a Fast DDS publisher then offers
        return {
            "reliable": "reliable",
            "best_effort": "best_effort",
            "volatile": "volatile",
            "transient_local": "transient_local",
            "keep_last": "keep_last",
            "keep_all": "keep_all",
            "automatic": "automatic",
            "manual_by_topic": "manual_by_topic",
        }.get(text, text)

    return qos_profile_dict(
        depth=profile.depth,
        reliability=name(profile.reliability, "reliable"),
        durability=name(profile.durability, "volatile"),
        history=name(profile.history, "keep_last"),
        liveliness=name(profile.liveliness, "automatic"),
        deadline=profile.deadline,
        lifespan=profile.lifespan,
        liveliness_lease_duration=profile.liveliness_lease_duration,
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
    )


class _Dumper(yaml.SafeDumper):
    """Block style like yaml-cpp: no anchors/aliases, sequences indented inside mappings."""

    def ignore_aliases(self, data: Any) -> bool:
        return True

    def increase_indent(self, flow: bool = False, indentless: bool = False):
        return super().increase_indent(flow, False)


def dump_yaml(doc: Any) -> str:
    """YAML text in the block style rosbag2 (yaml-cpp) writes."""
    return yaml.dump(doc, Dumper=_Dumper, sort_keys=False, default_flow_style=False)


def qos_profiles_yaml(profiles: Iterable[Mapping[str, Any]]) -> str:
    """The ``offered_qos_profiles`` channel-metadata string (a YAML sequence, as yaml-cpp dumps)."""
    profiles = [dict(p) for p in profiles]
    if not profiles:
        return ""
    return dump_yaml(profiles)
