"""The MuJoCo twin against closed forms, the intrinsic shape and the loaded Kirchhoff rod.

Tolerances are the measured discretisation errors with a safety factor (docs/twin.md has the
full convergence table, from scripts/twin_convergence.py):

* straight cantilever: the joints sample the curvature with the trapezoidal rule, so the linear
  tip deflection has relative error exactly ``1/N^2`` (self-weight) and ``1/(2 N^2)`` (tip load);
* unloaded: nodes are on the intrinsic centerline by construction; what remains is the intrinsic
  shape's own evaluation error (closed form ~1e-15, 6th-order Magnus ~1e-10 L);
* under gravity: second-order convergence to the statics solver, ~1e-4 L at N = 40 for gravity
  numbers 5-10.
"""

import mujoco
import numpy as np
import pytest

from twin.errors import SpecError
from twin.model.activation import ActivationOutOfBounds
from twin.model.kinematics import intrinsic_shape
from twin.model.rod import equilibrium
from twin.model.section import section
from twin.model.strains import NonPhysicalActivation
from twin.sim import (
    Twin,
    TwinBuildError,
    TwinParams,
    TwinUnstable,
    build_spec,
    params_for_gravity_number,
    play_path,
    rest_configuration,
    settle,
    settle_batch,
    to_mjcf,
)
from twin.spec.loads import Loads

FIG = ["fig2a", "fig2b", "fig2c", "fig2d", "fig3a", "fig3b", "fig3c", "fig3d"]
GAMMA = {  # curved, twisted and contracted activations of each arm
    "fig2a": [-4.0, -2.0, -2.0], "fig2b": [-1.0, -0.5, -2.0], "fig2c": [-1.0, -2.0, -0.5],
    "fig2d": [-2.0, -1.0, 0.0], "fig3a": [-1.0, 0.0, -2.0, -0.5, -1.5, 0.0],
    "fig3b": [0.0, -2.0, -1.0, -1.0, 0.0, -3.0], "fig3c": [-1.0, -0.5, -2.0, -3.0, 0.0, -1.0],
    "fig3d": [-2.0, 0.0, -1.0, -1.0, -3.0, 0.0],
}


def straight_cantilever(arm, G, N, **kw):
    tw = Twin(arm, params_for_gravity_number(arm, G, (0, -1, 0), n_segments=N, **kw))
    return settle(tw, np.zeros(arm.n_gamma), tol=1e-11)


# -- closed forms ------------------------------------------------------------------------------


def test_cantilever_self_weight(arms):
    """Small self-weight: delta = w L^4 / (8 E I). The joints sample the curvature with the
    trapezoidal rule (cells 1/2, 1, ..., 1, 1/2), whose error for the integrand (L - Z)^3 is
    exactly +1/N^2 relative; the twin shows that coefficient."""
    arm = arms["fig2a"]
    G = 1e-3  # = w L^3 / EI, so delta / L = G / 8 (geometric nonlinearity ~ (G/8)^2)
    for N in (10, 20):
        res = straight_cantilever(arm, G, N)
        assert res.settled
        rel = -res.tip[1] / (arm.length * G / 8) - 1
        assert abs(rel * N**2 - 1.0) < 0.01  # measured 0.99999


def test_cantilever_tip_load(arms):
    """Small tip load: delta = P L^3 / (3 E I); trapezoidal error +1/(2 N^2) exactly."""
    arm = arms["fig2b"]
    EI, L = float(section(arm).K[1]), arm.length
    P = 1e-4 * EI / L**2
    for N in (10, 20):
        res = settle(Twin(arm, TwinParams(n_segments=N, loads=Loads(tip_force=(P, 0, 0)))),
                     np.zeros(3),
                     tol=1e-11)
        rel = res.tip[0] / (P * L**3 / (3 * EI)) - 1
        assert res.settled and abs(rel * N**2 - 0.5) < 0.01  # measured 0.49999


# -- unloaded: the intrinsic shape ------------------------------------------------------------


