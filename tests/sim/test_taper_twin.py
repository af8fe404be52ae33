"""The MuJoCo twin of a tapered arm (docs/physics.md Sec. 5, docs/taper.md): local radii, masses
and stiffnesses along the rod, the unloaded intrinsic shape, and convergence to the loaded
statics."""

from pathlib import Path

import numpy as np
import pytest

from twin.model.kinematics import intrinsic_shape
from twin.model.rod import equilibrium, rod_fields
from twin.model.section import section
from twin.sim import Twin, TwinParams, build_spec, rest_configuration, settle
from twin.spec.arm import load_arm
from twin.spec.loads import Loads
from twin.spec.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
GAMMA = np.array([-1.0, -0.5, 0.0, 0.0, -0.8, -0.3])


@pytest.fixture(scope="module")
def trunk():
    return load_arm(ROOT / "models" / "arms" / "trunk.toml")


def test_rest_configuration_follows_the_local_section(trunk):
    N = 10
    rest = rest_configuration(trunk, GAMMA, N)
    dZ = trunk.length / N
    mid = (np.arange(N) + 0.5) * dZ
    np.testing.assert_allclose(rest.radii, 0.5 * (1 - 0.06 * mid), rtol=1e-14)
    loc = section(trunk, rest.Z)
    cell = rest.zeta_nodes * dZ * np.r_[0.5, np.ones(N - 1), 0.5]
    np.testing.assert_allclose(rest.stiffness, loc.K / cell[:, None], rtol=1e-14)
    np.testing.assert_allclose(rest.area_scale, (1 - 0.06 * mid) ** 2, rtol=1e-14)
    np.testing.assert_allclose(rest.polar_scale, (1 - 0.06 * mid) ** 4, rtol=1e-14)
    model = build_spec(trunk, TwinParams(n_segments=N, loads=Loads(density=2.0)), GAMMA).compile()
    seg = [model.body(f"seg{k}").id for k in range(N)]
    mass = np.sum(model.body_mass[seg]) + model.body("tip").mass[0]
    # midpoint rule for rho int A(Z) dZ, A(Z) = pi R0(Z)^2 (filled)
    np.testing.assert_allclose(mass, 2.0 * np.pi * 0.25 * np.sum((1 - 0.06 * mid) ** 2) * dZ)
    np.testing.assert_allclose([model.geom(f"seg{k}").size[0] for k in range(N)], rest.radii)


def test_unloaded_tapered_twin_reproduces_intrinsic_shape(trunk):
    tw = Twin(trunk, TwinParams(n_segments=20), GAMMA)
    tw.forward()
    Z = np.linspace(0, trunk.length, 21)
    ref = intrinsic_shape(trunk, GAMMA, Z)
    np.testing.assert_allclose(tw.node_positions(), ref.r, atol=1e-9 * trunk.length)
    np.testing.assert_allclose(tw.tip_frame(), ref.D[-1], atol=1e-9)


def test_rod_fields_vary_along_the_arm(trunk):
    f = rod_fields(trunk, GAMMA, Loads(density=1.0))
    Z = np.array([0.0, 5.0, 10.0])
    np.testing.assert_allclose(f.weight(Z), np.pi * (0.5 * (1 - 0.06 * Z)) ** 2)
    np.testing.assert_allclose(f.stiffness(Z)[:, 1], np.pi * (0.5 * (1 - 0.06 * Z)) ** 4 / 4)
    assert f.zeta_hat(Z).shape == (3,) and f.u_hat(Z).shape == (3, 3)


def test_tapered_twin_matches_statics_under_gravity(trunk):
    loads = Loads(density=1.0, gravity=(-2e-4, 0.0, 0.0))  # gravity number 3.2 at the base
    ref = equilibrium(trunk, GAMMA, loads, n_steps=200)
    errs = []
    for N in (20, 40):
        res = settle(Twin(trunk, TwinParams(n_segments=N, loads=loads)), GAMMA, tol=1e-8)
        assert res.settled
        errs.append(np.linalg.norm(res.tip - ref.r[-1]) / trunk.length)
    assert errs[1] <= 2e-3  # the brief's bound; measured 5.3e-5 L
    assert errs[1] <= 1.5e-4
    assert errs[0] / errs[1] > 3.0  # second order (measured 4.06)
    unloaded = intrinsic_shape(trunk, GAMMA, [0, trunk.length]).r[-1]
    assert np.linalg.norm(res.tip - unloaded) > 100 * errs[1] * trunk.length


def test_trunk_scenario_target_is_the_intrinsic_tip_of_its_activation():
    sc = load_scenario(ROOT / "models" / "scenarios" / "trunk.toml")
    assert sc.arm.tapered and sc.twin.segments == 40
    tip = intrinsic_shape(sc.arm, GAMMA, [0, sc.arm.length]).tip
    np.testing.assert_allclose(tip, sc.objective.terms[0].target, atol=1e-9)
