import base64
import json

import jsonschema
import numpy as np
import pytest

from helpers_recording import FOXGLOVE_SCHEMAS, samples
from sojourn.core import foxglove
from sojourn.core.message import message_types

SAMPLES = samples()
MAPPED = {k: m for k, m in SAMPLES.items() if m.__type_name__ in foxglove.FORMS}


def record(msg):
    name, schema, data = foxglove.to_record(msg)
    # Strict JSON: Foxglove's parser rejects NaN/Infinity literals.
    doc = json.loads(data, parse_constant=lambda c: pytest.fail(f"non-standard JSON constant {c}"))
    return name, json.loads(schema), doc


def test_every_mapped_type_has_a_sample():
    assert {m.__type_name__ for m in MAPPED.values()} == set(foxglove.FORMS)


@pytest.mark.parametrize("key", SAMPLES)
def test_round_trip_is_exact(key):
    msg = SAMPLES[key]
    _, _, data = foxglove.to_record(msg)
    back = foxglove.from_record(msg.__type_name__, data)
    assert back == msg  # values and array dtypes
    for field in type(msg).model_fields:
        value = getattr(msg, field)
        if isinstance(value, np.ndarray):
            assert getattr(back, field).shape == value.shape


@pytest.mark.parametrize("key", MAPPED)
def test_valid_against_official_foxglove_schema(key):
    if not FOXGLOVE_SCHEMAS.is_dir():
        pytest.skip(f"official Foxglove schemas not found at {FOXGLOVE_SCHEMAS.resolve()} "
                    "(set SOJOURN_FOXGLOVE_SCHEMAS to their folder)")
    name, _, doc = record(MAPPED[key])
    official = json.loads((FOXGLOVE_SCHEMAS / f"{name.removeprefix('foxglove.')}.json").read_text())
    assert official["title"] == name
    jsonschema.validate(doc, official)


@pytest.mark.parametrize("key", SAMPLES)
def test_valid_against_own_schema(key):
    name, schema, doc = record(SAMPLES[key])
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.validate(doc, schema)
    if name.startswith("foxglove."):
        assert schema["title"] == name
    else:
        assert name == SAMPLES[key].__type_name__


def test_every_registered_type_has_a_schema():
    for type_name in message_types():
        name, text = foxglove.schema_for(type_name)
        jsonschema.Draft202012Validator.check_schema(json.loads(text))


def test_laser_scan_form():
    _, _, doc = record(SAMPLES["scan"])
    msg = SAMPLES["scan"]
    assert doc["start_angle"] == msg.angle_min and doc["end_angle"] == msg.angle_max
    assert doc["pose"]["orientation"] == {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
    assert doc["timestamp"] == {"sec": 1_700_000_000, "nsec": 123_456_789}
    assert doc["ranges"][3] == 0.0 and doc["ranges"][0] == 0.5  # inf written as 0; float32 written short
    # Only what foxglove.LaserScan has no room for is kept aside (plus the JSON repair lists).
    assert set(doc["sojourn"]) - {"$arrays", "$nonfinite"} == {
        "angle_increment", "time_increment", "scan_time", "range_min", "range_max"}
    assert doc["sojourn"]["$nonfinite"]["/ranges"] == {"inf": [3, 7], "nan": [11]}


def test_point_cloud_is_packed_for_foxglove():
    msg = SAMPLES["cloud"]
    _, _, doc = record(msg)
    fields = {f["name"]: f for f in doc["fields"]}
    assert [fields[a]["offset"] for a in "xyz"] == [0, 4, 8] and fields["x"]["type"] == 7
    assert {"intensity", "ring", "t", "label"} <= set(fields) and not {"id", "valid", "h", "big"} & set(fields)
    raw = base64.b64decode(doc["data"])
    assert len(raw) == doc["point_stride"] * len(msg.points)
    packed = np.frombuffer(raw, np.dtype({"names": ["x", "y", "z", "t"], "formats": ["<f4"] * 3 + ["<f8"],
                                          "offsets": [0, 4, 8, fields["t"]["offset"]], "itemsize": doc["point_stride"]}))
    np.testing.assert_array_equal(np.stack([packed["x"], packed["y"], packed["z"]], axis=1), msg.points)
    np.testing.assert_array_equal(packed["t"], msg.fields["t"])
    for f in fields.values():
        assert f["offset"] % np.dtype(foxglove.NUMERIC_DTYPES[f["type"]]).itemsize == 0  # aligned


def test_raw_image_and_calibration():
    img = SAMPLES["image_mono16"]
    _, _, doc = record(img)
    assert (doc["encoding"], doc["width"], doc["height"], doc["step"]) == ("mono16", 4, 3, 8)
    assert base64.b64decode(doc["data"]) == img.data.astype("<u2").tobytes()
    _, _, cal = record(SAMPLES["camera_info"])
    assert cal["K"] == SAMPLES["camera_info"].k.ravel().tolist() and len(cal["P"]) == 12 and "sojourn" not in cal


def test_grid_and_poses():
    grid = SAMPLES["grid"]
    _, _, doc = record(grid)
    assert doc["cell_size"] == {"x": 0.05, "y": 0.05} and doc["column_count"] == 4 and doc["row_stride"] == 4
    assert doc["fields"] == [{"name": "occupancy", "offset": 0, "type": 2}]  # INT8
    assert np.frombuffer(base64.b64decode(doc["data"]), np.int8).tolist() == grid.data.ravel().tolist()
    assert doc["pose"] == grid.info.origin.model_dump()
    _, _, odom = record(SAMPLES["odom"])
    assert odom["pose"]["position"]["x"] == 3.0
    assert set(odom["sojourn"]) == {"child_frame_id", "pose", "twist"} and set(odom["sojourn"]["pose"]) == {"covariance"}
    assert "sojourn" not in record(SAMPLES["pose"])[2]
    _, _, tf = record(SAMPLES["tf"])
    assert tf["transforms"][1]["parent_frame_id"] == "base_link" and tf["transforms"][1]["child_frame_id"] == "laser"


@pytest.mark.parametrize("level,code", [(10, 1), (20, 2), (30, 3), (40, 4), (50, 5), (25, 2), (0, 0)])
def test_log_levels(level, code):
    msg = SAMPLES["log"].model_copy(update={"level": level})
    _, _, doc = record(msg)
    assert doc["level"] == code and doc["message"] == "close!"
    assert foxglove.from_foxglove("sojourn/Log", doc) == msg


def test_record_of_an_earlier_form_still_decodes():
    # A type recorded as plain JSON before it got a Foxglove form is read by the schema name it has.
    msg = SAMPLES["pose"]
    plain = json.dumps(msg.model_dump(mode="json")).encode()
    assert foxglove.from_record("sojourn/PoseStamped", plain, schema_name="sojourn/PoseStamped") == msg
