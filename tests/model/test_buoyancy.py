"""Buoyancy of a surrounding fluid ([loads] fluid_density): the weight per length becomes
``(rho - fluid_density) A g`` in the statics and in the twin alike (docs/physics.md Sec. 8)."""

import dataclasses

import numpy as np
import pytest

from twin.errors import SpecError
from twin.model.kinematics import intrinsic_shape
from twin.model.rod import equilibrium, gravity_number, loads_for_gravity_number
from twin.sim import Twin, TwinParams, settle
from twin.spec.loads import Loads

GAMMA = np.array([-1.0, -0.5, -2.0])


@pytest.fixture
def heavy(arms):
    arm = arms["fig2b"]
    return arm, loads_for_gravity_number(arm, 3.0, (0.0, -1.0, 0.0))


def test_neutral_buoyancy_is_the_unloaded_shape(heavy):
    arm, loads = heavy
    neutral = dataclasses.replace(loads, fluid_density=loads.density)
    assert gravity_number(arm, neutral) == 0.0
    st = equilibrium(arm, GAMMA, neutral)
    Z = np.linspace(0.0, arm.length, len(st.r))
    # the statics' own RKMK4 grid against the closed form: its discretisation error
    ref = intrinsic_shape(arm, GAMMA, Z).r
    assert np.max(np.linalg.norm(st.r - ref, axis=1)) / arm.length < 1e-8


def test_half_buoyant_is_half_the_weight(heavy):
    arm, loads = heavy
    half = dataclasses.replace(loads, fluid_density=loads.density / 2)
    halved = dataclasses.replace(loads, gravity=tuple(0.5 * g for g in loads.gravity))
    assert gravity_number(arm, half) == pytest.approx(1.5, rel=1e-12)
    a, b = equilibrium(arm, GAMMA, half).r, equilibrium(arm, GAMMA, halved).r
    assert np.max(np.abs(a - b)) / arm.length < 1e-12  # the same equations, the same Newton


def test_twin_buoyancy_matches_the_weight_it_removes(heavy):
    """Half-buoyant twin against the twin at half gravity: the buoyancy forces stand for half
    the weight of every body, so the settled shapes agree to the settle tolerance; a neutrally
    buoyant twin settles at the intrinsic pose."""
    arm, loads = heavy
    half = dataclasses.replace(loads, fluid_density=loads.density / 2)
    halved = dataclasses.replace(loads, gravity=tuple(0.5 * g for g in loads.gravity))
    tips = []
    for ld in (half, halved):
        tw = Twin(arm, TwinParams(n_segments=20, loads=ld), GAMMA)
        res = settle(tw, GAMMA)
        assert res.settled
        tips.append(res.tip)
    assert np.linalg.norm(tips[0] - tips[1]) / arm.length < 1e-5  # settle tol 1e-6 L, twice
    neutral = dataclasses.replace(loads, fluid_density=loads.density)
    tw = Twin(arm, TwinParams(n_segments=20, loads=neutral), GAMMA)
    res = settle(tw, GAMMA)
    dry = Twin(arm, TwinParams(n_segments=20, loads=Loads(density=loads.density)), GAMMA)
    ref = settle(dry, GAMMA)
    assert res.settled and np.linalg.norm(res.tip - ref.tip) / arm.length < 1e-5


def test_fluid_density_is_checked():
    with pytest.raises(SpecError, match="fluid_density"):
        Loads(fluid_density=-1.0)


def test_a_payload_with_volume_is_buoyed_in_statics_and_twin():
    """A payload of mass m and volume V in a fluid of density rho_f weighs (m - rho_f V) g
    (docs/physics.md Sec. 10): the statics with it equal the statics with a payload of that
    net mass and no volume exactly (the same tip load), and the twin, whose payload keeps its
    inertia m and is buoyed by a force at the tip, settles to the same shape as the twin with
    the net mass (to its settle tolerance)."""
    from pathlib import Path

    from twin.spec.arm import load_arm

    arm = load_arm(Path(__file__).resolve().parents[2] / "models" / "arms" / "si_one_ring.toml")
    gamma = np.array([-0.05, 0.0, -0.02])
    g, rho_f, m, V = (-9.81, 0.0, 0.0), 998.0, 0.02, 1.0e-5
    wet = Loads(gravity=g, density=arm.density, fluid_density=rho_f, tip_mass=m, tip_volume=V)
    net = Loads(gravity=g, density=arm.density, fluid_density=rho_f, tip_mass=m - rho_f * V)
    assert wet.tip_net_mass == pytest.approx(m - rho_f * V, rel=1e-15)
    a, b = equilibrium(arm, gamma, wet), equilibrium(arm, gamma, net)
    assert np.max(np.abs(a.r - b.r)) <= 1e-12 * arm.length
    dry = equilibrium(arm, gamma, Loads(gravity=g, density=arm.density, fluid_density=rho_f,
                                        tip_mass=m))
    assert np.max(np.abs(dry.r - a.r)) > 1e-3 * arm.length  # the payload's buoyancy matters
    ta = settle(Twin(arm, TwinParams(n_segments=12, loads=wet)), gamma, tol=1e-10)
    tb = settle(Twin(arm, TwinParams(n_segments=12, loads=net)), gamma, tol=1e-10)
    assert ta.settled and tb.settled
    assert np.max(np.abs(ta.centerline - tb.centerline)) <= 1e-7 * arm.length