@pytest.mark.parametrize("name", FIG)
def test_unloaded_twin_reproduces_intrinsic_shape(arms, name):
    arm, g = arms[name], np.array(GAMMA[name])
    N = 40
    res = settle(Twin(arm, TwinParams(n_segments=N)), g)
    shape = intrinsic_shape(arm, g, np.linspace(0, arm.length, N + 1))
    assert res.settled
    # the brief asks for 1e-3 L; the nodes are exact up to the Magnus integrator (~1e-10 L)
    assert np.max(np.linalg.norm(res.centerline - shape.r, axis=1)) <= 1e-9 * arm.length
    assert np.max(np.abs(res.tip_frame - shape.D[-1])) <= 1e-8


def test_rest_configuration_geometry(arms):
    """Chords are the body e3 axes, frames orthonormal, cells halved at both ends."""
    arm = arms["fig2d"]
    rest = rest_configuration(arm, np.array(GAMMA["fig2d"]), 16)
    chord = np.diff(rest.nodes, axis=0)
    np.testing.assert_allclose(chord, rest.frames[:, :, 2] * rest.lengths[:, None], atol=1e-14)
    np.testing.assert_allclose(rest.frames @ np.swapaxes(rest.frames, 1, 2),
                               np.broadcast_to(np.eye(3), (16, 3, 3)), atol=1e-14)
    K, dZ = section(arm).K, arm.length / 16
    np.testing.assert_allclose(rest.stiffness[5], K / (rest.zeta_hat * dZ))
    np.testing.assert_allclose(rest.stiffness[0], 2 * K / (rest.zeta_hat * dZ))
    assert rest.lengths.sum() <= rest.zeta_hat * arm.length  # chords are shorter than the arc


# -- under gravity: the loaded Kirchhoff rod ---------------------------------------------------


@pytest.mark.parametrize("name,G,direction", [
    ("fig2a", 5.0, (0, -1, 0)),   # contracted (zeta_hat = 0.56) and bent
    ("fig2c", 10.0, (0, -1, 0)),  # curved and twisted, strong gravity
    ("fig3c", 5.0, (0, -1, 0)),   # two rings of opposite helix: quasi-periodic u_hat(Z)
    ("fig3d", 10.0, (0, 0, 1)),   # hanging (gravity along the clamp's d3)
])
def test_gravity_matches_statics(arms, name, G, direction):
    arm, g = arms[name], np.array(GAMMA[name])
    ref = equilibrium(arm, g, params_for_gravity_number(arm, G, direction).loads, n_steps=200)
    errs = []
    for N in (20, 40):
        tw = Twin(arm, params_for_gravity_number(arm, G, direction, n_segments=N))
        res = settle(tw, g, tol=1e-8)
        assert res.settled
        errs.append(np.linalg.norm(res.tip - ref.r[-1]) / arm.length)
    assert errs[1] <= 2e-3  # the brief's bound; measured 4e-6 .. 1e-4
    assert errs[1] <= 2.5e-4
    assert errs[0] / errs[1] > 3.0  # second order (measured 3.6 .. 4.1)
    # the loads matter: the twin is far from the unloaded shape
    unloaded = intrinsic_shape(arm, g, [0, arm.length]).r[-1]
    assert np.linalg.norm(res.tip - unloaded) > 100 * errs[1] * arm.length


def test_hinges_representation_is_first_order(arms):
    """Three hinges (Euler angles) couple bend and twist at third order: first-order error."""
    arm, g = arms["fig2c"], np.array(GAMMA["fig2c"])
    ref = equilibrium(arm, g, params_for_gravity_number(arm, 10.0).loads, n_steps=200)
    err = {}
    for rep in ("hinges", "ball_twist"):
        tw = Twin(arm, params_for_gravity_number(arm, 10.0, n_segments=20, representation=rep))
        assert tw.representation == rep
        err[rep] = np.linalg.norm(settle(tw, g, tol=1e-8).tip - ref.r[-1]) / arm.length
    assert err["hinges"] > 5 * err["ball_twist"]  # measured 3.9e-3 vs 3.8e-4


