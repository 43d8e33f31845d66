"""Foxglove forms in protobuf: exact round trips, and records that the official schemas read."""

import base64
import json

import jsonschema
import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from helpers_recording import FOXGLOVE_SCHEMAS, samples
from sojourn.core import foxglove, foxglove_protobuf as fp

SAMPLES = samples()
MAPPED = {k: m for k, m in SAMPLES.items() if fp.has_form(m.__type_name__)}


def official_class(schema_name: str):
    """The message class of foxglove-sdk's schema as published, in a pool of its own."""
    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(fp.official_schema(schema_name)).file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))


def as_json_form(doc):
    """A record walked into what JSON can hold, to compare: bytes as base64, floats to float32
    (the JSON record writes a float32 array's shortest text), NaN and ±inf as 0 (as JSON does)."""
    if isinstance(doc, dict):
        return {k: as_json_form(v) for k, v in doc.items()}
    if isinstance(doc, list):
        return [as_json_form(v) for v in doc]
    if isinstance(doc, float):
        return float(np.float32(doc)) if np.isfinite(doc) else 0.0
    return base64.b64encode(doc).decode() if isinstance(doc, bytes) else doc


@pytest.mark.parametrize("key", MAPPED)
def test_round_trip_is_exact(key):
    msg = MAPPED[key]
    name, _, data = fp.to_record(msg)
    back = fp.from_record(msg.__type_name__, data)
    assert back == msg  # values, NaN and ±inf, array dtypes
    assert name == foxglove.FORMS[msg.__type_name__].schema
    for field in type(msg).model_fields:
        value = getattr(msg, field)
        if isinstance(value, np.ndarray):
            assert getattr(back, field).shape == value.shape and getattr(back, field).dtype == value.dtype


@pytest.mark.parametrize("key", MAPPED)
def test_the_official_schema_reads_the_record(key):
    msg = MAPPED[key]
    name, schema, data = fp.to_record(msg)
    pb = official_class(name).FromString(data)   # the sojourn field is unknown to it: skipped
    assert not hasattr(pb, fp.EXTRA)
    doc = as_json_form(fp._doc(pb))
    # What it reads is what the JSON record says (its "sojourn" property aside).
    json_doc = json.loads(foxglove.to_record(msg)[2])
    json_doc.pop(fp.EXTRA, None)
    assert {k: doc[k] for k in json_doc} == as_json_form(json_doc)
    if FOXGLOVE_SCHEMAS.is_dir():   # and it is valid against Foxglove's JSON Schema of the type
        official = json.loads((FOXGLOVE_SCHEMAS / f"{name.removeprefix('foxglove.')}.json").read_text())
        jsonschema.validate(doc, official)


@pytest.mark.parametrize("schema_name", sorted({f.schema for f in foxglove.FORMS.values()}))
def test_the_written_schema_is_the_official_one_and_the_sojourn_field(schema_name):
    official = descriptor_pb2.FileDescriptorSet.FromString(fp.official_schema(schema_name))
    written = descriptor_pb2.FileDescriptorSet.FromString(fp._schema(schema_name)[1])
    assert [f.name for f in written.file] == [f.name for f in official.file]
    package, _, name = schema_name.rpartition(".")
    for mine, theirs in zip(written.file, official.file):
        for m, t in zip(mine.message_type, theirs.message_type):
            added = [f for f in m.field if f not in t.field]
            if (mine.package, m.name) == (package, name):
                assert [(f.name, f.number, f.type) for f in added] == [(fp.EXTRA, fp.EXTRA_FIELD, descriptor_pb2.FieldDescriptorProto.TYPE_STRING)]
                assert list(m.field)[:-1] == list(t.field)
            else:
                assert m == t


def test_binary_fields_are_raw_bytes_not_text():
    img = SAMPLES["image_mono16"]
    pb = official_class("foxglove.RawImage").FromString(fp.to_record(img)[2])
    assert pb.data == img.data.astype("<u2").tobytes() and (pb.width, pb.height, pb.step) == (4, 3, 8)
    cloud = SAMPLES["cloud"]
    pb = official_class("foxglove.PointCloud").FromString(fp.to_record(cloud)[2])
    assert len(pb.data) == pb.point_stride * len(cloud.points)


def test_what_the_form_cannot_hold_is_in_the_sojourn_field():
    msg = SAMPLES["scan"]
    pb = fp._schema("foxglove.LaserScan")[0].FromString(fp.to_record(msg)[2])
    extra = json.loads(getattr(pb, fp.EXTRA))
    assert {"range_min", "range_max", "angle_increment", "$arrays"} <= set(extra)
    assert extra["$arrays"]["/ranges"] == ["<f4", [31]]        # float32 ranges travel as doubles
    assert extra["$nonfinite"] == {"/sojourn/range_max": "inf"}  # only the extra's own non-finite numbers
    assert np.isinf(pb.ranges[3]) and np.isnan(pb.ranges[11])  # protobuf holds those itself
    assert not getattr(fp._schema("foxglove.PoseInFrame")[0].FromString(fp.to_record(SAMPLES["pose"])[2]), fp.EXTRA)


def test_a_damaged_record_is_a_value_error():
    _, _, data = fp.to_record(SAMPLES["scan"])
    with pytest.raises(ValueError, match="foxglove.LaserScan"):
        fp.from_record("sojourn/LaserScan", data[:-7])
    with pytest.raises(KeyError):
        fp.official_schema("sojourn/NavStatus")
