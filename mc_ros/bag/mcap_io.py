"""A small, fast MCAP writer (spec: mcap.dev/spec), used by :class:`BagWriter`.

The ``mcap`` package's Writer builds every record through several Python objects (~15 us per
message); at sim_node's 1000 Hz x 6 topics that is most of the node's CPU. This writer appends
each message record with one ``struct.pack`` to the open chunk (a ``bytearray``) and keeps the
message index as two flat lists per channel. Output: the same records, chunked and indexed
(schemas and channels in the chunk where they are first needed and repeated in the summary,
message indexes after each chunk, chunk/metadata indexes, statistics, summary offsets, footer
with summary CRC), readable by the ``mcap`` library, rosbags and rosbag2.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Mapping, Sequence
from typing import IO

__all__ = ["McapStreamWriter", "MAGIC"]

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = (
    0x01,
    0x02,
    0x03,
    0x04,
    0x05,
    0x06,
)
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_METADATA = 0x07, 0x08, 0x0B, 0x0C
OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0D, 0x0E, 0x0F

_MSG = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log_time, publish_time
_REC = struct.Struct("<BQ")
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")


def _str(s: str) -> bytes:
    b = s.encode("utf-8")
    return _U32.pack(len(b)) + b


def _bytes32(b: bytes) -> bytes:
    return _U32.pack(len(b)) + b


def _map(m: Mapping[str, str]) -> bytes:
    body = b"".join(_str(k) + _str(v) for k, v in m.items())
    return _U32.pack(len(body)) + body


def _record(op: int, body: bytes) -> bytes:
    return _REC.pack(op, len(body)) + body


class McapStreamWriter:
    """Write MCAP records to a binary stream. ``compression``: "zstd", "lz4" or ""."""

    def __init__(
        self,
        stream: IO[bytes],
        *,
        compression: str = "zstd",
        chunk_size: int = 1 << 20,
        profile: str = "ros2",
        library: str = "mc_ros",
    ):
        if compression not in ("zstd", "lz4", ""):
            raise ValueError(f"compression {compression!r}: expected zstd, lz4 or ''")
        self._out = stream
        self._pos = 0
        self._compression = compression
        self._compress: Callable[[bytes], bytes] | None
        if compression == "zstd":
            import zstandard

            self._compress = zstandard.ZstdCompressor(level=3).compress
        elif compression == "lz4":
            import lz4.frame

            self._compress = lz4.frame.compress
        else:
            self._compress = None
        self.chunk_size = int(chunk_size)
        self._schemas: dict[int, bytes] = {}  # id -> record body
        self._channels: dict[int, bytes] = {}
        self._chunk = bytearray()
        self._idx: dict[int, tuple[list[int], list[int]]] = {}
        self._chunk_t0: int | None = None
        self._chunk_t1 = 0
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._counts: dict[int, int] = {}
        self.message_count = 0
        self._t_min: int | None = None
        self._t_max = 0
        self._metadata_count = 0
        self._chunk_count = 0
        self._emit(MAGIC)
        self._emit(_record(OP_HEADER, _str(profile) + _str(library)))

    def _emit(self, data: bytes) -> None:
        self._out.write(data)
        self._pos += len(data)

    # -- definitions ---------------------------------------------------------------------------
    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        body = _U16.pack(sid) + _str(name) + _str(encoding) + _bytes32(data)
        self._schemas[sid] = body
        self._chunk += _record(OP_SCHEMA, body)
        return sid

    def add_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: Mapping[str, str]
    ) -> int:
        cid = len(self._channels) + 1
        body = (
            _U16.pack(cid)
            + _U16.pack(schema_id)
            + _str(topic)
            + _str(message_encoding)
            + _map(metadata)
        )
        self._channels[cid] = body
        self._chunk += _record(OP_CHANNEL, body)
        self._counts[cid] = 0
        return cid

    # -- messages -----------------------------------------------------------------------------
    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int | None = None
    ) -> None:
        self.add_messages(
            channel_id, (data,), (log_time,), None if publish_time is None else (publish_time,)
        )

    def add_messages(
        self,
        channel_id: int,
        datas: Sequence[bytes],
        log_times: Sequence[int],
        publish_times: Sequence[int] | None = None,
    ) -> int:
        """Append messages of one channel (publish time = log time unless given).

        A chunk is finished as soon as it reaches ``chunk_size`` (uncompressed).
        """
        if channel_id not in self._channels:
            raise KeyError(f"unknown channel {channel_id}")
        pubs = log_times if publish_times is None else publish_times
        total = len(datas)
        i = 0
        while i < total:
            i = self._append(channel_id, datas, log_times, pubs, i, total)
            if len(self._chunk) >= self.chunk_size:
                self.finish_chunk()
        return total

    def _append(self, channel_id, datas, log_times, pubs, start, stop) -> int:
        chunk = self._chunk
        idx = self._idx.get(channel_id)
        if idx is None:
            idx = self._idx[channel_id] = ([], [])
        ts, offs = idx
        pack = _MSG.pack
        limit = self.chunk_size
        lo = hi = log_times[start]
        i = start
        while i < stop:
            data, t = datas[i], log_times[i]
            offs.append(len(chunk))
            ts.append(t)
            chunk += pack(OP_MESSAGE, 22 + len(data), channel_id, 0, t, pubs[i])
            chunk += data
            if t < lo:
                lo = t
            elif t > hi:
                hi = t
            i += 1
            if len(chunk) >= limit:
                break
        n = i - start
        self._counts[channel_id] += n
        self.message_count += n
        if self._chunk_t0 is None or lo < self._chunk_t0:
            self._chunk_t0 = lo
        if hi > self._chunk_t1:
            self._chunk_t1 = hi
        if self._t_min is None or lo < self._t_min:
            self._t_min = lo
        if hi > self._t_max:
            self._t_max = hi
        return i

    def finish_chunk(self) -> None:
        """Write the open chunk (if it holds a message) and its message indexes."""
        if not self._idx:
            return
        raw = bytes(self._chunk)
        data = self._compress(raw) if self._compress is not None else raw
        t0, t1 = self._chunk_t0 or 0, self._chunk_t1
        body = (
            struct.pack("<QQQI", t0, t1, len(raw), zlib.crc32(raw))
            + _str(self._compression)
            + _U64.pack(len(data))
        )
        chunk_start = self._pos
        self._emit(_REC.pack(OP_CHUNK, len(body) + len(data)) + body)
        self._emit(data)
        chunk_length = self._pos - chunk_start
        index_start = self._pos
        offsets = []
        parts = []
        pos = index_start
        for cid, (ts, offs) in self._idx.items():
            inter = [v for pair in zip(ts, offs) for v in pair]
            arr = struct.pack(f"<{len(inter)}Q", *inter)
            rec = _record(OP_MESSAGE_INDEX, _U16.pack(cid) + _bytes32(arr))
            offsets.append(_U16.pack(cid) + _U64.pack(pos))
            pos += len(rec)
            parts.append(rec)
        self._emit(b"".join(parts))
        index_length = self._pos - index_start
        offs_map = b"".join(offsets)
        self._chunk_indexes.append(
            _record(
                OP_CHUNK_INDEX,
                struct.pack("<QQQQ", t0, t1, chunk_start, chunk_length)
                + _U32.pack(len(offs_map))
                + offs_map
                + _U64.pack(index_length)
                + _str(self._compression)
                + struct.pack("<QQ", len(data), len(raw)),
            )
        )
        self._chunk_count += 1
        self._chunk = bytearray()
        self._idx = {}
        self._chunk_t0 = None
        self._chunk_t1 = 0

    # -- metadata ------------------------------------------------------------------------------
    def add_metadata(self, name: str, metadata: Mapping[str, str]) -> None:
        """A metadata record (between chunks: the open chunk is finished first)."""
        self.finish_chunk()
        rec = _record(OP_METADATA, _str(name) + _map(metadata))
        start = self._pos
        self._emit(rec)
        self._metadata_indexes.append(
            _record(OP_METADATA_INDEX, struct.pack("<QQ", start, len(rec)) + _str(name))
        )
        self._metadata_count += 1

    def flush(self) -> None:
        self.finish_chunk()
        self._out.flush()

    # -- closing -------------------------------------------------------------------------------
    def finish(self) -> None:
        """Last chunk, data end, summary (schemas, channels, statistics, indexes), footer."""
        if self._chunk and not self._idx:
            # definitions registered but never used: keep them in a chunk of their own? They
            # are repeated in the summary, which suffices.
            self._chunk = bytearray()
        self.finish_chunk()
        self._emit(_record(OP_DATA_END, _U32.pack(0)))
        summary_start = self._pos
        groups: list[tuple[int, bytes]] = [
            (OP_SCHEMA, b"".join(_record(OP_SCHEMA, b) for b in self._schemas.values())),
            (OP_CHANNEL, b"".join(_record(OP_CHANNEL, b) for b in self._channels.values())),
        ]
        counts = b"".join(_U16.pack(c) + _U64.pack(n) for c, n in self._counts.items())
        stats = (
            _U64.pack(self.message_count)
            + _U16.pack(len(self._schemas))
            + struct.pack("<IIII", len(self._channels), 0, self._metadata_count, self._chunk_count)
            + struct.pack("<QQ", self._t_min or 0, self._t_max)
            + _U32.pack(len(counts))
            + counts
        )
        groups.append((OP_STATISTICS, _record(OP_STATISTICS, stats)))
        groups.append((OP_CHUNK_INDEX, b"".join(self._chunk_indexes)))
        groups.append((OP_METADATA_INDEX, b"".join(self._metadata_indexes)))
        summary = bytearray()
        offsets = bytearray()
        for op, blob in groups:
            if not blob:
                continue
            offsets += _record(
                OP_SUMMARY_OFFSET, struct.pack("<BQQ", op, summary_start + len(summary), len(blob))
            )
            summary += blob
        summary_offset_start = summary_start + len(summary)
        summary += offsets
        footer_head = struct.pack("<BQQQ", OP_FOOTER, 20, summary_start, summary_offset_start)
        crc = zlib.crc32(footer_head, zlib.crc32(bytes(summary)))
        self._emit(bytes(summary))
        self._emit(footer_head + _U32.pack(crc))
        self._emit(MAGIC)
        self._out.flush()
