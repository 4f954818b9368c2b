"""Fast CDR (XCDR1, little endian) encoders and decoders for the messages mc_ros streams.

Byte-identical to ``rclpy.serialization.serialize_message`` (tested), but need no ROS graph,
no rclpy and no message objects, and work on whole batches with numpy:

* ``std_msgs/msg/Float64``      -> :func:`float64`, :func:`float64_batch`, :func:`decode_float64`
* ``geometry_msgs/msg/WrenchStamped`` -> :func:`wrench_stamped`, :func:`wrench_stamped_batch`,
  :func:`decode_wrench_stamped`
* ``rosgraph_msgs/msg/Clock``   -> :func:`clock`, :func:`decode_clock`

CDR alignment is relative to the start of the payload, after the 4-byte encapsulation header
(``00 01 00 00``: CDR little endian, no options).

Other types (``/diagnostics``) are serialized by rclpy in the node; ``ParameterEvent`` is
:mod:`mc_ros.bag.parameter_events`. This module never imports rclpy.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Sequence

import numpy as np

__all__ = [
    "CDR_LE",
    "float64",
    "float64_batch",
    "wrench_stamped",
    "wrench_stamped_batch",
    "clock",
    "split_stamp",
    "decode_float64",
    "decode_wrench_stamped",
    "decode_clock",
    "FLOAT64",
    "WRENCH_STAMPED",
    "CLOCK",
]

FLOAT64 = "std_msgs/msg/Float64"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
CLOCK = "rosgraph_msgs/msg/Clock"

#: Encapsulation header: representation id CDR_LE (0x0001), options 0.
CDR_LE = b"\x00\x01\x00\x00"
_CDR_BE = b"\x00\x00\x00\x00"

_F64_DTYPE = np.dtype([("h", "<u4"), ("v", "<f8")])  # packed: itemsize 12
_HDR_U32 = np.frombuffer(CDR_LE, "<u4")[0]
_CLOCK = struct.Struct("<4siI")
_F64 = struct.Struct("<4sd")


def split_stamp(stamp_ns: int) -> tuple[int, int]:
    """ROS time (sec, nanosec) of an integer nanosecond stamp (nanosec in [0, 1e9))."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return sec, nsec


def float64(value: float) -> bytes:
    """CDR bytes of one ``std_msgs/msg/Float64``."""
    return _F64.pack(CDR_LE, value)


def float64_batch(values: Sequence[float] | np.ndarray) -> list[bytes]:
    """CDR bytes of one ``std_msgs/msg/Float64`` per value (vectorised)."""
    arr = np.empty(len(values), dtype=_F64_DTYPE)
    arr["h"] = _HDR_U32
    arr["v"] = values
    buf = arr.tobytes()
    return [buf[i : i + 12] for i in range(0, len(buf), 12)]


def _wrench_struct(frame_id: str) -> tuple[struct.Struct, bytes]:
    raw = frame_id.encode("utf-8")
    n = len(raw) + 1  # with the terminating NUL
    end = 12 + n  # payload offset after the string
    pad = (-end) % 8  # doubles align to 8
    return struct.Struct(f"<4siII{n}s{pad}x6d"), raw


_WRENCH_CACHE: dict[str, tuple[struct.Struct, bytes]] = {}


def _wrench(frame_id: str) -> tuple[struct.Struct, bytes]:
    s = _WRENCH_CACHE.get(frame_id)
    if s is None:
        if len(_WRENCH_CACHE) > 64:
            _WRENCH_CACHE.clear()
        s = _WRENCH_CACHE[frame_id] = _wrench_struct(frame_id)
    return s


def wrench_stamped(
    stamp_ns: int,
    frame_id: str,
    force: Sequence[float] = (0.0, 0.0, 0.0),
    torque: Sequence[float] = (0.0, 0.0, 0.0),
) -> bytes:
    """CDR bytes of one ``geometry_msgs/msg/WrenchStamped``."""
    st, raw = _wrench(frame_id)
    sec, nsec = split_stamp(stamp_ns)
    return st.pack(CDR_LE, sec, nsec, len(raw) + 1, raw, *force, *torque)


def wrench_stamped_batch(
    stamps_ns: Iterable[int], frame_id: str, force_x: Iterable[float]
) -> list[bytes]:
    """CDR bytes of ``WrenchStamped`` messages with only ``force.x`` set, one per stamp."""
    st, raw = _wrench(frame_id)
    n = len(raw) + 1
    pack = st.pack
    out = []
    for stamp, fx in zip(stamps_ns, force_x):
        sec, nsec = divmod(int(stamp), 1_000_000_000)
        out.append(pack(CDR_LE, sec, nsec, n, raw, float(fx), 0.0, 0.0, 0.0, 0.0, 0.0))
    return out


