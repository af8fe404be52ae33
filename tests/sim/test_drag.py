"""Fluid drag on the twin ([loads] fluid_density, fluid_viscosity; docs/physics.md Sec. 10):
MuJoCo's ellipsoid fluid model with the twin's coefficients, checked against the formulas of
MuJoCo's manual by hand, the terminal sinking speed of a body, and the rule that a fluid changes
no quasi-static answer and counts buoyancy once."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from twin.errors import SpecError
from twin.model.rod import loads_for_gravity_number
from twin.sim import Twin, TwinParams, settle
from twin.sim.build import CYLINDER_DRAG, fluid_coefficients
from twin.spec.loads import Loads

RHO, RHO_F, MU = 1080.0, 998.0, 1.0e-3  # silicone, fresh water, water's viscosity (SI)
R, LSEG = 0.015, 0.0075  # a segment of si_one_ring at N = 40 (m)


def capsule(rho_f=RHO_F, mu=MU, gravity=(0.0, 0.0, 0.0)):
    """A free capsule of the twin's segment (axis along x: its ellipsoid is (l/2 + r, r, r))."""
    spec = mujoco.MjSpec()
    spec.option.density, spec.option.viscosity = rho_f, mu
    spec.option.gravity = gravity
    spec.option.timestep = 1e-3
    body = spec.worldbody.add_body(name="b")
    body.add_freejoint()
    g = body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[R, LSEG / 2, 0],
                      quat=[math.cos(math.pi / 4), 0, math.sin(math.pi / 4), 0], density=RHO)
    g.fluid_ellipsoid = 1.0
    g.fluid_coefs = fluid_coefficients(R, LSEG)
    m = spec.compile()
    return m, mujoco.MjData(m)


def hand_force(v, along_axis: bool):
    """MuJoCo's manual, Ellipsoid model: f = -rho [C_blunt A_proj + C_slender (A_max - A_proj)]
    |v| v - 6 pi r_D beta v, with C_slender = 0; A_proj = pi r (l/2 + r) across the axis and
    pi r^2 along it; r_D the mean semi-axis."""
    c_blunt = fluid_coefficients(R, LSEG)[0]
    a = math.pi * R * R if along_axis else math.pi * R * (LSEG / 2 + R)
    r_d = (2 * R + LSEG / 2 + R) / 3
    return -(RHO_F * c_blunt * a * abs(v) * v + 6 * math.pi * r_d * MU * v)


@pytest.mark.parametrize("axis,along", [(0, True), (1, False), (2, False)])
def test_translation_drag_matches_the_manual(axis, along):
    """Constant translation: MuJoCo's qfrc_fluid is the manual's formula (to rounding)."""
    m, d = capsule()
    for v in (0.05, -0.3):
        d.qvel[:] = 0.0
        d.qvel[axis] = v
        mujoco.mj_forward(m, d)
        want = np.zeros(3)
        want[axis] = hand_force(v, along)
        np.testing.assert_allclose(d.qfrc_fluid[:3], want, rtol=1e-10, atol=1e-15)
        assert np.all(np.abs(d.qfrc_fluid[3:]) < 1e-15)  # no torque in pure translation


def test_cross_flow_drag_per_length_is_a_cylinders():
    """The calibration (10.2): cross-flow drag per unit length rho_f C_D r v^2 (+ Stokes)."""
    v = 0.2
    per_length = -hand_force(v, along_axis=False) / LSEG
    stokes = 6 * math.pi * (3 * R + LSEG / 2) / 3 * MU * v / LSEG
    assert per_length - stokes == pytest.approx(RHO_F * CYLINDER_DRAG * R * v * v, rel=1e-12)


def test_terminal_sinking_speed():
    """A segment sinking across its axis under its net weight (buoyancy applied as the twin
    does, -rho_f/rho of its weight) reaches the speed where the net weight balances the drag:
    c2 v^2 + c1 v = (1 - rho_f / rho) m g. Semi-implicit Euler's steady state is exact, so the
    tolerance is the approach to it: after 40 relaxation times e^-40 of the start is left."""
    g = 9.81
    m, d = capsule(gravity=(0.0, 0.0, -g))
    mass = float(m.body_mass[1])
    assert mass == pytest.approx(RHO * math.pi * R * R * (LSEG + 4 * R / 3), rel=1e-12)
    d.xfrc_applied[1, 2] = RHO_F / RHO * mass * g  # buoyancy
    c_blunt = fluid_coefficients(R, LSEG)[0]
    c2 = RHO_F * c_blunt * math.pi * R * (LSEG / 2 + R)
    c1 = 6 * math.pi * (3 * R + LSEG / 2) / 3 * MU
    w = (1 - RHO_F / RHO) * mass * g
    v_t = (-c1 + math.sqrt(c1 * c1 + 4 * c2 * w)) / (2 * c2)
    relax = mass / (2 * c2 * v_t + c1)  # linearised relaxation time near v_t
    steps = int(40 * relax / m.opt.timestep) + 1
    for _ in range(steps):
        mujoco.mj_step(m, d)
    assert -d.qvel[2] == pytest.approx(v_t, rel=1e-6)
    assert np.all(np.abs(d.qvel[[0, 1, 3, 4, 5]]) < 1e-12)


