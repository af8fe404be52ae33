"""Stability as part of the statics verdict (docs/physics.md Sec. 8.5): Greenhill's heavy column.

An upright clamped column under its own weight buckles at the gravity number
``G = rho g A L^3 / EI = (9/4) j^2 = 7.837``, ``j`` the first zero of ``J_(-1/3)`` (Greenhill
1881). Past it the straight column is still an equilibrium, but an unstable one (two unstable
modes for a round section: it can buckle in any plane); the statics must not return it as the
answer. References here are independent of the solver: the Bessel zero, and scipy's
``solve_ivp`` shooting for the heavy elastica.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq
from scipy.special import jv

from twin.model.rod import equilibrium, gravity_number, loads_for_gravity_number
from twin.model.statics import RodFields, StaticsError, solve_statics
from twin.model.statics.grid import build_grid
from twin.model.statics.solve import evaluate
from twin.model.statics.stability import conjugate_points
from twin.spec.loads import Loads

UP = (0.0, 0.0, -1.0)  # gravity against the clamp axis +z: the arm stands upright


def column(K2=1.0):
    """Uniform straight column, L = 1, K1 = 1, unit weight: the gravity number is |g|."""
    return RodFields(
        length=1.0,
        zeta_hat=lambda Z: np.ones(np.shape(Z)),
        u_hat=lambda Z: np.zeros((len(Z), 3)),
        stiffness=lambda Z: np.tile([1e4, 1.0, K2, 0.8], (len(Z), 1)),
        weight=lambda Z: np.ones(np.shape(Z)),
    )


def greenhill() -> float:
    j = brentq(lambda x: jv(-1.0 / 3.0, x), 1.0, 2.5)
    return 2.25 * j**2


def heavy_elastica_tip(G: float) -> tuple[float, float]:
    """Tip (lateral, height) of the buckled inextensible heavy column, L = EI = w = 1, by
    shooting: theta'' = -G (1 - s) sin(theta), theta(0) = 0, theta'(0) = k, and k such that
    theta'(1) = 0. Past the second critical load there are several roots; the fundamental
    (stable) one leans to one side all along (theta > 0 on (0, 1])."""
    def shoot(k, rtol):
        def rhs(s, y):
            return [y[1], -G * (1.0 - s) * np.sin(y[0]), np.sin(y[0]), np.cos(y[0])]
        return solve_ivp(rhs, (0.0, 1.0), [0.0, k, 0.0, 0.0], rtol=rtol, atol=1e-14,
                         dense_output=True)

    # |theta'(0)| = |int G (1 - s) sin(theta)| <= G / 2: scan (0, G / 2] for sign changes.
    ks = np.linspace(1e-3, G / 2, 120)
    f = np.array([shoot(k, 1e-8).y[1, -1] for k in ks])
    for i in np.nonzero(np.sign(f[:-1]) != np.sign(f[1:]))[0]:
        k = brentq(lambda k: shoot(k, 1e-12).y[1, -1], ks[i], ks[i + 1], xtol=1e-14)
        sol = shoot(k, 1e-12)
        if np.all(sol.sol(np.linspace(0.01, 1.0, 200))[0] > 0):
            return float(sol.y[2, -1]), float(sol.y[3, -1])
    raise AssertionError(f"no buckled heavy elastica found at G = {G}")


@pytest.fixture(scope="module")
def fig2b(arms):
    return arms["fig2b"]


def test_greenhills_critical_load_by_bisection_on_the_stability_count():
    """The count of unstable modes of the straight column changes from 0 to 2 (round section)
    at Greenhill's load: bisection on G to 1e-4 lands on the Bessel value 7.8373 within the
    test's O(h^2) error (the Jacobi frames use the O(h^3)-per-interval transfer matrices, and a
    conjugate point within h^2 / L of the clamp counts as neutral): measured +5.1e-4 at 200
    intervals, +1.3e-4 at 400, +3.2e-5 at 800."""
    def modes(G):
        res = solve_statics(column(), Loads(gravity=(0, 0, -G)), inextensible=True,
                            seek_stable=False)
        assert np.all(res.r[:, :2] == 0.0)  # no imperfection: the column stays straight
        return res.unstable_modes

    lo, hi = 7.7, 8.0
    assert modes(lo) == 0 and modes(hi) == 2
    while hi - lo > 1e-4:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if modes(mid) == 0 else (lo, mid)
    assert abs(0.5 * (lo + hi) - greenhill()) < 1e-3
    assert abs(greenhill() - 7.837) < 1e-3


def test_upright_arm_past_greenhill_ends_stable_and_buckled(fig2b):
    """The issue's case: fig2b straight (gamma = 0), upright, gravity number 9 > 7.84. The
    straight column is an equilibrium with 2 unstable modes; the statics return the buckled
    neighbour, stable, and say they left the unstable branch."""
    loads = loads_for_gravity_number(fig2b, 9.0, UP)
    assert gravity_number(fig2b, loads) == pytest.approx(9.0, rel=1e-12)
    res = equilibrium(fig2b, np.zeros(fig2b.n_gamma), loads)
    assert res.stable is True and res.unstable_modes == 0
    assert res.left_unstable_branch and "unstable" in res.note
    # Lateral tip displacement: 0.672 L measured (a heavy elastica 15% past its critical load
    # leans over by about 50 degrees); the straight column has exactly 0.
    lateral = float(np.linalg.norm(res.r[-1, :2]))
    assert lateral > 0.3 * fig2b.length
    assert res.residual <= 1e-10
    # Asked not to look for a neighbour, the statics return the straight column, flagged.
    straight = equilibrium(fig2b, np.zeros(fig2b.n_gamma), loads, seek_stable=False)
    assert np.all(straight.r[:, :2] == 0.0)
    assert straight.unstable_modes == 2 and straight.stable is False
    assert straight.note.startswith("UNSTABLE") and not straight.left_unstable_branch


def test_upright_arm_below_greenhill_stays_straight_and_stable(fig2b):
    res = equilibrium(fig2b, np.zeros(fig2b.n_gamma), loads_for_gravity_number(fig2b, 7.0, UP))
    assert np.all(res.r[:, :2] == 0.0)
    assert res.stable is True and res.unstable_modes == 0
    assert not res.left_unstable_branch and res.note == ""


@pytest.mark.parametrize("G", [8.0, 9.0, 30.0, 60.0])
def test_buckled_column_matches_the_heavy_elastica(G):
    """The stable neighbour is the buckled heavy elastica (independent reference: shooting
    with solve_ivp), to the RKMK4 error at 200 intervals plus the shooting's tolerance
    (measured <= 5e-9), from just past Greenhill's load (tip 0.30 L sideways at 8) to past the
    second critical load 55.98 (at 60 the column hangs over, tip 0.71 L below the clamp)."""
    res = solve_statics(column(), Loads(gravity=(0, 0, -G)), inextensible=True)
    assert res.stable and res.left_unstable_branch
    lateral, height = heavy_elastica_tip(G)
    assert float(np.linalg.norm(res.r[-1, :2])) == pytest.approx(lateral, abs=1e-7)
    assert float(res.r[-1, 2]) == pytest.approx(height, abs=1e-7)
    # A round column buckles in one plane: which one is arbitrary, but it is one plane.
    plane = np.cross(res.r[-1], [0.0, 0.0, 1.0])
    assert np.max(np.abs(res.r @ plane)) < 1e-9


@pytest.mark.parametrize(("K2", "neutral"), [(1.0, 1), (2.0, 0)])
def test_buckled_round_column_has_one_neutral_mode(K2, neutral):
    """A buckled round column can turn about the vertical (the clamp frame stays fixed since
    the section is isotropic): a continuous family, one zero mode, counted as neutral and not
    as unstable. With K2 = 2 K1 it buckles in its weak plane and has no such family."""
    fields, loads = column(K2), Loads(gravity=(0, 0, -9.0))
    res = solve_statics(fields, loads)
    assert res.stable
    ev = evaluate(build_grid(fields, loads, res.n_steps, False), 1.0, res.D, res.m)
    K = np.tile([1.0, K2, 0.8], (res.n_steps + 1, 1))
    cp = conjugate_points(ev.T, res.D, res.m, K, 1.0)
    assert cp.count == 0 and cp.neutral == neutral
    # Warm-started at the buckled equilibrium, the solver keeps it (it is stable).
    again = solve_statics(fields, loads, warm_start=res)
    assert again.iterations == 0 and again.stable
    np.testing.assert_array_equal(again.r, res.r)


@pytest.mark.parametrize("n_steps", [50, 100, 200, 400])
def test_stability_count_does_not_depend_on_the_grid(fig2b, n_steps):
    """Soft arm (K / L ~ 2e-3): the count must not depend on the units of the moments. The
    upright column at G = 20 has 2 unstable modes (7.84 < 20 < 55.98) at every grid, 4 past
    Greenhill's second load."""
    g0 = np.zeros(fig2b.n_gamma)
    for G, modes in ((20.0, 2), (60.0, 4)):
        res = equilibrium(fig2b, g0, loads_for_gravity_number(fig2b, G, UP), n_steps=n_steps,
                          seek_stable=False)
        assert res.unstable_modes == modes, G


def test_far_past_the_second_critical_load_the_column_folds_over(fig2b):
    """At G = 60 (past 55.98) the straight column has 4 unstable modes; its stable neighbour
    hangs over (the tip below mid-height), found with the larger imperfection."""
    res = equilibrium(fig2b, np.zeros(fig2b.n_gamma), loads_for_gravity_number(fig2b, 60.0, UP))
    assert res.stable and res.left_unstable_branch and "4 unstable modes" in res.note
    assert res.r[-1, 2] < 0.5 * fig2b.length


def test_absurd_loads_raise_a_clean_statics_error(fig2b):
    """Gravity number 1e6 folds the arm on a length L / 100: no continuation gets there. The
    solver says so in a StaticsError, and numpy's overflow warnings of the failed trial states
    do not reach the user."""
    loads = loads_for_gravity_number(fig2b, 1e6, (0.0, -1.0, 0.0))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(StaticsError, match="loads too large for the continuation") as e:
            equilibrium(fig2b, [-1.0, -0.5, -2.0], loads)
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)], caught
    msg = str(e.value)
    assert "load factor 0 " in msg and "gravity number" in msg and "1e+06" in msg
    assert e.value.load_factor == 0.0
