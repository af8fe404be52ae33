"""The fast settle (issue 13): ``mj_setConst`` skipped where its constants cannot matter, and
the static warm start (twin.sim.constants, twin.sim.warm)."""

import dataclasses

import numpy as np
import pytest

from twin.model.section import section
from twin.sim import Twin, params_for_gravity_number, settle
from twin.sim.constants import constants_matter
from twin.sim.warm import static_equilibrium, static_force
from twin.spec.loads import Loads

GA, GB = np.zeros(3), np.array([-1.0, -0.5, -2.0])  # fig2b: straight, curved and twisted


def _trajectory(tw, gamma, **kw):
    qpos = []
    res = settle(tw, gamma, on_step=lambda t, k: qpos.append(t.data.qpos.copy()), **kw)
    return res, np.array(qpos)


def test_constants_matter_only_with_possible_constraints(arms):
    arm = arms["fig2b"]
    assert not constants_matter(Twin(arm, params_for_gravity_number(arm, 5.0,
                                                                    n_segments=6)).model)
    sphere = {"type": "sphere", "center": (0.0, -2.0, 6.0), "radius": 0.5}
    p = params_for_gravity_number(arm, 5.0, n_segments=6, obstacles=(sphere,))
    assert constants_matter(Twin(arm, p).model)


def test_skipped_set_const_is_bitwise_the_same_run(arms):
    """A twin compiled at GA and settled at GB without mj_setConst (its derived constants are
    GA's) steps bit for bit like one whose constants were recomputed at GB."""
    arm = arms["fig2b"]
    p = params_for_gravity_number(arm, 5.0, n_segments=10)
    fast, ref = Twin(arm, p, GA), Twin(arm, p, GA)
    res, traj = _trajectory(fast, GB)
    ref.reset(GB)  # the public reset recomputes the constants at GB
    # the constants do differ: the skipped call is not a no-op
    assert np.max(np.abs(fast.model.body_invweight0 - ref.model.body_invweight0)) > 1e-3
    res_ref, traj_ref = _trajectory(ref, GB, reset=False)
    assert res.settled and res.steps == res_ref.steps > 10
    assert np.array_equal(traj, traj_ref)
    assert np.array_equal(res.centerline, res_ref.centerline)


@pytest.mark.parametrize("loads", ["gravity", "tip_and_buoyancy", "gravity_20"])
def test_warm_start_settles_where_the_cold_start_does(arms, loads):
    """The warm start is the chain's own equilibrium: a few steps confirm rest, and the
    settled state agrees with the cold start's within the settle tolerance (the cold start at a
    100x tighter tolerance is the reference). At gravity number 20 the full Jacobi update
    overshoots and the half one converges (twin.sim.warm.RELAXATION)."""
    arm = arms["fig2b"]
    p = params_for_gravity_number(arm, 20.0 if loads == "gravity_20" else 5.0, n_segments=12)
    if loads == "tip_and_buoyancy":  # exercises the xfrc_applied part of the static force
        lo, EI, L = p.loads, float(section(arm).K[1]), arm.length
        F = EI / L**2  # loads of order one in the arm's bending scale
        p = dataclasses.replace(p, loads=Loads(
            gravity=lo.gravity, density=lo.density, fluid_density=0.3 * lo.density,
            tip_mass=0.3 * F / float(np.linalg.norm(lo.gravity)),
            tip_force=(0.5 * F, 0.0, -0.2 * F), tip_moment=(0.0, 0.3 * F * L, 0.0)))
    tw = Twin(arm, p)
    tol, L = 1e-6, arm.length
    ref = settle(tw, GB, tol=tol / 100)
    cold = settle(tw, GB, tol=tol)
    warm = settle(tw, GB, tol=tol, warm_start=True)
    assert ref.settled and cold.settled and warm.settled
    assert warm.warm_iterations > 0 and cold.warm_iterations == 0
    assert warm.steps <= 6 < cold.steps  # 2 steps of history + patience 3 (+1 margin)
    # the settle's guarantee: within tol L of rest (module docstring of twin.sim.run)
    assert np.max(np.abs(warm.centerline - ref.centerline)) < tol * L
    assert np.max(np.abs(cold.centerline - ref.centerline)) < tol * L
    # a hook (which gets mj_forward after the warm start) does not change the run
    hooked, traj = _trajectory(tw, GB, tol=tol, warm_start=True)
    assert len(traj) == hooked.steps + 1 and np.array_equal(hooked.centerline, warm.centerline)
    # and the loads did bend the arm (the test is not trivial)
    rest = tw.rest.nodes
    assert np.max(np.abs(warm.centerline - rest)) > 1e3 * tol * L


def test_static_equilibrium_is_a_root_of_the_static_force(arms):
    arm = arms["fig3c"]  # two rings, ball_twist joints
    tw = Twin(arm, params_for_gravity_number(arm, 5.0, n_segments=8))
    tw.reset(np.array([-1.0, -0.5, -2.0, -3.0, 0.0, -1.0]))
    bodies = np.nonzero(np.any(tw.data.xfrc_applied != 0, axis=1))[0]
    f0 = np.max(np.abs(static_force(tw.model, tw.data, bodies)))
    it = static_equilibrium(tw)
    assert it is not None and 3 < it < 200
    f = np.max(np.abs(static_force(tw.model, tw.data, bodies)))
    assert f < 1e-9 * f0  # the update is below 1e-13 of the spring scale


def test_warm_start_falls_back_with_obstacles(arms):
    """With a possible contact the warm start is not used: the run is the cold one."""
    arm = arms["fig2b"]
    sphere = {"type": "sphere", "center": (0.0, -3.0, 6.0), "radius": 0.5}
    p = params_for_gravity_number(arm, 5.0, n_segments=8, obstacles=(sphere,))
    tw = Twin(arm, p)
    cold, warm = settle(tw, GB), settle(tw, GB, warm_start=True)
    assert warm.warm_iterations == 0
    assert warm.steps == cold.steps and np.array_equal(warm.centerline, cold.centerline)


def test_warm_start_never_rests_on_an_unstable_equilibrium():
    """A straight upright column past buckling (si_one_ring, gravity number 8.5; unstable by
    twin.loop.dynamic.equilibrium_stability, tests/loop/test_stability.py) is an exact
    equilibrium the Jacobi iteration converges onto from the straight start; the stability
    probe refuses it, so the warm settle is the cold one bit for bit. Hanging, the same column
    is stable and the warm start is taken, ending within the settle tolerance of the cold."""
    from tests.conftest import ROOT
    from twin.sim import TwinParams
    from twin.spec.arm import load_arm

    arm = load_arm(ROOT / "models" / "arms" / "si_one_ring.toml")
    for gravity, taken in (((0.0, 0.0, -9.81), False), ((0.0, 0.0, 9.81), True)):
        runs = []
        for warm in (False, True):
            tw = Twin(arm, TwinParams(n_segments=12, loads=Loads(gravity=gravity,
                                                                 density=arm.density)))
            runs.append(settle(tw, np.zeros(3), warm_start=warm))
        cold, warm = runs
        assert cold.settled and warm.settled
        assert (warm.warm_iterations > 0) == taken
        if taken:
            assert warm.steps < cold.steps
            assert np.linalg.norm(warm.tip - cold.tip) <= 1e-6 * arm.length
        else:
            assert warm.steps == cold.steps and np.array_equal(warm.tip, cold.tip)