def test_tip_moment_matches_statics(arms):
    """A dead tip moment: tip position and tip frame converge at second order (the tip joint
    carries the last half cell)."""
    arm, g = arms["fig2b"], np.array(GAMMA["fig2b"])
    K1 = float(section(arm).K[1])
    p = dict(tip_moment=(0.05 * K1, 0.03 * K1, 0.0))
    ref = equilibrium(arm, g, Loads(**p), n_steps=200)
    pos, rot = [], []
    for N in (10, 20):
        res = settle(Twin(arm, TwinParams(n_segments=N, loads=Loads(**p))), g, tol=1e-9)
        pos.append(np.linalg.norm(res.tip - ref.r[-1]) / arm.length)
        rot.append(np.max(np.abs(res.tip_frame - ref.D[-1])))
    assert pos[1] < 1.5e-3 and rot[1] < 4e-3  # measured 8.0e-4, 2.2e-3
    assert pos[0] / pos[1] > 3.5 and rot[0] / rot[1] > 3.5


def test_tip_mass_equals_tip_force(arms):
    """A payload weighs like a dead tip force of the same weight."""
    arm = arms["fig2b"]
    g = np.array(GAMMA["fig2b"])
    base = dict(gravity=(0, -1.0, 0), density=1e-5)
    m = 2e-3
    a = settle(Twin(arm, TwinParams(n_segments=10, loads=Loads(tip_mass=m, **base))), g,
               tol=1e-10)
    b = settle(Twin(arm, TwinParams(n_segments=10, loads=Loads(tip_force=(0, -m, 0), **base))),
               g, tol=1e-10)
    assert np.linalg.norm(a.tip - b.tip) < 1e-7 * arm.length


# -- runtime rest changes ----------------------------------------------------------------------


@pytest.mark.parametrize("representation", ["ball_twist", "hinges"])
def test_rest_change_at_runtime_matches_fresh_model(arms, representation):
    arm = arms["fig3c"]
    gA, gB = np.zeros(6), np.array(GAMMA["fig3c"])
    p = params_for_gravity_number(arm, 5.0, n_segments=12, representation=representation)
    running = Twin(arm, p, gA)
    settle(running, gA)
    running.reset(gB)  # rest of gB written into the model compiled at gA
    fresh = Twin(arm, p, gB)
    skip = {"key_ctrl"}  # the keyframe keeps the build-time activation
    for name in dir(fresh.model):
        a = getattr(fresh.model, name)
        if name.startswith("_") or name in skip or not isinstance(a, np.ndarray):
            continue
        np.testing.assert_allclose(getattr(running.model, name), a, rtol=1e-12, atol=1e-14,
                                   err_msg=name)
    for tw in (running, fresh):
        tw.step(40)
    np.testing.assert_allclose(running.data.qpos, fresh.data.qpos, atol=1e-12)


def test_rest_change_mid_run_settles_like_fresh(arms):
    """Changing ctrl while running walks the twin to the same equilibrium."""
    arm = arms["fig2b"]
    gA, gB = np.zeros(3), np.array(GAMMA["fig2b"])
    p = params_for_gravity_number(arm, 5.0, n_segments=10)
    tw = Twin(arm, p, gA)
    settle(tw, gA)
    moved = settle(tw, gB, reset=False, tol=1e-9)
    fresh = settle(Twin(arm, p), gB, tol=1e-9)
    assert moved.settled and fresh.settled
    assert np.linalg.norm(moved.tip - fresh.tip) < 1e-7 * arm.length


def test_play_path_continuous(arms):
    arm = arms["fig2b"]
    g = np.array(GAMMA["fig2b"])
    tw = Twin(arm, params_for_gravity_number(arm, 2.0, n_segments=10))
    path = play_path(tw, np.linspace(0, 1, 4)[:, None] * g, tol=1e-9)
    assert path.settled and path.tips.shape == (4, 3)
    assert path.waypoints[1].steps > 3  # the state carried over: it had to move
    final = settle(Twin(arm, tw.params), g, tol=1e-9)
    assert np.linalg.norm(path.tips[-1] - final.tip) < 1e-7 * arm.length


