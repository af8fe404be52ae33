"""The closed loop (twin.loop.closed_loop, docs/control.md) against plants that are not the
controller's model: it must meet a goal the open-loop plan misses, every command it sends must
be inside the certified set, its final command must meet the goal when settled again on the
plant without noise, and a recorded run must replay bit for bit."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from twin.cli import main
from twin.control.path import check_path, pose_clearance
from twin.control.problem import Problem
from twin.loop.closed_loop import (
    Controller,
    ControlSettings,
    closed_loop,
    estimated_system,
    replay_control_run,
)
from twin.loop.plant import CallablePlant, Measurement, StaticsPlant, TwinPlant
from twin.model.kinematics import intrinsic_shape
from twin.record.control_log import ControlLogger, read_control_run
from twin.spec.scenario import load_scenario

SCENARIO = "models/scenarios/default_monte_carlo.toml"
PLANT = "models/scenarios/default_plant.toml"


@pytest.fixture(scope="module")
def sc():
    return load_scenario(SCENARIO)


@pytest.fixture(scope="module")
def plant_sc():
    return load_scenario(PLANT)


@pytest.fixture(scope="module")
def planned(sc):
    return Controller(sc).planned


def _true_error(sc, plant_sc, gamma) -> float:
    """The goal error / L of ``gamma`` on a fresh noise-free statics plant: independent of the
    loop's own plant object and its warm starts."""
    tip = StaticsPlant(plant_sc.arm, plant_sc.loads, n_steps=200).exact(gamma).tip
    return float(np.linalg.norm(tip - np.asarray(sc.objective.terms[0].target))) / sc.arm.length


def test_the_plant_differs_in_every_way_the_issue_names(sc, plant_sc):
    a, b = sc.arm.rings[0], plant_sc.arm.rings[0]
    assert b.young != a.young and b.helix_angle != a.helix_angle
    assert b.per_sector("gain") != a.per_sector("gain")
    assert plant_sc.loads.tip_mass > sc.loads.tip_mass
    g0, g1 = np.asarray(sc.loads.gravity), np.asarray(plant_sc.loads.gravity)
    tilt = np.degrees(np.arccos(g0 @ g1 / np.linalg.norm(g0) / np.linalg.norm(g1)))
    assert 4.0 < tilt < 6.0


@pytest.mark.parametrize("estimate", [(), ("young", "gain", "payload", "tilt")])
def test_open_loop_misses_closed_loop_meets_on_the_statics_plant(sc, plant_sc, planned,
                                                                 estimate):
    L, tol = sc.arm.length, sc.twin.tolerance
    noise = 1e-3 * L
    plant = StaticsPlant(plant_sc.arm, plant_sc.loads, noise=noise, seed=3)
    res = closed_loop(sc, plant, ControlSettings(noise=noise, estimate=estimate),
                      gamma0=planned)
    assert np.array_equal(res.history[0].gamma, planned)
    # the plan misses on this plant by more than the noise could explain ...
    assert res.open_loop_error > tol + 5 * noise / L
    assert _true_error(sc, plant_sc, planned) > tol
    # ... and the loop meets the goal within the default 6 measurements
    assert res.goal_met and res.verdict == "met" and res.cause == ""
    assert 2 <= res.iterations <= 6
    assert res.error <= tol - 3 * noise / L
    # the final command settled again on the plant, without noise: within tolerance
    assert _true_error(sc, plant_sc, res.gamma) <= tol
    assert len(res.estimates) == (0 if not estimate else 1 + 3 + 1 + 2)


def test_closed_loop_on_the_twin_plant_checked_by_settling_again(sc, plant_sc, planned):
    L, tol = sc.arm.length, sc.twin.tolerance
    plant = TwinPlant(plant_sc, segments=20)
    res = closed_loop(sc, plant, ControlSettings(), gamma0=planned)
    assert res.open_loop_error > tol and res.goal_met and res.iterations <= 6
    # settle the final command on a new twin of the plant, from its own start: same verdict
    again = TwinPlant(plant_sc, segments=20).exact(res.gamma)
    assert again.settled
    err = np.linalg.norm(again.tip - np.asarray(sc.objective.terms[0].target)) / L
    assert err <= tol
    # the twin's time stamps are its simulated time, increasing
    t = [s.measured.t for s in res.history]
    assert all(b > a for a, b in zip(t, t[1:], strict=False)) and t[0] > 0


