"""Sojourn messages as Foxglove JSON messages, and back, without loss.

A recording stores each message as JSON (MCAP message encoding ``json``, schema encoding
``jsonschema``). Types that Foxglove knows (LaserScan, PointCloud, RawImage, ...) are written in
the Foxglove form, so the Foxglove app draws them; every field that form has no room for
(LaserScan's range limits, Odometry's twist and covariances, ...) goes under an extra top-level
property ``"sojourn"``, so ``from_record(to_record(msg))`` gives back the same message, array
dtypes included. Other types are written as the plain JSON of their model, schema name = the
sojourn type name.

JSON cannot hold NaN or ±inf (Foxglove's parser rejects them), nor say whether ``[1, 2]`` was
int32 or int64. So non-finite floats are written as 0 and listed in ``sojourn["$nonfinite"]``,
and arrays whose dtype or shape a JSON list cannot show are listed in ``sojourn["$arrays"]``;
both are keyed by JSON Pointer (RFC 6901) into the record.
"""

from __future__ import annotations

import base64
import functools
import json
import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from sojourn.core.message import Message, message_type
from sojourn.schemas.sensor import IMAGE_ENCODINGS
from sojourn.schemas.std import NS_PER_S

EXTRA = "sojourn"  # top-level property holding what the Foxglove form does not
ENCODING, SCHEMA_ENCODING = "json", "jsonschema"

# -- JSON Schema pieces (written here from https://docs.foxglove.dev/docs/sdk/schemas) --------

NUM, STR = {"type": "number"}, {"type": "string"}
UINT = {"type": "integer", "minimum": 0}
B64 = {"type": "string", "contentEncoding": "base64"}  # Foxglove decodes these to bytes


def _obj(title: str | None = None, **props: Any) -> dict:
    return {**({"title": title} if title else {}), "type": "object", "properties": props}


def _arr(items: dict, n: int | None = None) -> dict:
    return {"type": "array", "items": items, **({"minItems": n, "maxItems": n} if n else {})}


TIME = _obj("time", sec=UINT, nsec={**UINT, "maximum": NS_PER_S - 1})
VEC3 = _obj("foxglove.Vector3", x=NUM, y=NUM, z=NUM)
QUAT = _obj("foxglove.Quaternion", x=NUM, y=NUM, z=NUM, w=NUM)
POSE = _obj("foxglove.Pose", position=VEC3, orientation=QUAT)
PACKED_FIELDS = _arr(_obj("foxglove.PackedElementField", name=STR, offset=UINT,
                          type={"title": "foxglove.NumericType", "type": "integer", "minimum": 0, "maximum": 8}))
EXTRA_SCHEMA = {"type": "object", "description": "sojourn fields the Foxglove form does not hold; "
                "with them the record turns back into the exact sojourn message"}

# foxglove.NumericType codes; Foxglove reads packed fields little-endian.
NUMERIC_TYPES = {np.dtype(t): code for code, t in enumerate(
    ["uint8", "int8", "uint16", "int16", "uint32", "int32", "float32", "float64"], start=1)}
NUMERIC_DTYPES = {code: dt for dt, code in NUMERIC_TYPES.items()}


# -- the converters ----------------------------------------------------------------------------

@dataclass(frozen=True)
class Form:
    """How one sojourn type maps to one Foxglove schema. ``covers`` names the sojourn fields
    (dotted paths, ``*`` = every list item) the Foxglove form holds; the rest of the message is
    kept under ``"sojourn"`` automatically. ``to_fox`` may add to ``doc["sojourn"]`` what it
    cannot fit (it gets that back in ``from_fox``, whose result wins over the kept fields)."""

    schema: str
    covers: tuple[str, ...]
    properties: dict
    to_fox: Callable[[Any], dict]
    from_fox: Callable[[dict], dict]


def _t(ns: int) -> dict:
    sec, nsec = divmod(int(ns), NS_PER_S)
    return {"sec": sec, "nsec": nsec}


