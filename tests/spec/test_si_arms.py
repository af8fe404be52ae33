"""The SI arm library (models/arms/si_*.toml, models/scenarios/si_*.toml, docs/si_arms.md):
every arm and scenario loads, their gravity numbers match the doc, and an SI arm is the same
arm as its nondimensional (L = 10, E = 1) copy with the same gravity number."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from twin.model.kinematics import intrinsic_shape
from twin.model.rod import equilibrium, gravity_number, loads_for_gravity_number
from twin.spec.arm import load_arm
from twin.spec.loads import Loads
from twin.spec.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
ARMS = ROOT / "models" / "arms"
SCENARIOS = ROOT / "models" / "scenarios"

SI_ARMS = ("si_one_ring", "si_two_ring", "si_octopus_taper")

#: Gravity numbers as written in docs/si_arms.md (hard-coded here on purpose: the doc is not
#: parsed; update both together).
DOC_GRAVITY_NUMBERS = {
    "si_one_ring_air": 8.48,
    "si_one_ring_water": 0.644,  # buoyancy: (1080 - 998) / 1080 of the weight in air
    "si_two_ring_air": 4.91,
    "si_octopus_air": 36.0,
    "si_two_ring_water": 0.372,  # (1080 - 998) / 1080 of 4.91
    "si_octopus_water": 2.42,  # (1070 - 998) / 1070 of 36.0
}


@pytest.mark.parametrize("name", SI_ARMS)
def test_si_arm_loads(name):
    arm = load_arm(ARMS / f"{name}.toml")
    assert arm.units == "SI"
    assert arm.density is not None and 1000.0 < arm.density < 1200.0
    assert all(1e4 < ring.young < 1e7 for ring in arm.rings)  # pascals, silicone rubber
    shape = intrinsic_shape(arm, np.full(arm.n_gamma, -0.3))
    assert np.all(shape.zeta_hat > 0)


@pytest.mark.parametrize("name", sorted(DOC_GRAVITY_NUMBERS))
def test_si_scenario_gravity_number_matches_doc(name):
    sc = load_scenario(SCENARIOS / f"{name}.toml")
    assert sc.arm.units == "SI"
    assert sc.loads.density == sc.arm.density  # density taken from the arm
    G = gravity_number(sc.arm, sc.loads)
    assert float(f"{G:.3g}") == pytest.approx(DOC_GRAVITY_NUMBERS[name], rel=1e-12)


def _nondimensional(arm):
    """The same arm in the paper's units: lengths times 10 / L (so L = 10), moduli over E."""
    s = 10.0 / arm.length
    E0 = arm.rings[0].young

    def scale(x):
        return None if x is None else x * s

    rings = tuple(dataclasses.replace(
        r, inner_radius=r.inner_radius * s, outer_radius=r.outer_radius * s,
        inner_radius_tip=scale(r.inner_radius_tip), outer_radius_tip=scale(r.outer_radius_tip),
        young=r.young / E0) for r in arm.rings)
    return dataclasses.replace(arm, length=10.0, rings=rings, density=None,
                               units="nondimensional"), s


def test_si_one_ring_equals_its_nondimensional_copy():
    arm = load_arm(ARMS / "si_one_ring.toml")
    nd, s = _nondimensional(arm)
    assert nd.length == pytest.approx(10.0) and nd.rings[0].young == 1.0
    gamma = np.array([-2.0, -0.5, -0.3])

    # intrinsic shape: r(Z) / L at the same activation and the same Z / L
    Z = np.linspace(0.0, arm.length, 21)
    r_si = intrinsic_shape(arm, gamma, Z).r / arm.length
    r_nd = intrinsic_shape(nd, gamma, Z * s).r / nd.length
    np.testing.assert_allclose(r_nd, r_si, rtol=0, atol=1e-12)

    # loaded statics at the same gravity number (arm upright, gravity along -z)
    loads_si = Loads(gravity=(0.0, 0.0, -9.81), density=arm.density)
    G = gravity_number(arm, loads_si)
    loads_nd = loads_for_gravity_number(nd, G, direction=(0.0, 0.0, -1.0))
    assert gravity_number(nd, loads_nd) == pytest.approx(G, rel=1e-12)
    tip_si = equilibrium(arm, gamma, loads_si).r[-1] / arm.length
    tip_nd = equilibrium(nd, gamma, loads_nd).r[-1] / nd.length
    # 1e-8: both solves stop at the statics' Newton tolerance (defects below 1e-10, in each
    # arm's own units), not at round-off, so the two tips agree only to that level
    np.testing.assert_allclose(tip_nd, tip_si, rtol=0, atol=1e-8)
    assert np.linalg.norm(tip_si - intrinsic_shape(arm, gamma).tip / arm.length) > 0.05  # sags


@pytest.mark.parametrize("orientation,gravity", [("hanging", (0.0, 0.0, 9.81)),
                                                 ("sideways", (-9.81, 0.0, 0.0)),
                                                 ("upright", (0.0, 0.0, -9.81))])
def test_heavy_arm_converges_to_the_stable_equilibrium_or_says_why_not(orientation, gravity):
    """si_octopus_taper in air, G = 36 (issue 14 item 5), hanging down, sideways and pointing
    up: the loaded statics and the twin (N = 16) agree on a stable equilibrium (to the twin's
    discretisation: measured 0, 4e-4 and 1.4e-3 L at N = 20), except where the start is
    past buckling: the straight upright column at zero activation, which the statics leave for
    a buckled neighbour and say so, and on which the twin, perfectly symmetric, comes to rest:
    the linearised transition then has growing modes (equilibrium_stability), so it is not
    reported as a stable rest."""
    from twin.loop.dynamic import equilibrium_stability
    from twin.sim import Twin, TwinParams, settle

    arm = load_arm(ARMS / "si_octopus_taper.toml")
    loads = Loads(gravity=gravity, density=arm.density)
    assert gravity_number(arm, loads) == pytest.approx(36.0, abs=0.01)
    for gamma in (np.zeros(3), np.array([-0.045, 0.0, -0.012])):
        st = equilibrium(arm, gamma, loads)
        assert st.stable and st.unstable_modes == 0
        tw = Twin(arm, TwinParams(n_segments=16, loads=loads))
        assert settle(tw, gamma).settled
        stab = equilibrium_stability(tw)
        gap = np.linalg.norm(st.r[-1] - tw.tip_position()) / arm.length
        if orientation == "upright" and not gamma.any():
            assert st.left_unstable_branch and "unstable" in st.note  # the statics say why
            assert not stab.stable and stab.growing_modes >= 1  # the twin's rest is flagged
            assert tw.tip_position()[2] > 0.95 * arm.length  # the straight column
            assert gap > 1.0  # the statics' buckled neighbour is far from it
        else:
            assert stab.stable and gap < 3e-3
