"""Playing a path in physical time (twin.loop.dynamic; docs/physics.md (11.5)-(11.7)): the
dynamic deviation from the quasi-static poses follows the quasi-static expansion (a Kelvin-Voigt
lag tau dx/dt plus an inertia term ~ (tau1 / T)^2), vanishes as T grows, exceeds the tolerance
when the path is rushed, and --max-speed brackets the shortest duration within the tolerance."""

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from twin.cli import main
from twin.loop.dynamic import max_speed, phi, phi_inverse, play_timed
from twin.model.kinematics import intrinsic_shape
from twin.record.reader import open_recording
from twin.sim import TwinParams
from twin.sim.params import time_scale

K = 5  # waypoints
GAMMA = np.array([-1.0, -0.5, -2.0])


def _path(arms, zeta, n=6):
    """fig2b unloaded from rest to GAMMA, retardation time 2 zeta tau1 (first-mode damping
    ratio zeta); the quasi-static poses are the intrinsic ones (no load: the twin reproduces
    them to round-off)."""
    params = TwinParams(n_segments=n)
    tau1 = time_scale(arms["fig2b"], params)
    arm = dataclasses.replace(arms["fig2b"], retardation_time=2 * zeta * tau1)
    G = np.linspace(0, 1, K)[:, None] * GAMMA
    Q = np.array([intrinsic_shape(arm, g, np.array([0, arm.length])).r[-1] for g in G])
    return arm, params, G, np.linspace(0, 1, K), Q, 2 * math.pi * tau1


def test_time_law_round_trip():
    x = np.linspace(0, 1, 11)
    np.testing.assert_allclose(phi_inverse(phi(x)), x, atol=1e-12)
    assert phi(0.5) == 0.5 and phi(0.0) == 0.0 and phi(1.0) == 1.0


def test_inertia_regime_scales_like_one_over_T_squared(arms):
    """Tiny damping (zeta 0.002; the step's own Kelvin-Voigt time h = T1/1000 is the lag):
    the inertia term dominates, lag / inertia ~ 0.002 T / tau1 = 3-5% here, so halving the
    duration multiplies the deviation by about 4 (1.03 / 1.05) (measured 3.88; at T = 2 T1
    the next order shows: 5.6)."""
    arm, params, G, S, Q, T1 = _path(arms, 0.002)
    d = [play_timed(arm, params, G, S, Q, T * T1, tolerance=0.02, stop_periods=0).max_deviation
         for T in (2.5, 5.0)]
    assert 3.5 < d[0] / d[1] < 4.3


def test_lag_regime_is_the_kelvin_voigt_lag(arms):
    """zeta = 0.05: for T >> tau1^2 / tau the deviation is the lag tau |dx_qs/dt| (11.7),
    first order in 1/T: doubling T halves it, and at the interior waypoints it matches the lag
    computed from the quasi-static poses (finite differences in u, du/dt from the time law)
    within 15% (the inertia term left: measured 5-10% at T = 20 T1)."""
    arm, params, G, S, Q, T1 = _path(arms, 0.05)
    runs = [play_timed(arm, params, G, S, Q, T * T1, tolerance=0.02) for T in (10.0, 20.0)]
    assert 1.8 < runs[0].max_deviation / runs[1].max_deviation < 2.3
    r = runs[1]
    x = np.array([w.time for w in r.waypoints]) / r.duration
    dudt = (K - 1) * 30 * x**2 * (1 - x) ** 2 / r.duration  # phi'(x) / T
    lag = arm.retardation_time * np.linalg.norm(np.gradient(Q, axis=0), axis=1) * dudt
    dev = np.array([w.deviation for w in r.waypoints])
    np.testing.assert_allclose(dev[2:4], lag[2:4] / arm.length, rtol=0.15)
    assert dev[0] == 0.0  # at rest in the first pose
    assert r.within_tolerance and r.max_deviation < runs[0].max_deviation


