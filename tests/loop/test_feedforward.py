"""Motion at speed (issue 28; twin.loop.trajectory, docs/physics.md Sec. 11.1): the first mode of
the linearised twin is the Euler-Bernoulli cantilever's with the Kelvin-Voigt damping; the
program over that mode has the analytic time-optimal limit of a bounded command; on the twin the
feedforward follows the path in time and arrives at rest where the quasi-static play, at the
same duration, does not; on the shipped SI scenarios its shortest duration is at least 3x
shorter; the play is recorded and replays bit for bit."""

import dataclasses
import json
import math

import jsonschema
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from twin.cli import main
from twin.loop.dynamic import max_speed, play_timed
from twin.loop.timed_record import RESPONSE_TOPIC, TRAJECTORY_TOPIC, replay_timed_play
from twin.loop.trajectory import (
    Mode,
    PathActivation,
    decoupled,
    feedforward_trajectory,
    first_mode,
    optimal_command,
    quasi_static_trajectory,
)
from twin.model.kinematics import intrinsic_shape
from twin.model.section import section
from twin.record.reader import open_recording
from twin.sim import TwinParams, params_from_scenario, settle_options_from_scenario
from twin.sim.params import time_scale
from twin.spec.scenario import load_scenario

N = 12
ARM = "fig2a"
GAMMA = np.array([-0.2, -0.1, -0.4])  # a small bend: the linear regime


def _cantilever(arms, zeta, gamma=GAMMA, K=5, n=N):
    """fig2b unloaded, first-mode damping ratio ~zeta, the path from rest to ``gamma`` in K
    waypoints; quasi-static tips are the intrinsic ones (no load)."""
    params = TwinParams(n_segments=n)
    tau1 = time_scale(arms[ARM], params)
    arm = dataclasses.replace(arms[ARM], retardation_time=2 * zeta * tau1)
    G = np.linspace(0, 1, K)[:, None] * gamma
    Q = np.array([intrinsic_shape(arm, g, np.array([0, arm.length])).r[-1] for g in G])
    return arm, params, G, np.linspace(0, 1, K), Q


def test_first_mode_is_the_euler_bernoulli_cantilever(arms):
    """The slowest oscillatory pole of the linearised twin (mjd_transitionFD) at the straight
    rest: omega = 1.8751^2 sqrt(K1 / (rho A L^4)) (measured 0.3-0.7% low at N = 10-40 by the
    free decay, tests/sim/test_physical_time.py: 1.5% allowed at N = 12) and the Kelvin-Voigt
    damping ratio omega tau / 2 (the joints' tau - h plus the step's own h, (11.2))."""
    arm, params, G, _, _ = _cantilever(arms, 0.05)
    sec = section(arm)
    K1, mu, L = float(min(sec.K[1:3])), (arm.density or 1.0) * sec.area, arm.length
    w_eb = 1.8751**2 * math.sqrt(K1 / (mu * L**4))
    mode = first_mode(arm, params, G[0])
    assert mode.omega == pytest.approx(w_eb, rel=0.015)
    assert mode.zeta == pytest.approx(mode.omega * arm.retardation_time / 2, rel=0.03)


def _modal_response(mode, knots, T, t_end):
    """An independent solve of p'' + 2 zeta omega p' + omega^2 p = omega^2 v(t), v linear
    between the knots (RK45 to 1e-10)."""
    tk = np.linspace(0.0, T, len(knots))

    def f(t, y):
        v = np.interp(t, tk, knots) if t <= T else 1.0
        return [y[1], mode.omega**2 * (v - y[0]) - 2 * mode.zeta * mode.omega * y[1]]

    return solve_ivp(f, (0.0, t_end), [0.0, 0.0], rtol=1e-10, atol=1e-12, max_step=T / 400,
                     dense_output=True)


