"""rosbag2-compatible MCAP bag writer (the layout ``ros2 bag record -s mcap`` produces).

A bag is a directory ``NAME/`` holding ``metadata.yaml`` and one ``NAME_0.mcap``. The MCAP file
has profile ``ros2``, one ``ros2msg`` schema per type (with the nested definitions), one channel
per topic with message encoding ``cdr`` and the channel metadata ``offered_qos_profiles`` and
``topic_type_hash``, messages in chunks (zstd by default), an ``mc_ros`` metadata record written
at the start (parameters as JSON) and the ``rosbag2`` metadata record (``serialized_metadata``)
written on close, as rosbag2 does. See docs/recording.md.

Crash safety: the open chunk is closed and the file flushed at least every ``flush_interval``
seconds of wall time (and on :meth:`BagWriter.flush`), and ``metadata.yaml`` is rewritten
atomically each time with the counts so far, so a killed process leaves a bag whose content up
to the last flush is readable (:func:`mc_ros.bag.read_bag` recovers it; the summary and
footer are written only by :meth:`BagWriter.close`).

No rclpy needed: messages are given as CDR bytes (see :mod:`mc_ros.bag.cdr`).

Length: a little over the house limit of ~400 lines since the formatting pass (one class,
``BagWriter``, whose methods share the open file and the chunk state; splitting it would
scatter one file format over modules).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mc_ros.bag.mcap_io import McapStreamWriter
from mc_ros.bag.msgdefs import (
    MessageDefinitionNotFound,
    dump_yaml,
    message_definition,
    qos_profile_dict,
    qos_profiles_yaml,
    type_description_hash,
)
from mc_ros.util.errors import McRosError

__all__ = [
    "BagWriter",
    "BagError",
    "RecordingError",
    "mc_ros_metadata",
    "ROSBAG2_VERSION",
    "MC_ROS_METADATA",
    "RESET_METADATA",
]

#: rosbag2 metadata version written (Jazzy).
ROSBAG2_VERSION = 9
#: Name of the MCAP metadata record holding mc_ros's parameters at the start.
MC_ROS_METADATA = "mc_ros"
#: Name of the MCAP metadata records sim_node writes at each ``~/reset`` (keys ``log_time_ns``:
#: stamp of the first sample after the reset, ``k``: its sample index, ``seed``, ``node``).
RESET_METADATA = "mc_ros.reset"
#: Version of the mc_ros metadata record layout.
MC_ROS_FORMAT = "mc_ros.recording/1"

_COMPRESSION = {"zstd": "zstd", "lz4": "lz4", "none": "", "": ""}


class BagError(McRosError, ValueError):
    """A bag cannot be read or written. The one-line message names the path and the cause."""


class RecordingError(BagError):
    """Writing a bag failed (unwritable directory, disk full, ...)."""


def _package_version() -> str:
    try:
        from mc_ros import __version__

        return str(__version__)
    except Exception:  # noqa: BLE001
        return "unknown"


def mc_ros_metadata(
    params: Any = None,
    *,
    seed: int | None = None,
    model: str | None = None,
    settings: Mapping[str, Any] | None = None,
    topics: Mapping[str, str] | None = None,
    **extra: Any,
) -> dict[str, str]:
    """Build the ``mc_ros`` metadata record (a str -> str map; structured values as JSON).

    ``params``: a :class:`mc_ros.core.params.Params` or a mapping of model parameters (SI).
    ``settings``: the other (node) settings. ``topics``: role -> recorded topic name, e.g.
    ``{"traction": "/fa1/traction"}``. ``extra`` values are stored as JSON unless str.
    """
    if params is not None and not isinstance(params, Mapping):  # a Params
        params = params.to_dict()
    out: dict[str, str] = {"format": MC_ROS_FORMAT, "package_version": _package_version()}
    if params is not None:
        out["parameters"] = json.dumps(dict(params), sort_keys=False)
    if seed is not None:
        out["seed"] = str(int(seed))
    if model is not None:
        out["model"] = str(model)
    if settings is not None:
        out["settings"] = json.dumps(dict(settings), sort_keys=False)
    if topics is not None:
        out["topics"] = json.dumps(dict(topics))
    for key, value in extra.items():
        out[key] = value if isinstance(value, str) else json.dumps(value)
    return out


@dataclass
class _Topic:
    name: str
    msgtype: str
    channel_id: int
    qos: list[dict]
    type_hash: str
    count: int = 0
    yaml_head: str = ""  #: cached metadata.yaml text of topic_metadata (all but the count)


def _scalar(text: str) -> str:
    """A YAML scalar: plain when safe, else double-quoted (JSON strings are valid YAML)."""
    if text and all(c.isalnum() or c in "_.-/" for c in text) and text[0] not in "-.":
        return text
    return json.dumps(text)


def _indent(text: str, spaces: int) -> str:
    pad = " " * spaces
    return "".join(pad + line + "\n" for line in text.splitlines())


def _default_qos() -> list[dict]:
    return [qos_profile_dict(depth=10)]


class BagWriter:
    """Write a rosbag2-style MCAP bag from CDR bytes.

    >>> with BagWriter("out/session") as bag:                    # doctest: +SKIP
    ...     bag.add_topic("/x_c", "std_msgs/msg/Float64")
    ...     bag.write("/x_c", cdr.float64(1e-9), log_time=stamp_ns)

    ``path``: the bag directory to create (must not exist; parents are created).
    ``compression``: chunk compression ``zstd`` (default), ``lz4`` or ``none``.
    ``flush_interval``: close the open chunk and flush at least this often [s of wall time].
    ``metadata``: the ``mc_ros`` record (see :func:`mc_ros_metadata`), written at the start.
    ``auto_flush``: check the flush interval in every write; with False only :meth:`poll` and
    :meth:`flush` flush (so a streaming caller can flush between whole batches).
    Errors raise :class:`RecordingError` with a one-line message; after one, the writer is
    broken and further writes raise again (``close`` never raises for an earlier error twice).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        compression: str = "zstd",
        chunk_size: int = 1 << 20,
        flush_interval: float = 1.0,
        metadata: Mapping[str, str] | None = None,
        ros_distro: str = "jazzy",
        fsync_on_close: bool = True,
        auto_flush: bool = True,
    ):
        self.path = Path(path)
        if compression not in _COMPRESSION:
            raise RecordingError(
                f"compression {compression!r}: allowed {', '.join(k for k in _COMPRESSION if k)}"
            )
        if not flush_interval > 0:
            raise RecordingError(f"flush_interval = {flush_interval!r}: must be > 0 s")
        self.flush_interval = float(flush_interval)
        self.auto_flush = bool(auto_flush)
        self.ros_distro = ros_distro
        self._fsync_on_close = fsync_on_close
        self._topics: dict[str, _Topic] = {}
        self._by_channel: dict[int, _Topic] = {}
        self._schemas: dict[str, int] = {}
        self._message_count = 0
        self._t_min: int | None = None
        self._t_max: int | None = None
        self._closed = False
        self._error: str | None = None
        if self.path.exists():
            raise RecordingError(f"cannot record to {str(self.path)!r}: it exists already")
        try:
            self.path.mkdir(parents=True)
            self.mcap_path = self.path / f"{self.path.name}_0.mcap"
            self._stream = open(self.mcap_path, "xb", buffering=1 << 16)
        except OSError as exc:
            raise RecordingError(self._oserror("cannot create bag", exc)) from None
        self._mcap = self._guard(
            McapStreamWriter,
            self._stream,
            compression=_COMPRESSION[compression],
            chunk_size=int(chunk_size),
            profile="ros2",
            library=f"mc_ros {_package_version()} (rosbag2-compatible MCAP writer)",
        )
        if metadata:
            self.add_metadata(MC_ROS_METADATA, metadata)
        self._next_flush = time.monotonic() + self.flush_interval
        self._write_metadata_yaml()

    # -- helpers --------------------------------------------------------------------------------
    def _oserror(self, what: str, exc: OSError) -> str:
        where = exc.filename if exc.filename else self.path
        return f"{what} {str(where)!r}: {exc.strerror or exc}"

    def _guard(self, fn, *args, **kwargs):
        if self._error is not None:
            raise RecordingError(self._error)
        try:
            return fn(*args, **kwargs)
        except OSError as exc:
            self._error = self._oserror("writing bag", exc)
            raise RecordingError(self._error) from None

    @property
    def broken(self) -> bool:
        """True after a write error (the file is abandoned where it failed)."""
        return self._error is not None

    @property
    def message_count(self) -> int:
        return self._message_count

    # -- topics ---------------------------------------------------------------------------------
    def add_topic(
        self,
        topic: str,
        msgtype: str,
        qos: Sequence[Mapping[str, Any]] | None = None,
        definition: str | None = None,
    ) -> int:
        """Register ``topic`` (a resolved name) with type ``pkg/msg/Type``; returns its channel id.

        ``qos``: offered QoS profiles (dicts from :func:`qos_profile_dict`); default reliable,
        volatile, keep_last 10. ``definition``: the ``ros2msg`` text, found on disk if omitted.
        Registering an existing topic again returns its id.
        """
        if topic in self._topics:
            return self._topics[topic].channel_id
        if self._closed:
            raise RecordingError(f"bag {str(self.path)!r} is closed")
        schema_id = self._schemas.get(msgtype)
        if schema_id is None:
            if definition is None:
                try:
                    definition = message_definition(msgtype)
                except MessageDefinitionNotFound as exc:
                    raise RecordingError(f"cannot record {topic}: {exc}") from None
            schema_id = self._guard(
                self._mcap.add_schema, msgtype, "ros2msg", definition.encode("utf-8")
            )
            self._schemas[msgtype] = schema_id
        profiles = [dict(p) for p in qos] if qos is not None else _default_qos()
        type_hash = type_description_hash(msgtype)
        channel_id = self._guard(
            self._mcap.add_channel,
            topic,
            "cdr",
            schema_id,
            {"offered_qos_profiles": qos_profiles_yaml(profiles), "topic_type_hash": type_hash},
        )
        info = _Topic(topic, msgtype, channel_id, profiles, type_hash)
        self._topics[topic] = info
        self._by_channel[channel_id] = info
        return channel_id

    def channel_id(self, topic: str) -> int:
        return self._topics[topic].channel_id

    # -- data -------------------------------------------------------------------------------------
    def write(
        self, topic: str | int, data: bytes, log_time: int, publish_time: int | None = None
    ) -> None:
        """Write one message (CDR bytes) with ``log_time`` [ns]; ``publish_time`` defaults to it."""
        info = self._by_channel[topic] if isinstance(topic, int) else self._topics[topic]
        log_time = int(log_time)
        self._guard(
            self._mcap.add_message,
            info.channel_id,
            log_time,
            data,
            None if publish_time is None else int(publish_time),
        )
        info.count += 1
        self._message_count += 1
        if self._t_min is None or log_time < self._t_min:
            self._t_min = log_time
        if self._t_max is None or log_time > self._t_max:
            self._t_max = log_time
        if self.auto_flush and time.monotonic() >= self._next_flush:
            self.flush()

    def write_many(
        self, topic: str | int, datas: Iterable[bytes], log_times: Iterable[int]
    ) -> None:
        """Write several messages of one topic (same rules as :meth:`write`)."""
        info = self._by_channel[topic] if isinstance(topic, int) else self._topics[topic]
        if not isinstance(log_times, (list, tuple)):
            log_times = [int(t) for t in log_times]
        if not isinstance(datas, (list, tuple)):
            datas = list(datas)
        n = self._guard(self._mcap.add_messages, info.channel_id, datas, log_times)
        if n:
            info.count += n
            self._message_count += n
            lo, hi = min(log_times[:n]), max(log_times[:n])
            self._t_min = lo if self._t_min is None else min(self._t_min, lo)
            self._t_max = hi if self._t_max is None else max(self._t_max, hi)
        if self.auto_flush and time.monotonic() >= self._next_flush:
            self.flush()

    def add_metadata(self, name: str, data: Mapping[str, Any]) -> None:
        """Write an MCAP metadata record (values converted to str; non-str as JSON)."""
        clean = {str(k): (v if isinstance(v, str) else json.dumps(v)) for k, v in data.items()}
        self._guard(self._mcap.add_metadata, name, clean)

    def poll(self) -> bool:
        """Flush if the flush interval has passed (call regularly, e.g. once per tick)."""
        if not self._closed and self._error is None and time.monotonic() >= self._next_flush:
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """Close the open chunk, flush to the OS and rewrite ``metadata.yaml``."""
        if self._closed:
            return
        self._guard(self._mcap.flush)
        self._next_flush = time.monotonic() + self.flush_interval
        self._guard(self._write_metadata_yaml)

    # -- metadata ---------------------------------------------------------------------------------
    def bag_metadata(self) -> dict[str, Any]:
        """The rosbag2 ``BagMetadata`` of what was written so far (version 9 layout)."""
        start = self._t_min if self._t_min is not None else 0
        duration = (
            self._t_max - self._t_min if self._t_min is not None and self._t_max is not None else 0
        )
        rel = self.mcap_path.name
        topics = [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.msgtype,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": [dict(q) for q in t.qos],
                    "type_description_hash": t.type_hash,
                },
                "message_count": t.count,
            }
            for t in self._topics.values()
        ]
        return {
            "version": ROSBAG2_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": int(duration)},
            "starting_time": {"nanoseconds_since_epoch": int(start)},
            "message_count": self._message_count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [rel],
            "files": [
                {
                    "path": rel,
                    "starting_time": {"nanoseconds_since_epoch": int(start)},
                    "duration": {"nanoseconds": int(duration)},
                    "message_count": self._message_count,
                }
            ],
            "custom_data": None,
            "ros_distro": self.ros_distro,
        }

    def metadata_yaml(self) -> str:
        """``metadata.yaml`` text (the layout of :meth:`bag_metadata`), built from cached
        per-topic blocks: it is rewritten every flush, so it must be cheap."""
        start = self._t_min if self._t_min is not None else 0
        duration = (
            self._t_max - self._t_min if self._t_min is not None and self._t_max is not None else 0
        )
        rel = self.mcap_path.name
        parts = [
            "rosbag2_bagfile_information:\n",
            f"  version: {ROSBAG2_VERSION}\n",
            "  storage_identifier: mcap\n",
            f"  duration:\n    nanoseconds: {int(duration)}\n",
            f"  starting_time:\n    nanoseconds_since_epoch: {int(start)}\n",
            f"  message_count: {self._message_count}\n",
        ]
        if self._topics:
            parts.append("  topics_with_message_count:\n")
            for t in self._topics.values():
                if not t.yaml_head:
                    tm = {
                        "name": t.name,
                        "type": t.msgtype,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": [dict(q) for q in t.qos],
                        "type_description_hash": t.type_hash,
                    }
                    t.yaml_head = "    - topic_metadata:\n" + _indent(dump_yaml(tm), 8)
                parts.append(t.yaml_head)
                parts.append(f"      message_count: {t.count}\n")
        else:
            parts.append("  topics_with_message_count: []\n")
        parts += [
            "  compression_format: ''\n",
            "  compression_mode: ''\n",
            f"  relative_file_paths:\n    - {_scalar(rel)}\n",
            f"  files:\n    - path: {_scalar(rel)}\n",
            f"      starting_time:\n        nanoseconds_since_epoch: {int(start)}\n",
            f"      duration:\n        nanoseconds: {int(duration)}\n",
            f"      message_count: {self._message_count}\n",
            "  custom_data: ~\n",
            f"  ros_distro: {_scalar(self.ros_distro)}\n",
        ]
        return "".join(parts)

    def _write_metadata_yaml(self) -> None:
        text = self.metadata_yaml()
        tmp = self.path / ".metadata.yaml.tmp"
        with open(tmp, "w") as f:
            f.write(text)
        os.replace(tmp, self.path / "metadata.yaml")

    # -- closing ----------------------------------------------------------------------------------
    def close(self) -> None:
        """Finish the file: last chunk, ``rosbag2`` metadata record, summary, footer, yaml.

        After a write error the file is left as it is (readable up to the last good flush) and
        the original error is raised once.
        """
        if self._closed:
            return
        self._closed = True
        try:
            if self._error is not None:
                raise RecordingError(self._error)
            try:
                serialized = dump_yaml(self.bag_metadata())
                self._mcap.add_metadata("rosbag2", {"serialized_metadata": serialized})
                self._mcap.finish()
                self._stream.flush()
                if self._fsync_on_close:
                    os.fsync(self._stream.fileno())
                self._write_metadata_yaml()
            except OSError as exc:
                self._error = self._oserror("finishing bag", exc)
                raise RecordingError(self._error) from None
        finally:
            try:
                self._stream.close()
            except OSError:
                pass

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"BagWriter({str(self.path)!r}, messages={self._message_count})"