def test_without_noise_the_error_contracts_every_measurement(sc, plant_sc, planned):
    """Near the goal the plant is the model plus a slowly varying offset, so the loop is a
    fixed-point iteration with the model's Jacobian: linear convergence, each correction
    removing most of the error (factors 0.15-0.3 on this plant, whose helix angle and gains
    differ), 0.032 L -> below 1e-4 L in six measurements."""
    plant = StaticsPlant(plant_sc.arm, plant_sc.loads)
    res = closed_loop(sc, plant, ControlSettings(tolerance=1e-9, iterations=6), gamma0=planned)
    e = np.array([s.error for s in res.history])
    assert not res.goal_met and len(e) == 6 and "budget" in res.cause
    ratios = e[1:] / e[:-1]
    assert np.all(ratios < 0.5), ratios
    assert e[-1] < 1e-4


def test_the_filter_recovers_gains_it_can_see(sc, planned):
    """A plant that differs from the model in its three sector gains only, measured at the tip
    and two markers without noise: the filter's gains move most of the way to the plant's, and
    with them the model's sensitivity, so the error falls faster than without the filter
    (0.05 L -> below 1e-8 L in five measurements, against factors of 0.15-0.3 each)."""
    true_gain = (1.05, 0.96, 1.02)
    ring = dataclasses.replace(sc.arm.rings[0], gain=true_gain)
    arm = dataclasses.replace(sc.arm, rings=(ring,))
    settings = ControlSettings(tolerance=1e-9, iterations=5, estimate=("gain",),
                               markers=(3.0, 6.0))
    res = closed_loop(sc, StaticsPlant(arm, sc.loads), settings, gamma0=planned)
    est = np.array([res.estimates[f"gain[0][{j}]"] for j in range(3)])
    start = np.abs(np.ones(3) - true_gain).max()
    assert np.abs(est - true_gain).max() < 0.2 * start, est
    e = [s.error for s in res.history]
    assert e[0] > 0.04 and e[-1] < 1e-8, e
    plain = closed_loop(sc, StaticsPlant(arm, sc.loads),
                        dataclasses.replace(settings, estimate=()), gamma0=planned)
    assert plain.history[-1].error > 100 * e[-1]
    # the estimated arm is the arm the controller's model now uses
    arm_est, _ = estimated_system(sc, Controller(sc, settings, gamma0=planned).params, est)
    assert arm_est.rings[0].per_sector("gain") == tuple(est)


def test_every_command_is_inside_the_certified_set():
    """An obstacle scenario whose plant has weaker gains: the corrections push towards the
    constraints and are cut back; every command must still satisfy the bounds, the curvature
    bound, and clear the obstacle along every move, checked independently of the controller."""
    sc = load_scenario("models/scenarios/fig3a_obstacle.toml")
    prob = Problem.from_scenario(sc)
    weak = tuple(dataclasses.replace(r, gain=0.9) for r in sc.arm.rings)
    plant = StaticsPlant(dataclasses.replace(sc.arm, rings=weak), sc.loads)
    # the open-loop command is fixed (the native kernels' plan of this scenario, 8 digits):
    # the 32-start plan is another local optimum under the numpy kernels' round-off, from
    # which the first correction is already refused; from this one both backends cut back
    # on every correction
    g0 = np.array([-0.80295519, -1.83333177, -0.10050305, -0.40921803, -0.836012, -0.12438268])
    res = closed_loop(sc, plant, ControlSettings(iterations=5), gamma0=g0)
    G = np.array([s.gamma for s in res.history])
    assert len(G) >= 3 and any(s.cut_backs > 0 for s in res.history)
    c = sc.constraints
    assert np.all(G >= np.asarray(c.gamma_min)) and np.all(G <= np.asarray(c.gamma_max))
    Z = np.linspace(0.0, sc.arm.length, 201)
    for g in G:
        u = intrinsic_shape(sc.arm, g, Z, check=False).u_hat
        assert np.max(np.linalg.norm(u, axis=-1)) <= c.u_max * (1 + 1e-9)
    assert np.all(pose_clearance(prob, G)[1] >= 0)
    chk = check_path(prob, np.linspace(0, 1, len(G)), G)
    assert chk.clear
    assert all(s.certified for s in res.history)
    # cut back to nothing: the loop says so instead of claiming anything
    if not res.goal_met:
        assert res.cause


