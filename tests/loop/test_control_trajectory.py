"""The closed loop playing a trajectory (twin.loop.tracking, ``twin control --trajectory``;
docs/control.md "Playing a trajectory"), and the replay of timed plays.

Fast settings throughout: si_one_ring under water at N = 10, 3 waypoints, the feedforward in
0.45 s (less than half the quasi-static play's shortest duration, docs/si_arms.md).
"""

import dataclasses
import json

import numpy as np
import pytest

from twin.analysis.monte_carlo import draw, perturbed
from twin.cli import main
from twin.loop.closed_loop import ControlSettings, closed_loop, replay_play
from twin.loop.plant import CallablePlant, StaticsPlant, TwinPlant
from twin.loop.tracking import plan_trajectory
from twin.loop.trajectory import play
from twin.record.control_log import read_control_run
from twin.sim import params_from_scenario, settle_options_from_scenario
from twin.spec.scenario import MonteCarloSettings, load_scenario

SCENARIO = "models/scenarios/si_one_ring_water.toml"
N, STEPS, T = 10, 2, 0.45
FAST = ["--segments", str(N), "--steps", str(STEPS)]


@pytest.fixture(scope="module")
def planned():
    sc = load_scenario(SCENARIO)
    return sc, plan_trajectory(sc, "feedforward", T, segments=N, steps=STEPS)


def _tips(res):
    return np.array([s.measured.tip for s in res.play.steps])


def test_the_twin_plant_in_time_is_the_open_loop_play(planned):
    """Commanded at the trajectory's own steps with no feedback (gain 0), the twin plant's
    ``move`` is the open-loop play (:func:`twin.loop.trajectory.play`), bit for bit: the plant
    runs the same physics (start at rest in the loaded equilibrium, spring rest of each step's
    activation) and the loop's schedule sends exactly the trajectory."""
    sc, pt = planned
    traj = pt.trajectory
    ol = play(sc.arm, params_from_scenario(sc, n_segments=N), traj,
              settle_kw=settle_options_from_scenario(sc))
    res = closed_loop(sc, TwinPlant(sc, segments=N), ControlSettings(iterations=1),
                      trajectory=traj, period=traj.timestep, gain=0.0)
    assert len(res.play.steps) == len(traj.times)
    assert np.array_equal(np.array([s.gamma for s in res.play.steps]), traj.activations)
    assert np.array_equal(_tips(res), ol.tips)


def test_unperturbed_the_loop_ends_where_the_open_loop_play_ends(planned):
    """The twin of the scenario itself as the plant: the closed loop playing the feedforward
    (default period and gain) meets the goal at once (no correction at rest), its tip over the
    last first period within the loop's tolerance of the open-loop play's (measured: 0.0025 L
    apart), and its feedback changed the commands only a little (a percent of the range)."""
    sc, pt = planned
    traj = pt.trajectory
    ps = pt.settings()
    res = closed_loop(sc, TwinPlant(sc, segments=N), trajectory=pt)  # the defaults
    assert res.play.settings == ps and ps.gain == pt.mode.zeta * pt.mode.omega
    assert res.goal_met and res.iterations == 1 and res.play.at_rest
    ol = play(sc.arm, params_from_scenario(sc, n_segments=N), traj,
              settle_kw=settle_options_from_scenario(sc))
    L, tol = sc.arm.length, res.tolerance
    window = [s for s in res.play.steps if s.t >= res.play.steps[-1].t - ps.mode_period]
    for s in window:
        k = int(round(s.t / traj.timestep))
        assert np.linalg.norm(s.measured.tip - ol.tips[k]) / L <= tol
    cmd = np.array([s.gamma for s in res.play.steps])
    ref = np.array([s.reference for s in res.play.steps])
    lo, hi = np.array(sc.constraints.gamma_min), np.array(sc.constraints.gamma_max)
    assert np.all(cmd >= lo - 1e-15) and np.all(cmd <= hi + 1e-15)
    assert 0 < np.max(np.abs(cmd - ref)) <= 0.01 * float(np.max(hi - lo))


