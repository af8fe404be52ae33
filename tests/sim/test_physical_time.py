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
