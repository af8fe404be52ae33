"""``twin validate``: the JSON contract, the goal under load, recording and progress."""

import json
from pathlib import Path

import numpy as np
import pytest

from twin.cli import main
from twin.record.replay import load_run, replay

ARMS = Path(__file__).resolve().parents[1] / "models" / "arms"

SCENARIO = """
name = "v"
arm = "{arm}"
[objective]
type = "endpoint"
target = [3.3333333333333335, 3.3333333333333335, 3.3333333333333335]
[constraints]
gamma_min = -8.0
gamma_max = 0.0
[solver]
starts = 4
[path]
steps = 2
[loads]
gravity = [-4.0e-6, 0.0, 0.0]
density = 1.0
[twin]
segments = 6
tolerance = {tol}
{extra}
"""


def write(tmp_path, tol=0.02, extra=""):
    p = tmp_path / "v.toml"
    p.write_text(SCENARIO.format(arm=ARMS / "fig2b.toml", tol=tol, extra=extra))
    return p


def test_validate_goal_met_json(tmp_path, capsys):
    rec = tmp_path / "v.mcap"
    code = main(["validate", str(write(tmp_path)), "--json", "--record", str(rec)])
    out, err = capsys.readouterr()
    data = json.loads(out)
    assert code == 0, data
    assert data["goal_met"] is True and data["tolerance"] == 0.02
    assert 0 < data["tip_error"] <= 0.02  # gravity number 0.1: a small sag, within 2% L
    wps = data["waypoints"]
    assert len(wps) >= 3 and wps[0]["s"] == 0.0 and wps[-1]["s"] == 1.0
    for w in wps:
        assert set(w) >= {"s", "gamma", "tip_model", "tip_twin", "deviation", "contacts"}
        assert w["settled"] and w["contacts"]["count"] == 0
        dev = np.linalg.norm(np.subtract(w["tip_twin"], w["tip_model"])) / 10.0
        assert abs(w["deviation"] - dev) < 1e-12
    target = np.full(3, 10 / 3)
    assert abs(np.linalg.norm(wps[-1]["tip_twin"] - target) / 10 - data["tip_error"]) < 1e-12
    assert data["recording"] == str(rec) and data["time_s"] > 0
    assert "waypoint 1/" in err and "solving" in err  # progress on stderr
    run = load_run(rec)
    assert run.command == "validate"
    assert run.recording.channels["/twin/settle"].message_count == len(wps)
    assert replay(run).verified


def test_validate_goal_not_met_exits_1(tmp_path, capsys):
    code = main(["validate", str(write(tmp_path, tol=1e-4)), "--no-record", "--quiet"])
    out, err = capsys.readouterr()
    assert code == 1 and err == ""
    assert "goal NOT met under load" in out


def test_validate_reports_contacts(tmp_path, capsys):
    # a wall in the sagging arm's way (gravity along -x): contacts: contacts at the first waypoint
    extra = """[[obstacles]]
type = "halfspace"
point = [-0.9, 0.0, 0.0]
normal = [1.0, 0.0, 0.0]
"""
    scenario = write(tmp_path, tol=0.05, extra=extra).read_text().replace(
        "gravity = [-4.0e-6", "gravity = [-4.0e-4").replace(
        "[solver]\nstarts = 4", "[solver]\nstarts = 2\nclearance_samples = 21").replace(
        "[path]\nsteps = 2", "[path]\nsteps = 1\nsamples = 4\nmax_refinements = 0")
    (tmp_path / "c.toml").write_text(scenario)
    code = main(["validate", str(tmp_path / "c.toml"), "--json", "--no-record", "--quiet"])
    data = json.loads(capsys.readouterr().out)
    assert code == (0 if data["goal_met"] else 1)  # the exit code is the verdict
    assert data["waypoints"][0]["contacts"]["count"] > 0
    # the wall holds: no node of the arm is through it beyond the contact's soft layer
    # (solimp width 1% of R0), whatever the verdict
    for w in data["waypoints"]:
        assert w["tip_twin"][0] >= -0.9 + 0.4 * (1 - 0.05)
    assert "recording" not in data


def test_validate_bad_steps(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:  # checked by the parser, before any work
        main(["validate", str(write(tmp_path)), "--steps", "0", "--no-record"])
    assert e.value.code == 2
    assert "twin validate: error: argument --steps" in capsys.readouterr().err
