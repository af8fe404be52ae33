"""The shipped schemas: official Foxglove copies, twin's own, and messages against both."""

from __future__ import annotations

import json
from importlib import resources

import jsonschema
import pytest

from twin.record import foxglove as fg
from twin.record import schemas
from twin.record.reader import open_recording

FOXGLOVE = ["foxglove.FrameTransform", "foxglove.FrameTransforms", "foxglove.Log",
            "foxglove.SceneUpdate"]  # fmt: skip
TWIN = ["twin.Activation", "twin.Centerline", "twin.Contacts", "twin.Segments", "twin.Settle",
        "twin.State"]  # fmt: skip
TIMED = ["twin.TimedResponse", "twin.TimedTrajectory"]  # timed plays (tests/loop/test_feedforward)
MEASURED = ["twin.MeasuredSample"]  # measured runs (tests/calib), not in a twin run recording
CONTROL = ["twin.ControlCommand", "twin.ControlEstimate", "twin.ControlMeasurement"]  # twin control


def test_shipped_schema_names():
    assert schemas.schema_names() == tuple(sorted(FOXGLOVE + TWIN + MEASURED + CONTROL
                                                  + TIMED))
    source = resources.files("twin.record").joinpath("schemas", "SOURCE.md").read_text()
    assert "@foxglove/schemas" in source and "2.1.0" in source and "MIT" in source


@pytest.mark.parametrize("name", FOXGLOVE + TWIN + MEASURED + CONTROL)
def test_schema_is_valid_self_contained_and_foxglove_parsable(name):
    schema = schemas.load_schema(name)
    jsonschema.Draft202012Validator.check_schema(schema)
    assert "$ref" not in json.dumps(schema), "must not depend on other files"
    assert schema["title"] == name
    assert schemas.foxglove_problems(schema) == []
    assert json.loads(schemas.schema_data(name)) == schema


def test_foxglove_problems_catches_what_foxglove_rejects():
    bad = {
        "type": "object",
        "properties": {
            "nullable": {"type": ["number", "null"]},
            "nested": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
            "untyped": {"description": "no type"},
            "obj": {"type": "object"},
            "enum": {"oneOf": [{"const": "a"}]},
        },
    }
    problems = schemas.foxglove_problems(bad)
    assert [p.split(":")[0] for p in problems] == ["nullable", "nested[]", "untyped", "obj", "enum"]


def test_enums_match_the_official_schemas():
    log_levels = schemas.load_schema("foxglove.Log")["properties"]["level"]["oneOf"]
    assert {o["title"]: o["const"] for o in log_levels} == {m.name: m.value for m in fg.LogLevel}
    entity = schemas.load_schema("foxglove.SceneUpdate")["properties"]["entities"]["items"]
    line_types = entity["properties"]["lines"]["items"]["properties"]["type"]["oneOf"]
    assert {o["title"]: o["const"] for o in line_types} == {m.name: m.value for m in fg.LineType}


def test_every_recorded_message_validates_against_its_stored_schema(sample_bytes):
    data, written = sample_bytes(steps=4)
    rec = open_recording(data)
    validators = {
        info.topic: jsonschema.Draft202012Validator(rec.schema(info.schema_name))
        for info in rec.channels.values()
    }
    seen = set()
    for topic, _t, message in rec.messages():
        validators[topic].validate(message)
        seen.add(rec.channels[topic].schema_name)
    assert seen == set(FOXGLOVE + TWIN) - {"foxglove.FrameTransform"}
    assert len(written) == rec.message_count


@pytest.mark.parametrize(
    ("schema", "message"),
    [
        ("twin.Activation", {"gamma": [0.1]}),  # no s
        ("twin.Activation", {"gamma": [None], "s": 0.0}),  # null (NaN) is not a number
        ("twin.Segments", {"segments": [{"position": {"x": 0, "y": 0, "z": 0},
                                          "quaternion": {"x": 0, "y": 0, "z": 0}}]}),  # no w
        ("twin.Centerline", {"points": [[0.0, 0.0, 0.0]]}),  # lists, not {x, y, z}
        ("twin.Contacts", {"count": -1, "max_penetration": 0, "max_normal_force": 0,
                           "contacts": []}),
        ("twin.Settle", {"step": 1, "kinetic_energy": 0.0, "max_velocity": 0.0,
                         "settled": "yes"}),
        ("twin.State", {"time": 0.0, "qpos": [], "qvel": [], "act": []}),  # no ctrl
        ("foxglove.Log", {**fg.log_message("info", "x", 0), "level": 9}),
    ],
)  # fmt: skip
def test_schemas_reject_malformed_messages(schema, message):
    with pytest.raises(jsonschema.ValidationError):
        schemas.validate(message, schema)


def test_default_topics_use_shipped_schemas():
    assert set(schemas.TOPIC_SCHEMAS.values()) <= set(schemas.schema_names())
    for topic in ("/twin/centerline", "/model/centerline", "/statics/centerline"):
        assert schemas.schema_for_topic(topic) == "twin.Centerline"
    assert schemas.schema_for_topic("/log") == "foxglove.Log"
