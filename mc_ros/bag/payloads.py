"""Do a channel's payloads fit its message type? A check before decoding or publishing them.

A bag may carry, under a type's name, bytes of another type (a ``Float64`` topic carrying
``WrenchStamped`` messages, a damaged or hand-made bag). Decoding them gives garbage; publishing
them makes the middleware refuse every write. :func:`check_payloads` says why (one line) or
gives ``""``:

* from the ``ros2msg`` definition, the CDR size of the type (:func:`layout`): every payload of a
  type without strings or sequences (``Float64``, ``Clock``) has exactly that size (or that size
  padded to a multiple of 4, as DDS sends it); any other type's payloads have at least the size
  with every string and sequence empty;
* a sample of at most :data:`SAMPLE` payloads (first, last, evenly spaced) starts with a CDR
  encapsulation header and, for the types of variable size, decodes with the definition
  (mcap_ros2's dynamic decoder).

Sizes are those of XCDR1 (what ROS 2 Jazzy sends): each primitive aligned to its size (at most
8) from the start of the payload after the 4-byte header; a string is a uint32 length, the bytes
and a NUL; a sequence a uint32 length and the elements. No rclpy.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

__all__ = ["Layout", "layout", "check_payloads", "payload_lengths", "definition_for", "SAMPLE"]

#: Payloads decoded per channel (the sizes of all are checked).
SAMPLE = 16
#: Bytes of the primitive types.
PRIMITIVES = {
    "bool": 1,
    "byte": 1,
    "char": 1,
    "int8": 1,
    "uint8": 1,
    "int16": 2,
    "uint16": 2,
    "int32": 4,
    "uint32": 4,
    "float32": 4,
    "int64": 8,
    "uint64": 8,
    "float64": 8,
}
#: Types mcap_ros2 (and rosbag2) know without a definition in the schema.
_BUILTIN = {
    "builtin_interfaces/Time": [("int32", None), ("uint32", None)],
    "builtin_interfaces/Duration": [("int32", None), ("uint32", None)],
}
_SEPARATOR = re.compile(r"^=+\s*$", re.M)
_FIELD = re.compile(r"^([A-Za-z][\w/]*)(<=\d+)?(?:\[(<=)?(\d*)\])?$")
_CONSTANT = re.compile(r"^\S+\s+[A-Za-z]\w*\s*=")
_MAX_ELEMENTS = 100_000
_MAX_DEPTH = 32


@dataclass(frozen=True)
class Layout:
    """CDR size of a message type, header included."""

    min_size: int  #: [bytes] with every string and sequence empty
    fixed: bool  #: no string or sequence anywhere: every message has min_size bytes


def _normal(name: str) -> str:
    """``pkg/msg/Type`` -> ``pkg/Type``."""
    parts = name.strip().split("/")
    return f"{parts[0]}/{parts[-1]}" if len(parts) == 3 else name.strip()


def _parse(msgtype: str, definition: str) -> dict[str, list[tuple[str, str | None]]]:
    """Every definition in the concatenated text: type -> [(field type, array spec)]; the
    array spec is None (one), ``"N"`` (fixed array) or ``"[]"`` (a sequence)."""
    blocks = _SEPARATOR.split(definition)
    out: dict[str, list[tuple[str, str | None]]] = {}
    for i, block in enumerate(blocks):
        lines = block.strip("\n").splitlines()
        name = _normal(msgtype)
        if i > 0:
            while lines and not lines[0].strip():
                lines.pop(0)
            if not lines or not lines[0].startswith("MSG:"):
                raise ValueError("a definition block without its MSG: line")
            name = _normal(lines.pop(0)[4:])
        fields = []
        for line in lines:
            line = line.split("#", 1)[0].strip()
            if not line or _CONSTANT.match(line):
                continue
            m = _FIELD.match(line.split()[0])
            if m is None:
                raise ValueError(f"field {line!r} not understood")
            base, bounded_string, bounded, count = m.groups()
            arr = None
            if line.split()[0].endswith("]"):
                arr = "[]" if bounded or not count else count
            fields.append((base, arr))
        out[name] = fields
    return out


def _resolve(base: str, owner: str, defs: dict) -> list | None:
    for key in (_normal(base), f"{owner.split('/')[0]}/{base}", base):
        if key in defs:
            return defs[key]
        if key in _BUILTIN:
            return _BUILTIN[key]
    hits = [v for k, v in defs.items() if k.split("/")[-1] == base.split("/")[-1]]
    return hits[0] if len(hits) == 1 else None


def _walk(owner: str, fields: list, offset: int, defs: dict, depth: int) -> tuple[int, bool]:
    """(offset after the fields with every string and sequence empty, fixed size?)."""
    if depth > _MAX_DEPTH:
        raise ValueError("definitions nested too deep")
    fixed = True
    for base, arr in fields:
        if arr == "[]":  # a sequence: its uint32 length, no elements
            offset = offset + (-offset % 4) + 4
            fixed = False
            continue
        count = int(arr) if arr else 1
        if count > _MAX_ELEMENTS:
            raise ValueError(f"array of {count} elements")
        size = PRIMITIVES.get(base)
        if size is not None:
            offset = offset + (-offset % size) + size * count if count else offset
            continue
        for _ in range(count):
            if base in ("string", "wstring"):
                offset = offset + (-offset % 4) + 4 + (1 if base == "string" else 0)
                fixed = False
                continue
            sub = _resolve(base, owner, defs)
            if sub is None:
                raise ValueError(f"no definition of {base}")
            offset, f = _walk(
                base if "/" in base else f"{owner.split('/')[0]}/{base}",
                sub,
                offset,
                defs,
                depth + 1,
            )
            fixed = fixed and f
    return offset, fixed


def layout(msgtype: str, definition: str) -> Layout | None:
    """The CDR :class:`Layout` of ``msgtype`` from its ``ros2msg`` definition (with the nested
    ones, as in an MCAP schema), or None when the definition is not understood."""
    try:
        defs = _parse(msgtype, definition)
        top = _normal(msgtype)
        end, fixed = _walk(top, defs[top], 0, defs, 0)
    except (ValueError, KeyError):
        return None
    return Layout(min_size=4 + end, fixed=fixed)


@lru_cache(maxsize=64)
def _installed_definition(msgtype: str) -> str:
    from mc_ros.bag.msgdefs import message_definition

    try:
        return message_definition(msgtype)
    except Exception:  # noqa: BLE001 - not installed, or a name that is no type name
        return ""


def definition_for(msgtype: str, schema_text: str = "") -> str:
    """The definition to check payloads against: the installed one of ``msgtype`` (what a
    decoder or a publisher of the installed type expects), else ``schema_text`` (the bag's)."""
    return _installed_definition(msgtype) or schema_text


def payload_lengths(datas: Sequence[bytes]) -> np.ndarray:
    """The byte length of every payload (int64); a LazyDatas answers without reading them."""
    lengths = getattr(datas, "lengths", None)
    if lengths is not None:
        return lengths()
    return np.fromiter((len(d) for d in datas), dtype=np.int64, count=len(datas))


def _sizes_problem(msgtype: str, lay: Layout | None, lengths: np.ndarray) -> str:
    n = len(lengths)
    if lay is None:
        ok = lengths >= 4
        want = "at least the 4 bytes of a CDR header"
    elif lay.fixed:
        size = lay.min_size
        ok = (lengths == size) | (lengths == size + (-size % 4))
        want = f"the {size} bytes of {msgtype}"
    else:
        ok = lengths >= lay.min_size
        want = f"at least the {lay.min_size} bytes of {msgtype}"
    bad = int(n - np.count_nonzero(ok))
    if not bad:
        return ""
    example = int(lengths[np.flatnonzero(~ok)[0]])
    return f"{bad} of {n} payloads do not fit {msgtype} ({example} bytes; {want})"


def _decoder(msgtype: str, definition: str):
    """mcap_ros2's dynamic decoder, or None when the definition does not parse."""
    try:
        from mcap.records import Schema
        from mcap_ros2.decoder import DecoderFactory

        schema = Schema(id=1, name=msgtype, encoding="ros2msg", data=definition.encode())
        return DecoderFactory().decoder_for("cdr", schema)
    except Exception:  # noqa: BLE001 - a definition mcap_ros2 cannot parse: no decode check
        return None


def check_payloads(
    msgtype: str, definition: str, datas: Sequence[bytes], sample: int = SAMPLE
) -> str:
    """``""`` when the payloads ``datas`` fit ``msgtype`` (its ``ros2msg`` ``definition``),
    else why not, one line (see the module docstring)."""
    n = len(datas)
    if not n:
        return ""
    lay = layout(msgtype, definition)
    problem = _sizes_problem(msgtype, lay, payload_lengths(datas))
    if problem:
        return problem
    decode = None if lay is not None and lay.fixed else _decoder(msgtype, definition)
    for i in sorted({int(i) for i in np.linspace(0, n - 1, min(n, sample))}):
        d = datas[i]
        if d[0] != 0 or d[1] > 1:
            return f"payload {i} of {n} has no CDR header (starts {bytes(d[:4]).hex()})"
        if decode is not None:
            try:
                decode(d)
            except Exception as exc:  # noqa: BLE001 - any decoder error: does not fit
                return (
                    f"payload {i} of {n} does not decode as {msgtype} "
                    f"({type(exc).__name__}: {exc})".replace("\n", " ")
                )
    return ""