@pytest.mark.parametrize("zeta", [0.0, 0.1])
def test_the_command_ends_at_rest_on_an_independent_modal_solve(zeta):
    """The program's command, integrated by an independent solver: the mode arrives at p = 1
    at T at rest (1e-6), stays there after, never decreases nor passes the goal, and the command
    stays within its bounds."""
    mode = Mode(omega=2 * math.pi, zeta=zeta)  # period 1
    T = 0.5
    v = optimal_command(mode, T, 0.0, 3.0, knots=120)
    assert v is not None and v.min() >= -1e-9 and v.max() <= 3.0 + 1e-9
    sol = _modal_response(mode, v, T, 3 * T)
    pT = sol.sol(T)
    assert abs(pT[0] - 1.0) < 1e-6 and abs(pT[1]) < 1e-6 * mode.omega
    t = np.linspace(0, 3 * T, 600)
    p, dp = sol.sol(t)
    assert p.max() <= 1.0 + 1e-6 and dp.min() >= -1e-5 * mode.omega
    assert np.max(np.abs(p[t >= T] - 1.0)) < 1e-6


def test_the_shortest_command_is_the_bang_bang_limit():
    """Undamped mode, command in [0, V]: the time-optimal rest-to-rest motion is bang-bang,
    v = V until the energy about v = 0 puts the turning point at p = 1 (cos theta = 1 -
    1 / (2 V^2)), then v = 0 to that turning point: omega T* = theta + atan2(sin theta, 1 - cos
    theta). The program (piecewise linear, 200 knots) finds a command 3% above T* and none 3%
    below it."""
    mode, V = Mode(omega=1.0, zeta=0.0), 2.0
    theta = math.acos(1 - 1 / (2 * V * V))
    t_star = theta + math.atan2(math.sin(theta), 1 - math.cos(theta))
    assert optimal_command(mode, 1.03 * t_star, 0.0, V, knots=200) is not None
    assert optimal_command(mode, 0.97 * t_star, 0.0, V, knots=200) is None


def test_path_activation_continues_within_the_bounds():
    G = np.array([[0.0, 0.0], [-1.0, -0.5], [-2.0, -1.5]])
    gam = PathActivation(G, np.array([-8.0, -8.0]), np.array([0.0, 0.0]))
    assert gam.v_lo == 0.0  # the start is on the upper bound: no room before it
    np.testing.assert_allclose(gam(np.arange(3.0)), G, atol=1e-15)
    # past the goal along the end tangent, up to OVERSHOOT path lengths or the bounds
    a = gam(np.linspace(0.0, gam.v_hi, 50))
    assert np.all(a >= -8.0) and np.all(a <= 0.0)
    assert gam.v_hi > 2.0


def test_decoupled_keeps_the_bending_and_moves_the_mean():
    """(11.11) on si_two_ring (two rings of three sectors): the activation's bending Fourier
    coefficients (a1, b1 per ring) are those of the bending command, its means (a0) those of
    the expected pose where the bounds allow, and every entry stays within the bounds."""
    from twin.model.strains import fourier_coefficients
    from twin.spec.arm import load_arm

    arm = load_arm("models/arms/si_two_ring.toml")
    lo, hi = np.full(6, -8.0), np.zeros(6)
    g_mean = np.array([[-0.08, -0.08, -0.03, -0.04, -0.07, -0.04]])
    g_bend = 2.5 * g_mean  # the command ahead of the pose
    out = decoupled(arm, g_bend, g_mean, lo, hi)
    c_out, c_bend, c_mean = (fourier_coefficients(arm, g[0]) for g in (out, g_bend, g_mean))
    np.testing.assert_allclose(c_out[:, 1:], c_bend[:, 1:], atol=1e-12)
    assert np.all(out >= lo) and np.all(out <= hi)
    # the second ring's shift fits within the bounds: its mean is the expected pose's
    np.testing.assert_allclose(c_out[1, 0], c_mean[1, 0], atol=1e-12)
    # the first ring's would push a sector past 0: shifted only up to the bound
    assert np.max(out[0, :3]) == 0.0 and c_bend[0, 0] < c_out[0, 0] < c_mean[0, 0]


