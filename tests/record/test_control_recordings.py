"""`twin inspect` and `twin export` of a `twin control` recording (docs/control.md,
docs/formats.md): the summary, the CSV and the figure say what the run measured, bit for bit,
and the verdict shown is the recorded one checked against the recorded errors."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from twin.cli import main
from twin.loop.closed_loop import PLAN_NOT_CERTIFIED, ControlSettings, closed_loop
from twin.loop.plant import CallablePlant, StaticsPlant
from twin.record.control_log import ControlLogger, plot_name, read_control_run
from twin.record.inspect import inspect_control_run
from twin.spec.scenario import load_scenario
from twin.viz.control import commanded_errors

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "models/scenarios/default_monte_carlo.toml"
PLANT = ROOT / "models/scenarios/default_plant.toml"


@pytest.fixture(scope="module")
def sc():
    return load_scenario(SCENARIO)


@pytest.fixture(scope="module")
def recorded(sc, tmp_path_factory):
    """A run on the loaded statics of default_plant (gains +6/-5/+4 %, ...), noise 1e-3 L,
    the gains estimated, a marker at Z = 5."""
    plant_sc = load_scenario(PLANT)
    path = tmp_path_factory.mktemp("control") / "run.mcap"
    settings = ControlSettings(noise=0.01, estimate=("gain",), markers=(5.0,))
    with ControlLogger(path, plant="statics") as log:
        res = closed_loop(sc, StaticsPlant(plant_sc.arm, plant_sc.loads, noise=0.01, seed=3),
                          settings, logger=log)
    assert res.goal_met and res.iterations >= 2
    return path, res


def test_inspect_summarises_the_run_as_it_ran(recorded, capsys):
    path, res = recorded
    assert main(["inspect", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["kind"] == "control" and info["complete"] is True
    assert info["commands"] == info["measurements"] == info["estimate_messages"] \
        == res.iterations
    for h, s in zip(info["history"], res.history, strict=True):
        assert h["gamma"] == s.gamma.tolist() and h["error"] == s.error
        assert [h["tip"][a] for a in "xyz"] == s.measured.tip.tolist()
        assert [h["predicted_tip"][a] for a in "xyz"] == s.predicted.tolist()
        assert h["markers"] == 1
    assert info["open_loop_error"] == res.open_loop_error and info["error"] == res.error
    assert {k: v["last"] for k, v in info["estimates"].items()} == \
        {plot_name(k): v for k, v in res.estimates.items()}
    assert info["verdict"] == "met" == res.verdict and info["verdict_checked"] is True
    assert info["met_threshold"] == res.threshold
    assert main(["inspect", str(path)]) == 0
    text = capsys.readouterr().out
    assert "verdict: goal MET" in text and f"{res.iterations} measurement(s)" in text


def test_inspect_flags_a_verdict_the_errors_do_not_support(recorded):
    run = read_control_run(recorded[0])
    forged = dict(run.result, met_threshold=0.5 * run.measurement_messages[-1]["error"])
    info = inspect_control_run(dataclasses.replace(run, result=forged))
    assert info["verdict"] == "met" and info["verdict_checked"] is False


def test_export_csv_is_the_history_bit_for_bit(recorded, sc, tmp_path, capsys):
    path, res = recorded
    assert main(["export", str(path), "--csv", str(tmp_path), "--json"]) == 0
    files = json.loads(capsys.readouterr().out)["files"]
    assert sorted(Path(f).name for f in files) == ["control_history.csv", "control_markers.csv"]
    with open(tmp_path / "control_history.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == res.iterations
    target = np.asarray(sc.objective.terms[0].target)
    for r, s in zip(rows, res.history, strict=True):
        gamma = [float(r[f"gamma{i}"]) for i in range(s.gamma.size)]
        tip = np.array([float(r[f"measured_{a}"]) for a in "xyz"])
        assert gamma == s.gamma.tolist() and tip.tolist() == s.measured.tip.tolist()
        assert float(r["error"]) == s.error
        # the recorded error is the endpoint's distance from the target / L (Sec. 6.1)
        assert float(r["error"]) == pytest.approx(
            np.linalg.norm(tip - target) / sc.arm.length, rel=1e-12)
        assert [float(r[plot_name(k)]) for k in s.estimates] == list(s.estimates.values())
    with open(tmp_path / "control_markers.csv") as f:
        marks = list(csv.DictReader(f))
    assert [float(m["Z"]) for m in marks] == [5.0] * res.iterations
    assert [float(m["x"]) for m in marks] == [s.measured.markers[0, 0] for s in res.history]


def test_export_png_commanded_against_measured(recorded, sc, tmp_path, capsys):
    path, res = recorded
    assert main(["export", str(path), "--png", str(tmp_path)]) == 0
    png = tmp_path / "control_error.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from matplotlib.image import imread

    assert imread(png).shape[:2] == (700, 700)  # 7 x 7 in at 100 dpi
    # what the figure shows: the plan meets the goal on the model (its commanded error is the
    # loaded solve's residual) while the plant, which is not the model, misses it
    commanded = commanded_errors(read_control_run(path), sc)
    assert commanded.shape == (res.iterations,)
    assert commanded[0] < 1e-6 < res.tolerance < res.open_loop_error


def test_a_run_with_nothing_measured(sc, tmp_path, capsys):
    # a first command beyond the curvature bound (all of ring 0's first sector at its lower
    # bound): the verdict, recorded, with nothing measured; inspect says so, export refuses
    path = tmp_path / "none.mcap"
    with ControlLogger(path, plant="callable") as log:
        res = closed_loop(sc, CallablePlant(lambda g, m: None),
                          gamma0=np.array([-8.0, 0.0, 0.0]), logger=log)
    assert res.iterations == 0 and res.cause.startswith(PLAN_NOT_CERTIFIED)
    assert main(["inspect", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["measurements"] == 0 and info["verdict"] == "not_met"
    assert info["cause"].startswith(PLAN_NOT_CERTIFIED) and info["verdict_checked"] is True
    out = tmp_path / "out"
    assert main(["export", str(path), "--csv", str(out), "--png", str(out)]) == 2
    assert "no measurement" in capsys.readouterr().err and not out.exists()


def test_a_truncated_control_recording_inspects_what_it_holds(recorded, tmp_path, capsys):
    data = recorded[0].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:int(0.6 * len(data))])
    assert main(["inspect", str(cut), "--json"]) == 0
    cap = capsys.readouterr()
    info = json.loads(cap.out)
    assert info["complete"] is False and "warning" in cap.err
    full = json.loads((main(["inspect", str(recorded[0]), "--json"]), capsys.readouterr().out)[1])
    k = info["measurements"]
    assert k <= full["measurements"] and info["history"] == full["history"][:k]