def test_callable_plant_and_its_mistakes(sc, plant_sc, planned):
    inner = StaticsPlant(plant_sc.arm, plant_sc.loads)
    res = closed_loop(sc, CallablePlant(lambda g, markers: inner.exact(g).tip),
                      ControlSettings(), gamma0=planned)
    assert res.goal_met and res.iterations >= 2
    bad = closed_loop(sc, CallablePlant(lambda g, markers: [1.0, float("nan"), 0.0]),
                      ControlSettings(), gamma0=planned)
    assert not bad.goal_met and bad.iterations == 0 and bad.cause.startswith("plant:")
    # an arm that is not at rest gives no verdict, even at the goal itself
    goal = np.asarray(sc.objective.terms[0].target)
    moving = closed_loop(sc, CallablePlant(lambda g, markers: {"tip": goal.tolist(),
                                                                "settled": False}),
                         ControlSettings(), gamma0=planned)
    assert not moving.goal_met and moving.iterations == 1 and "did not settle" in moving.cause


def test_recorded_run_replays_bitwise_and_a_changed_one_does_not(sc, plant_sc, planned,
                                                                 tmp_path):
    path = tmp_path / "control.mcap"
    plant = StaticsPlant(plant_sc.arm, plant_sc.loads, noise=1e-3, seed=1)
    settings = ControlSettings(noise=1e-3, estimate=("gain", "tilt"), markers=(5.0,),
                               tolerance=2e-3)
    with ControlLogger(path, plant="statics") as log:
        res = closed_loop(sc, plant, settings, gamma0=planned, logger=log)
    run = read_control_run(path)
    assert len(run.commands) == res.iterations >= 2
    for a, s in zip(run.commands, res.history, strict=True):
        assert np.array_equal(a, s.gamma)
    rep = replay_control_run(run)
    assert rep.verified and rep.max_difference == 0.0 and rep.plan_verified
    # every message validates against its channel's schema; the scene shows the target, the
    # commanded (predicted) and the measured tip of each measurement
    from twin.record.reader import open_recording
    from twin.record.schemas import validate

    recording = open_recording(path)
    chans = {c.topic: c.schema_name for c in recording.channels.values()}
    seen = set()
    for msg in recording.messages():
        validate(msg.data, chans[msg.topic])
        seen.add(msg.topic)
    assert {"/control/command", "/control/measurement", "/control/estimate",
            "/control/scene", "/log"} <= seen
    scene = [m.data for m in recording.messages(["/control/scene"])]
    spheres = scene[-1]["entities"][0]["spheres"]
    tips = {tuple(round(sp["pose"]["position"][k], 12) for k in "xyz") for sp in spheres}
    last = res.history[-1]
    assert tuple(np.round(last.measured.tip, 12)) in tips
    assert tuple(np.round(last.predicted, 12)) in tips
    # one measurement off by 1e-9: the commands after it are no longer the recorded ones
    meas = [dict(m) for m in run.measurements]
    meas[0]["tip"] = [x + 1e-9 for x in meas[0]["tip"]]
    rep2 = replay_control_run(dataclasses.replace(run, measurements=tuple(meas)))
    assert not rep2.verified and rep2.first_mismatch == 2