def _ns(t: dict) -> int:
    return t["sec"] * NS_PER_S + t["nsec"]


def _header(h: Any) -> dict:
    return {"timestamp": _t(h.stamp), "frame_id": h.frame_id}


def _unheader(doc: dict) -> dict:
    return {"stamp": _ns(doc["timestamp"]), "frame_id": doc["frame_id"]}


def _le(dtype: np.dtype) -> np.dtype:
    return np.dtype(dtype).newbyteorder("<")


def _bytes(arr: np.ndarray) -> bytes:
    return np.ascontiguousarray(arr, dtype=_le(arr.dtype)).tobytes()


def _raw(data: bytes | str) -> bytes:
    """A bytes field as read: raw from a binary record, base64 text from a JSON one."""
    return data if isinstance(data, (bytes, bytearray, memoryview)) else base64.b64decode(data)


def _unbytes(data: bytes | str, dtype: np.dtype) -> np.ndarray:
    # A read-only view of the field's bytes where they are in native order (as a message from the
    # bus is: codec.py), else a native copy; the copy was 5-20 % of a camera image's read.
    arr = np.frombuffer(_raw(data), dtype=_le(dtype))
    return arr if arr.dtype == dtype else arr.astype(dtype)


_IDENTITY = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


def _scan_to(m: Any) -> dict:
    return {**_header(m.header), "pose": _IDENTITY, "start_angle": m.angle_min, "end_angle": m.angle_max,
            "ranges": m.ranges, "intensities": m.intensities}


def _scan_from(d: dict) -> dict:
    return {"header": _unheader(d), "angle_min": d["start_angle"], "angle_max": d["end_angle"],
            "ranges": d["ranges"], "intensities": d["intensities"]}


