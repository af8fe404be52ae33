"""The compiled kernels (twin/model/kernels/_native.c, the native backend of twin.model.kernels,
forced for this file whatever TWIN_KERNELS says): the Magnus integrator and its tangent map
against the slow numpy reference (tests/reference.py) on random arms, tapered ones included,
against central differences of itself and against a tight ODE solve; its determinism (values
with and without derivatives, thread count, instruction set, batch composition); the series of
its exponential against mpmath; the closed-form helix's compiled assembly (bit for bit the
numpy formula)."""

import multiprocessing
import os

import mpmath as mp
import numpy as np
import pytest

import twin.model.magnus as magnus_module
from tests.conftest import ARMS
from tests.model.test_taper import linear_arm, table_arm
from tests.reference import helix_numpy, magnus_numpy, shape_ivp
from twin.model import kernels
from twin.model.activation import fourier_coefficients
from twin.model.helix import coefficient_constants, helix
from twin.model.kinematics import intrinsic_shape
from twin.model.magnus import PARALLEL_WORK, ROW_SLICE, STEP_ROTATION, magnus
from twin.model.strains import gamma_constants, rotation_rate_bound, strain_field, unit_coefficients
from twin.spec.arm import Arm, Ring, Sectors, load_arm

RNG = np.random.default_rng(2024)

pytestmark = pytest.mark.skipif(not kernels.native_available(),
                                reason="the compiled kernels are not built")


@pytest.fixture(autouse=True)
def native_backend():
    """Every test here runs on the native backend; the choice is restored afterwards."""
    before = kernels.backend_name()
    kernels._use("native")
    yield
    kernels._use(before)


def arm_named(name):
    if name.startswith("random"):
        return random_one_rate_arm(int(name[6:]))
    if name == "taper":
        return linear_arm(beta=0.1)
    if name == "table":
        return table_arm()
    return load_arm(ARMS / f"{name}.toml")


def random_coefficients(arm, B, lo=-3.0):
    return fourier_coefficients(arm, RNG.uniform(lo, 0.0, (B, arm.n_gamma)))


@pytest.mark.parametrize("name", ["fig3c", "trunk", "taper", "table"])
def test_kernel_matches_the_numpy_reference(name):
    """Values and tangents of the same discrete map, to rounding: random coefficients (not
    only activations), outputs inside the arm, duplicated and at 0, with the default step and a
    coarse one (steps of about 0.8 rad, where the exponential leaves its series)."""
    arm = arm_named(name)
    field = strain_field(arm)
    L = arm.length
    coef = np.concatenate([random_coefficients(arm, 9), RNG.uniform(-0.3, 0.3, (4, 2, 3))])
    Z = np.array([0.0, 0.1 * L, 0.37 * L, 0.37 * L, 0.8 * L, L])
    dirs = np.concatenate([unit_coefficients(arm), RNG.normal(size=(2, 2, 3))])
    coarse = 0.8 / rotation_rate_bound(field, coef)
    for max_step in (None, coarse):
        got = magnus(field, coef, Z, max_step=max_step, directions=dirs)
        ref = magnus_numpy(field, coef, Z, max_step=max_step, directions=dirs)
        r, D, ew, ev = got
        assert np.max(np.abs(r - ref[0])) < 1e-13 * L
        assert np.max(np.abs(D - ref[1])) < 1e-13
        assert np.max(np.abs(ew - ref[2])) < 1e-12
        assert np.max(np.abs(ev - ref[3])) < 1e-12 * L
        assert np.all(r[:, 0] == 0) and np.all(D[:, 0] == np.eye(3))
        assert np.array_equal(r[:, 2], r[:, 3]) and np.all(ew[:, 0] == 0)