def test_on_the_cantilever_the_twin_follows_the_modal_answer(arms):
    """The linear regime (fig2a, no helix: one sector bends the arm by 0.023 L; zeta1 = 0.05),
    the path in half a first period (T = 0.5 T1): the twin's tip, along the direction of its
    travel and over it, follows the modal model's answer p(t) to the command (integrated here
    by an independent solver; no learning) within 10% of the travel during the motion and 1%
    after it (measured 8.5% and 0.3%; the
    modal inverse is exact for mode 1; the higher modes, 6x faster and more damped, are what is
    left), ends at rest, and the quasi-static play at the same duration lags and rings (its
    largest deviation 5x the feedforward's)."""
    arm, params, G, S, Q = _cantilever(arms, 0.05, gamma=np.array([-0.01, 0.0, 0.0]), K=2)
    mode = first_mode(arm, params, G[-1])
    T = 0.5 * mode.period
    ff = play_timed(arm, params, G, S, Q, T, tolerance=0.02, feedforward=mode, iterations=0,
                    learning=0)
    qs = play_timed(arm, params, G, S, Q, T, tolerance=0.02)
    traj, tips = ff.trajectory, ff.response.tips
    assert traj.mode == mode and traj.iteration == 0  # the modal inverse, no learning
    travel = Q[-1] - Q[0]
    d = (tips - Q[0]) @ travel / (travel @ travel)
    knots = np.interp(np.linspace(0, T, 61), traj.times, traj.commanded)  # the 60 knots
    p = _modal_response(mode, knots, T, traj.times[-1]).sol(traj.times)[0]
    during, after = traj.times <= T, traj.times > T
    assert np.max(np.abs(d - p)[during]) < 0.1
    assert np.max(np.abs(d - 1.0)[after]) < 0.01
    assert np.max(np.abs(traj.expected - p)) < 1e-3  # the trajectory's own expected p
    assert ff.ok and ff.at_rest and qs.max_deviation > 5 * ff.max_deviation
    lo, hi = params.bounds(arm.n_gamma) or (-np.inf, np.inf)
    assert np.all(traj.activations >= lo) and np.all(traj.activations <= hi)
    # deterministic: the same trajectory, the same bits
    again = play_timed(arm, params, G, S, Q, T, tolerance=0.02, feedforward=mode, iterations=0,
                    learning=0)
    assert np.array_equal(again.response.tips, tips)


def test_every_pose_is_checked_clear_on_the_twin(arms):
    """A sphere just past the goal (its surface 20% of the tip's travel beyond the goal tip's
    surface): the waypoints are clear, the quasi-static play in half a period overshoots the
    goal and touches it (contacts counted at every step of the twin's trajectory: not clear,
    not ok), the feedforward, which never passes the goal, stays clear."""
    from twin.spec.obstacles import Sphere

    arm, params, G, S, Q = _cantilever(arms, 0.05, gamma=np.array([-0.01, 0.0, 0.0]), K=2)
    mode = first_mode(arm, params, G[-1])
    travel = Q[-1] - Q[0]
    R, r = max(ring.outer_radius for ring in arm.rings), 0.05 * arm.length
    centre = Q[-1] + travel / np.linalg.norm(travel) * (R + r + 0.2 * np.linalg.norm(travel))
    params = dataclasses.replace(params, obstacles=(Sphere(center=tuple(centre), radius=r),))
    kw = dict(tolerance=0.02, contacts_allowed=False)
    T = 0.5 * mode.period
    qs = play_timed(arm, params, G, S, Q, T, **kw)
    ff = play_timed(arm, params, G, S, Q, T, feedforward=mode, iterations=0, learning=0, **kw)
    assert qs.contact_steps > 0 and not qs.clear and not qs.ok
    assert ff.contact_steps == 0 and ff.clear and ff.ok
    # the clearance on the way (the spec's signed distance at every step): below zero where
    # the quasi-static play touched, above it all along the feedforward
    assert qs.min_clearance < 0 < ff.min_clearance


