"""The compiled loaded statics (twin/model/kernels/_statics_core.h) against the numpy solver it
replaced, now the kernels' numpy backend (tests/reference.py's ``statics_*_numpy`` adapt it to
the package's grids): the same discrete map, so the same equilibria to
round-off (the kernel sums in another order, and builds the unloaded start by a sequential
product instead of a prefix product; Newton stops at a scaled residual of 1e-10, which bounds
the distance to the exact discrete solution, so both land within ~1e-10 L of it and of each
other), the same Newton iteration counts, accepted load steps and Jacobi verdicts, on random
activations of uniform one- and two-ring arms, tapered arms and SI arms. Also: the batch equals
the single solves bit for bit whatever the thread split, and failures are reported per solve.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.reference import (
    statics_conjugate_points_numpy,
    statics_continuation_numpy,
    statics_evaluate_numpy,
)
from twin.model.activation import fourier_coefficients
from twin.model.rod import loads_for_gravity_number, rod_fields
from twin.model.statics import StaticsError, solve_statics, solve_statics_batch
from twin.model.statics.grid import build_grid, fine_abscissae, node_stiffness
from twin.model.statics.solve import _continuation, evaluate
from twin.model.statics.stability import conjugate_points
from twin.model.strains import strain_field, u_hat, zeta_hat
from twin.spec.arm import load_arm

ARMS = Path(__file__).resolve().parents[2] / "models" / "arms"
# uniform one ring, two rings of different pitch, tapered (nondimensional and SI), SI uniform
CASES = ["fig2b", "fig3c", "trunk", "si_octopus_taper", "si_one_ring"]


def _setup(name, seed, G=None):
    arm = load_arm(ARMS / f"{name}.toml")
    rng = np.random.default_rng(seed)
    gamma = rng.uniform(-3.0, 0.0, arm.n_gamma)
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    G = rng.uniform(0.5, 12.0) if G is None else G
    loads = loads_for_gravity_number(arm, G, tuple(direction))
    return arm, gamma, loads


@pytest.mark.parametrize("name", CASES)
def test_continuation_matches_numpy_reference(name):
    for seed in range(3):
        arm, gamma, loads = _setup(name, seed)
        grid = build_grid(rod_fields(arm, gamma, loads), loads, 100, arm.inextensible)
        try:
            ref = statics_continuation_numpy(grid, np.eye(3), True, 1, 1e-10, 20, 10, 64)
        except StaticsError:
            with pytest.raises(StaticsError):
                _continuation(grid, np.eye(3), True, 1, 1e-10, 20, 10, 64)
            continue
        out = _continuation(grid, np.eye(3), True, 1, 1e-10, 20, 10, 64)
        L = arm.length
        r_ref, r = np.cumsum(ref[2].dr, axis=0), np.cumsum(out[2].dr, axis=0)
        assert np.max(np.abs(r - r_ref)) <= 1e-10 * L
        assert np.max(np.abs(out[0] - ref[0])) <= 1e-10
        scale = np.max(node_stiffness(grid)) / L
        assert np.max(np.abs(out[1] - ref[1])) <= 1e-9 * scale
        # same verdicts and the same path: unstable modes, iterations, load steps, lost
        assert (out[3], out[4], out[5], out[6]) == (ref[3], ref[4], ref[5], ref[6])
        assert out[2].residual <= 1e-10


@pytest.mark.parametrize("name", ["fig2b", "trunk"])
def test_residual_and_transfer_matrices_match_numpy(name):
    """Off equilibrium (a perturbed state at half load): defects, tip error, residual and the
    transfer matrices are the numpy formulas' to round-off."""
    arm, gamma, loads = _setup(name, 7, G=6.0)
    grid = build_grid(rod_fields(arm, gamma, loads), loads, 50, arm.inextensible)
    res = solve_statics(rod_fields(arm, gamma, loads), loads, n_steps=50)
    rng = np.random.default_rng(1)
    from twin.lie import exp_so3
    D = res.D @ exp_so3(1e-2 * rng.normal(size=(51, 3)))
    m = res.m * (1.0 + 1e-2 * rng.normal(size=(51, 3)))
    a, b = evaluate(grid, 0.5, D, m), statics_evaluate_numpy(grid, 0.5, D, m)
    assert np.allclose(a.c, b.c, rtol=1e-11, atol=1e-14 * np.max(np.abs(b.c)))
    assert np.allclose(a.T, b.T, rtol=1e-12, atol=1e-14)
    assert np.allclose(a.tip, b.tip, rtol=1e-13, atol=0)
    assert a.residual == pytest.approx(b.residual, rel=1e-11)
    assert a.merit == pytest.approx(b.merit, rel=1e-11)


