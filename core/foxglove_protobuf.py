"""Sojourn messages as Foxglove protobuf messages, and back, without loss.

The binary twin of :mod:`sojourn.core.foxglove`'s JSON records: the same Foxglove forms
(``foxglove.FORMS``), serialised with the official Foxglove protobuf schemas (the
FileDescriptorSets foxglove-sdk ships), so the Foxglove app reads them natively and an image, a
point cloud or a grid is its raw bytes rather than base64 inside JSON (4/3 the size, and a text
decode to read it back).

What a form has no room for — the JSON record's ``"sojourn"`` property, plus the dtype of each
array that protobuf widens (a float32 LaserScan's ranges travel as doubles) — goes as JSON text
in one extra string field, ``sojourn``, numbered far above anything Foxglove will use
(:data:`EXTRA_FIELD`). The schema written to the file is the official one with that field
declared, so the Foxglove app shows it; a reader holding only the official schema skips it as an
unknown field and reads the rest as is. Protobuf holds NaN and ±inf itself, so only the extra's
own non-finite numbers need JSON's repair list.
"""

from __future__ import annotations

import functools
import json
from typing import Any

import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.descriptor import FieldDescriptor
from google.protobuf.message import DecodeError

from sojourn.core import foxglove
from sojourn.core.message import Message

ENCODING = SCHEMA_ENCODING = "protobuf"
EXTRA = foxglove.EXTRA
EXTRA_FIELD = 536_870_911  # protobuf's largest field number: clear of every Foxglove field to come
_TIMESTAMP = "google.protobuf.Timestamp"
# The element dtype a repeated field reads back as; an array of another dtype (or shape) is noted.
_NATURAL = {FieldDescriptor.CPPTYPE_DOUBLE: np.dtype("float64"), FieldDescriptor.CPPTYPE_FLOAT: np.dtype("float32"),
            FieldDescriptor.CPPTYPE_INT32: np.dtype("int32"), FieldDescriptor.CPPTYPE_INT64: np.dtype("int64"),
            FieldDescriptor.CPPTYPE_UINT32: np.dtype("uint32"), FieldDescriptor.CPPTYPE_UINT64: np.dtype("uint64")}


def official_schema(schema_name: str) -> bytes:
    """The FileDescriptorSet foxglove-sdk publishes for ``foxglove.X``."""
    import foxglove.messages as fm  # the SDK; imported here so that JSON-only users never load it

    cls = getattr(fm, schema_name.removeprefix("foxglove."), None)
    if cls is None or not schema_name.startswith("foxglove."):
        raise KeyError(f"foxglove-sdk has no protobuf schema {schema_name!r}")
    return cls.get_schema().data


@functools.cache
def _schema(schema_name: str) -> tuple[type, bytes]:
    """The message class and the FileDescriptorSet a recording uses: the official schema plus
    the ``sojourn`` field. Its own descriptor pool keeps it apart from the official classes."""
    files = descriptor_pb2.FileDescriptorSet.FromString(official_schema(schema_name))
    package, _, name = schema_name.rpartition(".")
    target = next(m for f in files.file if f.package == package for m in f.message_type if m.name == name)
    target.field.add(name=EXTRA, number=EXTRA_FIELD, type=FieldDescriptor.TYPE_STRING,
                     label=FieldDescriptor.LABEL_OPTIONAL, json_name=EXTRA)
    pool = descriptor_pool.DescriptorPool()
    for f in files.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name)), files.SerializeToString()


def has_form(type_name: str) -> bool:
    """True if ``type_name`` is recorded as protobuf (it has a Foxglove form); others stay JSON."""
    return type_name in foxglove.FORMS


def schema_for(type_name: str) -> tuple[str, bytes]:
    """The schema name and FileDescriptorSet a recording uses for a sojourn type with a form."""
    name = foxglove.FORMS[type_name].schema
    return name, _schema(name)[1]