def _perturbed_plants(sc, samples=(3, 4)):
    """Plants of the Monte Carlo perturbations (twin.analysis.monte_carlo.draw / perturbed)
    with spreads large enough that the open-loop play misses: moduli x exp(N(0, 0.2^2)),
    gains x (1 + N(0, 0.1^2)), payload up to 10 g, gravity tilted by N(0, 5 deg)."""
    mc = MonteCarloSettings(modulus_spread=0.2, gain_spread=0.1, gravity_direction_spread=5.0,
                            payload=(0.0, 0.01))
    d = draw(dataclasses.replace(sc, monte_carlo=mc), 6, 0)  # samples 0..5, seed 0
    for k in samples:
        problem, loads = perturbed(sc, d.young[k], d.tip_mass[k], d.gravity[k], d.gain[k])
        yield dataclasses.replace(sc, arm=problem.arm, loads=loads)


def test_on_perturbed_plants_the_loop_meets_the_goal_the_open_loop_misses(planned):
    """Two perturbed plants (MuJoCo twins of perturbed arms): the open-loop play of the same
    trajectory (gain 0, no correction at rest) ends outside the tolerance (measured 0.022 and
    0.038 L over its last first period); the closed loop meets it within 6 measurements, and
    its final command settled again on a fresh twin of the plant (quasi-static, from the
    plant's static equilibrium: an independent check) is within the tolerance."""
    from twin.control.problem import Problem
    from twin.loop.correct import twin_residuals

    sc, pt = planned
    traj, ps = pt.trajectory, pt.settings()
    for psc in _perturbed_plants(sc):
        ol = closed_loop(sc, TwinPlant(psc, segments=N), ControlSettings(iterations=1),
                         trajectory=traj, period=ps.period, gain=0.0)
        assert not ol.goal_met and ol.play.window_error > ol.tolerance
        cl = closed_loop(sc, TwinPlant(psc, segments=N), trajectory=traj, period=ps.period,
                         gain=ps.gain)
        assert cl.goal_met and cl.play.at_rest and cl.iterations <= 6, cl.cause
        check = TwinPlant(psc, segments=N)
        check.exact(cl.gamma)
        st = check.last
        # the settled plant's worst position error over L, against the plant's own plan
        err = twin_residuals(Problem.from_scenario(psc), st.centerline, st.tip_frame)[1]
        assert st.settled and err <= cl.tolerance


def test_replay_of_a_play_is_bitwise_and_catches_a_changed_measurement(planned):
    """The commands depend only on the measurements: fed the recorded measurements, a new
    controller sends the same commands bit for bit; a measurement changed by 1e-9 L changes
    every command after it (and none before)."""
    sc, pt = planned
    traj, ps = pt.trajectory, pt.settings()
    psc = next(_perturbed_plants(sc, (4,)))
    res = closed_loop(sc, TwinPlant(psc, segments=N), trajectory=traj, period=ps.period,
                      gain=ps.gain)
    sent = [s.gamma for s in res.play.steps]
    meas = [s.measured for s in res.play.steps]
    again = replay_play(sc, ControlSettings(), traj, res.play.settings, meas)
    assert len(again) == len(sent) and all(np.array_equal(a, b)
                                           for a, b in zip(again, sent, strict=True))
    j = 20
    m = meas[j]
    meas[j] = dataclasses.replace(m, tip=m.tip + 1e-9 * sc.arm.length)
    bad = replay_play(sc, ControlSettings(), traj, res.play.settings, meas)
    assert all(np.array_equal(a, b) for a, b in zip(bad[:j + 1], sent[:j + 1], strict=True))
    assert not np.array_equal(bad[j + 1], sent[j + 1])


