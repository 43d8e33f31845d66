"""The wire format: a small JSON header for the scalar fields, raw bytes for every array.

Layout of one payload::

    b"SJ" | version (u8) | 0 (u8) | header length (u32 LE) | header (UTF-8 JSON) | array bytes

The header is ``{"t": type name, "d": fields, "a": [[dtype, shape, offset], ...]}`` where each
array inside ``d`` is replaced by ``{"$nd": index}``. Arrays are 8-byte aligned after the header
and are decoded without copying (``numpy.frombuffer``), so a 640×360 float32 image costs one
memory copy per hop instead of a trip through JSON text. The message is validated against its
pydantic model on decode, so a corrupt or wrong payload raises :class:`DecodeError`.
"""

from __future__ import annotations

import json
import struct
from typing import Any

import numpy as np
from pydantic import ValidationError

from sojourn.core.message import Message, message_type

MAGIC = b"SJ"
VERSION = 1
_PREFIX = struct.Struct("<2sBBI")
_ALIGN = 8


class DecodeError(ValueError):
    """A payload that is not a valid sojourn message of the expected type."""


def encode(msg: Message) -> bytes:
    arrays: list[np.ndarray] = []

    def strip(value: Any) -> Any:
        if isinstance(value, np.ndarray):
            arrays.append(np.ascontiguousarray(value))
            return {"$nd": len(arrays) - 1}
        if isinstance(value, dict):
            return {k: strip(v) for k, v in value.items()}
        if isinstance(value, list):
            return [strip(v) for v in value]
        return value

    fields = strip(msg.model_dump())
    table, offset = [], 0
    for arr in arrays:
        table.append([arr.dtype.str, arr.shape, offset])
        offset += -(-arr.nbytes // _ALIGN) * _ALIGN
    header = json.dumps({"t": msg.__type_name__, "d": fields, "a": table}, separators=(",", ":"),
                        allow_nan=True).encode()
    pad = -(len(header) + _PREFIX.size) % _ALIGN
    parts = [_PREFIX.pack(MAGIC, VERSION, 0, len(header) + pad), header, b" " * pad]
    for arr in arrays:
        parts.append(arr.tobytes() if not arr.flags.c_contiguous else memoryview(arr).cast("B"))
        if arr.nbytes % _ALIGN:
            parts.append(b"\0" * (_ALIGN - arr.nbytes % _ALIGN))
    return b"".join(parts)


def peek_type(payload: bytes | memoryview) -> str:
    """The type name a payload claims, without validating it."""
    return _header(payload)[0]["t"]


def decode(payload: bytes | memoryview, expected: type[Message] | None = None) -> Message:
    """Rebuild and validate a message. ``expected`` rejects payloads of another type."""
    head, body_start = _header(payload)
    try:
        name, fields, table = head["t"], head["d"], head["a"]
        cls = expected if expected is not None and name == expected.__type_name__ else None
        if cls is None:
            if expected is not None:
                raise DecodeError(f"expected {expected.__type_name__}, got {name}")
            cls = message_type(name)
        buf = memoryview(payload)[body_start:]
        arrays = []
        for dtype, shape, offset in table:
            dt = np.dtype(dtype)
            count = int(np.prod(shape, dtype=np.int64))
            if offset < 0 or offset + count * dt.itemsize > len(buf):
                raise DecodeError("array data runs past the end of the payload")
            arrays.append(np.frombuffer(buf, dtype=dt, count=count, offset=offset).reshape(shape))
        return cls.model_validate(_restore(fields, arrays))
    except DecodeError:
        raise
    except ValidationError as e:
        raise DecodeError(f"invalid {head.get('t')}: {_short(e)}") from None
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise DecodeError(f"corrupt payload: {type(e).__name__}: {e}") from None


def _header(payload: bytes | memoryview) -> tuple[dict, int]:
    if len(payload) < _PREFIX.size:
        raise DecodeError(f"payload of {len(payload)} bytes is too short for a sojourn message")
    magic, version, _, length = _PREFIX.unpack_from(payload)
    if magic != MAGIC:
        raise DecodeError("not a sojourn message (bad magic)")
    if version != VERSION:
        raise DecodeError(f"wire version {version}, this build reads {VERSION}")
    end = _PREFIX.size + length
    if end > len(payload):
        raise DecodeError("header runs past the end of the payload")
    try:
        head = json.loads(bytes(payload[_PREFIX.size:end]))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DecodeError(f"corrupt header: {e}") from None
    if not isinstance(head, dict) or "t" not in head:
        raise DecodeError("corrupt header: no type name")
    return head, end


def _restore(value: Any, arrays: list[np.ndarray]) -> Any:
    if isinstance(value, dict):
        if len(value) == 1 and "$nd" in value:
            return arrays[value["$nd"]]
        return {k: _restore(v, arrays) for k, v in value.items()}
    if isinstance(value, list):
        return [_restore(v, arrays) for v in value]
    return value


def _short(e: ValidationError) -> str:
    parts = []
    for err in e.errors()[:3]:
        loc = ".".join(str(p) for p in err["loc"]) or "(message)"
        parts.append(f"{loc}: {err['msg']}")
    more = f" (+{e.error_count() - 3} more)" if e.error_count() > 3 else ""
    return "; ".join(parts) + more
