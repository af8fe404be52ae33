"""Every settle is judged for what "it stopped moving" cannot see (issue 24, findings 1 and 5;
twin.loop.rest_checks): a pose inside or through an obstacle is ``penetrated``, a rest past
Greenhill's buckling load is ``unstable_equilibrium`` and names the statics' stable neighbour.
References: the exact signed distance of a sphere by hand, Greenhill's critical gravity number
7.837 of the upright column, and the heavy SI arm resting on a prop the way the statics say a
propped arm rests (above it, touching it)."""

import dataclasses

import numpy as np
import pytest

from tests.conftest import ARMS, ROOT
from twin.loop import simulate
from twin.loop.rest_checks import PENETRATION_LIMIT, penetration
from twin.model.rod import loads_for_gravity_number
from twin.sim import Twin, TwinParams
from twin.sim.params import FALL_PER_STEP, resolved
from twin.spec.arm import load_arm
from twin.spec.loads import Loads
from twin.spec.obstacles import Cylinder, Sphere
from twin.spec.scenario import load_scenario


def test_penetration_depth_and_arc_length_by_hand(arms):
    """The straight arm (its intrinsic pose at gamma = 0) along +z through a sphere of radius
    ``r`` centred ``d`` off the axis at ``Z = Zc``: the surface is ``R0 - (d - r)`` deep at
    ``Z = Zc``: exactly at a sample, else within half the sample spacing (1/8 segment; the
    distance is 1-Lipschitz)."""
    arm = arms["fig2a"]
    tw = Twin(arm, TwinParams(n_segments=20), np.zeros(3))
    R0 = arm.outer_radius
    r, d, spacing = 0.5, 0.7, arm.length / 20 / 8
    for Zc in (6.125, 6.1):  # a sample point, and between two
        ball = Sphere(center=(d, 0.0, Zc), radius=r, name="ball")
        pen = penetration(tw, [ball])
        assert pen is not None and pen.obstacle == "ball" and not pen.passed_through
        exact = Zc == 6.125
        assert pen.depth == pytest.approx(R0 - (d - r), abs=1e-12 if exact else spacing / 2)
        assert abs(pen.Z - Zc) <= (1e-12 if exact else spacing / 2)
    # a surface within the contact model's penetration is a rest, not a failure
    touching = Sphere(center=(R0 + r - 0.5 * PENETRATION_LIMIT * R0, 0.0, Zc), radius=r)
    assert penetration(tw, [touching]) is None


def column(G):
    sc = load_scenario(ROOT / "models" / "scenarios" / "fig2b.toml")
    loads = loads_for_gravity_number(sc.arm, G, (0.0, 0.0, -1.0))
    return dataclasses.replace(sc, loads=loads)


@pytest.mark.parametrize("G, verdict", [(5.0, "settled"), (12.0, "unstable_equilibrium")])
def test_simulate_judges_the_stability_of_its_rest(G, verdict):
    """A perfect column upright: straight is its rest below Greenhill's 7.837 and an unstable
    one above; the statics find the buckled neighbour there and the verdict names it."""
    res = simulate(column(G), np.zeros(3), segments=20)
    assert res.settled  # it did stop moving, straight, in both cases
    assert np.linalg.norm(res.settle.tip[:2]) < 1e-6 * 10
    assert res.verdict == verdict and res.ok == (verdict == "settled")
    assert res.stability is not None and res.stability.stable == (G < 7.837)
    if verdict != "settled":
        assert res.statics_stable and "stable neighbour" in res.verdict_cause
        gap = np.linalg.norm(res.tip_statics - res.settle.tip) / 10
        assert gap > 0.5  # the buckled neighbour is far from the straight column
        assert f"{gap:.3g} L" in res.verdict_cause
        assert res.to_dict()["verdict"] == "unstable_equilibrium"


