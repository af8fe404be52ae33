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
