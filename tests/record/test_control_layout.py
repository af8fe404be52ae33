"""docs/foxglove/control_layout.json, the Foxglove layout of `twin control` recordings: it is
what the Foxglove SDK's layout model writes (regenerated here), and every topic and message
field it names is one a control recording has (checked against the schemas and a recording)."""

from __future__ import annotations

import pytest

from tests.record.layouts import ROOT, load_layout, panels, plot_series, script_text
from twin.loop.closed_loop import ControlSettings, closed_loop
from twin.loop.plant import StaticsPlant
from twin.record.control_log import _SCHEMAS, ControlLogger
from twin.record.reader import open_recording
from twin.record.schemas import load_schema
from twin.spec.scenario import load_scenario

LAYOUT = ROOT / "docs/foxglove/control_layout.json"
CHANNELS = {**_SCHEMAS, "/log": "foxglove.Log"}




def _split(value):
    """``/control/measurement.tip.x`` -> ("/control/measurement", ["tip", "x"])."""
    topic, _, path = value.partition(".")
    return topic, path.split(".")


def _resolve(schema, fields):
    for f in fields:
        schema = schema["properties"][f]
    return schema


def test_the_file_is_what_the_foxglove_sdk_writes():
    pytest.importorskip("foxglove.layouts")
    assert LAYOUT.read_text() == script_text("control_foxglove_layout")


def test_every_topic_and_field_is_in_the_control_schemas():
    layout = load_layout(LAYOUT)
    assert layout["version"] == 1
    kinds = {p["panelType"] for p in panels(layout["content"])}
    assert {"ThreeDee", "Plot", "Log"} <= kinds
    for p in panels(layout["content"]):
        if p["panelType"] == "ThreeDee":
            assert set(p["config"]["topics"]) == {"/control/scene"}
            assert CHANNELS["/control/scene"] == "foxglove.SceneUpdate"
        elif p["panelType"] == "Log":
            assert p["config"]["topicToRender"] == "/log"
    values = []
    for s in plot_series(layout):
        topic, fields = _split(s["value"])
        node = _resolve(load_schema(CHANNELS[topic]), fields)
        if "dynamicLabelField" in s:  # an array of objects: one series per element
            assert node["type"] == "array"
            item = node["items"]["properties"]
            assert item[s["dynamicLabelField"]]["type"] == "string"
            assert item[s["dynamicValueField"]]["type"] == "number"
        else:
            assert node["type"] == "number", s["value"]
        values.append(s["value"])
    assert "/control/measurement.error" in values
    assert {f"/control/command.predicted_tip.{a}" for a in "xyz"} | \
        {f"/control/measurement.tip.{a}" for a in "xyz"} <= set(values)


def test_a_recording_has_every_plotted_value(tmp_path):
    sc = load_scenario(ROOT / "models/scenarios/default_monte_carlo.toml")
    psc = load_scenario(ROOT / "models/scenarios/default_plant.toml")
    path = tmp_path / "run.mcap"
    with ControlLogger(path, plant="statics") as log:
        res = closed_loop(sc, StaticsPlant(psc.arm, psc.loads, noise=0.01, seed=5),
                          ControlSettings(noise=0.01, estimate=("gain",)), logger=log)
    rec = open_recording(path)
    by_topic = {}
    for m in rec.messages():
        by_topic.setdefault(m.topic, []).append(m)
    for s in plot_series(load_layout(LAYOUT)):
        topic, fields = _split(s["value"])
        msgs = by_topic[topic]
        assert len(msgs) == res.iterations
        for k, m in enumerate(msgs, 1):
            assert m.log_time_ns == k * 1_000_000_000  # the x axis counts measurements
            v = m.data
            for f in fields:
                v = v[f]
            if "dynamicLabelField" in s:
                assert [e[s["dynamicLabelField"]] for e in v] == ["gain_0_0", "gain_0_1",
                                                                 "gain_0_2"]
            else:
                assert isinstance(v, float)
