"""The strains of a batch in the kernels (issue 27). One-rate arms: ``intrinsic_shape`` takes the
shape, ``zeta_hat``, the strains ``u_hat`` and the ``zeta_hat <= 0`` count from one kernel pass
(``twin.model.helix.helix_shape``, ``kernels.helix_rows(..., u=...)``) instead of numpy
temporaries of the Fourier coefficients; Magnus arms (several rates, tapers): ``u_hat`` from its
affine map in one kernel pass (``twin.model.magnus.batch_strains``, ``kernels.affine_rows``).

* against the package's strains (twin.model.strains, Eqs. 3-6 summed over the Fourier
  coefficients): the same affine maps summed in another order, so they agree within the
  summation bound ``(2 n + 16) eps`` times the sum of the absolute terms (``n`` inputs);
  coefficient inputs of one ring give ``zeta_hat`` bit for bit (``dzeta = (c_zeta, 0, 0)``:
  the extra terms add exact zeros), which keeps the twin's rest geometry unchanged;
* ``r`` and ``D`` are those of :func:`twin.model.helix.helix` bit for bit (the kernel's values
  do not depend on the outputs asked for);
* the same bits for any thread count, batch split, slice of the batch and instruction set;
* both backends: ``zeta_hat``, ``u_hat`` and the count bitwise (the same sums in the same
  order), ``r``, ``D`` within the bound of tests/model/test_kernels.py;
* the physical check: the count is that of ``zeta_hat <= 0`` (and NaN), and
  ``intrinsic_shape`` refuses the batch with the strains module's one message.
"""

import numpy as np
import pytest

from tests.conftest import ARMS
from tests.model.test_kernels import NATIVE, on
from tests.model.test_native_kernels import random_one_rate_arm
from twin.model import kernels
from twin.model.activation import fourier_coefficients, fourier_matrix, model_input
from twin.model.helix import coefficient_constants, helix, helix_shape, helix_tip
from twin.model.kinematics import intrinsic_shape
from twin.model.magnus import ROW_SLICE, batch_strains
from twin.model.strains import (
    NonPhysicalActivation,
    check_physical,
    gamma_constants,
    strain_field,
    u_hat,
    zeta_hat,
)
from twin.spec.arm import load_arm

EPS = np.finfo(float).eps
BACKENDS = ["native", "numpy"] if NATIVE else ["numpy"]
needs_native = pytest.mark.skipif(not NATIVE, reason="the compiled kernels are not built")


def arms():
    out = [load_arm(ARMS / f"{n}.toml") for n in ("fig2a", "fig2b", "fig2c", "fig2d",
                                                   "si_one_ring")]
    return out + [random_one_rate_arm(s) for s in range(4)]  # two rings at seeds 1, 3


def term_sums(arm, gamma, Z):
    """Per row and ``Z``, ``1 + sum |c_zeta| |a0|`` and ``sum_i |c_bend_i| (|a1_i| + |b1_i|) +
    |c_twist_i| |a0_i|`` with each coefficient's terms in absolute value: the scale of the
    rounding of every sum in either order ``(B, nZ)``."""
    p = strain_field(arm).factors(Z)
    A = np.einsum("mcg,...g->...mc", np.abs(fourier_matrix(arm)),
                  np.abs(model_input(arm, gamma)))
    sz = 1.0 + A[..., 0] @ np.abs(p.c_zeta)
    su = (A[..., 1] + A[..., 2]) @ np.abs(p.c_bend) + A[..., 0] @ np.abs(p.c_twist)
    return sz, su


@pytest.mark.parametrize("backend", BACKENDS)
def test_fused_strains_are_the_package_strains_to_rounding(backend):
    rng = np.random.default_rng(27)
    for arm in arms():
        n = arm.n_gamma
        g = rng.uniform(-4, 1, (500, n))
        g[:20] *= 1e-6  # near rest: the strains small against the terms' scale
        Z = np.linspace(0, arm.length, 9)
        sh = on(backend, intrinsic_shape, arm, g, Z, check=False)
        coef = fourier_coefficients(arm, g)
        f = strain_field(arm)
        sz, su = term_sums(arm, g, Z)
        tol = (2 * n + 16) * EPS
        assert np.all(np.abs(sh.zeta_hat - zeta_hat(f, coef, Z)) <= tol * sz)
        du = np.abs(sh.u_hat - u_hat(f, coef, Z))
        assert np.all(du <= tol * su[..., None]), arm.name
        # what the centerline was computed with: the kernel's zeta_hat
        assert np.array_equal(sh.zeta_hat, np.broadcast_to(
            on(backend, helix, gamma_constants(arm), model_input(arm, g), Z)[2][:, None],
            sh.zeta_hat.shape))


