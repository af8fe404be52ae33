"""Per-sector gain and offset: the model sees ``gain * gamma + offset`` everywhere, and the
defaults change nothing (twin/model/activation.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from twin.errors import SpecError
from twin.model.activation import fourier_coefficients
from twin.model.kinematics import intrinsic_shape, shape_jacobian, tip
from twin.spec.arm import arm_from_dict, load_arm
from twin.spec.arm_toml import arm_to_toml, write_arm
from twin.spec.loads import Loads

ARMS = "models/arms"


def with_map(arm, gains, offsets):
    """``arm`` with per-sector gains and offsets given ring by ring."""
    rings = tuple(dataclasses.replace(r, gain=tuple(g), offset=tuple(o))
                  for r, g, o in zip(arm.rings, gains, offsets, strict=True))
    return dataclasses.replace(arm, rings=rings)


def split(arm, v):
    return [tuple(float(x) for x in v[sl]) for sl in arm.ring_slices]


@pytest.mark.parametrize("name", ["fig2b", "fig3c", "fig3a"])
def test_gain_and_offset_equal_a_changed_command(name):
    """gain g, offset o at command gamma is the default arm at g gamma + o: shape, tip and
    statics (closed form, Magnus and loaded paths alike) to round-off."""
    arm = load_arm(f"{ARMS}/{name}.toml")
    rng = np.random.default_rng(1)
    n = arm.n_gamma
    gain, offset = rng.uniform(0.7, 1.4, n), rng.uniform(-0.3, 0.3, n)
    cal = with_map(arm, split(arm, gain), split(arm, offset))
    gamma = rng.uniform(-2.0, 0.0, n)
    eff = gain * gamma + offset
    Z = np.linspace(0, arm.length, 9)
    for method in ("auto", "magnus"):
        a = intrinsic_shape(cal, gamma, Z, method=method)
        b = intrinsic_shape(arm, eff, Z, method=method)
        np.testing.assert_allclose(a.r, b.r, rtol=0, atol=1e-12 * arm.length)
    np.testing.assert_allclose(tip(cal, gamma), tip(arm, eff), rtol=0, atol=1e-12 * arm.length)
    # chain rule: d r / d gamma = gain * d r / d gamma_eff
    ja, jb = shape_jacobian(cal, gamma, Z), shape_jacobian(arm, eff, Z)
    np.testing.assert_allclose(ja.dr, jb.dr * gain, rtol=0, atol=1e-11 * arm.length)


def test_gain_two_is_twice_the_command():
    arm = load_arm(f"{ARMS}/fig2b.toml")
    cal = with_map(arm, [(2.0,) * 3], [(0.0,) * 3])
    g = np.array([-1.0, -0.5, -2.0])
    assert np.array_equal(fourier_coefficients(cal, g), fourier_coefficients(arm, 2 * g))
    np.testing.assert_allclose(intrinsic_shape(cal, g).r, intrinsic_shape(arm, 2 * g).r,
                               rtol=0, atol=1e-14 * arm.length)


def test_defaults_are_bitwise_unchanged():
    """Writing gain = 1 and offset = 0 explicitly gives the very same floats."""
    arm = load_arm(f"{ARMS}/fig3c.toml")
    explicit = with_map(arm, [(1.0,) * r.sectors.count for r in arm.rings],
                        [(0.0,) * r.sectors.count for r in arm.rings])
    assert explicit != arm
    g = np.random.default_rng(0).uniform(-2, 0, (4, arm.n_gamma))
    assert np.array_equal(intrinsic_shape(explicit, g).r, intrinsic_shape(arm, g).r)
    assert np.array_equal(fourier_coefficients(explicit, g), fourier_coefficients(arm, g))


def test_loaded_statics_see_the_effective_activation():
    from twin.model.rod import rod_fields
    from twin.model.statics import solve_statics

    arm = dataclasses.replace(load_arm(f"{ARMS}/fig2b.toml"), density=1.0)
    loads = Loads(gravity=(-1e-4, 0.0, 0.0))  # gravity number ~ 1
    gain, offset = np.array([1.2, 0.8, 1.1]), np.array([0.1, -0.2, 0.0])
    cal = with_map(arm, [tuple(gain)], [tuple(offset)])
    g = np.array([-1.0, -0.5, -2.0])
    a = solve_statics(rod_fields(cal, g, loads), loads)
    b = solve_statics(rod_fields(arm, gain * g + offset, loads), loads)
    np.testing.assert_allclose(a.r, b.r, rtol=0, atol=1e-9 * arm.length)


def test_spec_reads_scalars_lists_and_rejects_bad_values(tmp_path):
    base = {"length": 10.0, "rings": [{"inner_radius": 0.3, "outer_radius": 0.4,
                                      "sectors": {"count": 3}}]}
    arm = arm_from_dict(base)
    assert arm.rings[0].per_sector("gain") == (1.0, 1.0, 1.0)
    ring = dict(base["rings"][0], gain=[1.0, 1.1, 0.9], offset=0.2)
    arm = arm_from_dict(dict(base, rings=[ring]))
    assert arm.rings[0].per_sector("gain") == (1.0, 1.1, 0.9)
    assert arm.rings[0].per_sector("offset") == (0.2, 0.2, 0.2)
    for bad, field in (({"gain": [1.0, 1.0]}, "gain"), ({"gain": 0.0}, "gain"),
                       ({"gain": [1.0, -1.0, 1.0]}, "gain"), ({"offset": "x"}, "offset")):
        with pytest.raises(SpecError, match=rf"arm\.rings\[0\]\.{field}: got"):
            arm_from_dict(dict(base, rings=[dict(base["rings"][0], **bad)]))


def test_arm_toml_round_trips_every_shipped_arm(tmp_path):
    """load(write(arm)) == arm for every shipped arm, and for one with gains and offsets."""
    import pathlib

    paths = sorted(pathlib.Path(ARMS).glob("*.toml"))
    assert paths
    for p in paths:
        arm = load_arm(p)
        assert load_arm(write_arm(arm, tmp_path / p.name)) == arm, p.name
    arm = load_arm(f"{ARMS}/fig3c.toml")
    cal = with_map(arm, [(1.1, 0.9, 1.0), (1.0,) * 3], [(0.1, 0.0, -0.05), (0.0,) * 3])
    cal = dataclasses.replace(cal, name='cal "x"', density=1100.0)
    assert load_arm(write_arm(cal, tmp_path / "cal.toml")) == cal
    assert "gain = [1.1, 0.9, 1.0]" in arm_to_toml(cal)


@pytest.mark.parametrize("name", ["fig2b", "fig3c"])  # closed form and Magnus planners
def test_solver_kinematics_and_jacobians_with_gain_and_offset(name):
    """The planner's kinematics (twin/control/problem.py) on a calibrated arm are the default
    arm's at the effective activation, and its exact Jacobians match central differences in
    the commanded gamma (the chain rule's gain is there, the offset drops out)."""
    from twin.control.problem import Problem
    from twin.spec.scenario import Constraints, EndpointTerm, Objective, SolverSettings

    arm = load_arm(f"{ARMS}/{name}.toml")
    n = arm.n_gamma
    rng = np.random.default_rng(2)
    gain, offset = rng.uniform(0.7, 1.4, n), rng.uniform(-0.3, 0.3, n)
    cal = with_map(arm, split(arm, gain), split(arm, offset))

    def problem(a):
        return Problem(arm=a, objective=Objective(terms=(EndpointTerm(target=(3.0, 3.0, 3.0)),)),
                       constraints=Constraints(gamma_min=(-8.0,) * n, gamma_max=(0.0,) * n,
                                               u_max=2.2, u_max_at=5),
                       obstacles=(), settings=SolverSettings())

    g = rng.uniform(-1.5, 0.0, n)
    kc = problem(cal).kinematics(g[None], jac=True)
    kd = problem(arm).kinematics((gain * g + offset)[None], jac=False)
    tol = 1e-11 * arm.length
    np.testing.assert_allclose(kc.r, kd.r, rtol=0, atol=tol)
    np.testing.assert_allclose(kc.zeta_hat, kd.zeta_hat, rtol=0, atol=1e-13)
    np.testing.assert_allclose(kc.u_hat, kd.u_hat, rtol=0, atol=1e-12)
    eps = 1e-6  # central differences: truncation ~eps^2 |r'''| ~ 1e-11, round-off ~1e-10
    fd = np.stack([(problem(cal).kinematics((g + eps * e)[None], jac=False).r
                    - problem(cal).kinematics((g - eps * e)[None], jac=False).r) / (2 * eps)
                   for e in np.eye(n)], axis=-1)
    np.testing.assert_allclose(kc.dr, fd, rtol=0, atol=1e-7 * arm.length)


def test_loaded_planner_jacobian_with_gain_and_offset():
    """The load-aware planner's residual Jacobian (statics sensitivities through
    activation_perturbations) on a calibrated arm matches central differences."""
    from twin.control.loaded import LoadedProblem
    from twin.control.problem import Problem
    from twin.model.rod import loads_for_gravity_number
    from twin.spec.scenario import load_scenario

    sc = load_scenario("models/scenarios/fig2b.toml")
    cal = with_map(sc.arm, [(1.2, 0.85, 1.1)], [(0.1, -0.15, 0.05)])
    sc = dataclasses.replace(sc, arm=cal)
    lp = LoadedProblem(Problem.from_scenario(sc), loads_for_gravity_number(cal, 2.0),
                       min_steps=60)
    g0 = np.array([-1.6, -0.4, -1.2])
    ev = lp.evaluate(g0, jac=True)
    h = 1e-4  # central differences: truncation ~1e-8, statics noise ~1e-10 L / h
    for j in range(3):
        e = np.eye(3)[j] * h
        ep, em = lp.evaluate(g0 + e, jac=False), lp.evaluate(g0 - e, jac=False)
        np.testing.assert_allclose(ev.de[:, j], (ep.e - em.e) / (2 * h), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(ev.dg[:, j], (ep.g - em.g) / (2 * h), rtol=1e-5, atol=1e-6)


def test_twin_rest_update_sees_the_effective_activation():
    """The MuJoCo twin's rest configuration (set at build and by every ctrl change) of a
    calibrated arm is the default arm's at gain * gamma + offset."""
    from twin.sim.rest import rest_configuration
    from twin.sim.twin import Twin

    arm = load_arm(f"{ARMS}/fig2b.toml")
    gain, offset = np.array([1.2, 0.85, 1.1]), np.array([0.1, -0.15, 0.05])
    cal = with_map(arm, [tuple(gain)], [tuple(offset)])
    g = np.array([-1.0, -0.5, -2.0])
    a, b = rest_configuration(cal, g, 12), rest_configuration(arm, gain * g + offset, 12)
    for x, y in zip(dataclasses.astuple(a), dataclasses.astuple(b), strict=True):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12)
    tw, ref = Twin(cal, gamma=g), Twin(arm, gamma=gain * g + offset)
    tw.forward()
    ref.forward()
    np.testing.assert_allclose(tw.node_positions(), ref.node_positions(), atol=1e-9)
