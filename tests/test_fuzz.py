"""Property-based: malformed payloads for every message type, malformed launch files and params.
Nothing may escape but the documented errors (DecodeError, LaunchError, ValueError)."""

from __future__ import annotations

import json

import pytest
import yaml
from hypothesis import HealthCheck, given, settings, strategies as st

from sojourn.core import codec
from sojourn.core.launch import LaunchError, load_launch
from sojourn.core.message import Message, message_types
from sojourn.core.params import apply_assignments, validate_params
from sojourn.core.registry import load
from test_messages import samples

FUZZ = settings(max_examples=60, derandomize=True, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
TYPES = sorted(message_types().items())
json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats(allow_nan=True) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=12)


@pytest.mark.parametrize("name,cls", TYPES, ids=[n for n, _ in TYPES])
@FUZZ
@given(fields=st.dictionaries(st.text(max_size=10), json_values, max_size=6), data=st.data())
def test_forged_fields_give_a_message_or_decode_error(name, cls, fields, data):
    # Mix real field names in, so validation gets past "unknown field" and into the values.
    for f in data.draw(st.lists(st.sampled_from(sorted(cls.model_fields)), max_size=4)):
        fields[f] = data.draw(json_values)
    body = json.dumps(fields).encode()
    name_b = name.encode()
    prefix = codec._PREFIX.pack(codec.MAGIC, codec.VERSION, len(name_b), 0, len(body))
    try:
        msg = codec.decode(prefix + name_b + body, cls)
    except codec.DecodeError:
        return
    assert isinstance(msg, cls)


@FUZZ
@given(msg=st.sampled_from(samples()), cut=st.integers(0, 10_000), junk=st.binary(max_size=64))
def test_truncated_or_extended_payloads(msg, cut, junk):
    payload = codec.encode(msg)
    for bad in (payload[: cut % (len(payload) + 1)], payload + junk, junk + payload):
        try:
            out = codec.decode(bad, type(msg))
        except codec.DecodeError:
            continue
        assert isinstance(out, Message)


yaml_docs = st.recursive(
    st.none() | st.booleans() | st.integers(-5, 5) | st.floats(allow_nan=False, width=32) | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(
        st.sampled_from(["name", "namespace", "plugins", "plugin", "params", "include", "file", "args", "bus",
                         "listen", "remap", "env", "respawn", "required", "clock", "x"]), inner, max_size=5),
    max_leaves=20)


@FUZZ
@given(doc=yaml_docs)
def test_malformed_launch_structures_give_launch_errors(tmp_path_factory, doc):
    path = tmp_path_factory.mktemp("fuzz") / "launch.yaml"
    path.write_text(yaml.safe_dump(doc))
    try:
        load_launch(path)
    except LaunchError as e:
        assert str(path) in str(e) or "launch.yaml" in str(e) or str(e).startswith("--set")


@FUZZ
@given(text=st.text(alphabet=st.sampled_from(list("abc: -[]{}\"'\n\t#&*!|>%@`,?$")), max_size=80))
def test_malformed_launch_text_gives_launch_errors(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("fuzz") / "launch.yaml"
    path.write_text(text)
    try:
        load_launch(path)
    except LaunchError as e:
        assert "launch.yaml" in str(e)


@FUZZ
@given(assignments=st.lists(st.text(max_size=20), max_size=4))
def test_malformed_param_overrides_give_value_errors(assignments):
    cls = load("synthetic_scan")
    try:
        validate_params(cls.Params, apply_assignments({}, assignments))
    except ValueError:
        pass