def test_too_short_for_the_bounds_is_not_a_success(arms):
    """A path from the straight arm with activations bounded at 0: the arm can be braked only by
    letting it go straight, so below about a quarter period no command exists; the trajectory
    says it left the bounds (clipped) and the play is not ok."""
    arm, params, G, S, Q = _cantilever(arms, 0.05)
    params = dataclasses.replace(params, gamma_range=(-8.0, 0.0))
    mode = first_mode(arm, params, G[-1])
    traj = feedforward_trajectory(arm, params, G, Q, 0.1 * mode.period, 0.0, mode)
    assert not traj.within_bounds
    assert np.all(traj.activations <= 0.0) and np.all(traj.activations >= -8.0)
    r = play_timed(arm, params, G, S, Q, 0.1 * mode.period, tolerance=0.02, feedforward=mode)
    assert not r.ok
    qs = quasi_static_trajectory(arm, params, G, Q, 1.0, 0.0)
    assert qs.within_bounds and np.array_equal(qs.commanded, qs.expected)


def _si(name, n=10, steps=2):
    from twin.loop import validate

    sc = load_scenario(f"models/scenarios/{name}.toml")
    res = validate(sc, steps=steps, segments=n, under_loads=True)
    params = params_from_scenario(sc, n_segments=n)
    G = np.array([w.gamma for w in res.waypoints])
    S = np.array([w.s for w in res.waypoints])
    Q = np.array([w.tip_twin for w in res.waypoints])
    return sc, params, settle_options_from_scenario(sc), G, S, Q


def test_si_two_ring_air_three_times_faster():
    """si_two_ring (5 g payload) in air, fast settings (N = 10, 3 waypoints): the shortest
    duration within 0.02 L with the feedforward is at least 3x shorter (3.08x at N = 40 and
    9 waypoints, docs/si_arms.md), and there the arm ends within the tolerance and at rest."""
    sc, params, opts, G, S, Q = _si("si_two_ring_air")
    tol = float(sc.twin.tolerance)
    plain = max_speed(sc.arm, params, G, S, Q, tolerance=tol, settle_kw=opts)
    ff = max_speed(sc.arm, params, G, S, Q, tolerance=tol, settle_kw=opts, feedforward=True)
    assert plain.found and ff.found
    assert plain.duration / ff.duration >= 3.0
    end = play_timed(sc.arm, params, G, S, Q, ff.duration, tolerance=tol, settle_kw=opts,
                     feedforward=True)
    assert end.ok and end.stop_deviation <= tol and end.at_rest


def test_si_water_at_less_than_half_the_quasi_static_shortest(tmp_path, capsys):
    """si_one_ring under water (fast settings): played in 0.45 s, less than half the
    quasi-static play's shortest duration (0.99 s at N = 40), the quasi-static play exceeds the
    tolerance and the feedforward stays within it and arrives at rest (CLI, recorded; 3x is not
    reached in water: docs/si_arms.md): the recording holds the trajectory and the response on
    their channels, valid against their schemas, and the trajectory replays bit for bit."""
    out = tmp_path / "ff.mcap"
    base = ["validate", "models/scenarios/si_one_ring_water.toml", "--segments", "10",
            "--steps", "2", "--under-loads", "--duration", "0.45", "--json", "--quiet"]
    code_qs = main(base + ["--no-record"])
    qs = json.loads(capsys.readouterr().out)
    code = main(base + ["--feedforward", "--record", str(out)])
    data = json.loads(capsys.readouterr().out)
    assert code_qs == 1 and not qs["dynamic"]["within_tolerance"]
    dyn = data["dynamic"]
    assert code == 0 and dyn["method"] == "feedforward" and dyn["within_tolerance"]
    assert dyn["at_rest"] and dyn["trajectory"]["within_bounds"]
    assert dyn["max_deviation"] < qs["dynamic"]["max_deviation"] / 2
    run = open_recording(out)
    schemas = {i.topic: jsonschema.Draft202012Validator(run.schema(i.schema_name))
               for i in run.channels.values() if i.topic in (TRAJECTORY_TOPIC, RESPONSE_TOPIC)}
    msgs = list(run.messages([TRAJECTORY_TOPIC, RESPONSE_TOPIC]))
    assert len(msgs) == 2 * (dyn["steps"] + 1)
    for m in msgs:
        schemas[m.topic].validate(m.data)
    dev = max(m.data["deviation"] for m in msgs if m.topic == RESPONSE_TOPIC)
    assert dev == pytest.approx(dyn["max_path_deviation"], rel=1e-12)
    sc = load_scenario("models/scenarios/si_one_ring_water.toml")
    rep = replay_timed_play(run, sc.arm, params_from_scenario(sc, n_segments=10),
                            settle_options_from_scenario(sc))
    assert rep.bitwise and rep.steps == dyn["steps"]


