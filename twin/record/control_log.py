"""Recordings of closed-loop runs (``twin control``; docs/control.md, docs/formats.md).

One MCAP per run, every message at log time ``seq`` seconds (the measurement's number: the
loop is quasi-static, so its clock is the count of measurements; the plant's own time stamp is
in each measurement):

* ``/control/command`` (``twin.ControlCommand``): every command sent, with the model's
  predicted tip, its cut-backs and whether it was certified;
* ``/control/measurement`` (``twin.ControlMeasurement``): the plant's settled measurement and
  its goal error / L;
* ``/control/estimate`` (``twin.ControlEstimate``): the filter's estimates after it, as
  ``{name, value}`` pairs (names with brackets as underscores: ``gain_0_2``);
* ``/control/scene`` (``foxglove.SceneUpdate``): target, commanded (predicted) and measured
  tips, the measured markers;
* ``/log``: one line per measurement and the verdict.

Metadata ``twin.control`` holds what a replay needs to rebuild the controller: the scenario
(with its arm inline), the settings, the planned command, the plant's kind, the versions.

A trajectory play (``twin control --trajectory``, :mod:`twin.loop.tracking`) logs at the play's
clock instead (log time ``t`` of each control period): ``/control/command`` and
``/control/measurement`` once per period (``seq`` = period + 1; the measurement adds
``deviation``, ``|tip - expected tip| / L``, ``expected_tip`` and ``phase``: ``track`` or
``hold``; ``certified`` is false there: a period's command is only held within the bounds, the
set is checked at rest), ``/control/estimate``, ``/control/scene`` and ``/log`` at each
measurement at rest, the trajectory on ``/timed/trajectory`` with metadata
``twin.timed_trajectory`` (as ``twin validate --duration T`` writes them,
:mod:`twin.loop.timed_record`) and the play's settings in ``twin.control.play``.
:func:`read_control_run` reads it all back; ``twin replay`` re-runs the controller on the
recorded measurements and compares its commands bit for bit
(:func:`twin.loop.closed_loop.replay_commands`).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from twin.record import foxglove
from twin.record.metadata import arm_to_dict, encode_metadata, time_ns, versions
from twin.record.reader import open_recording
from twin.record.writer import Recorder

COMMAND_TOPIC = "/control/command"
MEASUREMENT_TOPIC = "/control/measurement"
ESTIMATE_TOPIC = "/control/estimate"
SCENE_TOPIC = "/control/scene"
METADATA = "twin.control"
PLAY_METADATA = "twin.control.play"
RESULT_METADATA = "twin.control.result"  # written last: absent from a run cut short
_SCHEMAS = {COMMAND_TOPIC: "twin.ControlCommand", MEASUREMENT_TOPIC: "twin.ControlMeasurement",
            ESTIMATE_TOPIC: "twin.ControlEstimate", SCENE_TOPIC: "foxglove.SceneUpdate"}
_NS = 1_000_000_000
#: colours of the scene: target (green), commanded / predicted (blue), measured (orange)
TARGET_RGBA, COMMAND_RGBA, MEASURED_RGBA = (0.1, 0.8, 0.2, 0.8), (0.2, 0.4, 1.0, 0.8), \
    (1.0, 0.5, 0.0, 0.9)


def plot_name(name: str) -> str:
    """``gain[0][2]`` -> ``gain_0_2`` (a key a Foxglove plot path can name)."""
    return re.sub(r"\[(\d+)\]", r"_\1", name)


def _xyz(p) -> dict:
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def measurement_message(k: int, m, error: float) -> dict:
    """``/control/measurement`` of measurement ``m`` (a :class:`twin.loop.plant.Measurement`):
    Foxglove-plottable fields (``tip.x``, ``markers[i].z``)."""
    return {"seq": k, "tip": _xyz(m.tip), "t": float(m.t),
            "markers": [{"Z": float(z), **_xyz(p)} for z, p in zip(m.Z, m.markers,
                                                                   strict=True)],
            "orientation": [] if m.orientation is None else m.orientation.reshape(-1).tolist(),
            "settled": bool(m.settled), "error": float(error)}


def measurement_dict(msg: dict) -> dict:
    """A ``/control/measurement`` message as the plant's measurement dict
    (:meth:`twin.loop.plant.Measurement.from_dict`), bit for bit."""
    o = msg["orientation"]
    return {"tip": [msg["tip"][k] for k in "xyz"], "t": msg["t"],
            "Z": [p["Z"] for p in msg["markers"]],
            "markers": [[p[k] for k in "xyz"] for p in msg["markers"]],
            "orientation": [o[0:3], o[3:6], o[6:9]] if o else None,
            "settled": msg["settled"]}


def scenario_document(sc) -> dict:
    """The scenario's parsed TOML with its arm inline, so that
    :func:`twin.spec.scenario.scenario_from_dict` rebuilds it without the arm file."""
    doc = dict(sc.raw)
    doc["arm"] = arm_to_dict(sc.arm)
    return doc


class ControlLogger:
    """Writes a closed-loop run (module docstring); :func:`twin.loop.closed_loop.closed_loop`
    calls :meth:`start`, :meth:`step` per measurement and :meth:`finish`."""

    def __init__(self, path: str | Path, *, plant: str = "", command: str = ""):
        self.path = str(path)
        Path(self.path).parent.mkdir(parents=True, exist_ok=True)
        self.rec = Recorder(self.path)
        for topic, schema in _SCHEMAS.items():
            self.rec.channel(topic, schema)
        self.plant, self.command = plant, command
        self._target = None
        self._d = 0.02
        self._play = False

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        if not self.rec.finished:
            self.rec.finish()

    def start(self, ctl) -> None:
        """Metadata of the run, from the :class:`~twin.loop.closed_loop.Controller`."""
        sc = ctl.sc
        self._d = 2.0 * sc.arm.outer_radius
        tips = [t.target[0] for t in ctl.problem.plan.terms if t.kind == "endpoint"]
        self._target = None if not tips else np.asarray(tips[0], dtype=float)
        self.rec.add_metadata(METADATA, {
            "scenario": encode_metadata(scenario_document(sc)), "name": sc.name,
            "source": str(sc.path or ""), "settings": encode_metadata(ctl.settings.to_dict()),
            "planned": encode_metadata(ctl.planned.tolist()), "plant": self.plant,
            "command": self.command, "markers": encode_metadata(list(ctl.markers)),
            "tolerance": encode_metadata(ctl.tolerance),
            "versions": encode_metadata(versions())})
        plan = np.array2string(ctl.planned, precision=6, separator=", ")
        self.rec.log("info", f"control {sc.name}: plan {plan} on plant {self.plant}", 0)

    def play(self, settings: dict) -> None:
        """A trajectory play: its settings (``twin.control.play``, the
        :class:`twin.loop.tracking.PlaySettings` as a dict; the caller writes the trajectory,
        :func:`twin.loop.timed_record.write_trajectory`)."""
        self._play = True
        self.rec.add_metadata(PLAY_METADATA, {k: encode_metadata(v)
                                              for k, v in settings.items()})

    def track(self, st) -> None:
        """One control period of a play (a :class:`twin.loop.tracking.TrackStep`)."""
        t, k = time_ns(st.t), st.k + 1
        self.rec.write(COMMAND_TOPIC, {"seq": k, "gamma": st.gamma.tolist(),
                                       "predicted_tip": _xyz(st.expected_tip),
                                       "cut_backs": 0, "certified": False}, t)
        msg = measurement_message(k, st.measured, st.error)
        msg.update(deviation=float(st.deviation), expected_tip=_xyz(st.expected_tip),
                   phase=st.phase)
        self.rec.write(MEASUREMENT_TOPIC, msg, t)

    def step(self, k: int, step, next_command) -> None:
        """Measurement ``k`` (from 1) of ``step`` (a ControlStep); in a play, a measurement
        at rest (its commands and measurements are the periods', :meth:`track`)."""
        m = step.measured
        if self._play:
            t = time_ns(float(m.t))
        else:
            t = k * _NS
            self.rec.write(COMMAND_TOPIC, {"seq": k, "gamma": step.gamma.tolist(),
                                           "predicted_tip": _xyz(step.predicted),
                                           "cut_backs": int(step.cut_backs),
                                           "certified": bool(step.certified)}, t)
            self.rec.write(MEASUREMENT_TOPIC, measurement_message(k, m, step.error), t)
        self.rec.write(ESTIMATE_TOPIC, {"seq": k, "estimates": [
            {"name": plot_name(n), "value": float(v)} for n, v in step.estimates.items()]}, t)
        spheres = [foxglove.sphere(step.predicted, self._d, COMMAND_RGBA),
                   foxglove.sphere(m.tip, self._d, MEASURED_RGBA)]
        spheres += [foxglove.sphere(p, 0.7 * self._d, MEASURED_RGBA) for p in m.markers]
        if self._target is not None:
            spheres.append(foxglove.sphere(self._target, self._d, TARGET_RGBA))
        self.rec.write(SCENE_TOPIC, foxglove.scene_update([foxglove.scene_entity(
            "control", "world", t, spheres=spheres)]), t)
        self.rec.log("info", f"measurement {k}: error {step.error:.4g} L"
                     + ("" if next_command is None else ", next command "
                        + np.array2string(np.asarray(next_command), precision=6,
                                          separator=", ")), t)

    def finish(self, result) -> None:
        t = (len(result.history) + 1) * _NS
        if self._play:
            t = time_ns(float(result.play.steps[-1].t)) + 1
        text = (f"goal met: measured error {result.error:.4g} L" if result.goal_met else
                f"goal NOT met: {result.cause}")
        self.rec.log("info" if result.goal_met else "warning", text, t)
        self.rec.add_metadata(RESULT_METADATA, {
            "goal_met": encode_metadata(result.goal_met), "cause": result.cause,
            "iterations": encode_metadata(result.iterations),
            "gamma": encode_metadata(result.gamma.tolist()),
            "met_threshold": encode_metadata(result.threshold)})


@dataclass(frozen=True, eq=False)
class ControlRun:
    """A recorded closed-loop run (:func:`read_control_run`)."""

    path: str
    scenario: dict  # the scenario document (arm inline)
    settings: dict
    planned: np.ndarray
    commands: tuple[np.ndarray, ...]  # as sent, in order
    measurements: tuple[dict, ...]  # as received (measurement dicts, :func:`measurement_dict`)
    metadata: dict
    #: the rest of each measurement's messages, in order: ``/control/command`` and
    #: ``/control/measurement`` as written (``seq``, ``predicted_tip``, ``cut_backs``,
    #: ``certified``; ``error``), and ``/control/estimate``'s values by name
    command_messages: tuple[dict, ...] = ()
    measurement_messages: tuple[dict, ...] = ()
    estimates: tuple[dict, ...] = ()
    result: dict | None = None  # the decoded ``twin.control.result`` (None: run cut short)
    play: dict | None = None  # the decoded ``twin.control.play`` (None: the quasi-static loop)
    recording: object = None  # the :class:`twin.record.reader.Recording`

    @property
    def complete(self) -> bool:
        return self.recording is None or self.recording.complete


def is_control_run(path: str | Path) -> bool:
    """Does the MCAP at ``path`` hold a closed-loop run? (``False`` for a file that cannot be
    read: the caller's own reader reports why, once.)"""
    import warnings

    from twin.errors import RecordingError
    from twin.record.errors import RecordingWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RecordingWarning)
        try:
            return METADATA in open_recording(path).metadata
        except RecordingError:
            return False