def test_no_fluid_forces_at_rest_so_buoyancy_is_counted_once():
    """MuJoCo's fluid model adds no buoyancy (a body at rest feels no fluid force): the
    twin's own buoyancy is the only one, as in the statics."""
    m, d = capsule(gravity=(0.0, 0.0, -9.81))
    mujoco.mj_forward(m, d)
    assert np.all(d.qfrc_fluid == 0.0)


def _water_twin(arms, viscosity, drag=True):
    arm = arms["fig2b"]
    dry = loads_for_gravity_number(arm, 1.0, (0.0, -1.0, 0.0))
    loads = dataclasses.replace(dry, fluid_density=dry.density / 2, fluid_viscosity=viscosity)
    tw = Twin(arm, TwinParams(n_segments=10, loads=loads))
    if not drag:
        tw.model.opt.density = tw.model.opt.viscosity = 0.0
    return tw


def test_fluid_changes_no_settled_state(arms):
    """Quasi-static answers do not depend on the fluid's drag: the settled tip with drag off,
    with drag and with viscous fluids agree within a few settle tolerances (the settle test is
    a speed test: an overdamped arm creeps, and stops counting as moving a little earlier). At
    viscosity 2e-4 a segment's Stokes relaxation time m / (6 pi r_D beta) is ~0.01 tau1: the
    chain is heavily overdamped (584 settle steps instead of 25; measured tip shift 4.6e-5 L),
    and the 'discrete' integrator stays stable at the statics timestep tau1 / 2.
    """
    gamma = np.array([-1.0, -0.5, -2.0])
    tips = []
    for visc, drag in ((0.0, False), (0.0, True), (1e-5, True), (2e-4, True)):
        tw = _water_twin(arms, visc, drag)
        res = settle(tw, gamma)
        assert res.settled
        tips.append(tw.tip_position())
    L = arms["fig2b"].length
    tol = 1e-4  # TwinSettings.settle_speed
    for t in tips[1:]:
        assert np.linalg.norm(t - tips[0]) / L < 5 * tol
    tw = _water_twin(arms, 1e-3)
    mujoco.mj_forward(tw.model, tw.data)
    assert np.all(tw.data.qfrc_fluid == 0.0)  # at rest: no fluid force in the twin either


def test_fluid_viscosity_is_checked():
    with pytest.raises(SpecError, match="fluid_viscosity"):
        Loads(fluid_viscosity=-1e-3)
    assert not Loads(fluid_density=0.0).fluid and Loads(fluid_viscosity=1e-3).fluid
    assert dataclasses.replace(Loads(), fluid_viscosity=2.0).scaled(0.5).fluid_viscosity == 2.0


def _cantilever_modes(n, x):
    """The first ``n`` clamped-free Euler-Bernoulli modes on ``x in [0, 1]``, unit L2 norm."""
    out, betas = [], np.array([1.8751040687, 4.6940911330, 7.8547574382][:n])
    for b in betas:
        s = (math.cosh(b) + math.cos(b)) / (math.sinh(b) + math.sin(b))
        p = np.cosh(b * x) - np.cos(b * x) - s * (np.sinh(b * x) - np.sin(b * x))
        out.append(p / math.sqrt(np.trapezoid(p * p, x)))
    return betas, np.array(out)