def test_cli_feedforward_needs_a_timed_play(capsys):
    code = main(["validate", "models/scenarios/si_one_ring_water.toml", "--feedforward",
                 "--no-record"])
    assert code == 2 and "--duration" in capsys.readouterr().err


def test_the_command_learning_converges_as_its_lifted_model_predicts(arms):
    """(11.12) on the linear cantilever (fig2a, a 0.023 L bend, zeta1 = 0.05, T = half a
    period), seeded with a command planned on a first mode 20% too slow (the error to learn):
    the lifted model J is measured on the twin, so for a linear arm each update leaves exactly
    the error (I - gain J J^+) e that the model predicts: on the part of e the basis reaches it
    shrinks by 1 - gain per update, the rest (the higher modes' share, measured 12% of the
    seed's RMS with gain 1) stays. Measured, with gain 1/2: every play's RMS error is the
    predicted one within 1% (the twin's nonlinearity at this bend; measured 0.01%), the first
    update halves it (0.519: 1/2 on the reachable part, the floor added in quadrature) and the
    second nearly again (0.551)."""
    from twin.loop.trajectory import learn_command

    arm, params, G, S, Q = _cantilever(arms, 0.05, gamma=np.array([-0.01, 0.0, 0.0]), K=2)
    mode = first_mode(arm, params, G[-1])
    T = 0.5 * mode.period
    wrong = Mode(omega=0.8 * mode.omega, zeta=mode.zeta)
    tau1 = time_scale(arm, params)
    seed = feedforward_trajectory(arm, params, G, Q, T, 2 * 2 * math.pi * tau1, wrong)
    out = learn_command(arm, params, Q, seed, iterations=2, gain=0.5, regularisation=1e-4)
    rec = out.learning
    assert len(rec) == 3 and math.isnan(rec[0].predicted_rms)
    for p in rec[1:]:
        assert p.rms_error == pytest.approx(p.predicted_rms, rel=0.01)
    assert rec[1].rms_error / rec[0].rms_error == pytest.approx(0.5, abs=0.03)
    assert rec[2].rms_error / rec[1].rms_error == pytest.approx(0.5, abs=0.06)
    lo, hi = params.bounds(arm.n_gamma) or (-np.inf, np.inf)
    assert np.all(out.activations >= lo) and np.all(out.activations <= hi)


def test_si_water_at_a_third_of_the_quasi_static_shortest(monkeypatch):
    """si_one_ring under water (fast settings: N = 10, 3 waypoints): at a third of the
    quasi-static play's shortest duration within the tolerance (bracketed here: 0.99 s), the
    first round's feedforward (the fitted mode, no learning of the command) exceeds the
    tolerance (measured 0.024 L) and the command learned on the twin (11.12) stays within it
    (0.013 L) and arrives at rest, its activation within the bounds at every step."""
    sc, params, opts, G, S, Q = _si("si_one_ring_water")
    tol = float(sc.twin.tolerance)
    plain = max_speed(sc.arm, params, G, S, Q, tolerance=tol, settle_kw=opts)
    assert plain.found
    T = plain.duration / 3
    mode = first_mode(sc.arm, params, G[-1], opts)
    kw = dict(tolerance=tol, settle_kw=opts, feedforward=mode)
    first = play_timed(sc.arm, params, G, S, Q, T, learning=0, **kw)
    import twin.loop.dynamic as dynamic
    import twin.loop.trajectory as trajectory

    plays, real = [], trajectory.play

    def counted(*a, **k):
        plays.append(1)
        return real(*a, **k)

    monkeypatch.setattr(trajectory, "play", counted)  # the learning's plays
    monkeypatch.setattr(dynamic, "play", counted)  # the verdict's
    learned = play_timed(sc.arm, params, G, S, Q, T, **kw)
    # the plays validate's size estimate counts for one feedforward trial are the plays made
    assert len(plays) == trajectory.feedforward_plays()
    assert not first.ok
    assert learned.ok and learned.within_tolerance and learned.at_rest
    assert learned.trajectory.within_bounds and len(learned.trajectory.learning) > 1
    lo, hi = params.bounds(sc.arm.n_gamma)
    acts = learned.trajectory.activations
    assert np.all(acts >= lo) and np.all(acts <= hi)


