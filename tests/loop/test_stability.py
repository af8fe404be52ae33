"""The two stability tests of a settled twin (docs/physics.md (11.8)) agree: the tangent
stiffness ``K`` (Kelvin-Tait-Chetaev, conservative forces) and the eigenvalues of one step's
linearised transition, on a straight upright column past buckling (unstable: a degenerate pair
of buckling modes) and on the same arm hanging or bent sideways (stable)."""

import numpy as np
import pytest

from tests.conftest import ROOT
from twin.loop.dynamic import equilibrium_stability
from twin.sim import Twin, TwinParams, settle
from twin.spec.arm import load_arm
from twin.spec.loads import Loads

ARM = ROOT / "models" / "arms" / "si_one_ring.toml"


@pytest.mark.parametrize("gravity,gamma,stable", [
    ((0.0, 0.0, -9.81), (0.0, 0.0, 0.0), False),   # upright, straight: past buckling (G 8.5)
    ((0.0, 0.0, 9.81), (0.0, 0.0, 0.0), True),     # hanging
    ((-9.81, 0.0, 0.0), (-0.03, 0.0, -0.01), True),  # sideways, bent
])
def test_stiffness_and_transition_agree(gravity, gamma, stable):
    arm = load_arm(ARM)
    tw = Twin(arm, TwinParams(n_segments=12, loads=Loads(gravity=gravity, density=arm.density)))
    assert settle(tw, np.array(gamma)).settled
    assert tw.data.ncon == 0
    k = equilibrium_stability(tw, "stiffness")
    t = equilibrium_stability(tw, "transition")
    assert k.method == "stiffness" and equilibrium_stability(tw).method == "stiffness"
    assert k.stable == t.stable == stable
    assert k.growing_modes == t.growing_modes
    # undamped growth bounds the damped one (11.8); both are 1 at most when stable
    assert k.growth >= t.growth - 1e-6 if not stable else (k.growth <= 1.0 + 1e-9)


def test_a_floating_twin_is_judged_by_its_transition():
    # buoyancy is an applied force that K = d qfrc_inverse / dq does not see: the stiffness
    # test would judge the arm at its full weight (an upright si_one_ring at G 8.5 buckles;
    # in water its net G is 0.64 and it stands)
    arm = load_arm(ARM)
    loads = Loads(gravity=(0.0, 0.0, -9.81), density=arm.density, fluid_density=1000.0)
    tw = Twin(arm, TwinParams(n_segments=12, loads=loads))
    assert settle(tw, np.zeros(3)).settled
    s = equilibrium_stability(tw)
    assert s.method == "transition" and s.stable
    with pytest.raises(ValueError, match="applied forces"):
        equilibrium_stability(tw, "stiffness")


@pytest.mark.parametrize("gravity,gamma", [((0.0, 0.0, -9.81), (0.0, 0.0, 0.0)),
                                           ((-9.81, 0.0, 0.0), (-0.03, 0.0, -0.01))])
def test_tangent_stiffness_is_mujocos_inverse_dynamics_derivative(gravity, gamma):
    """``K`` from O(N) static-force differences (twin.sim.warm.tangent_stiffness) is MuJoCo's
    own ``d qfrc_inverse / dq`` (``mjd_inverseFD``, centred, the whole inverse dynamics) at a
    rest: both are central differences of the same forces (qacc ~ 0 at rest), so they agree to
    the differences' truncation and round-off, ~1e-10 of the largest entry; the state is left
    as it was."""
    import mujoco

    from twin.sim.warm import tangent_stiffness

    arm = load_arm(ARM)
    tw = Twin(arm, TwinParams(n_segments=12, loads=Loads(gravity=gravity, density=arm.density)))
    assert settle(tw, np.array(gamma)).settled
    m, d = tw.model, tw.data
    qpos = d.qpos.copy()
    K = tangent_stiffness(m, d)
    assert np.array_equal(d.qpos, qpos)
    ref = np.zeros((m.nv, m.nv))
    mujoco.mjd_inverseFD(m, d, 1e-6, 1, ref, None, None, None, None, None, None)
    scale = np.abs(ref).max()
    # mjd_inverseFD's matrices are transposed (row = the perturbed coordinate); K is symmetric
    # at an equilibrium to the same accuracy, so either orientation compares
    assert np.abs(K - ref.T).max() < 1e-7 * scale
    assert np.abs(K - K.T).max() < 1e-7 * scale
