"""The shortcuts of the path planner (issue 13) keep its verdicts: ``clear_segment`` stops
bisecting once a pose's own certificate fails, and a Cylinder computes its on-axis gradient
fallback once (the short sub-goal solves: tests/control/test_path.py)."""

import numpy as np
import pytest

from tests.control.test_path import post_problem
from twin.control.path import check_path, clear_segment
from twin.control.solver import solve
from twin.lie import frame_with_z
from twin.spec.obstacles import Cylinder


@pytest.fixture(scope="module")
def case():
    P = post_problem()
    return P, solve(P)


def test_clear_segment_is_the_verdict_of_the_full_check(case):
    # segments from clear ones through grazing ones to colliding ones: the early stop may
    # only cut the bisection short, never change "certified clear"
    P, goal = case
    rng = np.random.default_rng(3)
    seen = set()
    for _ in range(24):
        g0 = goal.gamma * rng.uniform(0.0, 1.0)
        g1 = np.clip(goal.gamma * rng.uniform(0.5, 1.0) + rng.normal(0, 0.3, P.n),
                     P.lower, P.upper)
        full = check_path(P, np.array([0.0, 1.0]), np.stack([g0, g1]))
        assert clear_segment(P, g0, g1) == full.clear
        seen.add((full.clear, full.collides))
    assert (True, False) in seen and (False, True) in seen  # both verdicts were exercised


def test_cylinder_gradient_on_its_axis_is_a_unit_normal():
    # on the axis every direction perpendicular to it is a valid one-sided gradient; the
    # cached fallback is the first axis of frame_with_z(axis), as computed per call before
    # (points exactly on the axis: an axis along z, so that the radial part is exactly 0)
    c = Cylinder(center=(0.3, -0.2, 1.0), axis=(0.0, 0.0, 2.0), radius=0.5)
    x = np.array(c.center) + np.outer([-1.0, 0.0, 2.5], c.axis)
    phi, grad = c.signed_distance(x)
    np.testing.assert_allclose(phi, -0.5, atol=1e-15)
    np.testing.assert_array_equal(grad, np.broadcast_to(frame_with_z(c.axis)[:, 0], (3, 3)))
    np.testing.assert_allclose(grad @ np.array(c.axis), 0.0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(grad, axis=-1), 1.0, rtol=1e-15)