def test_clearance_is_the_signed_distance_on_the_twin(arms):
    """A sphere on the axis of the straight cantilever, beyond its tip: at the start (straight,
    tip at (0, 0, L)) the arm's clearance is the analytic c_z - r - L - R (the tip's distance to
    the sphere minus the arm's radius), at the tip (Z = L); over the play the least clearance
    is no larger, and where it is, it is the clearance of that step."""
    from twin.spec.obstacles import Sphere

    arm, params, G, S, Q = _cantilever(arms, 0.05, gamma=np.array([-0.01, 0.0, 0.0]), K=2)
    L, R, r = arm.length, arm.outer_radius, 0.05 * arm.length
    cz = L + R + r + 0.1 * L
    params = dataclasses.replace(params, obstacles=(Sphere(center=(0.0, 0.0, cz), radius=r),))
    mode = first_mode(arm, params, G[-1])
    res = play_timed(arm, params, G, S, Q, 0.5 * mode.period, tolerance=0.02,
                     contacts_allowed=False)
    gap = res.response.clearance
    assert gap[0] == pytest.approx(cz - r - L - R, abs=1e-9 * L)
    assert res.response.clearance_at[0] == pytest.approx(L, abs=1e-12)
    assert res.min_clearance == pytest.approx(float(gap.min()), abs=0)
    assert res.min_clearance <= gap[0] and res.min_clearance > 0 and res.clear
    assert res.min_clearance == gap[res.min_clearance_step]
    d = res.to_dict()
    assert d["min_clearance"] == res.min_clearance and "min_clearance_at" in d


def test_minimum_time_is_the_closed_form_bang_bang():
    """(11.16) on the linear oscillator: undamped, one-sided input [0, V] (the paths' start on
    a bound), the shortest rest-to-rest time is omega T* = theta + atan2(sin theta, 1 - cos
    theta), cos theta = 1 - 1 / (2 V^2) (11.1); two-sided and symmetric about 1/2, [1 - c, c],
    the two arcs are mirror images, omega T* = 2 acos(1 - 1 / (2 c)) with the switch at T*/2;
    both within 1e-9. Damped (zeta = 0.1, [-1, 3]): the bang-bang it returns, integrated
    independently (RK45 to 1e-12), ends at rest at 1 within 1e-8, and the program of 11.1
    (200 knots) has a command 3% above T* and none 3% below."""
    from twin.loop.trajectory import minimum_time

    w = 2.0
    for V in (1.5, 2.0, 4.0):
        theta = math.acos(1 - 1 / (2 * V * V))
        T, _ = minimum_time(Mode(omega=w, zeta=0.0), 0.0, V)
        assert T == pytest.approx((theta + math.atan2(math.sin(theta), 1 - math.cos(theta)))
                                  / w, abs=1e-9)
    for c in (1.5, 2.0, 5.0):
        T, ts = minimum_time(Mode(omega=w, zeta=0.0), 1.0 - c, c)
        assert T == pytest.approx(2 * math.acos(1 - 1 / (2 * c)) / w, abs=1e-9)
        assert ts == pytest.approx(T / 2, abs=1e-9)
    mode, lo, hi = Mode(omega=w, zeta=0.1), -1.0, 3.0
    T, ts = minimum_time(mode, lo, hi)

    def rhs(t, z):
        u = hi if t < ts else lo
        return [z[1], -2 * mode.zeta * w * z[1] - w * w * (z[0] - u)]

    z = solve_ivp(rhs, (0, ts), [0.0, 0.0], rtol=1e-12, atol=1e-14).y[:, -1]
    z = solve_ivp(rhs, (ts, T), z, rtol=1e-12, atol=1e-14).y[:, -1]
    assert abs(z[0] - 1.0) < 1e-8 and abs(z[1] / w) < 1e-8
    assert optimal_command(mode, 1.03 * T, lo, hi, knots=200) is not None
    assert optimal_command(mode, 0.97 * T, lo, hi, knots=200) is None