def test_jacobi_count_and_frames_match_numpy_past_greenhill():
    """The upright round column past Greenhill's load (7.84) and its second critical load
    (55.98): the kernel's count (2 and 4 unstable modes: double, a round section) and frames
    are numpy's."""
    from twin.model.statics import RodFields
    from twin.spec.loads import Loads

    fields = RodFields(length=1.0, zeta_hat=lambda Z: np.ones(np.shape(Z)),
                       u_hat=lambda Z: np.zeros((len(Z), 3)),
                       stiffness=lambda Z: np.tile([1e4, 1.0, 1.0, 0.8], (len(Z), 1)),
                       weight=lambda Z: np.ones(np.shape(Z)))
    for G, count in ((5.0, 0), (10.0, 2), (60.0, 4)):
        loads = Loads(gravity=(0.0, 0.0, -G))
        res = solve_statics(fields, loads, n_steps=100, seek_stable=False, load_steps=8)
        grid = build_grid(fields, loads, 100, False)
        ev = evaluate(grid, 1.0, res.D, res.m)
        K = node_stiffness(grid)
        a = conjugate_points(ev.T, res.D, res.m, K, 1.0)
        b = statics_conjugate_points_numpy(ev.T, res.D, res.m, K, 1.0)
        assert (a.count, a.neutral) == (b.count, b.neutral)
        assert a.count == count
        assert np.array_equal(a.nodes, b.nodes)
        assert np.allclose(a.frames, b.frames, rtol=1e-9, atol=1e-12 * np.max(np.abs(b.frames)))


def _batch_inputs(arm, gammas, loads, n):
    field, Zf = strain_field(arm), fine_abscissae(arm.length, n)
    coef = fourier_coefficients(arm, gammas)
    return (rod_fields(arm, gammas[0], loads), loads, zeta_hat(field, coef, Zf),
            u_hat(field, coef, Zf), lambda i: rod_fields(arm, gammas[i], loads))


@pytest.mark.parametrize("name", ["fig3c", "si_octopus_taper"])
def test_batch_is_the_single_solves(name):
    arm, _, loads = _setup(name, 3, G=4.0)
    rng = np.random.default_rng(5)
    gammas = rng.uniform(-3.0, 0.0, (9, arm.n_gamma))
    args = _batch_inputs(arm, gammas, loads, 60)
    one = solve_statics_batch(*args, n_steps=60, threads=1)
    three = solve_statics_batch(*args, n_steps=60, threads=3)
    assert np.array_equal(one.tip, three.tip) and np.array_equal(one.converged, three.converged)
    assert one.converged.all()
    for i, g in enumerate(gammas):
        res = solve_statics(rod_fields(arm, g, loads), loads, n_steps=60)
        # the strains of the batch are evaluated for all rows at once (a batched matmul can
        # round differently from a single row's): the same equilibrium to round-off
        assert np.max(np.abs(one.tip[i] - res.r[-1])) <= 1e-11 * arm.length
        assert np.max(np.abs(one.tip_direction[i] - res.D[-1][:, 2])) <= 1e-11
        assert one.unstable_modes[i] == res.unstable_modes


