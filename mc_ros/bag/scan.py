"""MCAP scanning for :mod:`mc_ros.bag.reader`: record by record, needing no summary or footer.

:func:`scan_files` walks the data section of each ``.mcap`` file record by record, so that a
file cut short by a killed writer is read up to its last complete record and a damaged chunk is
skipped (and said so). It collects the schemas, channels, metadata records and, per channel,
every message's log time and bytes -- or, for ``read_bag(..., lazy_raw=True)``, only where the
bytes are (:class:`~mc_ros.bag.chunks.ChunkStore`), read back on demand through
:class:`~mc_ros.bag.chunks.LazyDatas`.
:meth:`Scans.topics` merges the channels of all files by topic name, in log-time order.
Decoding is the reader's business; this module knows only the MCAP records (mcap.dev/spec, the
opcodes of :mod:`mc_ros.bag.mcap_io`).
"""

from __future__ import annotations

import os
import stat
import struct
from array import array
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mc_ros.bag.chunks import ChunkStore, LazyDatas, decompress
from mc_ros.bag.mcap_file import read_mcap
from mc_ros.bag.mcap_io import (
    MAGIC,
    OP_CHANNEL,
    OP_CHUNK,
    OP_DATA_END,
    OP_FOOTER,
    OP_HEADER,
    OP_MESSAGE,
    OP_METADATA,
    OP_SCHEMA,
)
from mc_ros.bag.writer import RESET_METADATA, BagError

__all__ = ["scan_files", "Scans", "ScannedTopic", "Scan"]

_REC = struct.Struct("<BQ")
_MSG_HDR = struct.Struct("<HIQQ")
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_CHUNK_HDR = struct.Struct("<QQQI")
_I64_MAX = (1 << 63) - 1