def clock(stamp_ns: int) -> bytes:
    """CDR bytes of one ``rosgraph_msgs/msg/Clock``."""
    sec, nsec = split_stamp(stamp_ns)
    return _CLOCK.pack(CDR_LE, sec, nsec)


# -- decoding --------------------------------------------------------------------------------


def _endian(data: bytes | memoryview) -> str:
    rep = data[1]
    if data[0] != 0 or rep not in (0, 1):
        raise ValueError(f"unsupported CDR representation {bytes(data[:2]).hex()}")
    return "<" if rep == 1 else ">"


def decode_float64(datas: Sequence[bytes]) -> np.ndarray:
    """Values of a sequence of CDR ``Float64`` messages (vectorised when all are 12-byte LE)."""
    if not datas:
        return np.empty(0)
    if all(len(d) == 12 for d in datas):
        arr = np.frombuffer(b"".join(datas), dtype=np.dtype([("h", "<u4"), ("v", "<f8")]))
        if np.all(arr["h"] == _HDR_U32):
            return arr["v"].astype(np.float64)
    out = np.empty(len(datas))
    for i, d in enumerate(datas):
        e = _endian(d)
        (out[i],) = struct.unpack_from(e + "d", d, 4)
    return out


def _decode_wrench_one(d: bytes) -> tuple[int, int, str, tuple[float, ...]]:
    e = _endian(d)
    sec, nsec, n = struct.unpack_from(e + "iII", d, 4)
    if n == 0 or 16 + n > len(d):
        raise ValueError("bad frame_id length in WrenchStamped")
    frame = bytes(d[16 : 16 + n - 1]).decode("utf-8", "replace")
    off = 12 + n
    off += (-off) % 8
    vals = struct.unpack_from(e + "6d", d, 4 + off)
    return sec, nsec, frame, vals


def decode_wrench_stamped(datas: Sequence[bytes]) -> dict[str, np.ndarray | list[str]]:
    """Header stamps [ns], frame ids and the six wrench components of CDR ``WrenchStamped``s.

    Returns a dict with ``stamp_ns`` (int64), ``frame_id`` (list of str, usually all equal),
    ``force_x`` ... ``torque_z`` (float64 arrays).
    """
    m = len(datas)
    keys = ("force_x", "force_y", "force_z", "torque_x", "torque_y", "torque_z")
    if m == 0:
        out: dict = {k: np.empty(0) for k in keys}
        out["stamp_ns"] = np.empty(0, np.int64)
        out["frame_id"] = []
        return out
    first = datas[0]
    length = len(first)
    fast = all(len(d) == length for d in datas) and first[:4] == CDR_LE
    if fast:
        (n,) = struct.unpack_from("<I", first, 12)
        off = 12 + n
        pad = (-off) % 8
        dt = np.dtype(
            {
                "names": ["h", "sec", "nsec", "n", "frame", "w"],
                "formats": ["<u4", "<i4", "<u4", "<u4", f"S{n}", ("<f8", 6)],
                "offsets": [0, 4, 8, 12, 16, 4 + off + pad],
                "itemsize": length,
            }
        )
        if 4 + off + pad + 48 <= length:
            arr = np.frombuffer(b"".join(datas), dtype=dt)
            if np.all(arr["n"] == n) and np.all(arr["h"] == _HDR_U32):
                out = {k: arr["w"][:, i].copy() for i, k in enumerate(keys)}
                out["stamp_ns"] = arr["sec"].astype(np.int64) * 1_000_000_000 + arr["nsec"]
                frames = np.unique(arr["frame"])
                if len(frames) == 1:
                    f = frames[0].rstrip(b"\x00").decode("utf-8", "replace")
                    out["frame_id"] = [f] * m
                else:
                    out["frame_id"] = [
                        x.rstrip(b"\x00").decode("utf-8", "replace") for x in arr["frame"]
                    ]
                return out
    stamps = np.empty(m, np.int64)
    w = np.empty((m, 6))
    frames_l = []
    for i, d in enumerate(datas):
        sec, nsec, frame, vals = _decode_wrench_one(d)
        stamps[i] = sec * 1_000_000_000 + nsec
        w[i] = vals
        frames_l.append(frame)
    out = {k: w[:, i].copy() for i, k in enumerate(keys)}
    out["stamp_ns"] = stamps
    out["frame_id"] = frames_l
    return out


def decode_clock(datas: Sequence[bytes]) -> np.ndarray:
    """Clock times [ns] (int64) of CDR ``rosgraph_msgs/msg/Clock`` messages."""
    out = np.empty(len(datas), np.int64)
    for i, d in enumerate(datas):
        e = _endian(d)
        sec, nsec = struct.unpack_from(e + "iI", d, 4)
        out[i] = sec * 1_000_000_000 + nsec
    return out
