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
