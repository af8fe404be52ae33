"""The compiled rest geometry of the twin (twin.sim.rest.rest_geometry, issue 13) against the
numpy composition of twin.lie it replaced (tests/reference.py), on every shipped arm (tapered
and two-ring ones included) at several N and activations, and its invariants."""

from pathlib import Path

import numpy as np
import pytest

from tests.reference import rest_geometry_reference
from twin.lie import quat_to_matrix
from twin.model.kinematics import intrinsic_shape
from twin.sim.rest import rest_configuration, rest_geometry
from twin.spec.arm import load_arm

ROOT = Path(__file__).resolve().parents[2] / "models" / "arms"
ARMS = ("fig2b", "fig3c", "trunk", "si_octopus_taper")


def _shape(arm, gamma, N):
    return intrinsic_shape(arm, gamma, Z=np.linspace(0.0, arm.length, 2 * N + 1), strains=False)


@pytest.mark.parametrize("name", ARMS)
def test_rest_geometry_matches_the_numpy_composition(name):
    """The same operations; the kernels sum every 3x3 product left to right without fused
    multiply-adds (both backends, bitwise alike: tests/model/test_kernels.py), the reference
    in whatever order the BLAS picks: they differ by a few roundings of the unit-size entries
    (each of the chained products Q = F^T F, R D, R^T contributes at most 3 eps / 2 per
    entry), so the bar is 8e-16 (measured: 4.4e-16 on the taper, 2.2e-16 elsewhere)."""
    arm = load_arm(ROOT / f"{name}.toml")
    rng = np.random.default_rng(3)
    for N in (1, 7, 40):
        for gamma in [np.zeros(arm.n_gamma), *rng.uniform(-1.0, 0.0, (2, arm.n_gamma))]:
            sh = _shape(arm, gamma, N)
            new, ref = rest_geometry(sh.r, sh.D), rest_geometry_reference(sh.r, sh.D)
            for a, b in zip(new, ref, strict=True):
                assert a.shape == b.shape
                np.testing.assert_allclose(a, b, rtol=0, atol=8e-16 * max(1.0, arm.length))


def test_rest_geometry_reassembles_the_intrinsic_frames(arms):
    """The joint rotations compose back to the intrinsic tip frame (each body quaternion is
    ``Q_k = F_{k-1}^T F_k``), the slide axis is the mid-frame tangent, the axes orthonormal."""
    arm = arms["fig3c"]
    sh = _shape(arm, np.array([-0.8, -0.2, -0.5, -0.1, -0.3, -0.6][:arm.n_gamma]), 20)
    lengths, frames, quat, axes, slide = rest_geometry(sh.r, sh.D)
    F = np.eye(3)
    for q in quat:
        F = F @ quat_to_matrix(q)
    np.testing.assert_allclose(F, sh.D[-1], atol=1e-13)
    np.testing.assert_allclose(axes @ np.swapaxes(axes, -1, -2), np.broadcast_to(np.eye(3),
                               axes.shape), atol=1e-14)
    assert np.array_equal(slide, axes[:, 2])
    np.testing.assert_allclose(lengths, np.linalg.norm(np.diff(sh.r[0::2], axis=0), axis=-1),
                               rtol=1e-15)
    rc = rest_configuration(arm, np.array([-0.8, -0.2, -0.5, -0.1, -0.3, -0.6][:arm.n_gamma]),
                            20)
    assert np.array_equal(rc.body_quat, quat) and np.array_equal(rc.frames, frames)


def test_rest_geometry_rejects_a_reversed_chord(arms):
    arm = arms["fig2b"]
    sh = _shape(arm, np.zeros(arm.n_gamma), 4)
    r = sh.r.copy()
    r[2] = r[0] - (r[2] - r[0])  # node 1 behind the clamp: chord 0 antiparallel to d3
    with pytest.raises(ValueError, match="antiparallel"):
        rest_geometry(r, sh.D)