@pytest.mark.parametrize("backend", BACKENDS)
def test_one_ring_coefficients_keep_zeta_hat_bitwise(backend):
    """The twin's rest geometry passes coefficients: for one ring the kernel's ``1 +
    dzeta . x`` with ``dzeta = (c_zeta, 0, 0)`` is numpy's ``1 + c_zeta a0`` exactly."""
    rng = np.random.default_rng(3)
    for arm in arms():
        if len(arm.rings) != 1:
            continue
        coef = fourier_coefficients(arm, rng.uniform(-4, 1, (300, arm.n_gamma)))
        Z = np.linspace(0, arm.length, 5)
        sh = on(backend, intrinsic_shape, arm, coefficients=coef, Z=Z, check=False)
        assert np.array_equal(sh.zeta_hat, zeta_hat(strain_field(arm), coef, Z))
        du = np.abs(sh.u_hat - u_hat(strain_field(arm), coef, Z))
        scale = np.abs(coef[..., 1:]).sum(-1) @ np.abs(strain_field(arm).c_bend) + \
            np.abs(coef[..., 0]) @ np.abs(strain_field(arm).c_twist)
        assert np.all(du <= 24 * EPS * scale[:, None, None])


@pytest.mark.parametrize("backend", BACKENDS)
def test_fused_shape_is_the_helix_bit_for_bit(backend):
    rng = np.random.default_rng(5)
    for arm in arms()[:2] + arms()[-2:]:
        C = gamma_constants(arm)
        x = model_input(arm, rng.uniform(-4, 0, (257, arm.n_gamma)))
        Z = np.linspace(0, arm.length, 6)
        h = on(backend, helix_shape, C, x, Z)
        r, D, z, _, _ = on(backend, helix, C, x, Z)
        j = on(backend, helix_shape, C, x, Z, jac=True, slice_rows=50)
        for a in (h, j):
            assert np.array_equal(a.r, r) and np.array_equal(a.D, D)
            assert np.array_equal(a.zeta_hat, z)
        assert np.array_equal(j.u_hat, h.u_hat) and j.nonphysical == h.nonphysical == 0
        d3 = on(backend, helix_shape, C, x, Z, frames=False, strains=False)
        assert np.array_equal(d3.D, D[..., 2]) and d3.u_hat is None


@pytest.mark.parametrize("backend", BACKENDS)
def test_fused_path_is_independent_of_threads_and_split(backend, monkeypatch):
    """A row is its own sequence of operations: the same bits for 1 and 2 threads, the whole
    batch (several ROW_SLICE slices, a ragged last lane block) and any piece of it, and the
    scalar controller path ``tip``."""
    arm = load_arm(ARMS / "fig2b.toml")
    rng = np.random.default_rng(11)
    B = 2 * ROW_SLICE + 37 if backend == "native" else ROW_SLICE + 37
    g = rng.uniform(-4, 0, (B, arm.n_gamma))
    Z = np.array([0.25 * arm.length, arm.length])
    runs = []
    for threads in ("1", "2"):
        monkeypatch.setenv("TWIN_THREADS", threads)
        runs.append(on(backend, intrinsic_shape, arm, g, Z))
    parts = [on(backend, intrinsic_shape, arm, g[s], Z)
             for s in (slice(0, 5), slice(5, 1000), slice(1000, B))]
    for name in ("r", "D", "zeta_hat", "u_hat"):
        a, b = getattr(runs[0], name), getattr(runs[1], name)
        assert np.array_equal(a, b), name
        assert np.array_equal(a, np.concatenate([getattr(p, name) for p in parts])), name
    one = on(backend, intrinsic_shape, arm, g[777], Z)
    assert np.array_equal(one.r, runs[0].r[777]) and np.array_equal(one.u_hat, runs[0].u_hat[777])
    assert np.array_equal(on(backend, helix_tip, arm, g[777]), runs[0].r[777, -1])