def _align(n: int, k: int) -> int:
    return -(-n // k) * k


def _packed(fields: list[dict], stride: int) -> np.dtype:
    """The numpy view of Foxglove packed elements (foxglove.PackedElementField)."""
    return np.dtype({"names": [f["name"] for f in fields], "offsets": [f["offset"] for f in fields],
                     "formats": [_le(NUMERIC_DTYPES[f["type"]]) for f in fields], "itemsize": stride})


def _cloud_to(m: Any) -> dict:
    # x, y, z float32 first, then each extra field Foxglove has a numeric type for, aligned.
    fields, end, kept = [{"name": a, "offset": 4 * i, "type": NUMERIC_TYPES[np.dtype("float32")]}
                         for i, a in enumerate("xyz")], 12, {}
    for name, values in m.fields.items():
        if values.dtype not in NUMERIC_TYPES or name in ("x", "y", "z"):
            kept[name] = values  # int64, bool, ...: exact under "sojourn"
            continue
        fields.append({"name": name, "offset": _align(end, values.itemsize), "type": NUMERIC_TYPES[values.dtype]})
        end = fields[-1]["offset"] + values.itemsize
    stride = _align(end, max(NUMERIC_DTYPES[f["type"]].itemsize for f in fields))
    packed = np.zeros(len(m.points), _packed(fields, stride))
    packed["x"], packed["y"], packed["z"] = m.points.T
    for f in fields[3:]:
        packed[f["name"]] = m.fields[f["name"]]
    return {**_header(m.header), "pose": _IDENTITY, "point_stride": stride, "fields": fields,
            "data": packed.tobytes(), **({EXTRA: {"fields": kept}} if kept else {})}


def _cloud_from(d: dict) -> dict:
    raw, stride = _raw(d["data"]), d["point_stride"]
    packed = np.frombuffer(raw, _packed(d["fields"], stride))
    xyz = [(f["name"], f["offset"], f["type"]) for f in d["fields"][:3]]
    if xyz == [(a, 4 * i, NUMERIC_TYPES[np.dtype("float32")]) for i, a in enumerate("xyz")]:
        # As _cloud_to packs them: the first 12 bytes of each point are x, y, z, one strided copy.
        points = np.frombuffer(raw, np.uint8).reshape(-1, stride)[:, :12].view("<f4").astype(np.float32)
    else:   # another writer's layout
        points = np.stack([packed[a].astype(np.float32) for a in "xyz"], axis=1).reshape(-1, 3)
    fields = {f["name"]: packed[f["name"]].astype(NUMERIC_DTYPES[f["type"]])
              for f in d["fields"] if f["name"] not in ("x", "y", "z")}
    return {"header": _unheader(d), "points": points, "fields": {**fields, **d.get(EXTRA, {}).get("fields", {})}}


def _image_to(m: Any) -> dict:
    return {**_header(m.header), "width": m.width, "height": m.height, "encoding": m.encoding,
            "step": m.step, "data": _bytes(m.data)}


def _image_from(d: dict) -> dict:
    dtype, channels = IMAGE_ENCODINGS[d["encoding"]]
    shape = (d["height"], d["width"]) + ((channels,) if channels > 1 else ())
    return {"header": _unheader(d), "width": d["width"], "height": d["height"], "encoding": d["encoding"],
            "data": _unbytes(d["data"], np.dtype(dtype)).reshape(shape)}


def _calib_to(m: Any) -> dict:
    return {**_header(m.header), "width": m.width, "height": m.height, "distortion_model": m.distortion_model,
            "D": m.d, "K": m.k.ravel(), "R": m.r.ravel(), "P": m.p.ravel()}


def _calib_from(d: dict) -> dict:
    mat = lambda v, *shape: np.asarray(v, dtype=np.float64).reshape(shape)
    return {"header": _unheader(d), "width": d["width"], "height": d["height"],
            "distortion_model": d["distortion_model"], "d": d["D"], "k": mat(d["K"], 3, 3),
            "r": mat(d["R"], 3, 3), "p": mat(d["P"], 3, 4)}


def _tf_to(m: Any) -> dict:
    return {"transforms": [{"timestamp": _t(t.header.stamp), "parent_frame_id": t.header.frame_id,
                            "child_frame_id": t.child_frame_id, "translation": t.transform.translation.model_dump(),
                            "rotation": t.transform.rotation.model_dump()} for t in m.transforms]}


def _tf_from(d: dict) -> dict:
    return {"transforms": [{"header": {"stamp": _ns(t["timestamp"]), "frame_id": t["parent_frame_id"]},
                            "child_frame_id": t["child_frame_id"],
                            "transform": {"translation": t["translation"], "rotation": t["rotation"]}}
                           for t in d["transforms"]]}


def _grid_to(m: Any) -> dict:
    res = m.info.resolution
    return {**_header(m.header), "pose": m.info.origin.model_dump(), "column_count": m.info.width,
            "cell_size": {"x": res, "y": res}, "row_stride": m.info.width, "cell_stride": 1,
            "fields": [{"name": "occupancy", "offset": 0, "type": NUMERIC_TYPES[np.dtype("int8")]}],
            "data": _bytes(m.data)}


def _grid_from(d: dict) -> dict:
    # info.height is not covered (a zero-width grid's data cannot tell it), so it is under "sojourn".
    height = d[EXTRA]["info"]["height"]
    return {"header": _unheader(d), "data": _unbytes(d["data"], np.dtype("int8")).reshape(height, d["column_count"]),
            "info": {"resolution": d["cell_size"]["x"], "width": d["column_count"], "origin": d["pose"]}}


def _path_to(m: Any) -> dict:
    return {**_header(m.header), "poses": [p.pose.model_dump() for p in m.poses]}


def _path_from(d: dict) -> dict:
    return {"header": _unheader(d), "poses": [{"pose": p} for p in d["poses"]]}


def _pose_to(pose_of: Callable[[Any], Any]) -> Callable[[Any], dict]:
    return lambda m: {**_header(m.header), "pose": pose_of(m).model_dump()}


LEVELS = {10: 1, 20: 2, 30: 3, 40: 4, 50: 5}  # Python/ROS level -> foxglove.LogLevel
LEVEL_NAMES = {level: code for code, level in LEVELS.items()}


def _log_to(m: Any) -> dict:
    # A level between the standard ones shows as the one below it; its exact value is kept.
    code = LEVELS.get(m.level, min(5, m.level // 10) if m.level >= 10 else 0)
    doc = {"timestamp": _t(m.stamp), "level": code, "message": m.msg, "name": m.name, "file": m.file,
           "line": max(m.line, 0)}
    if m.level not in LEVELS or m.line < 0:
        doc[EXTRA] = {"level": m.level, "line": m.line}
    return doc


def _log_from(d: dict) -> dict:
    exact = d.get(EXTRA, {})
    return {"stamp": _ns(d["timestamp"]), "level": exact.get("level", LEVEL_NAMES.get(d["level"], 0)),
            "msg": d["message"], "name": d["name"], "file": d["file"], "line": exact.get("line", d["line"])}


_STAMPED = dict(timestamp=TIME, frame_id=STR)
FORMS: dict[str, Form] = {
    "sojourn/LaserScan": Form(
        "foxglove.LaserScan", ("header", "angle_min", "angle_max", "ranges", "intensities"),
        dict(_STAMPED, pose=POSE, start_angle=NUM, end_angle=NUM, ranges=_arr(NUM), intensities=_arr(NUM)),
        _scan_to, _scan_from),
    "sojourn/PointCloud": Form(
        "foxglove.PointCloud", ("header", "points", "fields"),
        dict(_STAMPED, pose=POSE, point_stride=UINT, fields=PACKED_FIELDS, data=B64), _cloud_to, _cloud_from),
    "sojourn/Image": Form(
        "foxglove.RawImage", ("header", "height", "width", "encoding", "data"),
        dict(_STAMPED, width=UINT, height=UINT, encoding=STR, step=UINT, data=B64), _image_to, _image_from),
    "sojourn/CameraInfo": Form(
        "foxglove.CameraCalibration", ("header", "height", "width", "distortion_model", "d", "k", "r", "p"),
        dict(_STAMPED, width=UINT, height=UINT, distortion_model=STR, D=_arr(NUM), K=_arr(NUM, 9),
             R=_arr(NUM, 9), P=_arr(NUM, 12)), _calib_to, _calib_from),
    "sojourn/TFMessage": Form(
        "foxglove.FrameTransforms", ("transforms",),
        dict(transforms=_arr(_obj("foxglove.FrameTransform", timestamp=TIME, parent_frame_id=STR,
                                  child_frame_id=STR, translation=VEC3, rotation=QUAT))), _tf_to, _tf_from),
    "sojourn/OccupancyGrid": Form(
        "foxglove.Grid", ("header", "info.resolution", "info.width", "info.origin", "data"),
        dict(_STAMPED, pose=POSE, column_count=UINT, cell_size=_obj("foxglove.Vector2", x=NUM, y=NUM),
             row_stride=UINT, cell_stride=UINT, fields=PACKED_FIELDS, data=B64), _grid_to, _grid_from),
    "sojourn/Path": Form(
        "foxglove.PosesInFrame", ("header", "poses.*.pose"), dict(_STAMPED, poses=_arr(POSE)), _path_to, _path_from),
    "sojourn/PoseStamped": Form(
        "foxglove.PoseInFrame", ("header", "pose"), dict(_STAMPED, pose=POSE),
        _pose_to(lambda m: m.pose), lambda d: {"header": _unheader(d), "pose": d["pose"]}),
    "sojourn/Odometry": Form(
        "foxglove.PoseInFrame", ("header", "pose.pose"), dict(_STAMPED, pose=POSE),
        _pose_to(lambda m: m.pose.pose), lambda d: {"header": _unheader(d), "pose": {"pose": d["pose"]}}),
    "sojourn/Log": Form(
        "foxglove.Log", ("stamp", "level", "name", "msg", "file", "line"),
        dict(timestamp=TIME, level={"title": "foxglove.LogLevel", "type": "integer", "minimum": 0, "maximum": 5},
             message=STR, name=STR, file=STR, line=UINT), _log_to, _log_from),
}


# -- public API --------------------------------------------------------------------------------

@functools.cache
def schema_for(type_name: str) -> tuple[str, bytes]:
    """The schema name and JSON Schema text a recording uses for a sojourn type."""
    form = FORMS.get(type_name)
    if form is not None:
        schema = {"title": form.schema, "type": "object", "properties": {**form.properties, EXTRA: EXTRA_SCHEMA}}
    else:
        schema = message_type(type_name).model_json_schema()
        schema.setdefault("properties", {})[EXTRA] = EXTRA_SCHEMA
    return (form.schema if form else type_name), json.dumps(schema, separators=(",", ":")).encode()


def to_foxglove(msg: Message) -> dict:
    """The JSON document of ``msg`` (Foxglove form where there is one), ready for ``json.dumps``."""
    return _finished(_document(msg))


def _document(msg: Message) -> dict:
    """``to_foxglove``'s document before its arrays and non-finite numbers are made JSON."""
    form = FORMS.get(msg.__type_name__)
    if form is None:
        doc = msg.model_dump()
    else:
        doc = form.to_fox(msg)
        kept = msg.model_dump()
        for path in form.covers:
            _remove(kept, path.split("."))
        extra = _merge(kept, doc.pop(EXTRA, {}))
        if extra:
            doc[EXTRA] = extra
    return doc


def _finished(doc: dict) -> dict:
    meta: dict[str, dict] = {}
    doc = _jsonable(doc, "", meta)
    if meta:
        doc.setdefault(EXTRA, {}).update(meta)
    return doc


def from_foxglove(type_name: str, doc: dict, schema_name: str | None = None) -> Message:
    """Rebuild the message ``to_foxglove`` made (``doc`` is modified). ``schema_name`` says which
    form the record has, should the type's form have changed since it was written."""
    cls = message_type(type_name)
    extra = doc.get(EXTRA, {})
    _restore(doc, extra.pop("$arrays", {}), extra.pop("$nonfinite", {}))
    form = FORMS.get(type_name)
    if form is None or (schema_name is not None and schema_name != form.schema):
        doc.pop(EXTRA, None)
        return cls.model_validate(doc)
    return cls.model_validate(_merge(doc.get(EXTRA, {}), form.from_fox(doc)))


def to_record(msg: Message) -> tuple[str, bytes, bytes]:
    """``(schema name, JSON Schema text, message JSON)`` for an MCAP json channel."""
    name, schema = schema_for(msg.__type_name__)
    doc = _document(msg)
    try:   # most messages hold no arrays and no NaN: json's C encoder takes them as they are
        return name, schema, json.dumps(doc, separators=(",", ":"), allow_nan=False).encode()
    except (TypeError, ValueError):    # an array, a numpy scalar, a NaN or an infinity somewhere
        return name, schema, json.dumps(_finished(doc), separators=(",", ":"), allow_nan=False).encode()


def from_record(type_name: str, data: bytes, schema_name: str | None = None) -> Message:
    return from_foxglove(type_name, json.loads(data), schema_name)


# -- generic plumbing ----------------------------------------------------------------------------

def _remove(d: dict, path: list[str]) -> None:
    """Delete a covered field from a model_dump, and the containers that leaves empty."""
    key, rest = path[0], path[1:]
    if key not in d:
        return
    if rest:
        items, sub = (d[key], rest[1:]) if rest[0] == "*" else ([d[key]], rest)
        for item in items:
            _remove(item, sub)
        if any(items):
            return
    del d[key]


def _merge(a: Any, b: Any) -> Any:
    """``b`` over ``a``, recursing into dicts and into lists of the same length."""
    if isinstance(a, dict) and isinstance(b, dict):
        return {**a, **{k: _merge(a[k], v) if k in a else v for k, v in b.items()}}
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [_merge(x, y) for x, y in zip(a, b)]
    return b


_LIST_DTYPES = {"f": np.dtype("float64"), "i": np.dtype("int64"), "u": np.dtype("int64"), "b": np.dtype("bool")}


def _nonfinite_name(x: float) -> str:
    return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")


def _jsonable(value: Any, ptr: str, meta: dict) -> Any:
    if isinstance(value, np.ndarray):
        finite = np.isfinite(value) if value.dtype.kind == "f" else None
        if finite is not None and not finite.all():
            bad = np.flatnonzero(~finite)
            kinds = value.ravel()[bad]
            groups = {name: bad[mask].tolist() for name, mask in
                      (("nan", np.isnan(kinds)), ("inf", kinds == np.inf), ("-inf", kinds == -np.inf)) if mask.any()}
            meta.setdefault("$nonfinite", {})[ptr] = groups
            value = np.where(finite, value, 0).astype(value.dtype)
        # Listed arrays come back as arrays of this dtype and shape, so ``.flat`` can refill them.
        if (value.dtype != _LIST_DTYPES.get(value.dtype.kind) or (value.size == 0 and value.ndim > 1)
                or ptr in meta.get("$nonfinite", {})):
            meta.setdefault("$arrays", {})[ptr] = [value.dtype.str, list(value.shape)]
        if value.dtype.kind == "f" and value.itemsize < 8:
            # 0.3f as "0.3", not its float64 expansion 0.30000001192092896: the shortest text
            # that reads back to the same float32 once the dtype is restored; half the size.
            value = value.astype(str).astype(np.float64)
        return value.tolist()
    if isinstance(value, (bytes, bytearray, memoryview)):  # a form's bytes field (image, cloud, grid data)
        return base64.b64encode(value).decode()
    if isinstance(value, float) and not math.isfinite(value):
        meta.setdefault("$nonfinite", {})[ptr] = _nonfinite_name(value)
        return 0.0
    if isinstance(value, dict):
        # Plain scalars go as they are: most of a message is those, and building the JSON pointer
        # of each (needed only for what has to be noted in ``meta``) was most of a small message's cost.
        return {k: v if _plain(v) else _jsonable(v, f"{ptr}/{_escape(k)}", meta) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [v if _plain(v) else _jsonable(v, f"{ptr}/{i}", meta) for i, v in enumerate(value)]
    return value


def _plain(v: Any) -> bool:
    """A value JSON takes as it is: a string, an int, a bool, None or a finite float."""
    t = type(v)
    return t is str or t is int or t is bool or v is None or (t is float and math.isfinite(v))


def _escape(key: Any) -> str:
    return str(key).replace("~", "~0").replace("/", "~1")


def _restore(doc: dict, arrays: dict[str, list], nonfinite: dict[str, Any]) -> None:
    """Undo ``_jsonable``'s losses in place: dtypes and shapes first, then NaN and ±inf."""
    for ptr, (dtype, shape) in arrays.items():
        _at(doc, ptr, lambda v: np.array(v, dtype=np.dtype(dtype)).reshape(shape))
    for ptr, what in nonfinite.items():
        if isinstance(what, str):
            _at(doc, ptr, lambda _: float(what))
        else:
            def fill(arr: np.ndarray) -> np.ndarray:
                for name, idx in what.items():
                    arr.flat[idx] = float(name)
                return arr
            _at(doc, ptr, fill)


def _at(doc: Any, ptr: str, change: Callable[[Any], Any]) -> None:
    *parents, last = [p.replace("~1", "/").replace("~0", "~") for p in ptr.split("/")[1:]]
    for p in parents:
        doc = doc[int(p)] if isinstance(doc, list) else doc[p]
    key = int(last) if isinstance(doc, list) else last
    doc[key] = change(doc[key])
