"""Physical time (docs/physics.md Sec. 11): the free decay of a cantilever's first bending mode in
the twin at the material's Kelvin-Voigt retardation time has the Euler-Bernoulli frequency and
the Kelvin-Voigt damping ratio omega tau / 2."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest
from scipy.optimize import curve_fit

from twin.errors import SpecError
from twin.model.section import section
from twin.sim import Twin, TwinParams, settle
from twin.sim.params import axial_rate, physical_params, physical_timestep, time_scale
from twin.spec.arm import load_arm
from twin.spec.loads import Loads

N = 20


def _decay(arm, zeta1):
    """Release a cantilever from its static deflection under a small tip force (mode 1 holds
    ~97% of it) and fit a damped cosine to the tip after one period (the higher modes, damped
    omega_n / omega_1 times more, are gone by then)."""
    K1, mu, L = float(section(arm).K[1]), (arm.density or 1.0) * section(arm).area, arm.length
    w1 = 1.8751**2 * math.sqrt(K1 / (mu * L**4))  # Euler-Bernoulli cantilever, mode 1
    arm = dataclasses.replace(arm, retardation_time=2 * zeta1 / w1)
    loads = Loads(tip_force=(0.01 * 3 * K1 / L**2, 0.0, 0.0), density=arm.density)  # 0.01 L
    static = Twin(arm, TwinParams(n_segments=N, loads=loads))
    assert settle(static, np.zeros(arm.n_gamma), tol=1e-9, max_steps=20000).settled
    tw = Twin(arm, physical_params(arm, TwinParams(n_segments=N, loads=loads)))
    tw.data.qpos[:] = static.data.qpos
    tw.data.xfrc_applied[:] = 0.0  # release
    mujoco.mj_forward(tw.model, tw.data)
    T1 = 2 * math.pi / w1
    ts, xs = [0.0], [tw.tip_position()[0]]
    while tw.time < 6 * T1:
        tw.step()
        ts.append(tw.time)
        xs.append(tw.tip_position()[0])
    ts, xs = np.array(ts), np.array(xs)
    sel = ts > T1

    def f(t, a, z, w, ph):
        return a * np.exp(-z * w * t) * np.cos(w * math.sqrt(1 - z * z) * t + ph)

    p, _ = curve_fit(f, ts[sel], xs[sel], p0=[xs[0], zeta1, w1, 0.0])
    return p[2] / w1, p[1], tw


@pytest.mark.parametrize("zeta1", [0.02, 0.1])
def test_free_decay_of_the_first_bending_mode(arms, zeta1):
    """Frequency: sqrt(EI / (rho A L^4)) 1.8751^2 to the twin's discretisation (measured at
    zeta 0.02: 0.72%, 0.35%, 0.27% low at N = 10, 20, 40: rotary inertia and the O(h^2) step;
    at zeta 0.1 and N = 20: 0.50% low, the step's frequency error grows with damping); damping ratio
    omega tau / 2 (Kelvin-Voigt, the joints' damping plus the integrator's own, (11.2)-(11.3);
    measured within 0.3%)."""
    arm = dataclasses.replace(arms["fig2b"], density=1.0)
    w, z, tw = _decay(arm, zeta1)
    assert w == pytest.approx(1.0, abs=1e-2)
    assert w < 1.0  # measured low at every N and zeta (rotary inertia, the step)
    assert z == pytest.approx(zeta1 * w, rel=0.02)


def test_si_arm_physical_time_scales():
    """The SI arms carry a retardation time; their physical timestep is (11.3) and the fastest
    axial mode is over-damped (11.4), so the implicit integrator need not resolve it."""
    for name in ("si_one_ring", "si_two_ring", "si_octopus_taper"):
        arm = load_arm(f"models/arms/{name}.toml")
        assert arm.units == "SI" and arm.retardation_time > 0
        p = TwinParams(n_segments=40, loads=Loads(gravity=(0, 0, -9.81), density=arm.density))
        T1 = 2 * math.pi * time_scale(arm, p)
        h = physical_timestep(arm, p)
        assert T1 / 1000 <= h <= min(T1 / 100, arm.retardation_time / 2)
        assert axial_rate(arm, p) * arm.retardation_time / 2 > 1  # over-damped
        assert physical_params(arm, p).damping == pytest.approx(arm.retardation_time - h)


def test_physical_time_needs_a_retardation_time(arms):
    with pytest.raises(SpecError, match="retardation_time"):
        physical_params(arms["fig2b"], TwinParams())


def test_spring_drive_has_the_pose_drives_equilibria(arms):
    """Driven by the springs' rest positions (11.5), the twin settles where the pose-driven
    twin does: unloaded on the intrinsic nodes (to the settle tolerance), under gravity number 1
    within 2e-5 L (measured 2e-6 L: the twist hinge's and slide's axes are the pose rest's)."""
    from twin.model.kinematics import intrinsic_shape
    from twin.model.rod import loads_for_gravity_number

    arm, n = arms["fig2b"], 10
    g = np.array([-1.0, -0.5, -2.0])
    for loads in (Loads(), loads_for_gravity_number(arm, 1.0, (0.0, -1.0, 0.0))):
        a = Twin(arm, TwinParams(n_segments=n, loads=loads))
        assert settle(a, np.zeros(3), tol=1e-8).settled
        a.drive_by_springs(True)
        assert settle(a, g, reset=False, tol=1e-8, max_steps=20000).settled
        b = Twin(arm, TwinParams(n_segments=n, loads=loads))
        assert settle(b, g, tol=1e-8).settled
        assert np.max(np.abs(a.node_positions() - b.node_positions())) / arm.length < 2e-5
        if not loads.any:
            Z = np.linspace(0, arm.length, n + 1)
            ref = intrinsic_shape(arm, g, Z).r
            assert np.max(np.abs(a.node_positions() - ref)) / arm.length < 1e-6
        a.drive_by_springs(False)  # back to the pose rest: the model as built
        fresh = Twin(arm, TwinParams(n_segments=n, loads=loads))
        np.testing.assert_array_equal(a.model.qpos_spring, fresh.model.qpos_spring)


def test_si_arm_in_water_plays_like_its_nondimensional_copy():
    """Unit consistency in time: si_one_ring under water (buoyancy, drag) and its copy in the
    paper's units (L = 10, E = 1) with the same gravity number, density ratio, retardation time
    and Reynolds number, all in units of tau1, play the same path with the same dynamic
    deviations (over L) at the same T / tau1. The timesteps are the same fraction of tau1, so
    the two runs differ by round-off and the statics tolerance of their starts (1e-8)."""
    from tests.spec.test_si_arms import _nondimensional
    from twin.loop.dynamic import play_timed
    from twin.model.kinematics import intrinsic_shape
    from twin.model.rod import gravity_number, loads_for_gravity_number

    si = load_arm("models/arms/si_one_ring.toml")
    nd, scale = _nondimensional(si)
    dry = Loads(gravity=(0.0, 0.0, -9.81), density=si.density)
    wet_si = dataclasses.replace(dry, fluid_density=998.0, fluid_viscosity=1.0e-3)
    nd_dry = loads_for_gravity_number(nd, gravity_number(si, dry), (0.0, 0.0, -1.0))
    p_si = TwinParams(n_segments=6, loads=wet_si)
    t_si = time_scale(si, p_si)
    t_nd = time_scale(nd, TwinParams(n_segments=6, loads=nd_dry))
    rho_f = nd_dry.density * 998.0 / si.density
    mu = 1.0e-3 * (nd_dry.density * nd.length**2 / t_nd) / (si.density * si.length**2 / t_si)
    p_nd = TwinParams(n_segments=6, loads=dataclasses.replace(nd_dry, fluid_density=rho_f,
                                                                fluid_viscosity=mu))
    nd = dataclasses.replace(nd, retardation_time=si.retardation_time * t_nd / t_si)
    G = np.linspace(0, 1, 3)[:, None] * np.array([-0.3, -0.1, 0.0])
    devs = []
    for arm, p, t1 in ((si, p_si, t_si), (nd, p_nd, t_nd)):
        Q = np.array([intrinsic_shape(arm, g, np.array([0, arm.length])).r[-1] for g in G])
        r = play_timed(arm, p, G, np.linspace(0, 1, 3), Q, 15 * t1, tolerance=0.02,
                       stop_periods=0.5)
        assert r.timestep / t1 == pytest.approx(si.retardation_time / 2 / t_si, rel=1e-9)
        devs.append([w.deviation for w in r.waypoints] + [r.stop_deviation])
    assert max(devs[0]) > 1e-4  # a real dynamic deviation, not zeros
    np.testing.assert_allclose(devs[1], devs[0], rtol=0, atol=1e-8)