@needs_native
def test_fused_path_native_and_numpy_agree():
    """``zeta_hat``, ``u_hat`` and the count: the same sums, rotations and comparisons in the
    same order on both (bitwise); ``r``, ``D`` as tests/model/test_kernels.py bounds them."""
    rng = np.random.default_rng(13)
    for arm in arms():
        for C, n in ((gamma_constants(arm), arm.n_gamma),
                     (coefficient_constants(arm), 3 * len(arm.rings))):
            x = rng.uniform(-4, 1, (300, n))
            Z = np.linspace(0, arm.length, 7)
            a = on("native", helix_shape, C, x, Z)
            b = on("numpy", helix_shape, C, x, Z)
            assert np.array_equal(a.zeta_hat, b.zeta_hat) and np.array_equal(a.u_hat, b.u_hat)
            assert a.nonphysical == b.nonphysical
            U0, dzeta, k = C
            w = (1.0 + x @ dzeta)[:, None] * (x @ U0.T)
            w[:, 2] += k
            t = arm.length * np.linalg.norm(w, axis=-1)[:, None, None]
            assert np.all(np.abs(a.r - b.r) <= 16 * EPS * arm.length * (1 + t))
            assert np.all(np.abs(a.D - b.D).reshape(300, 7, 9) <= 16 * EPS * (1 + t))


@needs_native
def test_helix_instruction_sets_agree_bitwise():
    """The AVX2 copy of the helix rows and the portable one (variant 1): no fused
    multiply-adds in either, so the same bits (series and closed-form lanes mixed)."""
    rng = np.random.default_rng(17)
    arm = load_arm(ARMS / "fig2b.toml")
    U0, dzeta, k = gamma_constants(arm)
    x = rng.uniform(-4, 0, (1000, arm.n_gamma))
    x[::3] *= 1e-3  # rotations below 1 rad at the first points: the series
    Z = np.linspace(0, arm.length, 5)
    outs = []
    for variant in (0, 1):
        B, nZ = len(x), len(Z)
        o = [np.empty((B, nZ, 3)), np.empty((B, nZ, 3, 3)), np.empty(B), np.empty((B, 3)),
             np.empty((5, B, nZ)), np.empty((B, nZ, 3)), np.empty((B, nZ, 3))]
        bad = on("native", kernels.helix_rows, x, U0, dzeta, k, Z, np.cos(k * Z),
                 np.sin(k * Z), *o[:6], u=o[6], variant=variant)
        outs.append((bad, [a.tobytes() for a in o]))
    assert outs[0] == outs[1]


@pytest.mark.parametrize("backend", BACKENDS)
def test_nonphysical_rows_are_counted_and_refused(backend):
    arm = load_arm(ARMS / "fig2b.toml")
    U0, dzeta, k = gamma_constants(arm)
    g = np.random.default_rng(19).uniform(-3, 0, (100, arm.n_gamma))
    g[[3, 50]] = -40.0  # zeta_hat = 1 + dzeta . g far below 0
    g[70] = np.nan
    Z = np.array([arm.length])
    h = on(backend, helix_shape, gamma_constants(arm), g, Z)
    assert h.nonphysical == 3
    assert h.nonphysical == np.count_nonzero(~(1.0 + g @ dzeta > 0))
    with pytest.raises(NonPhysicalActivation) as got:
        on(backend, intrinsic_shape, arm, g, Z)
    with pytest.raises(NonPhysicalActivation) as want:
        check_physical(np.broadcast_to(h.zeta_hat[:, None], (100, 1)))
    assert str(got.value) == str(want.value) and "3 of 100 values" in str(got.value)
    on(backend, intrinsic_shape, arm, g, Z, check=False)  # no check: no error
    with pytest.raises(ValueError, match="gamma must have shape"):
        intrinsic_shape(arm, g[:, :2], Z)
    with pytest.raises(ValueError, match="exactly one"):
        intrinsic_shape(arm, g, Z, coefficients=fourier_coefficients(arm, g))


MAGNUS_ARMS = ("fig3a", "fig3c", "si_two_ring", "trunk", "si_octopus_taper")


@pytest.mark.parametrize("backend", BACKENDS)
def test_magnus_batch_strains_are_the_package_strains_to_rounding(backend):
    """``u_hat`` of several-rate and tapered arms: the affine map summed over the ``K = 3 M``
    coefficients (each basis entry one rounding) against the sum over the rings: both within
    ``(2 K + 16) eps`` of the absolute terms; ``r``, ``D`` and ``zeta_hat`` untouched (the
    Magnus kernel's and numpy's, as before)."""
    rng = np.random.default_rng(29)
    for name in MAGNUS_ARMS:
        arm = load_arm(ARMS / f"{name}.toml")
        g = rng.uniform(-2, 0.5, (200, arm.n_gamma))
        Z = np.linspace(0, arm.length, 6)
        sh = on(backend, intrinsic_shape, arm, g, Z)
        coef = fourier_coefficients(arm, g)
        f = strain_field(arm)
        _, su = term_sums(arm, g, Z)
        tol = (2 * 3 * len(arm.rings) + 16) * EPS
        assert np.all(np.abs(sh.u_hat - u_hat(f, coef, Z)) <= tol * su[..., None]), name
        assert np.array_equal(sh.zeta_hat, zeta_hat(f, coef, Z))
        bare = on(backend, intrinsic_shape, arm, g, Z, strains=False)
        assert np.array_equal(bare.r, sh.r) and np.array_equal(bare.D, sh.D)