@pytest.mark.parametrize("name", ["fig3c", "table"])
def test_tangent_is_the_derivative_of_the_kernel(name):
    """Fourth-order central differences of the kernel's own values along random directions
    (the step held fixed, so the map is smooth); their error, ~eps^4 |f^(5)| + 1e-16/eps,
    is ~1e-10 at eps = 1e-4 (measured; 3e-8 at eps = 1e-3, so it is the differences')."""
    arm = arm_named(name)
    field = strain_field(arm)
    coef = random_coefficients(arm, 3)
    Z = np.linspace(0, arm.length, 5)
    h = STEP_ROTATION / rotation_rate_bound(field, coef)
    dirs = RNG.normal(size=(3, 2, 3))
    r, D, ew, ev = magnus(field, coef, Z, max_step=h, directions=dirs)
    dr = ev + np.cross(ew, r[..., :, None], axis=-2)
    eps = 1e-4
    for j, d in enumerate(dirs):
        f = [magnus(field, coef + k * eps * d, Z, max_step=h)[:2] for k in (-2, -1, 1, 2)]
        num_r, num_D = ((f[0][i] - 8 * f[1][i] + 8 * f[2][i] - f[3][i]) / (12 * eps)
                        for i in (0, 1))
        assert np.max(np.abs(num_r - dr[..., j])) < 2e-9 * arm.length
        for i in range(3):  # d(d_i) = eta_w x d_i
            assert np.max(np.abs(num_D[..., :, i] - np.cross(ew[..., j], D[..., :, i]))) < 2e-9


@pytest.mark.parametrize("name", ["fig3c", "trunk", "table"])
def test_default_step_is_within_1e9_of_a_tight_ode_solve(name):
    arm = arm_named(name)
    Z = np.linspace(0, arm.length, 5)
    for gamma in RNG.uniform(-3, 0, (2, arm.n_gamma)):
        r_ref, D_ref = shape_ivp(arm, gamma, Z)
        shape = intrinsic_shape(arm, gamma, Z)
        assert np.max(np.abs(shape.r - r_ref)) <= 1e-9 * arm.length
        assert np.max(np.abs(shape.D - D_ref)) <= 1e-9


@pytest.mark.parametrize("B", [1, 3, 40])
def test_values_are_bitwise_the_same_with_and_without_derivatives(B):
    for name in ("fig3c", "table"):
        arm = arm_named(name)
        field = strain_field(arm)
        coef = random_coefficients(arm, B)
        Z = np.linspace(0, arm.length, 6)
        r0, D0, _, _ = magnus(field, coef, Z)
        r1, D1, _, _ = magnus(field, coef, Z, directions=unit_coefficients(arm))
        assert np.array_equal(r0, r1) and np.array_equal(D0, D1)


def test_results_do_not_depend_on_threads_isa_or_the_rest_of_the_batch(monkeypatch):
    arm = arm_named("fig3c")
    field = strain_field(arm)
    coef = random_coefficients(arm, 1000)
    Z = np.array([0.5 * arm.length, arm.length])
    h = STEP_ROTATION / rotation_rate_bound(field, coef)
    assert 1000 * 2 * arm.length / h > PARALLEL_WORK  # large enough to be split
    base = magnus(field, coef, Z, max_step=h, threads=1)
    for threads in (2, 3):
        assert all(np.array_equal(a, b) for a, b in zip(
            base[:2], magnus(field, coef, Z, max_step=h, threads=threads)[:2], strict=True))
    monkeypatch.setattr(magnus_module, "_VARIANT", 1)  # the portable build
    generic = magnus(field, coef, Z, max_step=h, threads=2)
    assert np.array_equal(base[0], generic[0]) and np.array_equal(base[1], generic[1])
    monkeypatch.setattr(magnus_module, "_VARIANT", 0)
    for i in (0, 31, 32, 999):  # alone, and at the edges of the kernel's blocks of lanes
        one = magnus(field, coef[i:i + 1], Z, max_step=h)
        assert np.array_equal(one[0][0], base[0][i]) and np.array_equal(one[1][0], base[1][i])
    dirs = unit_coefficients(arm)
    t1 = magnus(field, coef[:300], Z, max_step=h, directions=dirs, threads=1)
    t2 = magnus(field, coef[:300], Z, max_step=h, directions=dirs, threads=2)
    assert all(np.array_equal(a, b) for a, b in zip(t1, t2, strict=True))