def test_rushed_path_exceeds_the_tolerance_and_max_speed_brackets_it(arms):
    arm, params, G, S, Q, T1 = _path(arms, 0.05)
    rushed = play_timed(arm, params, G, S, Q, 1.0 * T1, tolerance=0.01)
    assert not rushed.within_tolerance and rushed.max_deviation > 0.01
    ms = max_speed(arm, params, G, S, Q, tolerance=0.01, resolution=0.1)
    assert ms.found and ms.resolution <= 0.1 and ms.too_fast < ms.duration
    dev = dict(ms.trials)
    assert dev[ms.duration] <= 0.01 < dev[ms.too_fast]
    # deterministic: the same duration, the same deviation
    again = play_timed(arm, params, G, S, Q, ms.duration, tolerance=0.01)
    assert again.max_deviation == dev[ms.duration]


def test_cli_duration_on_an_si_arm_records_real_seconds(tmp_path, capsys):
    out = tmp_path / "run.mcap"
    code = main(["validate", "models/scenarios/si_one_ring_water.toml", "--segments", "10",
                 "--steps", "2", "--duration", "1.5", "--json", "--quiet", "--record", str(out)])
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and data["goal_met"]
    dyn = data["dynamic"]
    assert dyn["time_unit"] == "s" and dyn["duration"] == 1.5 and dyn["within_tolerance"]
    assert len(dyn["waypoints"]) == data["path"]["waypoints"]
    assert dyn["max_deviation"] >= max(w["deviation"] for w in dyn["waypoints"])
    run = open_recording(out)
    md = run.metadata
    assert md["twin.time"]["unit"] == "s"
    assert json.loads(md["twin.dynamic"]["max_deviation"]) == pytest.approx(dyn["max_deviation"])


def test_cli_duration_needs_a_retardation_time(capsys):
    code = main(["validate", "models/scenarios/default.toml", "--duration", "10", "--no-record"])
    assert code == 2
    assert "retardation_time" in capsys.readouterr().err


def test_goal_met_on_an_unstable_rest_is_not_a_success(tmp_path, capsys):
    """Issue 14 item 5: si_one_ring upright in air (G = 8.48, past Greenhill's 7.84) with the
    straight tip as the goal: the plan is zero activation, the perfectly symmetric twin comes
    to rest on the straight column and its tip meets the goal (0.003 L), but that equilibrium
    is unstable (growing modes of the linearised step): the verdict says so and exits 1."""
    sc = tmp_path / "straight.toml"
    sc.write_text(f'''name = "straight_upright"
arm = "{Path("models/arms/si_one_ring.toml").resolve()}"
[objective]
type = "endpoint"
target = [0.0, 0.0, 0.3]
[solver]
starts = 4
[loads]
gravity = [0.0, 0.0, -9.81]
[twin]
segments = 16
''')
    code = main(["validate", str(sc), "--steps", "2", "--no-record", "--json", "--quiet"])
    data = json.loads(capsys.readouterr().out)
    assert code == 1 and data["verdict"] == "unstable_equilibrium" and not data["goal_met"]
    assert data["tip_error"] < data["tolerance"]  # the tip alone would have passed
    assert not data["stability"]["stable"] and data["stability"]["growth"] > 1.0


def test_heavy_upright_arm_missed_under_load_says_why(capsys):
    """si_one_ring upright in air (G = 8.48): the loaded solve's optimisation meets the goal
    (1e-7 L) on its warm-started statics, but its stability-checked statics at that activation
    rest 0.57 L away (two branches at one activation), as does the twin; the solve is judged
    on the stable one, so the plan does not reach the goal, and the straight start is past
    buckling. The verdict is a miss and its cause names both (issue 14 item 5)."""
    code = main(["validate", "models/scenarios/si_one_ring_air.toml", "--under-loads",
                 "--segments", "16", "--steps", "2", "--no-record", "--json", "--quiet"])
    data = json.loads(capsys.readouterr().out)
    assert code == 1 and data["verdict"] == "unreachable"
    assert data["tolerance"] < data["model_error"] and data["tolerance"] < data["tip_error"]
    assert "UNSTABLE equilibrium" in data["cause"]
    assert "starts past buckling" in data["cause"]
