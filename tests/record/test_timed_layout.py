"""docs/foxglove/timed_layout.json, the Foxglove layout of timed plays (`twin validate --duration
T`, `twin control --trajectory`): what the Foxglove SDK's layout model writes (regenerated here),
every topic and field it names is in the schemas, and the recordings of both commands hold the
values it plots (numbers at every message)."""

from __future__ import annotations

import re

import pytest

from tests.record.layouts import ROOT, load_layout, plot_series, script_text
from twin.cli import main
from twin.record.reader import open_recording
from twin.record.schemas import load_schema

LAYOUT = ROOT / "docs/foxglove/timed_layout.json"
CHANNELS = {"/timed/trajectory": "twin.TimedTrajectory", "/timed/response": "twin.TimedResponse",
            "/control/command": "twin.ControlCommand",
            "/control/measurement": "twin.ControlMeasurement", "/log": "foxglove.Log"}
FAST = ["models/scenarios/si_one_ring_water.toml", "--segments", "10", "--steps", "2",
        "--duration", "0.45"]


def _split(value):
    """``/timed/trajectory.gamma[2]`` -> ("/timed/trajectory", [("gamma", 2)])."""
    topic, _, path = value.partition(".")
    out = []
    for f in path.split("."):
        m = re.fullmatch(r"(\w+)(?:\[(\d+)\])?", f)
        out.append((m.group(1), None if m.group(2) is None else int(m.group(2))))
    return topic, out


def _value(data, fields):
    for name, i in fields:
        data = data[name] if i is None else data[name][i]
    return data


def test_the_file_is_what_the_foxglove_sdk_writes():
    pytest.importorskip("foxglove.layouts")
    assert LAYOUT.read_text() == script_text("timed_foxglove_layout")


def test_every_topic_and_field_is_a_number_in_the_schemas():
    values = []
    for s in plot_series(load_layout(LAYOUT)):
        topic, fields = _split(s["value"])
        node = load_schema(CHANNELS[topic])
        for name, i in fields:
            node = node["properties"][name]
            if i is not None:
                assert node["type"] == "array"
                node = node["items"]
        assert node["type"] == "number", s["value"]
        values.append(s["value"])
    assert {"/timed/response.deviation", "/control/measurement.deviation",
            "/timed/trajectory.commanded", "/timed/trajectory.expected",
            "/timed/trajectory.gamma[0]", "/control/command.gamma[0]"} <= set(values)


def test_both_recordings_have_the_plotted_values(tmp_path, capsys):
    """A validate timed play has every /timed/* value at every step; a control play every
    /control/* and /timed/trajectory value at every message (the arm has 3 activations: the
    series past gamma[2] stay empty, as the script says)."""
    runs = {"validate": tmp_path / "v.mcap", "control": tmp_path / "c.mcap"}
    assert main(["validate", *FAST, "--under-loads", "--feedforward", "--record",
                 str(runs["validate"]), "--quiet"]) == 0
    assert main(["control", FAST[0], "--plant", FAST[0], "--plant-model", "statics",
                 "--trajectory", "feedforward", *FAST[1:], "--record", str(runs["control"]),
                 "--quiet"]) == 0
    capsys.readouterr()
    wanted = {"validate": ("/timed/",), "control": ("/timed/trajectory", "/control/")}
    for kind, path in runs.items():
        by_topic = {}
        for m in open_recording(path).messages():
            by_topic.setdefault(m.topic, []).append(m.data)
        checked = 0
        for s in plot_series(load_layout(LAYOUT)):
            topic, fields = _split(s["value"])
            if not topic.startswith(wanted[kind]):
                continue
            if any(i is not None and i >= 3 and name == "gamma" for name, i in fields):
                continue
            msgs = by_topic[topic]
            assert msgs, (kind, topic)
            for d in msgs:
                assert isinstance(_value(d, fields), float), (kind, s["value"])
            checked += 1
        assert checked >= 5