def test_the_path_mirror_bends_the_other_way():
    """(11.15) on si_two_ring (two rings of three equally spaced sectors), a path from the
    straight start on the upper bound 0: below the start the activation is the mirror, whose
    bending Fourier coefficients (a1, b1 per ring) are minus the path's at the same distance
    (a ring's common value moves only a0), within the bounds with a sector of every ring on the
    upper bound; on the path and past it nothing changes; a start inside the bounds keeps the
    tangent continuation (no mirror)."""
    from twin.model.strains import fourier_coefficients
    from twin.spec.arm import load_arm

    arm = load_arm("models/arms/si_two_ring.toml")
    lo, hi = np.full(6, -8.0), np.zeros(6)
    goal = np.array([-0.08, -0.01, -0.03, -0.04, -0.07, 0.0])
    G = np.linspace(0.0, 1.0, 5)[:, None] ** np.array([1.0, 1.2, 0.9, 1.0, 1.1, 1.0]) * goal
    plain = PathActivation(G, lo, hi)
    gam = PathActivation(G, lo, hi, arm.ring_slices)
    assert plain.v_lo == 0.0 and plain.v_brake == 0.0
    assert gam.v_brake == pytest.approx(-3.0 * 4)  # the OVERSHOOT cap: the bounds allow more
    w = np.array([0.5, 2.0, 4.0, 7.5, 12.0])
    mirror, ahead = gam(-w), gam(w)
    assert np.all(mirror >= lo) and np.all(mirror <= hi)
    for gm, ga in zip(mirror, ahead, strict=True):
        cm, ca = fourier_coefficients(arm, gm), fourier_coefficients(arm, ga)
        np.testing.assert_allclose(cm[:, 1:], -ca[:, 1:], atol=1e-12)
        assert all(np.max(gm[sl]) == 0.0 for sl in arm.ring_slices)
    v = np.linspace(0.0, gam.v_max, 40)
    np.testing.assert_array_equal(gam(v), plain(v))
    inside = PathActivation(G - 0.5, lo, hi, arm.ring_slices)
    assert inside.v_lo < 0 and inside.v_brake == inside.v_lo
    np.testing.assert_array_equal(inside(-w), PathActivation(G - 0.5, lo, hi)(-w))


def test_verdict_rows_are_the_verdict_and_the_line_search_keeps_the_best(arms, monkeypatch):
    """(11.14) and the line search on the linear cantilever (fig2a, 0.023 L bend, T = half a
    period, seeded on a mode 20% too slow), with a gain of 4 (past the 0 < g < 2 of (11.13):
    the full steps overshoot, so the search must reject some): verdict_rows' largest measure of
    a play's tips is judge_play's verdict (max of the deviation and the residual) within
    1e-12; every play kept as the best lowers it (never raises it), the kept trajectory is
    the least of all plays, its replay judged as such, and the learning played 1 + 11 +
    iterations times, as feedforward_plays counts."""
    import twin.loop.trajectory as trajectory
    from twin.loop.dynamic import judge_play
    from twin.loop.trajectory import learn_command, play, verdict_rows

    arm, params, G, S, Q = _cantilever(arms, 0.05, gamma=np.array([-0.01, 0.0, 0.0]), K=2)
    mode = first_mode(arm, params, G[-1])
    tau1 = time_scale(arm, params)
    stop = 2 * 2 * math.pi * tau1
    seed = feedforward_trajectory(arm, params, G, Q, 0.5 * mode.period, stop,
                                  Mode(omega=0.8 * mode.omega, zeta=mode.zeta))
    R, r0 = verdict_rows(seed, Q, tau1, arm.length)
    first = judge_play(arm, seed, play(arm, params, seed), S, Q, 0.02, tau1, stop)
    score = float(np.max(np.linalg.norm(R @ first.response.tips - r0, axis=1)))
    assert score == pytest.approx(max(first.max_deviation, first.residual), abs=1e-12)
    plays, real = [], trajectory.play

    def counted(*a, **k):
        plays.append(1)
        return real(*a, **k)

    monkeypatch.setattr(trajectory, "play", counted)
    out = learn_command(arm, params, Q, seed, iterations=5, gain=4.0, regularisation=1e-3)
    assert len(plays) == 1 + (trajectory.ILC_BASIS - 1) + 5
    assert len(plays) == trajectory.feedforward_plays(iterations=0, learning=5) - 1
    scores = [p.score for p in out.learning]
    assert scores[0] == pytest.approx(score, abs=1e-12)
    best = list(np.minimum.accumulate(scores))
    kept = [s for i, s in enumerate(scores) if i == 0 or s < best[i - 1]]
    assert len(kept) < len(scores)  # some steps were rejected (the gain overshoots)
    assert all(b < a for a, b in zip(kept, kept[1:], strict=False))
    again = judge_play(arm, out, real(arm, params, out), S, Q, 0.02, tau1, stop)
    assert max(again.max_deviation, again.residual) == pytest.approx(min(scores), abs=1e-12)
    assert min(scores) < scores[0]