@pytest.mark.parametrize("G, stable", [(5.0, True), (12.0, False)])
def test_a_buoyant_column_is_judged_like_a_heavy_one(G, stable):
    """A light arm pointing along gravity in a denser fluid is pushed back onto its clamp:
    Greenhill's column again (the buoyancy enters the cheap stiffness test as scaled gravity,
    rest_checks.rest_stability)."""
    sc = column(G)
    rho = sc.loads.density
    loads = dataclasses.replace(sc.loads, fluid_density=2 * rho, gravity=(0.0, 0.0, 1.0))
    res = simulate(dataclasses.replace(sc, loads=loads), np.zeros(3), segments=20)
    assert res.settled and res.stability.method == "stiffness"
    assert res.stability.stable == stable
    assert res.verdict == ("settled" if stable else "unstable_equilibrium")


def heavy_prop_scenario(radius=0.02, **twin):
    """Issue 24's repro: si_one_ring held sideways over a cylinder along x touching its
    underside at Z = 0.2 m (G = 8.5)."""
    sc = load_scenario(ROOT / "models" / "scenarios" / "si_one_ring_air.toml")
    prop = Cylinder(center=(0.0, -0.015 - radius, 0.2), axis=(1.0, 0.0, 0.0), radius=radius,
                    name="prop")
    return dataclasses.replace(sc, loads=Loads(gravity=(0.0, -9.81, 0.0)), obstacles=(prop,),
                               twin=dataclasses.replace(sc.twin, **twin))


def test_a_heavy_arm_stepping_through_a_prop_is_penetrated():
    """At the old default step (tau1 / 2) the arm steps through the prop and settles on the
    far side with no contact: that is ``penetrated``, naming the prop and where."""
    arm = load_arm(ARMS / "si_one_ring.toml")
    tau1 = resolved(arm, TwinParams(loads=Loads(gravity=(0.0, -9.81, 0.0))))["tau1"]
    res = simulate(heavy_prop_scenario(timestep=tau1 / 2), np.zeros(3), segments=40)
    assert res.settled and res.settle.contacts.count == 0
    assert res.verdict == "penetrated" and not res.ok
    assert res.penetration.obstacle == "prop" and res.penetration.passed_through
    assert abs(res.penetration.Z - 0.2) < 0.03  # where the prop crosses the arm
    assert "'prop'" in res.verdict_cause and "Z = 0." in res.verdict_cause


@pytest.mark.parametrize("radius", [0.02, 0.005])
def test_a_heavy_arm_rests_on_a_thin_prop_at_the_default_step(radius):
    """At the default step (one step's free fall FALL_PER_STEP R0) it rests on the prop:
    touching it, within the contact model's penetration, above it, and far above the free
    sag (tip y = -0.198 m)."""
    res = simulate(heavy_prop_scenario(radius), np.zeros(3), segments=20)
    assert 9.81 * res.timestep**2 == pytest.approx(FALL_PER_STEP * 0.015, rel=1e-12)
    assert res.verdict == "settled", res.verdict_cause
    c = res.settle.contacts
    assert c.count >= 1 and c.max_penetration < PENETRATION_LIMIT * 0.015
    assert -0.01 < res.settle.tip[1] < 0.0


def test_a_batch_pose_is_judged_like_the_twin(arms):
    """Monte Carlo in the twin judges each sample's settled centreline (batch settles return
    no twin): the arm's section radii stand for the capsules', the same verdict to the bit."""
    from twin.loop.rest_checks import pose_penetration

    arm = arms["fig3c"]
    tw = Twin(arm, TwinParams(n_segments=16), np.array([-1.0, 0.0, -2.0, 0.0, -1.0, 0.0]))
    x = tw.node_positions()
    ball = Sphere(center=tuple(x[9] + np.array([0.5, 0.0, 0.0])), radius=0.3, name="b")
    a, b = penetration(tw, [ball]), pose_penetration(arm, x, [ball])
    assert a is not None and a == b
    assert a.depth == pytest.approx(arm.outer_radius - 0.2, abs=1e-9)