def _child(queue):
    arm = arm_named("fig3c")
    coef = random_coefficients(arm, 2000)
    queue.put(float(magnus(strain_field(arm), coef, [arm.length], threads=2)[0][0, 0, 2]))


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_a_forked_child_gets_its_own_threads():
    """A child forked after the parent used its pool (a process pool's workers) must not wait
    on the parent's threads, which it does not have."""
    arm = arm_named("fig3c")
    magnus(strain_field(arm), random_coefficients(arm, 2000), [arm.length], threads=2)
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    proc = ctx.Process(target=_child, args=(queue,))
    proc.start()
    proc.join(timeout=60)
    alive = proc.is_alive()
    if alive:
        proc.kill()
    assert not alive and proc.exitcode == 0 and np.isfinite(queue.get(timeout=5))


def _exact(x):
    t = mp.sqrt(x)
    if x == 0:
        return [mp.mpf(1), mp.mpf(0.5), mp.mpf(0.5), mp.mpf(1) / 6, mp.mpf(1) / 24,
                mp.mpf(1) / 120]
    s, c = mp.sin(t), mp.cos(t)
    return [mp.cos(t / 2), mp.sin(t / 2) / t, (1 - c) / x, (t - s) / (x * t),
            (x / 2 + c - 1) / x**2, (2 * t - 3 * s + t * c) / (2 * x**2 * t)]


@pytest.mark.parametrize("x", [0.0, 1e-12, 1e-6, 1e-3, 0.0225, 0.1, 0.5, 0.9, 1.0])
def test_series_of_the_exponential_are_exact_to_rounding(x):
    """Below one radian per step the kernel's exponential uses truncated series (no trig):
    the omitted terms are below half an ulp, so only Horner's rounding remains (60-digit
    references)."""
    mp.mp.dps = 60
    got = kernels.exp_coefficients(x)
    for g, e in zip(got, _exact(mp.mpf(x)), strict=True):
        assert abs(g - float(e)) <= 4e-16 * abs(float(e)), (x, g, float(e))


@pytest.mark.parametrize("x", [1.0000001, 2.0, 10.0, 100.0])
def test_closed_forms_of_the_exponential_above_the_series(x):
    mp.mp.dps = 60
    got = kernels.exp_coefficients(x)
    for g, e in zip(got, _exact(mp.mpf(x)), strict=True):
        assert abs(g - float(e)) <= 1e-12 * abs(float(e)) + 1e-16, (x, g, float(e))


def test_kernel_checks_its_buffers():
    arm = arm_named("fig3c")
    field = strain_field(arm)
    coef = random_coefficients(arm, 2)
    r, D, _, _ = magnus(field, coef, [arm.length])
    key, m, rec, h, ub, zs = magnus_module._setup(field, np.array([arm.length]).tobytes(),
                                                  1.0)
    args = [coef, ub, zs, h, rec, r, D, None, None, None, None, 6, 0]
    args[0] = coef.reshape(2, 6)
    with pytest.raises(ValueError, match=r"rows \[0, 3\) outside"):
        kernels.magnus(*args, 0, 3, 0)
    bad = list(args)
    bad[5] = np.empty((2, 2, 3))
    with pytest.raises(ValueError, match=r"r must have shape \(2, 1, 3\)"):
        kernels.magnus(*bad, 0, 2, 0)
    bad = list(args)
    bad[0] = args[0].astype(np.float32)
    with pytest.raises(ValueError, match="coef must be float64"):
        kernels.magnus(*bad, 0, 2, 0)
    bad = list(args)
    bad[4] = rec[::-1].copy() if len(rec) > 1 else np.array([len(h) + 1], dtype=np.int64)
    with pytest.raises(ValueError, match="rec"):
        kernels.magnus(*bad, 0, 2, 0)


def random_one_rate_arm(seed):
    """A random uniform arm whose rings share one helix rate ``k = tan(alpha2) / R2``: one
    ring, or two rings whose helix angles give the same rate (random radii, moduli, sector
    counts, widths and offsets)."""
    rng = np.random.default_rng(seed)
    k = rng.uniform(-4.0, 4.0)
    rings, inner = [], rng.uniform(0.05, 0.2)
    for _ in range(1 + seed % 2):
        outer = inner + rng.uniform(0.05, 0.2)
        rings.append(Ring(inner_radius=inner, outer_radius=outer,
                          helix_angle=float(np.arctan(k * outer)),
                          young=rng.uniform(0.5, 2.0),
                          sectors=Sectors(count=int(rng.integers(2, 6)),
                                          width=rng.uniform(0.2, 1.0),
                                          offset=rng.uniform(-1, 1))))
        inner = outer
    arm = Arm(length=rng.uniform(2.0, 12.0), rings=tuple(rings), name=f"random{seed}")
    assert strain_field(arm).single_rate
    return arm