def test_the_program_brakes_on_the_mirror_only_below_the_one_sided_limit():
    """11.1 with (11.15): on si_two_ring's straight start on the bound gamma_max = 0, above the
    one-sided limit (10% above the continuous-time bang-bang bound of the path's range,
    (11.16); the program's own limit is within 3% of it) the command stays on the path (v >= 0,
    the learning's range starts at 0); 10% below it the one-sided program has none, and the
    command brakes below the start (v < 0), the activation within the bounds at every step,
    its bending there minus the path's (the mirror)."""
    from twin.loop.trajectory import minimum_time
    from twin.model.strains import fourier_coefficients
    from twin.spec.arm import load_arm

    arm = load_arm("models/arms/si_two_ring.toml")
    params = TwinParams(n_segments=6, gamma_range=(-8.0, 0.0))
    goal = np.array([-0.08, -0.01, -0.03, -0.04, -0.07, 0.0])
    G = np.linspace(0.0, 1.0, 5)[:, None] * goal
    Q = np.linspace(0.0, 1.0, 5)[:, None] * np.array([0.01, 0.0, 0.0])
    lo, hi = np.full(6, -8.0), np.zeros(6)
    gam = PathActivation(G, lo, hi, arm.ring_slices)
    top = max(gam.v_hi, gam.v_max) / 4
    mode = Mode(omega=2 * math.pi, zeta=0.05)
    t_one, _ = minimum_time(mode, 0.0, top)
    above = feedforward_trajectory(arm, params, G, Q, 1.1 * t_one, 1.0, mode)
    assert above.within_bounds and above.room[0] == 0.0 and above.knots.min() >= 0.0
    assert optimal_command(mode, 0.9 * t_one, 0.0, top) is None
    below = feedforward_trajectory(arm, params, G, Q, 0.9 * t_one, 1.0, mode)
    assert below.within_bounds and below.room[0] < 0.0 and below.knots.min() < 0.0
    acts = below.activations
    assert np.all(acts >= lo) and np.all(acts <= hi)
    k = int(np.argmin(below.commanded))
    c = fourier_coefficients(arm, acts[k])
    c_path = fourier_coefficients(arm, gam(-below.commanded[k]))
    np.testing.assert_allclose(c[:, 1:], -c_path[:, 1:], atol=1e-12)


def test_validate_help_states_the_plays_a_trial_makes(capsys):
    """``twin validate --help`` names the timed plays of a feedforward trial; the parser cannot
    import the trajectory module (no numpy at start-up, tests/test_startup.py), so the number is
    written there by hand and must stay what feedforward_plays counts (it went stale once,
    18 -> 35)."""
    from twin.cli import main
    from twin.loop.trajectory import feedforward_plays

    with pytest.raises(SystemExit):
        main(["validate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"{feedforward_plays()} timed plays per trial" in text