def _string(buf, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    if pos + n > len(buf):
        raise ValueError("string runs past its record")
    return bytes(buf[pos : pos + n]).decode("utf-8"), pos + n


def _map(buf, pos: int) -> tuple[dict[str, str], int]:
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    end = pos + n
    if end > len(buf):
        raise ValueError("map runs past its record")
    out = {}
    while pos < end:
        k, pos = _string(buf, pos)
        v, pos = _string(buf, pos)
        out[k] = v
    return out, end


class Scan:
    """What one file's records hold: schemas, channels, metadata, and per channel the log times
    and message bytes (or their locations in lazy mode)."""

    def __init__(
        self, store: ChunkStore | None = None, file_no: int = 0, publish_times: bool = False
    ):
        self.store = store  #: lazy mode: message locations instead of bytes
        self.file_no = file_no
        self._chunk_no = -1 - file_no  # where messages being parsed are (-1 - file: not chunked)
        self.schemas: dict[int, tuple[str, str, str]] = {}  # id -> name, encoding, text
        self.channels: dict[int, tuple[str, int, str, dict]] = {}  # id -> topic, schema, enc, md
        self.times: dict[int, array] = {}  # int64 log times per channel
        self.datas: dict[int, list[bytes]] = {}  # message bytes per channel
        self.locs: dict[int, array] = {}  # lazy mode instead: ChunkStore locations per channel
        #: int64 publish times per channel (``publish_times=True`` only)
        self.pubs: dict[int, array] | None = {} if publish_times else None
        self.metadata: dict[str, dict[str, str]] = {}
        self.resets: list[dict[str, str]] = []  # every mc_ros.reset record, file order
        self.profile = ""
        self.library = ""
        self.messages = 0
        self.skipped_bytes = 0  #: bytes of damaged records (chunks, ...) skipped
        self.bad_messages = 0  #: damaged message records skipped
        self.data_end: int | None = None  #: offset after the data-end record
        self.problems: list[str] = []

    @staticmethod
    def _check_chunk(inner: bytes) -> str:
        """'' when ``inner`` is a clean sequence of records, else what is wrong."""
        pos, end = 0, len(inner)
        while pos + 9 <= end:
            _op, length = _REC.unpack_from(inner, pos)
            pos += 9 + length
        return "" if pos == end else "records do not fill the chunk"

    def records(self, buf, pos: int, end: int, top: bool) -> tuple[int, bool, str]:
        """Parse records in buf[pos:end]; returns (pos reached, data end seen, problem).

        A damaged record whose length is intact (a chunk, schema, channel, metadata or message
        record that does not parse) is skipped and noted in :attr:`problems`; a record running
        past ``end`` stops the scan there (a truncated file)."""
        unpack_rec = _REC.unpack_from
        unpack_msg = _MSG_HDR.unpack_from
        times, datas, locs, pubs = self.times, self.datas, self.locs, self.pubs
        while pos + 9 <= end:
            op, length = unpack_rec(buf, pos)
            body = pos + 9
            stop = body + length
            if stop > end:
                if self.data_end is not None:  # cut in the summary: all data was read
                    return self.data_end, True, ""
                return pos, False, "incomplete record at the end"
            if op == OP_MESSAGE:
                if length < 22:  # shorter than a message header: damaged
                    self._bad_message(stop - pos)
                    pos = stop
                    continue
                cid, _seq, log_time, pub = unpack_msg(buf, body)
                if log_time > _I64_MAX or (pubs is not None and pub > _I64_MAX):
                    self._bad_message(stop - pos)  # a time >= 2**63 ns: damaged
                    pos = stop
                    continue
                lst = times.get(cid)
                if lst is None:  # channel defined earlier, or later (summary), or lost
                    lst = times[cid] = array("q")
                    if self.store is None:
                        datas[cid] = []
                    else:
                        locs[cid] = array("q")
                    if pubs is not None:
                        pubs[cid] = array("q")
                lst.append(log_time)
                if pubs is not None:
                    pubs[cid].append(pub)
                if self.store is None:
                    datas[cid].append(bytes(buf[body + 22 : stop]))
                else:
                    locs[cid].append(self.store.add(self._chunk_no, body + 22, stop - body - 22))
                self.messages += 1
            elif op == OP_CHUNK:
                if not top:
                    return pos, False, "nested chunk"
                self._chunk(buf, pos, body, stop)
            elif op == OP_SCHEMA or op == OP_CHANNEL or (op == OP_METADATA and top):
                try:
                    self._definition(op, buf, body)
                except (ValueError, struct.error) as exc:  # (UnicodeDecodeError: a ValueError)
                    what = {OP_SCHEMA: "schema", OP_CHANNEL: "channel"}.get(op, "metadata")
                    self.problems.append(f"bad {what} record at byte {pos} skipped ({exc})")
                    self.skipped_bytes += stop - pos
            elif op == OP_HEADER and top:
                try:
                    self.profile, p = _string(buf, body)
                    self.library, p = _string(buf, p)
                except (ValueError, struct.error):
                    pass
            elif op == OP_DATA_END and top:
                self.data_end = stop  # the summary follows: its schemas/channels are read too
            elif op == OP_FOOTER and top:
                return (self.data_end or stop), True, ""
            pos = stop
        if self.data_end is not None:
            return self.data_end, True, ""
        if pos < end:
            return pos, False, "incomplete record at the end"
        return pos, False, ("" if not top else "no data-end record")

    def _bad_message(self, size: int) -> None:
        """A message record too short or with a time beyond int64: skipped, counted."""
        self.bad_messages += 1
        self.skipped_bytes += size

    def _chunk(self, buf, pos: int, body: int, stop: int) -> None:
        """The chunk record at ``pos``: its records parsed, or the chunk skipped if damaged."""
        try:
            _t0, _t1, usize, crc = _CHUNK_HDR.unpack_from(buf, body)
            comp, p = _string(buf, body + 28)
            (rlen,) = _U64.unpack_from(buf, p)
            p += 8
            if p + rlen > stop:
                raise ValueError("chunk records run past the chunk")
            inner = decompress(comp, memoryview(buf)[p : p + rlen], usize, crc)
            problem = self._check_chunk(inner)
        except (ValueError, struct.error, ImportError) as exc:
            problem = str(exc)
        if problem:  # skip the damaged chunk, go on with the next record
            self.problems.append(f"bad chunk at byte {pos} skipped ({problem})")
            self.skipped_bytes += stop - pos
            return
        if self.store is not None:
            self.store.chunks.append((self.store.files[self.file_no], p, rlen, comp, usize, crc))
            self._chunk_no = len(self.store.chunks) - 1
        _end, _done, nested = self.records(inner, 0, len(inner), top=False)
        if nested:
            self.problems.append(f"chunk at byte {pos}: {nested}; the rest of the chunk skipped")
        self._chunk_no = -1 - self.file_no

    def _definition(self, op: int, buf, body: int) -> None:
        """A schema, channel or (top-level) metadata record (ValueError when damaged)."""
        if op == OP_SCHEMA:
            (sid,) = _U16.unpack_from(buf, body)
            name, p = _string(buf, body + 2)
            enc, p = _string(buf, p)
            (n,) = _U32.unpack_from(buf, p)
            text = bytes(buf[p + 4 : p + 4 + n]).decode("utf-8", "replace")
            self.schemas[sid] = (name, enc, text)
        elif op == OP_CHANNEL:
            cid, sid = struct.unpack_from("<HH", buf, body)
            topic, p = _string(buf, body + 4)
            enc, p = _string(buf, p)
            md, p = _map(buf, p)
            self.channels[cid] = (topic, sid, enc, md)
        else:
            name, p = _string(buf, body)
            md, p = _map(buf, p)
            if name == RESET_METADATA:
                self.resets.append(md)
            else:
                self.metadata[name] = md


@dataclass
class ScannedTopic:
    """One topic's messages over all files, in log-time order (ties in file order)."""

    name: str
    msgtype: str  #: the schema name, "" when the schema was lost
    schema_text: str
    message_encoding: str
    metadata: dict[str, str]  #: the channel's metadata (``offered_qos_profiles``, ...)
    log_time_ns: np.ndarray  #: int64 [ns]
    datas: Sequence[bytes]  #: message bytes (a :class:`LazyDatas` in lazy mode)
    publish_time_ns: np.ndarray | None = None  #: int64 [ns] (``publish_times=True`` only)


@dataclass
class Scans:
    """Every file of a bag scanned, and what could not be read."""

    scans: list[Scan]
    store: ChunkStore | None  #: lazy mode: where the message bytes are
    file_size: int = 0  #: bytes in all files
    bytes_read: int = 0  #: offset reached in the data sections, summed
    bytes_skipped: int = 0  #: damaged records (chunks, ...) skipped
    complete: bool = True  #: every record of every data section read
    data_end: bool = True  #: every data-end record reached
    reasons: list[str] = field(default_factory=list)  #: why not complete, per file
    warnings: list[str] = field(default_factory=list)

    @property
    def messages(self) -> int:
        return sum(s.messages for s in self.scans)

    def metadata(self) -> dict[str, dict[str, str]]:
        """Every metadata record by name (a later file's record replaces an earlier one's)."""
        out: dict[str, dict[str, str]] = {}
        for s in self.scans:
            out.update(s.metadata)
        return out

    def resets(self) -> list[dict[str, str]]:
        """Every ``mc_ros.reset`` record, in file order."""
        return [md for s in self.scans for md in s.resets]

    def first_log_time(self) -> int | None:
        firsts = [min(t) for s in self.scans for t in s.times.values() if t]
        return min(firsts) if firsts else None

    def topics(self, warnings: list[str]) -> dict[str, ScannedTopic]:
        """The channels of all files merged by topic name; lost messages noted in ``warnings``."""
        lazy = self.store is not None
        # topic -> [type, schema text, encoding, md, times, datas, publish times or None]
        gathered: dict[str, list] = {}
        for s in self.scans:
            orphans = sum(len(v) for c, v in s.times.items() if c not in s.channels)
            if orphans:
                warnings.append(
                    f"{orphans} messages on channels whose definition was lost "
                    "(damaged chunk) dropped"
                )
            for cid, (topic, sid, enc, md) in s.channels.items():
                name, _senc, text = s.schemas.get(sid, ("", "", ""))
                g = gathered.setdefault(
                    topic,
                    [
                        name,
                        text,
                        enc,
                        md,
                        array("q"),
                        array("q") if lazy else [],
                        None if s.pubs is None else array("q"),
                    ],
                )
                g[4].extend(s.times.get(cid, ()))
                g[5].extend(s.locs.get(cid, ()) if lazy else s.datas.get(cid, ()))
                if s.pubs is not None:
                    g[6].extend(s.pubs.get(cid, ()))
        return {topic: self._topic(topic, *g) for topic, g in gathered.items()}

    def _topic(
        self,
        topic: str,
        name: str,
        text: str,
        enc: str,
        md: dict[str, str],
        times: array,
        datas,
        pubs: array | None,
    ) -> ScannedTopic:
        log_times = _int64(times)
        publish = None if pubs is None else _int64(pubs)
        if self.store is not None:
            datas = _int64(datas)
        if len(log_times) > 1 and np.any(np.diff(log_times) < 0):
            order = np.argsort(log_times, kind="stable")
            log_times = log_times[order]
            datas = datas[order] if self.store is not None else [datas[i] for i in order]
            publish = None if publish is None else publish[order]
        if self.store is not None:
            datas = LazyDatas(self.store, datas)
        return ScannedTopic(
            name=topic,
            msgtype=name,
            schema_text=text,
            message_encoding=enc,
            metadata=md,
            log_time_ns=log_times,
            datas=datas,
            publish_time_ns=publish,
        )


def _int64(values: array) -> np.ndarray:
    """An ``array("q")`` as an int64 numpy array (a copy)."""
    return np.frombuffer(values, dtype=np.int64).copy() if len(values) else np.zeros(0, np.int64)


def scan_files(files: Sequence[Path], lazy: bool = False, publish_times: bool = False) -> Scans:
    """Scan every file's records (see the module docstring); BagError when one is no MCAP file
    or when nothing, not even a channel, could be read of a damaged bag. ``publish_times``:
    keep the messages' publish times too (:attr:`ScannedTopic.publish_time_ns`)."""
    store = ChunkStore() if lazy else None
    if store is not None:
        store.files = list(files)
    out = Scans(scans=[], store=store)
    for f in files:
        buf = read_mcap(f)
        if store is not None and not stat.S_ISREG(os.stat(f).st_mode):
            store.memory[f] = buf  # a pipe cannot be read again
        scan = Scan(store, len(out.scans), publish_times)
        pos, done, problem = scan.records(buf, 8, len(buf), top=True)
        buf_ends_with_magic = len(buf) >= 16 and buf[-8:] == MAGIC
        size = len(buf)
        del buf
        out.scans.append(scan)
        if scan.bad_messages:
            scan.problems.append(f"{scan.bad_messages} damaged message records skipped")
        if scan.problems:
            out.complete = False
            out.reasons.extend(f"{f.name}: {p}" for p in scan.problems)
            out.bytes_skipped += scan.skipped_bytes
        if done and not buf_ends_with_magic:
            out.warnings.append(f"{f.name}: summary or footer cut short (all data present)")
        out.file_size += size
        out.bytes_read += pos
        if not done:
            out.complete = False
            out.data_end = False
            out.reasons.append(f"{f.name}: {problem or 'no data-end record'}")
        if scan.profile and scan.profile != "ros2":
            out.warnings.append(f"{f.name}: MCAP profile is {scan.profile!r}, not 'ros2'")
    if not out.complete and out.messages == 0 and not any(s.channels for s in out.scans):
        raise BagError(f"{str(files[0])!r}: truncated before any channel was written")
    if store is not None:
        store.finish()
    return out