def test_bent_arm_released_in_water_decays_like_an_independent_integration():
    """si_one_ring in water (no gravity: buoyancy and weight out of the way), released from
    its static deflection under a tip force (2% and 5% of L), with its retardation time:
    the twin's tip peaks over 2.5 periods match a 3-mode Galerkin integration of the
    Euler-Bernoulli cantilever with Kelvin-Voigt damping, the cylinder's quadratic drag
    rho_f C_D r |w_t| w_t and slender-body Stokes drag per length (scipy, tight tolerances)
    within 3%
    (measured <= 1.1%: the twin's N = 20 frequency is 0.35% low). Drag matters here: without
    it the peaks are ~50% higher after 2.5 periods. (Before the tip body had a zero-coefficient
    fluid geom, MuJoCo's inertia-box model dragged it too: 20% more drag, 8% off here.)"""
    from scipy.integrate import solve_ivp

    from twin.model.section import section
    from twin.sim.params import physical_params
    from twin.spec.arm import load_arm

    arm = load_arm("models/arms/si_one_ring.toml")
    n, L, r = 20, arm.length, arm.outer_radius
    K1, rho_a = float(section(arm).K[1]), arm.density * section(arm).area
    w1 = 1.8751040687**2 * math.sqrt(K1 / (rho_a * L**4))
    x = np.linspace(0, 1, 801)
    betas, P = _cantilever_modes(3, x)
    w = betas**2 * math.sqrt(K1 / (rho_a * L**4))
    # the twin's linear drag per length: slender-body theory's (10.5), at every N
    stokes = 4 * math.pi * MU / (math.log(L / r) + 0.5)
    for amp in (0.02, 0.05):
        loads = Loads(tip_force=(amp * 3 * K1 / L**2, 0, 0), density=arm.density,
                      fluid_density=RHO_F, fluid_viscosity=MU)
        static = Twin(arm, TwinParams(n_segments=n, loads=loads))
        assert settle(static, np.zeros(3), tol=1e-9, max_steps=20000).settled
        tw = Twin(arm, physical_params(arm, TwinParams(n_segments=n, loads=loads)))
        tw.data.qpos[:] = static.data.qpos
        tw.data.xfrc_applied[:] = 0.0
        tw.forward()
        ts, xs = [0.0], [tw.tip_position()[0]]
        while tw.time < 2.75 * 2 * math.pi / w1:
            tw.step()
            ts.append(tw.time)
            xs.append(tw.tip_position()[0])
        ts, xs = np.array(ts), np.array(xs)

        def rhs(t, y):
            v = y[3:]
            wt = v @ P
            q = np.trapezoid(P * -(RHO_F * CYLINDER_DRAG * r * np.abs(wt) * wt + stokes * wt),
                             x, axis=1) / rho_a
            return np.concatenate([v, -w**2 * y[:3] - arm.retardation_time * w**2 * v + q])

        q0 = np.trapezoid(P * xs[0] * (3 * x**2 - x**3) / 2, x, axis=1)  # the static shape
        sol = solve_ivp(rhs, (0, ts[-1]), np.concatenate([q0, np.zeros(3)]), t_eval=ts,
                        rtol=1e-9, atol=1e-14)
        tip = P[:, -1] @ sol.y[:3]
        half = math.pi / w1
        for k in range(1, 6):  # the extremum of each half period
            sel = (ts > (k - 0.5) * half) & (ts < (k + 0.5) * half)
            assert np.max(np.abs(xs[sel])) == pytest.approx(np.max(np.abs(tip[sel])), rel=0.03)
        zeta1 = w1 * arm.retardation_time / 2
        kelvin_voigt_only = xs[0] * math.exp(-5 * math.pi * zeta1)  # 2.5 periods, no drag
        assert np.max(np.abs(xs[ts > 4.5 * half])) < 0.8 * kelvin_voigt_only


@pytest.mark.parametrize("N", [20, 40, 80])
def test_linear_drag_per_length_is_slender_body_theory_at_every_N(N):
    """The arm turned rigidly about its clamp at a tiny rate omega (normal velocity omega z)
    in a viscous fluid without density (Stokes drag alone): the fluid's moment about the
    clamp is ``c_n omega L^3 / 3`` with slender-body theory's ``c_n = 4 pi beta / (ln(L/R0)
    + 1/2)`` (docs/physics.md (10.5)), within the chain's sum over segments (1/N^2) and the tip
    sphere's own drag. It was 6x / 11x / 22x that at N = 20 / 40 / 80 (issue 24, finding 6)."""
    import mujoco

    from twin.sim.build import slender_body_drag
    from twin.spec.arm import load_arm

    arm = load_arm("models/arms/si_one_ring.toml")
    tw = Twin(arm, TwinParams(n_segments=N, loads=Loads(fluid_viscosity=MU)))
    m, d = tw.model, tw.data
    assert m.opt.density == 0
    omega = 1e-6
    d.qvel[:] = 0.0
    d.qvel[m.joint("bend0").dofadr[0]] = omega  # the clamp's ball joint, about x
    mujoco.mj_forward(m, d)
    moment = -float(d.qfrc_fluid[m.joint("bend0").dofadr[0]])
    L = arm.length
    expect = slender_body_drag(arm, MU) * omega * L**3 / 3
    assert moment == pytest.approx(expect, rel=0.02)  # measured +1.3% / +1.2% / +1.1%