def test_any_plant_that_moves_in_time(planned):
    """The statics (no dynamics: at each command's equilibrium at once) and a timed callable
    (here the statics again, called with the play's clock) play the same trajectory the same
    way; every command is within the bounds and the clock runs in control periods. A callable
    without ``timed`` cannot play in time: a one-line cause, no command lost."""
    from twin.errors import LoopError

    sc, pt = planned
    traj, ps = pt.trajectory, pt.settings()
    a = closed_loop(sc, StaticsPlant(sc.arm, sc.loads), trajectory=traj, period=ps.period,
                    gain=ps.gain)
    inner, clock = StaticsPlant(sc.arm, sc.loads), []

    def fn(gamma, markers, t):
        clock.append(t)
        return inner.exact(gamma, markers)

    b = closed_loop(sc, CallablePlant(fn, timed=True), trajectory=traj, period=ps.period,
                    gain=ps.gain)
    assert a.goal_met and b.goal_met
    assert np.array_equal(_tips(a), _tips(b))
    assert clock[0] == 0.0 and np.allclose(np.diff(clock)[:-1], ps.period)
    with pytest.raises(LoopError, match="cannot play a trajectory in time"):
        closed_loop(sc, CallablePlant(lambda g, m: inner.exact(g, m)), trajectory=traj)