# -- actuators ---------------------------------------------------------------------------------


def test_actuators_exert_zero_force(arms):
    arm = arms["fig3c"]
    tw = Twin(arm, TwinParams(n_segments=6, gamma_range=(-8.0, 0.0)))
    m, d = tw.model, tw.data
    assert m.nu == arm.n_gamma == 6
    np.testing.assert_array_equal(m.actuator_ctrlrange, np.tile([-8.0, 0.0], (6, 1)))
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(m.nu)]
    assert names == ["gamma0_0", "gamma0_1", "gamma0_2", "gamma1_0", "gamma1_1", "gamma1_2"]
    tw.set_ctrl(np.array(GAMMA["fig3c"]))
    tw.step(5)
    assert np.all(d.actuator_force == 0.0) and np.all(d.qfrc_actuator == 0.0)
    np.testing.assert_array_equal(tw.rest_gamma, GAMMA["fig3c"])


def test_ctrl_outside_ctrlrange_is_refused_not_clamped(arms):
    """One policy for every stage: out-of-bounds activations are refused with the bounds
    (MuJoCo would clamp data.ctrl silently while the model and statics would not)."""
    arm = arms["fig2b"]
    tw = Twin(arm, TwinParams(n_segments=6, gamma_range=(-8.0, 0.0)))
    with pytest.raises(ActivationOutOfBounds, match=r"gamma\[0\] = -9 is outside \[-8, 0\]"):
        tw.set_ctrl([-9.0, 1.0, -2.0])
    with pytest.raises(ActivationOutOfBounds, match="ctrlrange"):
        settle(tw, [0.0, 1.0, -2.0])
    # a controller writing data.ctrl directly is clamped by MuJoCo, and activation() says so
    tw.data.ctrl[:] = [-9.0, 1.0, -2.0]
    np.testing.assert_array_equal(tw.activation(), [-8.0, 0.0, -2.0])


def test_activation_dynamics_filter(arms):
    """First-order activation through MuJoCo's act state (filterexact): exact exponential."""
    arm = arms["fig2b"]
    tau_a, h = 0.5, 0.05
    tw = Twin(arm, TwinParams(n_segments=6, activation_timeconst=tau_a, timestep=h))
    g = np.array(GAMMA["fig2b"])
    tw.set_ctrl(g)
    tw.step(10)
    expected = g * (1 - np.exp(-10 * h / tau_a))
    np.testing.assert_allclose(tw.data.act, expected, rtol=1e-12)
    # the rest configuration follows act (written before the last step)
    np.testing.assert_allclose(tw.rest_gamma, g * (1 - np.exp(-9 * h / tau_a)), rtol=1e-12)
    res = settle(tw, g, reset=False, max_steps=5000)
    assert res.settled and np.max(np.abs(tw.activation() - g)) <= 1e-6 * 2
    assert np.all(tw.data.actuator_force == 0.0)


# -- contact ------------------------------------------------------------------------------------


@pytest.mark.parametrize("support", [
    {"type": "cylinder"},  # infinite
    {"type": "capsule", "length": 3.0},  # a table edge across the arm
])
def test_contact_propped_cantilever(arms, support):
    """The straight arm sags onto a frictionless cylinder (or capsule) below it at Z = a: the
    support force of a propped cantilever, R = (delta_free(a) - gap) 3 E I / a^3 (linear
    theory)."""
    arm = arms["fig2a"]
    EI, L, R0 = float(section(arm).K[1]), arm.length, arm.outer_radius
    G, a, Rc = 0.1, 6.0, 0.5
    w = G * EI / L**3
    delta_free = w * a**2 * (6 * L**2 - 4 * L * a + a**2) / (24 * EI)
    gap = 0.3 * delta_free
    cyl = {**support, "center": (0.0, -(R0 + Rc + gap), a), "axis": (1, 0, 0), "radius": Rc}
    p = params_for_gravity_number(arm, G, n_segments=40, obstacles=(cyl,), friction=0.0)
    res = settle(Twin(arm, p), np.zeros(3))
    c = res.contacts
    assert res.settled and c.count >= 1
    assert c.max_penetration < 1e-2 * R0  # stated tolerance; measured 9e-4 R0 here (condim 1)
    support = (delta_free - gap - c.max_penetration) * 3 * EI / a**3  # sunk in by it
    assert abs(c.total_normal_force / support - 1) < 0.003  # measured 0.01% (N = 20: 0.14%)