def to_record(msg: Message) -> tuple[str, bytes, bytes]:
    """``(schema name, FileDescriptorSet, message bytes)`` for an MCAP protobuf channel."""
    name = foxglove.FORMS[msg.__type_name__].schema
    cls, schema = _schema(name)
    doc = foxglove._document(msg)
    meta: dict[str, dict] = {}
    extra = foxglove._jsonable(doc.pop(EXTRA, {}), f"/{EXTRA}", meta)
    pb = cls()
    _fill(pb, doc, "", meta)
    extra.update(meta)
    if extra:
        setattr(pb, EXTRA, json.dumps(extra, separators=(",", ":"), allow_nan=False))
    return name, schema, pb.SerializeToString()


def from_record(type_name: str, data: bytes, schema_name: str | None = None) -> Message:
    """Rebuild the message ``to_record`` wrote; ``schema_name`` as in ``foxglove.from_foxglove``."""
    form = foxglove.FORMS.get(type_name)
    name = schema_name or (form.schema if form else None)
    if name is None:
        raise KeyError(f"no protobuf schema for {type_name!r}")
    try:
        pb = _schema(name)[0].FromString(data)
    except DecodeError as e:
        raise ValueError(f"not a {name} protobuf message: {e}") from None
    doc = _doc(pb)
    text = getattr(pb, EXTRA)
    if text:
        doc[EXTRA] = json.loads(text)
    return foxglove.from_foxglove(type_name, doc, name)


def _fill(pb: Any, doc: dict, ptr: str, meta: dict) -> None:
    fields = _fields(pb.DESCRIPTOR)
    for key, value in doc.items():
        try:
            kind, natural = fields[key]
        except KeyError:   # a form out of step with the SDK's schema: say so rather than drop it
            raise ValueError(f"{pb.DESCRIPTOR.full_name} has no field {key!r}") from None
        if kind == _SCALAR:
            setattr(pb, key, value.item() if isinstance(value, np.generic) else value)
        elif kind == _SCALARS:
            if isinstance(value, np.ndarray):
                if value.dtype != natural or value.ndim != 1:
                    meta.setdefault("$arrays", {})[f"{ptr}/{foxglove._escape(key)}"] = [value.dtype.str,
                                                                                      list(value.shape)]
                value = value.ravel().tolist()
            getattr(pb, key).extend(value)
        elif kind == _STAMP:
            stamp = getattr(pb, key)
            stamp.seconds, stamp.nanos = value["sec"], value["nsec"]
        elif kind == _MESSAGE:
            _fill(getattr(pb, key), value, f"{ptr}/{foxglove._escape(key)}", meta)
        else:
            container, here = getattr(pb, key), f"{ptr}/{foxglove._escape(key)}"
            for i, item in enumerate(value):
                _fill(container.add(), item, f"{here}/{i}", meta)


_SCALAR, _SCALARS, _STAMP, _MESSAGE, _MESSAGES = range(5)


@functools.cache
def _layout(descriptor: Any) -> tuple[tuple[str, int], ...]:
    """(name, kind) of a message type's fields, the sojourn field left out: walked per message."""
    def kind(f: Any) -> int:
        if f.message_type is None:
            return _SCALARS if f.is_repeated else _SCALAR
        if f.is_repeated:
            return _MESSAGES
        return _STAMP if f.message_type.full_name == _TIMESTAMP else _MESSAGE
    return tuple((f.name, kind(f)) for f in descriptor.fields if f.number != EXTRA_FIELD)


@functools.cache
def _fields(descriptor: Any) -> dict[str, tuple[int, np.dtype | None]]:
    """name -> (kind, the dtype a repeated scalar reads back as) for filling a message."""
    kinds = dict(_layout(descriptor))
    return {f.name: (kinds[f.name], _NATURAL.get(f.cpp_type)) for f in descriptor.fields if f.number != EXTRA_FIELD}


def _doc(pb: Any) -> dict:
    # Every field, defaults included: proto3 does not write a zero, but the forms read each key.
    out = {}
    for name, kind in _layout(pb.DESCRIPTOR):
        value = getattr(pb, name)
        if kind == _SCALAR:
            out[name] = value
        elif kind == _SCALARS:
            out[name] = list(value)
        elif kind == _STAMP:
            out[name] = {"sec": value.seconds, "nsec": value.nanos}
        elif kind == _MESSAGE:
            out[name] = _doc(value)
        else:
            out[name] = [_doc(v) for v in value]
    return out
