"""``twin simulate``: the JSON contract and one-line errors."""

import json

import numpy as np
import pytest

from tests.conftest import ARMS
from twin.cli import main

SCENARIO = """
name = "sag"
arm = "{arm}"
[objective]
type = "endpoint"
target = [3.0, 3.0, 3.0]
[constraints]
gamma_min = -8.0
gamma_max = 0.0
[loads]
gravity = [0.0, -1.0, 0.0]
density = 0.0002
[twin]
segments = 12
{extra}
"""


def write(tmp_path, arms_dir, extra=""):
    p = tmp_path / "sag.toml"
    p.write_text(SCENARIO.format(arm=arms_dir / "fig2b.toml", extra=extra))
    return p


def test_simulate_json(capsys, tmp_path):
    path = write(tmp_path, ARMS)
    mjcf = tmp_path / "twin.xml"
    code = main(["simulate", str(path), "--gamma=-1,-0.5,-2", "--json", "--mjcf", str(mjcf)])
    out, err = capsys.readouterr()
    assert code == 0, err
    data = json.loads(out)
    for key in ("tip_model", "tip_twin", "tip_statics", "contacts", "settled", "time_s",
                "sim_time"):
        assert key in data, key
    # time_s is wall time (README); simulated time is sim_time: steps x timestep, in the
    # arm's time unit
    assert data["sim_time"] == pytest.approx(data["steps"] * data["timestep"], rel=1e-12)
    assert 0 < data["time_s"] < 60
    assert data["settled"] and data["source"] == "given"
    assert set(data["contacts"]) >= {"count", "max_penetration", "max_normal_force"}
    assert abs(data["gravity_number"] - 5.0) < 1e-9
    # gravity number 5: a large sag, and the twin agrees with the statics (N = 12: ~1e-3 L)
    assert data["sag_over_L"] > 0.1 and data["twin_vs_statics_over_L"] < 3e-3
    assert np.linalg.norm(np.subtract(data["tip_twin"], data["tip_statics"])) < 0.03
    assert mjcf.exists() and "<mujoco" in mjcf.read_text()


def test_simulate_contact_skips_statics(capsys, tmp_path):
    extra = """[[obstacles]]
type = "cylinder"
center = [0.0, -1.2, 6.0]
axis = [1.0, 0.0, 0.0]
radius = 0.5
"""
    path = write(tmp_path, ARMS, extra)
    code = main(["simulate", str(path), "--gamma=0,0,0", "--json"])
    data = json.loads(capsys.readouterr()[0])
    assert code == 0 and data["contacts"]["count"] >= 1 and data["tip_statics"] is None


def test_simulate_errors_are_one_line(capsys, tmp_path):
    path = write(tmp_path, ARMS)
    code = main(["simulate", str(path), "--gamma=-1,-0.5"])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and err.count("\n") == 1 and "3 sectors" in err