def test_measurement_messages_are_checked():
    m = Measurement.from_dict({"tip": [1, 2, 3], "t": 0.5, "markers": [[0, 0, 1]]}, (1.0,))
    assert m.Z.tolist() == [1.0] and m.markers.shape == (1, 3)
    from twin.loop.plant import PlantError

    for bad in ({"tip": [1, 2]}, {"tip": [1, 2, "x"]}, {"tip": [1, 2, 3], "t": "now"},
                {"tip": [1, 2, 3], "settled": 1}, [1, 2, 3]):
        with pytest.raises(PlantError):
            Measurement.from_dict(bad)


def test_cli_json_contract_and_exit_codes(capsys, tmp_path):
    rec = tmp_path / "c.mcap"
    code = main(["control", SCENARIO, "--plant", PLANT, "--plant-model", "statics",
                 "--noise", "0.01", "--seed", "2", "--record", str(rec), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    for key in ("goal_met", "iterations", "open_loop_error", "error", "gamma", "history",
                "estimates", "verdict", "cause", "time_s"):
        assert key in out
    assert out["goal_met"] is True and out["verdict"] == "met"
    assert out["iterations"] == len(out["history"])
    for h in out["history"]:
        assert {"gamma", "measured", "error", "estimates"} <= set(h)
    assert out["open_loop_error"] == out["history"][0]["error"] > 0.02
    assert out["gamma"] == out["history"][-1]["gamma"]
    assert main(["replay", str(rec), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["verified"] is True
    # one measurement: the open-loop plan alone misses (exit 1, with its cause)
    code = main(["control", SCENARIO, "--plant", PLANT, "--plant-model", "statics",
                 "--iterations", "1", "--no-record", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 1 and out["goal_met"] is False and "budget" in out["cause"]
    # user errors: exit 2, one line
    for argv, says in ((["--plant", PLANT, "--noise", "0.1"], "--noise 0.1"),
                       (["--live", "70000"], "--live"),
                       (["--plant", PLANT, "--estimate", "mass"], "--estimate"),
                       (["--plant", PLANT, "--markers=11"], "--markers"),
                       ([], "--plant")):
        try:
            code = main(["control", SCENARIO, *argv, "--no-record"])
        except SystemExit as e:  # argparse's own errors
            code = e.code
        err = capsys.readouterr().err
        assert code == 2 and says in err.strip().splitlines()[-1], err


def test_closed_loop_monte_carlo_beats_the_open_loop(sc):
    from twin.analysis.monte_carlo import monte_carlo

    L = sc.arm.length
    open_, _ = monte_carlo(sc, 16, under_loads=True)
    closed, _ = monte_carlo(sc, 16, under_loads=True, gamma=open_.gamma,
                            closed_loop=ControlSettings(noise=1e-3 * L), noise=1e-3 * L)
    assert closed.met == 16 > open_.met
    by = closed.by_measurements()
    p = [b["probability"] for b in by]
    assert p == sorted(p) and p[-1] == 1.0 and len(by) == 6
    # a met sample is one whose final command meets the goal on the noise-free plant
    assert np.all(closed.errors <= closed.tolerance)
    d = closed.to_dict()
    assert d["closed_loop"]["measurements_max"] <= 6


def test_closed_loop_monte_carlo_in_the_twin(sc):
    """``--in-twin``: each sample's plant is its perturbed arm's twin; a met sample's final
    command is settled again on a new twin of that arm, and must be within tolerance there."""
    from twin.analysis.monte_carlo import monte_carlo

    L = sc.arm.length
    res, _ = monte_carlo(sc, 4, under_loads=True, in_twin=True, segments=20,
                         closed_loop=ControlSettings(noise=1e-3 * L), noise=1e-3 * L)
    d = res.to_dict()
    assert d["mode"] == "twin" and d["closed_loop"]["plant"] == "twin"
    assert res.met == 4 and np.all(res.errors <= res.tolerance)
    assert np.all(res.measurements >= 1) and np.all(res.measurements <= 6)
