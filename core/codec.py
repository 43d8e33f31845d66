"""The wire format: JSON for the scalar fields, raw bytes for every array.

Layout of one payload::

    b"SJ" | version (u8) | name length (u8) | table length (u32 LE) | fields length (u32 LE)
          | type name | table JSON | fields JSON | padding to 8 | array bytes (each 8-byte aligned)

The table is ``[[dtype, shape, offset], ...]`` (empty, zero bytes, for a message without
arrays); the fields are the message as pydantic JSON with each array replaced by
``{"$nd": index}``. pydantic writes and
parses the fields in one pass in Rust (the arrays go out of band through a serialization /
validation context), and arrays are decoded without copying (``numpy.frombuffer``), so a
640×360 float32 image costs one memory copy per hop instead of a trip through JSON text.
Every message is validated against its model on decode; a corrupt or wrong payload raises
:class:`DecodeError`.
"""

from __future__ import annotations

import math
import struct

import numpy as np
from pydantic import ValidationError
from pydantic_core import from_json, to_json

from sojourn.core.message import WIRE_ARRAYS_IN, WIRE_ARRAYS_OUT, Message, message_type

MAGIC = b"SJ"
VERSION = 2
_PREFIX = struct.Struct("<2sBBII")
_ALIGN = 8
_PADS = [b"\0" * n for n in range(_ALIGN)]
_DTYPES: dict[str, np.dtype] = {}  # np.dtype() of a string costs about a microsecond


class DecodeError(ValueError):
    """A payload that is not a valid sojourn message of the expected type."""


def encode(msg: Message) -> bytes:
    arrays: list[np.ndarray] = []
    fields = msg.__pydantic_serializer__.to_json(msg, context={WIRE_ARRAYS_OUT: arrays})
    table, offset = [], 0
    for arr in arrays:
        table.append((arr.dtype.str, arr.shape, offset))
        offset += -(-arr.nbytes // _ALIGN) * _ALIGN
    name = msg.__type_name__.encode()
    head = to_json(table) if table else b""
    parts = [_PREFIX.pack(MAGIC, VERSION, len(name), len(head), len(fields)), name, head, fields,
             _PADS[-(_PREFIX.size + len(name) + len(head) + len(fields)) % _ALIGN]]
    for arr in arrays:
        # memoryview cannot cast a view with a zero in its shape (an empty N×3 cloud): no bytes then.
        parts.append(memoryview(arr).cast("B") if arr.ndim and arr.size else arr.tobytes())
        parts.append(_PADS[-arr.nbytes % _ALIGN])
    return b"".join(parts)


def peek_type(payload: bytes | memoryview) -> str:
    """The type name a payload claims, without validating it."""
    return _table(payload)[0]


def decode(payload: bytes | memoryview, expected: type[Message] | None = None) -> Message:
    """Rebuild and validate a message. ``expected`` rejects payloads of another type."""
    name, table, fields_at, fields_len = _table(payload)
    try:
        if expected is not None:
            if name != expected.__type_name__:
                raise DecodeError(f"expected {expected.__type_name__}, got {name}")
            cls = expected
        else:
            cls = message_type(name)
        return cls.model_validate_json(bytes(payload[fields_at:fields_at + fields_len]),
                                       context={WIRE_ARRAYS_IN: _arrays(payload, table, fields_at + fields_len)})
    except DecodeError:
        raise
    except ValidationError as e:
        raise DecodeError(f"invalid {name}: {_short(e)}") from None
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise DecodeError(f"corrupt payload: {type(e).__name__}: {e}") from None


def split(payload: bytes | memoryview) -> tuple[str, bytes, list[np.ndarray]]:
    """The type name, the fields JSON (arrays as ``{"$nd": i}``) and the arrays of a payload,
    neither validated nor made a message (``bench/bus.py`` measures what this much costs)."""
    name, table, fields_at, fields_len = _table(payload)
    try:
        return name, bytes(payload[fields_at:fields_at + fields_len]), _arrays(payload, table, fields_at + fields_len)
    except DecodeError:
        raise
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise DecodeError(f"corrupt payload: {type(e).__name__}: {e}") from None


def _arrays(payload: bytes | memoryview, table: list, fields_end: int) -> list[np.ndarray]:
    """Each array of the table, mapped onto the payload without a copy."""
    body = fields_end + -fields_end % _ALIGN
    arrays, size = [], len(payload)
    for dtype, shape, offset in table:
        dt = _DTYPES.get(dtype) or _dtype(dtype)
        count = math.prod(shape)
        if offset < 0 or count < 0 or body + offset + count * dt.itemsize > size:
            raise DecodeError("array data runs past the end of the payload")
        arr = np.frombuffer(payload, dtype=dt, count=count, offset=body + offset)
        arrays.append(arr if len(shape) == 1 else arr.reshape(shape))
    return arrays


def _dtype(name: str) -> np.dtype:
    dt = np.dtype(name)
    if len(_DTYPES) < 64:  # a peer sending odd dtype names must not grow the cache without bound
        _DTYPES[name] = dt
    return dt


def _table(payload: bytes | memoryview) -> tuple[str, list, int, int]:
    """Type name, array table, and where the fields JSON starts and how long it is."""
    if len(payload) < _PREFIX.size:
        raise DecodeError(f"payload of {len(payload)} bytes is too short for a sojourn message")
    magic, version, name_len, table_len, fields_len = _PREFIX.unpack_from(payload)
    if magic != MAGIC:
        raise DecodeError("not a sojourn message (bad magic)")
    if version != VERSION:
        raise DecodeError(f"wire version {version}, this build reads {VERSION}")
    table_at = _PREFIX.size + name_len
    fields_at = table_at + table_len
    if fields_at + fields_len > len(payload):
        raise DecodeError("header runs past the end of the payload")
    try:
        name = bytes(payload[_PREFIX.size:table_at]).decode()
        table = from_json(bytes(payload[table_at:fields_at])) if table_len else []
    except ValueError as e:  # UnicodeDecodeError is one
        raise DecodeError(f"corrupt header: {e}") from None
    if not name or not isinstance(table, list):
        raise DecodeError("corrupt header: no type name or array table")
    return name, table, fields_at, fields_len


def _short(e: ValidationError) -> str:
    parts = []
    for err in e.errors()[:3]:
        loc = ".".join(str(p) for p in err["loc"]) or "(message)"
        parts.append(f"{loc}: {err['msg']}")
    more = f" (+{e.error_count() - 3} more)" if e.error_count() > 3 else ""
    return "; ".join(parts) + more
