"""twin.lie against independent references: scipy's matrix exponential and its Frechet
derivative, scipy's Rotation, np.cross, and plain loops."""

import numpy as np
import pytest
from scipy.linalg import expm, expm_frechet
from scipy.spatial.transform import Rotation

from twin import lie

RNG = np.random.default_rng(7)
# angles across the series switch (t^2 = 1e-3), near zero, exactly zero and close to pi
ANGLES = [0.0, 1e-9, 1e-4, 0.0316, 0.0317, 0.5, 2.0, np.pi - 1e-6]


def rotvecs():
    axes = RNG.normal(size=(len(ANGLES), 3))
    return axes / np.linalg.norm(axes, axis=1, keepdims=True) * np.array(ANGLES)[:, None]


def test_hat_vee_cross_agree_with_numpy():
    a, b = RNG.normal(size=(2, 5, 4, 3))
    assert np.allclose(lie.cross(a, b), np.cross(a, b), rtol=0, atol=1e-15)
    assert np.allclose(lie.cross(a.T, b.T, axis=0), np.cross(a, b).T, rtol=0, atol=1e-15)
    assert np.allclose(lie.cross(np.moveaxis(a, -1, 1), np.moveaxis(b, -1, 1), axis=1),
                       np.moveaxis(np.cross(a, b), -1, 1), rtol=0, atol=1e-15)
    assert np.allclose(lie.hat(a) @ b[..., None], np.cross(a, b)[..., None], atol=1e-15)
    assert np.array_equal(lie.vee(lie.hat(a)), a)


def test_exp_so3_is_the_matrix_exponential_and_log_inverts_it():
    x = rotvecs()
    R = lie.exp_so3(x)
    for xi, Ri in zip(x, R, strict=True):
        assert np.allclose(Ri, expm(lie.hat(xi)), rtol=0, atol=4e-15)
    assert np.allclose(lie.log_so3(R), x, rtol=0, atol=1e-9)  # near pi: atan2 keeps ~1e-10
    assert np.allclose(lie.log_so3(R[:-1]), x[:-1], rtol=0, atol=1e-15)
    assert np.allclose(Rotation.from_rotvec(x).as_matrix(), R, rtol=0, atol=4e-15)


@pytest.mark.parametrize("angle", ANGLES[:-1])
def test_complex_step_through_exp_so3_is_the_frechet_derivative(angle):
    """``Im exp(x + i h v) / h`` equals the Frechet derivative to rounding, also through the
    identity, where a 0/0 guard or a real-only branch would break analyticity."""
    axis = RNG.normal(size=3)
    x = axis / np.linalg.norm(axis) * angle
    v = RNG.normal(size=3)
    h = 1e-30
    got = np.imag(lie.exp_so3(x + 1j * h * v)) / h
    _, ref = expm_frechet(lie.hat(x), lie.hat(v))
    assert np.allclose(got, ref, rtol=0, atol=1e-14)
    got_q = np.imag(lie.quat_from_rotvec(x + 1j * h * v)) / h
    eps = 1e-6
    ref_q = (lie.quat_from_rotvec(x + eps * v) - lie.quat_from_rotvec(x - eps * v)) / (2 * eps)
    assert np.allclose(got_q, ref_q, rtol=0, atol=1e-9)


def test_quaternions_match_rotation_matrices():
    x = rotvecs()
    q = lie.quat_from_rotvec(x)
    assert np.allclose(np.linalg.norm(q, axis=-1), 1.0, rtol=0, atol=1e-15)
    R = lie.quat_to_matrix(q.T)
    assert np.allclose(R, lie.exp_so3(x), rtol=0, atol=4e-15)
    v = RNG.normal(size=(len(x), 3))
    assert np.allclose(lie.quat_rotate(q.T, v.T).T, np.einsum("kij,kj->ki", R, v), atol=1e-14)
    scipy_xyzw = Rotation.from_rotvec(x).as_quat()
    assert np.allclose(np.abs(q), np.abs(np.roll(scipy_xyzw, 1, axis=-1)), atol=1e-15)


def test_se3_exponential_compose_and_left_jacobian():
    w, v = rotvecs(), RNG.normal(size=(len(ANGLES), 3))
    T = lie.exp_se3(w, v)
    for wi, vi, Ti in zip(w, v, T, strict=True):
        X = np.zeros((4, 4))
        X[:3, :3], X[:3, 3] = lie.hat(wi), vi
        assert np.allclose(Ti, expm(X), rtol=0, atol=1e-14)
    q, p = lie.se3_exp_quat(np.concatenate([w, v], axis=1).T)
    assert np.allclose(lie.quat_to_matrix(q), T[:, :3, :3], atol=4e-15)
    assert np.allclose(p.T, T[:, :3, 3], atol=1e-14)
    qc, pc = lie.se3_compose(q[:, :-1], p[:, :-1], q[:, 1:], p[:, 1:])
    TT = T[:-1] @ T[1:]
    assert np.allclose(lie.quat_to_matrix(qc), TT[:, :3, :3], atol=1e-14)
    assert np.allclose(pc.T, TT[:, :3, 3], atol=1e-14)
    # exp(X + dX) exp(-X) = exp(J_l dX): differentiate at dX = 0 with the Frechet derivative
    for wi, vi in zip(w[:-1], v[:-1], strict=True):
        J, Q = lie.se3_left_jacobian(wi, vi)
        X = np.zeros((4, 4))
        X[:3, :3], X[:3, 3] = lie.hat(wi), vi
        for k in range(6):
            d = np.zeros(6)
            d[k] = 1.0
            dX = np.zeros((4, 4))
            dX[:3, :3], dX[:3, 3] = lie.hat(d[:3]), d[3:]
            _, dE = expm_frechet(X, dX)
            G = dE @ expm(-X)  # the twist exp(X + dX) exp(-X) moves along, to first order
            want = np.concatenate([lie.vee(G[:3, :3]), G[:3, 3]])
            got = np.concatenate([J @ d[:3], Q @ d[:3] + J @ d[3:]])
            assert np.allclose(got, want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("left", [False, True])
def test_prefix_products_equal_the_running_product(left):
    M = lie.exp_so3(RNG.normal(size=(2, 13, 3)))
    P = lie.prefix_products(M, left=left)
    for b in range(2):
        acc = np.eye(3)
        for n in range(13):
            acc = M[b, n] @ acc if left else acc @ M[b, n]
            assert np.allclose(P[b, n], acc, rtol=0, atol=1e-14)


def test_align_rotation_and_frame_with_z():
    a = RNG.normal(size=(6, 3))
    b = RNG.normal(size=(6, 3))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    R = lie.align_rotation(a, b)
    assert np.allclose(np.einsum("kij,kj->ki", R, a), b, atol=1e-14)
    assert np.allclose(R @ np.swapaxes(R, 1, 2), np.eye(3), atol=1e-14)
    # the smallest rotation: its axis is a x b, so it leaves a x b fixed
    n = np.cross(a, b)
    assert np.allclose(np.einsum("kij,kj->ki", R, n), n, atol=1e-14)
    F = lie.frame_with_z(b[0])
    assert np.allclose(F[:, 2], b[0]) and np.allclose(F.T @ F, np.eye(3), atol=1e-15)
    assert np.isclose(np.linalg.det(F), 1.0)