def read_control_run(path: str | Path) -> ControlRun:
    """The run at ``path``: its metadata, commands, measurements and estimates (floats bit for
    bit: the writer writes ``repr``). A truncated file gives a
    :class:`~twin.record.errors.RecordingWarning` and the run up to the cut."""
    from twin.record.errors import RecordingError

    rec = open_recording(path)
    if METADATA not in rec.metadata:
        raise RecordingError(f"{path}: not a twin control recording (no {METADATA} metadata)")
    md = rec.metadata[METADATA]
    cmds, meas, cmd_msgs, meas_msgs, est = [], [], [], [], []
    for msg in rec.messages([COMMAND_TOPIC, MEASUREMENT_TOPIC, ESTIMATE_TOPIC]):
        if msg.topic == COMMAND_TOPIC:
            cmds.append(np.asarray(msg.data["gamma"], dtype=float))
            cmd_msgs.append(msg.data)
        elif msg.topic == MEASUREMENT_TOPIC:
            meas.append(measurement_dict(msg.data))
            meas_msgs.append(msg.data)
        else:
            est.append({e["name"]: e["value"] for e in msg.data["estimates"]})
    res = rec.metadata.get(RESULT_METADATA)
    if res is not None:
        res = {k: (v if k == "cause" else json.loads(v)) for k, v in res.items()}
    play = rec.metadata.get(PLAY_METADATA)
    if play is not None:
        play = {k: json.loads(v) for k, v in play.items()}
    return ControlRun(path=str(path), scenario=json.loads(md["scenario"]), play=play,
                      settings=json.loads(md["settings"]),
                      planned=np.asarray(json.loads(md["planned"]), dtype=float),
                      commands=tuple(cmds), measurements=tuple(meas), metadata=dict(md),
                      command_messages=tuple(cmd_msgs), measurement_messages=tuple(meas_msgs),
                      estimates=tuple(est), result=res, recording=rec)


__all__ = ["COMMAND_TOPIC", "ESTIMATE_TOPIC", "MEASUREMENT_TOPIC", "METADATA", "PLAY_METADATA",
           "RESULT_METADATA",
           "SCENE_TOPIC",
           "ControlLogger", "ControlRun", "is_control_run", "measurement_dict",
           "measurement_message", "plot_name", "read_control_run", "scenario_document"]