@needs_native
def test_magnus_batch_strains_native_numpy_threads_and_split(monkeypatch):
    """The same sums in the same order on both backends (bitwise), and for any thread count
    and slice of the batch (several ROW_SLICE slices)."""
    arm = load_arm(ARMS / "fig3c.toml")
    coef = fourier_coefficients(arm, np.random.default_rng(31).uniform(-3, 0, (
        2 * ROW_SLICE + 5, arm.n_gamma)))
    Z = np.array([0.5 * arm.length, arm.length])
    f = strain_field(arm)
    runs = [on("native", batch_strains, f, coef, Z, threads=t) for t in (1, 2)]
    assert np.array_equal(runs[0], runs[1])
    assert np.array_equal(runs[0][7:9], on("native", batch_strains, f, coef[7:9], Z))
    assert np.array_equal(runs[0][:300], on("numpy", batch_strains, f, coef[:300], Z))


def _new_entry_calls():
    """Good arguments of the two new entries (helix_rows' strains output, affine_rows) and the
    bad variants of each: a transposed array of the right size, float32, non-contiguous, a
    read-only output."""
    arm = load_arm(ARMS / "fig2b.toml")
    U0, dzeta, k = gamma_constants(arm)
    x, Z = np.full((4, 3), -0.5), np.array([0.5, arm.length])
    hx = [x, U0, dzeta, k, Z, np.cos(k * Z), np.sin(k * Z), np.empty((4, 2, 3)),
          np.empty((4, 2, 3, 3)), np.empty(4)]
    u = np.empty((4, 2, 3))
    ro = np.empty((4, 2, 3))
    ro.setflags(write=False)
    bad_u = [(np.empty((4, 3, 2)), "shape"), (u.astype(np.float32), "float64"),
             (np.asfortranarray(np.empty((4, 2, 3))), "contiguous"), (ro, "writable")]
    af = [np.ones((5, 6)), np.ones((9, 6)), np.zeros(9), np.empty((5, 9))]
    ro2 = np.empty((5, 9))
    ro2.setflags(write=False)
    bad_af = [(0, np.ones((6, 5)), "shape"), (1, np.ones((6, 9)), "shape"),
              (0, af[0].astype(np.float32), "float64"), (1, np.asfortranarray(af[1]), "contiguous"),
              (3, ro2, "writable"), (2, np.zeros(8), "shape")]
    return hx, u, bad_u, af, bad_af


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_new_entries_refuse_bad_arguments(backend):
    hx, u, bad_u, af, bad_af = _new_entry_calls()
    assert on(backend, kernels.helix_rows, *hx, u=u) == 0  # the good calls run
    on(backend, kernels.affine_rows, *af)
    assert np.array_equal(af[3], np.full((5, 9), 6.0))
    for a, msg in bad_u:
        with pytest.raises(kernels.KernelArgumentError, match=msg):
            on(backend, kernels.helix_rows, *hx, u=a)
    for i, a, msg in bad_af:
        bad = list(af)
        bad[i] = a
        with pytest.raises(kernels.KernelArgumentError, match=msg):
            on(backend, kernels.affine_rows, *bad)
    with pytest.raises(kernels.KernelArgumentError, match="variant"):
        on(backend, kernels.helix_rows, *hx, u=u, variant=2)


@needs_native
def test_the_c_code_of_the_new_entries_refuses_them_too():
    """Behind the wrappers the extension reads every size from the leading shapes."""
    from twin.model.kernels import _native

    hx, u, bad_u, af, bad_af = _new_entry_calls()
    assert _native.helix_rows(*hx, None, None, None, u, 0, 4, True, 0) == 0
    for a, _ in bad_u:
        with pytest.raises((ValueError, BufferError, TypeError)):
            _native.helix_rows(*hx, None, None, None, a, 0, 4, True, 0)
    _native.affine_rows(*af, 0, 5)
    for i, a, _ in bad_af:
        bad = list(af)
        bad[i] = a
        with pytest.raises((ValueError, BufferError, TypeError)):
            _native.affine_rows(*bad, 0, 5)
    with pytest.raises(ValueError, match="rows"):
        _native.affine_rows(*af, 0, 6)
