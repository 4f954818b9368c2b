"""Message bytes read back from MCAP chunks: decompression, and the lazy byte sequences of
``read_bag(..., lazy_raw=True)``.

:class:`ChunkStore` remembers where each message's bytes are in the files (chunk, offset,
length: ~24 bytes per message) and reads them back on demand through a small cache of
decompressed chunks; :class:`LazyDatas` is the read-only sequence of bytes a topic (or a
player's merged schedule) holds instead of the bytes themselves.
"""

from __future__ import annotations

import zlib
from array import array
from pathlib import Path

import numpy as np

__all__ = ["decompress", "ChunkStore", "LazyDatas", "MAX_CHUNK_BYTES"]

#: Refuse chunks claiming to decompress to more than this (memory bounded by the data).
MAX_CHUNK_BYTES = 1 << 30


def decompress(compression: str, data, size: int, crc: int = 0) -> bytes:
    """Chunk records; ValueError (one line) for anything wrong, CRC checked when present."""
    if size > MAX_CHUNK_BYTES or size > 5000 * len(data) + (1 << 20):
        raise ValueError(f"chunk claims {size} uncompressed bytes from {len(data)}")
    try:
        if compression == "":
            out = bytes(data)
        elif compression == "zstd":
            import zstandard

            out = zstandard.ZstdDecompressor().decompress(bytes(data), max_output_size=size)
        elif compression == "lz4":
            import lz4.frame

            # at most one byte more than claimed: a frame that expands further is refused below
            out = lz4.frame.LZ4FrameDecompressor().decompress(bytes(data), max_length=size + 1)
        else:
            raise ValueError(f"unsupported chunk compression {compression!r}")
    except ValueError:
        raise
    except Exception as exc:  # noqa: BLE001 - zstd/lz4 errors on damaged data
        raise ValueError(f"{type(exc).__name__}: {exc}") from None
    if len(out) != size:
        raise ValueError("chunk decompressed to the wrong size")
    if crc and zlib.crc32(out) != crc:
        raise ValueError("chunk CRC mismatch")
    return out


class ChunkStore:
    """Where each message's bytes are in the files, for ``read_bag(..., lazy_raw=True)``: chunk
    locations plus (chunk, offset, length) per message; bytes are read back on demand through a
    small cache of decompressed chunks (a player walks the chunks nearly in order). A file that
    is not a regular file (a pipe) cannot be read twice: its bytes are kept in :attr:`memory`."""

    CACHE_CHUNKS = 16

    def __init__(self):
        #: file, offset and length of the compressed records, compression, size, crc
        self.chunks: list[tuple[Path, int, int, str, int, int]] = []
        self.files: list[Path] = []
        #: the bytes of the files that cannot be read again (pipes, devices), by path
        self.memory: dict[Path, bytes] = {}
        self.loc_chunk = array("q")  # chunk index, or -1 - file index (record not in a chunk)
        self.loc_off = array("q")
        self.loc_len = array("q")
        self._cache: dict[int, bytes] = {}
        self._last, self._last_data = -1, b""

    def add(self, chunk: int, off: int, length: int) -> int:
        self.loc_chunk.append(chunk)
        self.loc_off.append(off)
        self.loc_len.append(length)
        return len(self.loc_len) - 1

    def finish(self) -> None:
        self.loc_chunk, self.loc_off, self.loc_len = (
            np.frombuffer(a, dtype=np.int64) if len(a) else np.zeros(0, np.int64)
            for a in (self.loc_chunk, self.loc_off, self.loc_len)
        )

    def _read(self, path: Path, at: int, n: int) -> bytes:
        """``n`` bytes of ``path`` from offset ``at`` (from :attr:`memory` for a pipe)."""
        kept = self.memory.get(path)
        if kept is not None:
            return kept[at : at + n]
        with open(path, "rb") as f:
            f.seek(at)
            return f.read(n)

    def _chunk(self, c: int) -> bytes:
        data = self._cache.pop(c, None)
        if data is None:
            path, at, rlen, comp, size, crc = self.chunks[c]
            data = decompress(comp, self._read(path, at, rlen), size, crc)
            if len(self._cache) >= self.CACHE_CHUNKS:
                self._cache.pop(next(iter(self._cache)))
        self._cache[c] = data  # most recently used last
        return data

    def get(self, loc: int) -> bytes:
        c, off, n = int(self.loc_chunk[loc]), int(self.loc_off[loc]), int(self.loc_len[loc])
        if c < 0:
            return self._read(self.files[-1 - c], off, n)
        if c != self._last:  # consecutive messages mostly share a chunk
            self._last, self._last_data = c, self._chunk(c)
        return self._last_data[off : off + n]


class LazyDatas:
    """A read-only sequence of message bytes read from the file when indexed (see
    ``read_bag(..., lazy_raw=True)``): memory is ~24 bytes per message instead of the bytes."""

    def __init__(self, store: ChunkStore, locs: np.ndarray):
        self._store = store
        self._locs = np.asarray(locs, dtype=np.int64)

    def __len__(self) -> int:
        return int(self._locs.size)

    def lengths(self) -> np.ndarray:
        """The byte length of every message (int64), without reading the bytes."""
        return np.asarray(self._store.loc_len, dtype=np.int64)[self._locs]

    def __getitem__(self, i: int) -> bytes:
        return self._store.get(int(self._locs[i]))

    def __iter__(self):
        get = self._store.get
        for loc in self._locs.tolist():
            yield get(loc)

    def take(self, idx) -> LazyDatas:
        """The messages at positions ``idx``, in that order."""
        return LazyDatas(self._store, self._locs[np.asarray(idx, dtype=np.int64)])

    @staticmethod
    def concat(parts: list[LazyDatas]) -> LazyDatas:
        stores = {id(p._store) for p in parts}
        if len(stores) > 1:
            raise ValueError("LazyDatas of different bags")
        locs = np.concatenate([p._locs for p in parts]) if parts else np.zeros(0, np.int64)
        return LazyDatas(parts[0]._store if parts else ChunkStore(), locs)