def test_cli_plays_records_and_replays_bitwise(tmp_path, capsys):
    """``twin control --trajectory feedforward --duration T``: exit 0 with the issue-26 JSON
    keys and a ``play`` object; the recording holds every period on /control/* and the
    trajectory on /timed/trajectory, and ``twin replay`` re-computes every command bit for
    bit."""
    out = tmp_path / "play.mcap"
    code = main(["control", SCENARIO, "--plant", SCENARIO, "--trajectory", "feedforward",
                 "--duration", str(T), *FAST, "--record", str(out), "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and data["goal_met"]
    for key in ("goal_met", "iterations", "open_loop_error", "error", "gamma", "history",
                "estimates", "verdict", "cause", "time_s"):
        assert key in data
    play_ = data["play"]
    assert play_["trajectory"]["method"] == "feedforward" and play_["at_rest"]
    assert len(play_["steps"]) == play_["periods"] > 20
    run = read_control_run(out)
    assert len(run.commands) == play_["periods"] and run.play["period"] == play_["period"]
    code = main(["replay", str(out), "--json"])
    rep = json.loads(capsys.readouterr().out)
    assert code == 0 and rep["kind"] == "control" and rep["verified"]
    assert rep["replayed"] == rep["commands"] == play_["periods"]
    # twin inspect reads the play from the recording: no open-loop error (a play's first
    # period is not one), the largest deviation and the error at the end of the play as run
    code = main(["inspect", str(out), "--json"])
    info = json.loads(capsys.readouterr().out)
    track = [s for s in play_["steps"] if s["phase"] == "track"]
    assert code == 0 and info["open_loop_error"] is None
    assert info["play"]["periods"] == play_["periods"]
    assert info["play"]["track_periods"] == len(track) > 0
    assert info["play"]["max_deviation"] == max(s["deviation"] for s in track)
    assert info["play"]["end_error"] == track[-1]["error"]


def test_cli_validate_timed_play_replays_bitwise(tmp_path, capsys):
    """``twin validate --feedforward --duration T`` records /timed/*; ``twin replay`` plays
    the recorded trajectory again and finds every tip bit for bit (same versions here)."""
    out = tmp_path / "ff.mcap"
    code = main(["validate", SCENARIO, *FAST, "--under-loads", "--duration", str(T),
                 "--feedforward", "--record", str(out), "--json", "--quiet"])
    dyn = json.loads(capsys.readouterr().out)["dynamic"]
    assert code == 0
    code = main(["replay", str(out), "--json"])
    rep = json.loads(capsys.readouterr().out)
    assert code == 0 and rep["verified"] and rep["bitwise"]
    assert rep["timed"] == {"steps": dyn["steps"], "bitwise": True, "max_difference": 0.0,
                            "verified": True, "tolerance": 0.0}


@pytest.mark.parametrize("extra, needle", [
    (["--trajectory", "feedforward"], "--duration"),
    (["--duration", "0.5"], "--trajectory"),
    (["--period", "0.01"], "--trajectory"),
])
def test_cli_trajectory_flags_need_each_other(extra, needle, capsys):
    code = main(["control", SCENARIO, "--plant", SCENARIO, "--no-record", *extra])
    err = capsys.readouterr().err
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1


def test_a_live_rig_plays_the_trajectory(planned):
    """A rig written from the documented protocol alone (socket + json; its arm the loaded
    statics, answering at once): every command of a play carries ``t``, the play's clock in
    control periods, and the loop meets the goal on it as on the statics plant."""
    import socket
    import threading

    from twin.loop.plant import PROTOCOL, LivePlant
    from twin.model.rod import equilibrium

    sc, pt = planned
    traj, ps = pt.trajectory, pt.settings()
    plant = LivePlant("127.0.0.1", 0, timeout=60)
    got, errors = [], []

    def rig():
        try:
            with socket.create_connection(plant.address, timeout=60) as sock:
                f = sock.makefile("rwb")
                f.write(json.dumps({"type": "hello", "protocol": PROTOCOL}).encode() + b"\n")
                f.flush()
                f.readline()
                while (msg := json.loads(f.readline()))["type"] == "command":
                    got.append(msg)
                    st = equilibrium(sc.arm, np.array(msg["gamma"]), sc.loads)
                    f.write(json.dumps({"type": "measurement", "seq": msg["seq"],
                                        "tip": st.r[-1].tolist(), "t": msg["t"],
                                        "settled": False}).encode() + b"\n")
                    f.flush()
        except Exception as e:  # reported below
            errors.append(e)

    th = threading.Thread(target=rig, daemon=True)
    th.start()
    with plant:
        res = closed_loop(sc, plant, trajectory=traj, period=ps.period, gain=ps.gain)
    th.join(30)
    assert not errors and res.goal_met
    t = np.array([m["t"] for m in got])
    assert len(got) == len(res.play.steps) and t[0] == 0.0
    assert np.allclose(np.diff(t)[:-1], ps.period) and t[-1] == pytest.approx(traj.times[-1])
    assert all(np.array_equal(m["gamma"], s.gamma) for m, s in zip(got, res.play.steps,
                                                                   strict=True))


def test_with_noise_and_estimation_the_loop_still_meets(planned):
    """Measurement noise of 1e-3 L on every period (seeded) and the gains re-estimated at rest:
    the loop meets the goal on a perturbed plant the open loop misses (the verdict window's 50
    noisy measurements all within the tolerance less 3 sigma), and the same seed gives the same
    commands (determinism)."""
    sc, pt = planned
    traj, ps = pt.trajectory, pt.settings()
    psc = next(_perturbed_plants(sc, (3,)))
    sigma = 1e-3 * sc.arm.length
    settings = ControlSettings(noise=sigma, estimate=("gain",))
    runs = [closed_loop(sc, TwinPlant(psc, segments=N, noise=sigma, seed=1), settings,
                        trajectory=traj, period=ps.period, gain=ps.gain) for _ in range(2)]
    res = runs[0]
    assert res.goal_met and res.play.window_error <= res.threshold < res.tolerance
    assert np.array_equal(np.array([s.gamma for s in runs[0].play.steps]),
                          np.array([s.gamma for s in runs[1].play.steps]))


def test_cli_a_heavier_plant_open_loop_exit_1_closed_loop_exit_0(tmp_path, capsys):
    """The plant carries a 30 g payload the controller's scenario does not know: with no
    feedback and no correction at rest (``--integral-gain 0 --iterations 1``) the play ends
    outside the tolerance, exit 1 with the cause; the loop meets the goal, exit 0."""
    from pathlib import Path

    text = Path(SCENARIO).read_text().replace(
        'arm = "../arms/si_one_ring.toml"',
        f'arm = "{Path("models/arms/si_one_ring.toml").resolve()}"')
    text = text.replace("[loads]\n", "[loads]\ntip_mass = 0.03\n")
    plant = tmp_path / "heavy.toml"
    plant.write_text(text)
    base = ["control", SCENARIO, "--plant", str(plant), "--trajectory", "feedforward",
            "--duration", str(T), *FAST, "--no-record", "--json"]
    code = main(base + ["--integral-gain", "0", "--iterations", "1"])
    ol = json.loads(capsys.readouterr().out)
    assert code == 1 and not ol["goal_met"] and "budget spent" in ol["cause"]
    assert ol["play"]["window_error"] > ol["tolerance"] and ol["play"]["gain"] == 0.0
    code = main(base)
    cl = json.loads(capsys.readouterr().out)
    assert code == 0 and cl["goal_met"] and cl["play"]["window_error"] <= cl["met_threshold"]
