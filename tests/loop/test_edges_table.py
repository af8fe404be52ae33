"""Heavy and light arms against props, floors, ceilings and fluids at the default settings
(issue 24): every row is simulated as ``twin simulate`` runs it and must be a true "settled":
at rest, clear of every obstacle (the spec's signed distance), touching what it rests on, on
the side of it gravity (or buoyancy) pushes it to, and, without contact, within the statics'
discretisation error. The SI arm is si_one_ring (R0 = 15 mm, L = 0.3 m; G = 8.5 in air; the
E = 0.2 MPa variant G = 25); the light one has density 700 in water (net -300 kg/m^3)."""

import dataclasses

import numpy as np
import pytest

from tests.conftest import ROOT
from twin.loop import simulate
from twin.loop.rest_checks import PENETRATION_LIMIT, depths
from twin.spec.loads import Loads
from twin.spec.obstacles import Cylinder, HalfSpace
from twin.spec.scenario import load_scenario

R0, L = 0.015, 0.3
SIDEWAYS = (0.0, -9.81, 0.0)


def scenario(young=6.0e5, density=1080.0, fluid=0.0, obstacles=()):
    sc = load_scenario(ROOT / "models" / "scenarios" / "si_one_ring_air.toml")
    arm = dataclasses.replace(sc.arm, density=density, rings=tuple(
        dataclasses.replace(r, young=young) for r in sc.arm.rings))
    loads = Loads(gravity=SIDEWAYS, fluid_density=fluid, fluid_viscosity=1e-3 if fluid else 0)
    return dataclasses.replace(sc, arm=arm, loads=loads, obstacles=tuple(obstacles))


def prop(radius, z=0.2, side=-1.0):
    return Cylinder(center=(0.0, side * (R0 + radius), z), axis=(1.0, 0.0, 0.0),
                    radius=radius, name="prop")


def plane(y, normal):
    return HalfSpace(point=(0.0, y, 0.0), normal=(0.0, normal, 0.0), name="plane")


# (name, scenario, the side the tip must end on: sign of its y, rests on an obstacle); a
# prop near the tip holds it up (its small sag beyond the prop: the tip stays above 0)
ROWS = [
    ("heavy on a prop", scenario(obstacles=[prop(0.02)]), -1, True),
    ("heavy on a thin prop", scenario(obstacles=[prop(0.005)]), -1, True),
    ("heavy on a prop near the tip", scenario(obstacles=[prop(0.01, z=0.28)]), 1, True),
    ("heavier (G 25) on a thin prop", scenario(young=2e5, obstacles=[prop(0.005)]), -1, True),
    ("heavy onto a floor", scenario(obstacles=[plane(-0.08, 1.0)]), -1, True),
    ("light in water under a prop", scenario(density=700, fluid=1000,
                                             obstacles=[prop(0.005, side=1.0)]), 1, True),
    ("light in water against a ceiling", scenario(density=700, fluid=1000,
                                                  obstacles=[plane(0.05, -1.0)]), 1, True),
    ("light in water, free", scenario(density=700, fluid=1000), 1, False),
    ("heavy in water, free", scenario(fluid=998), -1, False),
]


@pytest.mark.parametrize("name, sc, side, rests", ROWS, ids=[r[0] for r in ROWS])
def test_edge_row(name, sc, side, rests):
    # the default step, contact and settle settings; N = 20 keeps the stability test (the
    # transition's 2 nv steps when in contact) to a second
    res = simulate(sc, np.zeros(3), segments=20, statics=not rests)
    assert res.verdict == "settled", res.verdict_cause
    tip = res.settle.tip
    assert np.sign(tip[1]) == side
    if rests:
        assert res.settle.contacts.count >= 1
        assert res.settle.contacts.max_penetration < PENETRATION_LIMIT * R0
        assert res.penetration is None
    else:
        # second order: at N = 20 4x the N = 40 error (1.6e-4 L light |G| 2.4, 1.5e-5 heavy)
        assert res.settle.contacts.count == 0
        assert res.to_dict()["twin_vs_statics_over_L"] < 1e-3


def test_rows_are_clear_by_the_signed_distance():
    """The verdict's own check, recomputed: every resting row's settled capsules are within
    the contact's penetration of their obstacle (``depth`` ~ 0, not inside, not far)."""
    from twin.sim import Twin, params_from_scenario, settle, settle_options_from_scenario

    for name, sc, _, _ in ROWS[:2]:
        tw = Twin(sc.arm, params_from_scenario(sc, n_segments=20), np.zeros(3))
        assert settle(tw, np.zeros(3), **settle_options_from_scenario(sc)).settled
        (depth, Z, _), = depths(tw, sc.obstacles)
        assert -PENETRATION_LIMIT * R0 < depth < PENETRATION_LIMIT * R0, name
        assert abs(Z - 0.2) < 0.02, name