@pytest.mark.parametrize("name", ["fig2a", "fig2b", "fig2d", "random0", "random1", "random2",
                                  "random3"])
def test_compiled_helix_is_the_numpy_formula_to_rounding(name):
    """The compiled closed form (kernels.helix_rows) against the numpy array formula it
    replaced (tests/reference.py), series regime included: the same formula, so the two differ
    by rounding only. The frames are sin and cos of ``t = Z |w|``, whose argument carries a
    relative rounding of ~eps, so the bound is a few eps times ``1 + t`` (and ``L`` for r).
    Each row's values are its own sequence of operations: the same bits with and without the
    derivatives, in any slicing and on any number of threads."""
    arm = arm_named(name)
    eps = np.finfo(float).eps
    for Z in (np.linspace(0, arm.length, 7), np.array([0.3, 1.0]) * arm.length):
        K = 3 * len(arm.rings)  # Fourier coefficients
        for constants, x in ((gamma_constants(arm), RNG.uniform(-6, 0, (50, arm.n_gamma))),
                             (coefficient_constants(arm), RNG.uniform(-2, 2, (20, K)))):
            x[0] = 0.0
            x[1] = 1e-6 * x[1]  # rotations in the series regime
            U0, dzeta, k = constants
            w = (1.0 + x @ dzeta)[:, None] * (x @ U0.T)
            w[:, 2] += k
            t = Z.max() * np.linalg.norm(w, axis=-1)[:, None, None]
            for frames in (True, False):
                r, D, z, _, _ = helix(constants, x, Z, frames=frames)
                r0, D0 = helix_numpy(constants, x, Z, frames=frames)
                assert np.all(abs(r - r0) <= 16 * eps * arm.length * (1 + t))
                assert np.all(abs(D - D0).reshape(len(x), len(Z), -1) <= 16 * eps * (1 + t))
                assert np.all(abs(z - (1.0 + x @ dzeta)) <= 4 * eps * (1 + abs(x) @ abs(dzeta)))
            jac = helix(constants, x, Z, jac=True, slice_rows=7)
            assert np.array_equal(jac[0], r) and np.array_equal(jac[1][..., 2], D)
        g = RNG.uniform(-6, 0, (3 * ROW_SLICE + 5, arm.n_gamma))  # several threads' slices
        shape = intrinsic_shape(arm, g, Z, check=False)  # zeta_hat <= 0 is not the point
        for threads in (1, 2):
            r, D, _, _, _ = helix(gamma_constants(arm), g, Z, threads=threads)
            assert np.array_equal(shape.r, r) and np.array_equal(shape.D, D)
        one = helix(gamma_constants(arm), g[-3:], Z)
        assert np.array_equal(one[0], shape.r[-3:]) and np.array_equal(one[1], shape.D[-3:])


def test_helix_kernel_refuses_mismatched_buffers():
    arm = arm_named("fig2b")
    U0, dzeta, k = gamma_constants(arm)
    x, Z = RNG.uniform(-1, 0, (4, arm.n_gamma)), np.array([0.5, 1.0])
    ck, sk = np.cos(k * Z), np.sin(k * Z)
    r, D, z = np.empty((4, 2, 3)), np.empty((4, 2, 3, 3)), np.empty(4)
    kernels.helix_rows(x, U0, dzeta, k, Z, ck, sk, r, D, z, None, None, None, 0, 4)
    with pytest.raises(ValueError, match="rows"):
        kernels.helix_rows(x, U0, dzeta, k, Z, ck, sk, r, D, z, None, None, None, 0, 5)
    with pytest.raises(ValueError, match=r"r must have shape \(4, 2, 3\)"):
        kernels.helix_rows(x, U0, dzeta, k, Z, ck, sk, r[:3], D, z, None, None, None, 0, 4)
    with pytest.raises(ValueError, match="all None or all given"):
        kernels.helix_rows(x, U0, dzeta, k, Z, ck, sk, r, D, z, np.empty((4, 3)), None, None,
                           0, 4)
