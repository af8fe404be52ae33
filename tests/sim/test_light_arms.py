"""Net weight of either sign (issue 24, finding 2; docs/physics.md Sec. 8): an arm lighter than
the fluid around it weighs ``(rho - rho_f) A g < 0`` per length, so it bends *up*. The
independent reference is an exact symmetry: the same arm in air under reversed gravity
``-g`` carries the same distributed load ``|rho - rho_f| A (-g)`` (and the same mass, for the
twin), so every stage must give it the same shape."""

import dataclasses

import numpy as np
import pytest

from tests.conftest import ROOT
from twin.analysis.reach import reach_cloud
from twin.control.loaded import solve_loaded
from twin.model.rod import equilibrium, gravity_number, loads_for_gravity_number
from twin.sim import Twin, TwinParams, settle
from twin.spec.loads import Loads
from twin.spec.scenario import load_scenario

GAMMA = np.array([-1.0, -0.5, -2.0])


def light_and_mirror(arm, G=3.0, g=(0.0, -1.0, 0.0)):
    """A buoyant arm (density ``rho``, fluid ``2 rho``: net density ``-rho``, gravity number
    ``-G``) and its mirror: density ``rho`` in air under ``-g``: the same load on every
    length, the same mass."""
    rho = loads_for_gravity_number(arm, G).density
    light = Loads(density=rho, fluid_density=2 * rho, gravity=g)
    mirror = Loads(density=rho, gravity=tuple(-x for x in g))
    return light, mirror


def test_buoyant_statics_bend_up_like_reversed_gravity(arms):
    arm = arms["fig2b"]
    light, mirror = light_and_mirror(arm)
    assert gravity_number(arm, light) == pytest.approx(-gravity_number(arm, mirror), rel=1e-12)
    assert gravity_number(arm, light) == pytest.approx(-3.0, rel=1e-12)
    a, b = equilibrium(arm, GAMMA, light), equilibrium(arm, GAMMA, mirror)
    # n(Z) = W(Z) g is the same product in both: the same Newton iterates to rounding
    assert np.max(np.abs(a.r - b.r)) / arm.length < 1e-12
    straight = equilibrium(arm, np.zeros(3), light)
    assert straight.r[-1, 1] > 0.05 * arm.length  # it floats up, against gravity


def test_buoyant_twin_settles_like_reversed_gravity_and_its_statics(arms):
    arm = arms["fig2b"]
    light, mirror = light_and_mirror(arm)
    tips = []
    for ld in (light, mirror):
        res = settle(Twin(arm, TwinParams(n_segments=20, loads=ld), GAMMA), GAMMA)
        assert res.settled
        tips.append(res.tip)
    # the same forces on the same masses: equal up to the settle tolerance (1e-6 L, twice)
    assert np.linalg.norm(tips[0] - tips[1]) / arm.length < 2e-6
    st = equilibrium(arm, GAMMA, light)
    # twin vs statics as for a heavy arm at |G| (test_twin.test_gravity_matches_statics)
    assert np.linalg.norm(tips[0] - st.r[-1]) / arm.length < 2e-3


def test_plan_under_loads_for_a_buoyant_arm(arms):
    """``solve --under-loads`` of a buoyant arm: the same answer as for its mirror."""
    sc = load_scenario(ROOT / "models" / "scenarios" / "fig2b.toml")
    light, mirror = light_and_mirror(sc.arm, G=1.0)
    res = [solve_loaded(dataclasses.replace(sc, loads=ld)) for ld in (light, mirror)]
    assert res[0].gamma is not None and res[1].gamma is not None
    assert np.max(np.abs(np.asarray(res[0].gamma) - np.asarray(res[1].gamma))) < 1e-8
    assert res[0].reached == res[1].reached


def test_loaded_reach_cloud_of_a_buoyant_arm(arms):
    arm = arms["fig2b"]
    light, mirror = light_and_mirror(arm)
    clouds = [reach_cloud(arm, 16, seed=3, loads=ld) for ld in (light, mirror)]
    assert clouds[0].failed == clouds[1].failed == 0
    np.testing.assert_allclose(clouds[0].tip, clouds[1].tip, rtol=0, atol=1e-12 * arm.length)


@pytest.mark.parametrize("G", [-3.0, 3.0])
def test_sweep_keeps_the_sign_of_the_net_weight(arms, G):
    from twin.analysis.sweep import gravity_loads
    arm = arms["fig2b"]
    light, _ = light_and_mirror(arm)
    base = light if G < 0 else Loads(density=light.density, gravity=(0.0, -1.0, 0.0))
    scaled = gravity_loads(arm, 5.0, base)
    assert gravity_number(arm, scaled) == pytest.approx(np.sign(G) * 5.0, rel=1e-12)