def test_contact_with_friction_reported(arms):
    arm = arms["fig2b"]
    R0 = arm.outer_radius
    cyl = {"type": "cylinder", "center": (0.0, -(R0 + 0.5 + 0.3), 6.0), "axis": (1, 0, 0),
           "radius": 0.5}
    res = settle(Twin(arm, params_for_gravity_number(arm, 2.0, n_segments=20,
                                                     obstacles=(cyl,))), np.zeros(3))
    c = res.contacts
    assert res.settled and c.count >= 1 and c.max_normal_force > 0
    assert 0 < c.max_penetration < 1e-2 * R0
    assert c.max_normal_force <= c.total_normal_force
    assert res.tip[1] > -(R0 + 0.3) * 10 / 6 * 2  # held up by the cylinder


# -- bad input ---------------------------------------------------------------------------------


def test_unstable_timestep_is_diagnosed(arms):
    arm = arms["fig2b"]
    p = params_for_gravity_number(arm, 5.0, n_segments=10, integrator="euler", damping=0.0,
                                  representation="hinges", timestep=0.05)
    tw = Twin(arm, p)
    with pytest.raises(TwinUnstable) as e:
        settle(tw, np.array(GAMMA["fig2b"]), max_steps=2000)
    err = e.value
    assert err.step >= 1 and err.time > 0
    assert "timestep" in err.hint and "discrete" in err.hint
    assert "step" in str(err) and "Hint" in str(err)


@pytest.mark.parametrize("corrupt,reason", [
    (lambda d: d.qvel.__setitem__(0, np.nan), "non-finite"),
    (lambda d: setattr(d.warning[mujoco.mjtWarning.mjWARN_BADQACC], "number", 1), "BADQACC"),
    (lambda d: d.qvel.__setitem__(slice(None), 1e6), "kinetic energy"),
])
def test_instability_reasons(arms, corrupt, reason):
    tw = Twin(arms["fig2b"], TwinParams(n_segments=4))
    tw.step(2)
    corrupt(tw.data)
    if reason == "kinetic energy":
        mujoco.mj_forward(tw.model, tw.data)  # energies of the corrupted state
    with pytest.raises(TwinUnstable, match=reason) as e:
        tw.check()
    assert e.value.step == 2 and "timestep" in e.value.hint


def test_nonphysical_activation(arms):
    arm = arms["fig2a"]
    bad = np.array([-8.0, -8.0, -8.0])  # zeta_hat = 1 - 1.31 < 0
    with pytest.raises(NonPhysicalActivation, match="zeta_hat"):
        Twin(arm, TwinParams(n_segments=4), bad)
    tw = Twin(arm, TwinParams(n_segments=4))
    with pytest.raises(NonPhysicalActivation):
        settle(tw, bad)
    tw.reset(np.zeros(3))
    tw.data.ctrl[:] = bad  # a controller writing it directly
    with pytest.raises(NonPhysicalActivation):
        tw.step()


def test_obstacle_at_the_base_is_rejected(arms):
    arm = arms["fig2b"]
    sphere = {"type": "sphere", "center": (0.3, 0.0, 0.2), "radius": 0.2, "name": "rock"}
    # the spec stage's check (twin.spec.obstacles.check_base_clear), as for scenario files
    with pytest.raises(SpecError, match="rock.*base"):
        build_spec(arm, TwinParams(n_segments=4, obstacles=(sphere,)))
    floor = {"type": "halfspace", "point": (0, 0, 0.1), "normal": (0, 0, 1)}
    with pytest.raises(SpecError, match="base"):
        Twin(arm, TwinParams(n_segments=4, obstacles=(floor,)))


