"""A plan outside the certified set is a verdict of the closed loop (exit 1 with its cause, no
command sent, the JSON contract kept), not an input error; mistakes in the input stay exit 2
(docs/control.md)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from twin.cli import main
from twin.errors import LoopError
from twin.loop.closed_loop import PLAN_NOT_CERTIFIED, Controller, ControlSettings, closed_loop
from twin.loop.plant import CallablePlant
from twin.spec.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "models/scenarios/default_monte_carlo.toml"
PLANT = ROOT / "models/scenarios/default_plant.toml"
CEILING = 0.7  # height of the ceiling's underside (the arm's axis starts up the z axis)
KEYS = ("goal_met", "iterations", "open_loop_error", "error", "gamma", "history", "estimates",
        "verdict", "cause", "time_s")


@pytest.fixture(scope="module")
def ceiling(tmp_path_factory) -> Path:
    """The default scenario under a ceiling at z = 0.7: the arm (R0 = 0.4, |u_hat| <= 2.2, so
    a bend radius of at least 0.45 about its centerline, and it leaves the clamp along +z)
    cannot keep its surface below 0.7 - which every pose must; the clamp itself is clear
    (0.7 > R0), so the scenario is valid and only its plan is not certified."""
    text = SCENARIO.read_text().replace('arm = "../arms/fig2b.toml"',
                                        f'arm = "{ROOT / "models/arms/fig2b.toml"}"')
    text += ('\n[[obstacles]]\ntype = "halfspace"\nname = "ceiling"\n'
             f'point = [0.0, 0.0, {CEILING}]\nnormal = [0.0, 0.0, -1.0]\n')
    path = tmp_path_factory.mktemp("uncertified") / "ceiling.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def controller(ceiling):
    return Controller(load_scenario(ceiling), ControlSettings(noise=0.01))


def _never(gamma, markers):
    raise AssertionError("an uncertified plan was sent to the plant")


def test_the_plan_really_violates_the_ceiling(controller):
    # independent of the certificate: the planned loaded pose, solved again, pokes through
    st = controller.lp.statics(controller.planned)
    top = float(np.max(st.r[:, 2])) + controller.sc.arm.outer_radius
    assert top > CEILING + 0.05
    assert not controller.certified and "violated" in controller.why


def test_uncertified_plan_is_a_verdict_with_nothing_sent(controller):
    res = closed_loop(controller.sc, CallablePlant(_never), controller.settings,
                      gamma0=controller.planned, controller=controller)
    assert res.goal_met is False and res.verdict == "not_met" and res.iterations == 0
    assert res.cause.startswith(PLAN_NOT_CERTIFIED) and controller.why in res.cause
    d = res.to_dict()
    assert set(KEYS) <= set(d)
    assert d["history"] == [] and d["open_loop_error"] is None and d["error"] is None
    assert d["gamma"] == d["planned"] == controller.planned.tolist()


def test_gamma0_outside_the_bounds_is_an_input_error(controller):
    bad = controller.planned.copy()
    bad[0] = controller.problem.upper[0] + 1.0
    with pytest.raises(LoopError, match="gamma0"):
        Controller(controller.sc, gamma0=bad)
    with pytest.raises(LoopError, match="gamma0"):
        Controller(controller.sc, gamma0=np.full_like(bad, np.nan))


def test_cli_exit_1_with_its_cause_and_the_contract(ceiling, tmp_path, capsys):
    rec = tmp_path / "u.mcap"
    code = main(["control", str(ceiling), "--plant", str(PLANT), "--noise", "0.01",
                 "--record", str(rec), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 1
    assert set(KEYS) <= set(out)
    assert out["goal_met"] is False and out["verdict"] == "not_met" and out["iterations"] == 0
    assert out["history"] == [] and out["cause"].startswith(PLAN_NOT_CERTIFIED)
    assert "(not started)" in out["plant"]
    # the recording holds the verdict, and replays: no command either way
    assert main(["replay", str(rec), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["verified"] is True and rep["commands"] == rep["replayed"] == 0
    # a live rig is not waited for: the verdict comes at once, not after the timeout
    t0 = time.perf_counter()
    code = main(["control", str(ceiling), "--live", "127.0.0.1:0", "--live-timeout", "60",
                 "--no-record", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 1 and out["cause"].startswith(PLAN_NOT_CERTIFIED)
    assert time.perf_counter() - t0 < 60
    # a user error in the input is still exit 2, found before the verdict
    code = main(["control", str(ceiling), "--plant",
                 str(ROOT / "models/scenarios/fig3a_obstacle.toml"), "--no-record"])
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert code == 2 and "activations" in err
