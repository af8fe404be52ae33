"""Fluids act on free objects (issue 24, finding 3; docs/physics.md Sec. 10.1): buoyancy from
the object's volume and the drag of the arm's model, against hand computations: a sphere's
terminal speed from ``(rho - rho_f) V g = (1/2) rho_f C_D pi r^2 v^2 + 6 pi beta r v``, a
lighter sphere leaving the floor, a heavier one pressing on it with its net weight."""

import math

import numpy as np
import pytest

from tests.conftest import ARMS
from twin.sim import Twin, TwinParams
from twin.sim.build import OBJECT_DRAG
from twin.sim.objects import object_bodies, object_state
from twin.spec.arm import load_arm
from twin.spec.loads import Loads
from twin.spec.obstacles import FreeObject, HalfSpace, Sphere

R, RHO_F, BETA, G = 0.02, 1000.0, 1.0e-3, 9.81
V = 4.0 / 3.0 * math.pi * R**3


def water_twin(density, z0, floor=None):
    arm = load_arm(ARMS / "si_one_ring.toml")
    ball = FreeObject(shape=Sphere(center=(0.2, 0.0, z0), radius=R, name="ball"),
                      mass=density * V)
    loads = Loads(gravity=(0.0, 0.0, -G), fluid_density=RHO_F, fluid_viscosity=BETA)
    obstacles = () if floor is None else (HalfSpace(point=(0.0, 0.0, floor),
                                                    normal=(0.0, 0.0, 1.0), name="floor"),)
    return Twin(arm, TwinParams(n_segments=8, loads=loads, objects=(ball,),
                                obstacles=obstacles), np.zeros(3))


def terminal_speed(density):
    """The root of ``c2 v^2 + c1 v = (rho - rho_f) V g``."""
    c2 = 0.5 * RHO_F * OBJECT_DRAG["Sphere"] * math.pi * R**2
    c1 = 6 * math.pi * BETA * R
    w = (density - RHO_F) * V * G
    return (-c1 + math.sqrt(c1**2 + 4 * c2 * w)) / (2 * c2)


def test_terminal_sinking_speed_by_hand():
    tw = water_twin(1200.0, 0.0)
    v_hand = terminal_speed(1200.0)
    assert v_hand == pytest.approx(0.47, abs=0.01)  # the hand computation
    steps = math.ceil(3.0 / tw.timestep)  # ~10 relaxation times v_t / g_net
    tw.step(steps)
    v = object_state_velocity(tw)
    # the issue asks 5%; the model is this formula, so it holds to the approach (~1e-8)
    assert v[2] < 0 and abs(-v[2] / v_hand - 1) < 1e-3
    assert np.linalg.norm(v[:2]) < 1e-9  # straight down: no lift on a sphere


def object_state_velocity(tw):
    import mujoco

    ids = object_bodies(tw)
    out = np.zeros(6)
    mujoco.mj_objectVelocity(tw.model, tw.data, mujoco.mjtObj.mjOBJ_BODY, int(ids[0]), out, 0)
    return out[3:]


def test_lighter_object_leaves_the_floor_heavier_presses_with_its_net_weight():
    floor = -0.2
    light = water_twin(500.0, floor + R, floor)
    light.step(math.ceil(0.5 / light.timestep))
    z = object_state(light).position[0, 2]
    assert z > floor + R + 0.05  # it rose: buoyancy 0.328 N > weight 0.164 N
    heavy = water_twin(1200.0, floor + R, floor)
    heavy.step(math.ceil(1.0 / heavy.timestep))
    heavy.forward()
    f = object_state(heavy).contact_force[0]
    net = (1200.0 - RHO_F) * V * G  # 0.066 N, not its weight 0.394 N
    assert f[2] == pytest.approx(net, rel=1e-3)