@pytest.mark.parametrize("kw,field", [
    ({"n_segments": 1}, "n_segments"),
    ({"timestep": -1.0}, "timestep"),
    ({"loads": {"gravity": (0, 0, 1)}}, "loads"),
    ({"gamma_range": (0.0, -8.0)}, "gamma_range"),
    ({"integrator": "implicit"}, "integrator"),
    ({"obstacles": ({"type": "torus"},)}, "torus"),
    ({"obstacles": ({"type": "sphere", "center": (5, 5, 5)},)}, "radius"),
])
def test_bad_parameters_name_the_field(kw, field):
    with pytest.raises(TwinBuildError, match=field):
        TwinParams(**kw)


def test_params_from_scenario():
    from tests.conftest import ROOT
    from twin.sim import params_from_scenario
    from twin.spec.scenario import load_scenario

    sc = load_scenario(ROOT / "models" / "scenarios" / "fig3a_obstacle.toml")
    p = params_from_scenario(sc, n_segments=6)
    assert p.n_segments == 6 and len(p.obstacles) == 1
    assert p.bounds(sc.arm.n_gamma)[0].tolist() == [-8.0] * 6
    tw = Twin(sc.arm, p)
    assert tw.model.ngeom == 6 + 1 and tw.model.nu == 6


def test_gravity_without_density_is_rejected(arms):
    with pytest.raises(SpecError, match="density"):
        build_spec(arms["fig2b"], TwinParams(n_segments=4, loads=Loads(gravity=(0, 0, -9.81))))


def test_wrong_gamma_shape(arms):
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        Twin(arms["fig2b"], TwinParams(n_segments=4), np.zeros(6))


# -- determinism, batch, MJCF ------------------------------------------------------------------


def test_batch_equals_serial_bitwise(arms):
    arm = arms["fig3c"]
    tw = Twin(arm, params_for_gravity_number(arm, 5.0, n_segments=8))
    gammas = np.array([GAMMA["fig3c"], np.zeros(6), [-2.0, 0, 0, 0, -1.0, 0],
                       [0, -1.0, -1.0, -0.5, 0, -2.0], [-0.5] * 6])
    serial = [settle(tw, g) for g in gammas]
    batch = settle_batch(tw, gammas, nthread=2)
    again = [settle(tw, g) for g in gammas]
    for s, b, a in zip(serial, batch, again, strict=True):
        assert s.steps == b.steps == a.steps
        for f in ("tip", "centerline", "segment_quat", "tip_frame"):
            assert np.array_equal(getattr(s, f), getattr(b, f)), f
            assert np.array_equal(getattr(s, f), getattr(a, f)), f


def test_mjcf_round_trip(arms, tmp_path):
    arm = arms["fig3c"]
    p = params_for_gravity_number(arm, 5.0, n_segments=6, gamma_range=(-8.0, 0.0),
                                  activation_timeconst=0.2,
                                  obstacles=({"type": "cylinder", "center": (2, 2.5, 0),
                                              "axis": (0, 0, 1), "radius": 0.5},
                                             {"type": "box", "center": (-3, 0, 5),
                                              "half_sizes": (0.5, 0.5, 1.0)}))
    spec = build_spec(arm, p, np.array(GAMMA["fig3c"]))
    m = spec.compile()
    xml = to_mjcf(spec)
    m2 = mujoco.MjModel.from_xml_string(xml)
    for f in ("body_quat", "body_pos", "jnt_axis", "jnt_stiffness", "dof_damping", "body_mass",
              "body_inertia", "geom_size", "geom_pos", "geom_quat", "actuator_ctrlrange",
              "actuator_dynprm", "opt.timestep", "opt.gravity"):
        get = (lambda mm, f=f: getattr(mm.opt, f[4:])) if f.startswith("opt.") else (
            lambda mm, f=f: getattr(mm, f))
        assert np.array_equal(get(m), get(m2)), f