def test_batch_reports_failures_and_hands_unstable_ones_to_the_full_solver():
    """Per solve: loads far too large fail (converged False, nan tips, as solve_statics
    raises); an upright column past Greenhill's load loses stability on the way and gets the
    full solver's stable neighbour."""
    arm = load_arm(ARMS / "fig2b.toml")
    gammas = np.zeros((3, arm.n_gamma))
    loads = loads_for_gravity_number(arm, 1e7, (0.0, 1.0, 0.0))
    with pytest.raises(StaticsError):
        solve_statics(rod_fields(arm, gammas[0], loads), loads, n_steps=40)
    out = solve_statics_batch(*_batch_inputs(arm, gammas, loads, 40), n_steps=40)
    assert not out.converged.any() and np.all(np.isnan(out.tip))
    up = loads_for_gravity_number(arm, 9.0, (0.0, 0.0, -1.0))
    out = solve_statics_batch(*_batch_inputs(arm, gammas[:1], up, 40), n_steps=40)
    res = solve_statics(rod_fields(arm, gammas[0], up), up, n_steps=40)
    assert out.full_solver[0] and res.left_unstable_branch
    assert out.converged[0] and out.unstable_modes[0] == 0
    assert np.array_equal(out.tip[0], res.r[-1])


@pytest.mark.parametrize("name", ["fig3c", "si_octopus_taper"])
def test_tangent_matches_the_complex_step(name):
    """The compiled forward-mode tangent of the RKMK4 map gives the complex-step numpy
    sensitivities (both exact derivatives of the same discrete map: round-off apart), along
    every activation and a load perturbation, extensible tapered arms included."""
    from tests.reference import statics_sensitivity_numpy
    from twin.model.rod import activation_perturbations
    from twin.model.statics import Perturbation, statics_sensitivity

    arm, gamma, loads = _setup(name, 11, G=3.0)
    fields = rod_fields(arm, gamma, loads)
    res = solve_statics(fields, loads, n_steps=80, inextensible=arm.inextensible)
    perts = [*activation_perturbations(arm), Perturbation(gravity=(0.1, 0.0, 0.2),
                                                          tip_force=(0.0, 0.3, 0.0))]
    a = statics_sensitivity(fields, loads, res, perts)
    b = statics_sensitivity_numpy(fields, loads, res, perts)
    for key in ("r", "rotation", "m"):
        x, y = getattr(a, key), getattr(b, key)
        assert np.max(np.abs(x - y)) <= 1e-10 * max(1.0, np.max(np.abs(y))), key
    assert np.array_equal(a.n, b.n)


def test_condense_matches_numpy_and_solves_the_recursion():
    """The compiled condensation against the numpy prefix products, and the defining
    equations: x_(k+1) = T_k x_k + c_k, xi_0 = 0, mu_n = tip (to round-off)."""
    from tests.reference import statics_condense_numpy
    from twin.model.statics.solve import condense

    rng = np.random.default_rng(2)
    n, q = 40, 4
    T = np.eye(6)[None] + 0.05 * rng.normal(size=(n, 6, 6))
    c = rng.normal(size=(n, 6, q))
    tip = rng.normal(size=(3, q))
    x = condense(T, c, tip)
    assert np.allclose(x, statics_condense_numpy(T, c, tip), rtol=1e-9, atol=1e-11)
    assert np.max(np.abs(x[1:] - (T @ x[:-1] + c))) <= 1e-10 * np.max(np.abs(x))
    assert np.all(x[0, :3] == 0.0) and np.allclose(x[-1, 3:], tip, rtol=0, atol=1e-10)


def test_statics_error_survives_a_process_boundary():
    # worker pools pickle a chunk's exception back to the parent (twin.batch)
    import pickle

    from twin.model.statics import StaticsError

    e = pickle.loads(pickle.dumps(StaticsError("no equilibrium", load_factor=0.5, residual=2.0)))
    assert isinstance(e, StaticsError) and str(e) == "no equilibrium"
    assert (e.load_factor, e.residual) == (0.5, 2.0)
