"""delta_0..3 against the paper's literal formulas in 50-digit arithmetic (docs/physics.md
Sec. 3)."""

import mpmath as mp
import numpy as np
import pytest

from twin.model.deltas import deltas

mp.mp.dps = 50


def literal(R1, R2, a, nu):
    """The closed forms exactly as printed, evaluated where cancellation cannot hurt."""
    R1, R2, a, nu = (mp.mpf(v) for v in (R1, R2, a, nu))
    if a == 0:
        return R2**2 - R1**2, R2**3 - R1**3, mp.mpf(0)
    c, t = mp.cot(a), mp.tan(a)
    d0 = (1 + nu) * R2**2 * c**2 * mp.log(R2**2 * mp.sec(a) ** 2 / (R1**2 * t**2 + R2**2)) + nu * (
        R1**2 - R2**2
    )
    d1 = (
        (R1 - R2) * (nu * (R1**2 + R1 * R2 + R2**2) - 3 * (1 + nu) * R2**2 * c**2)
        + 3 * (1 + nu) * R2**3 * c**3 * mp.atan(R1 * t / R2)
        - 3 * a * (1 + nu) * R2**3 * c**3
    )
    d3 = -(1 + nu) * R2 * c * (
        R1**2
        - R2**2
        + R2**2 * c**2 * mp.log(2 * R2**2 / ((R2**2 - R1**2) * mp.cos(2 * a) + R1**2 + R2**2))
    )
    return d0, d1, d3


ANGLES = [0.0, 1e-12, 1e-8, 1e-5, 1e-3, 0.01, 0.05, 0.0999, 0.1001, 0.2, 0.2499, 0.2501, 0.3,
          np.pi / 8, np.pi / 5, 0.6, 1.0, 1.4, 1.55]
RINGS = [(0.3, 0.4, 0.5), (0.0, 0.4, 0.3), (0.2, 0.3, 0.5), (0.39, 0.4, -0.5), (0.1, 0.4, 0.0)]


@pytest.mark.parametrize("R1,R2,nu", RINGS)
def test_deltas_match_literal_formulas_to_1e12(R1, R2, nu):
    for sign in (1, -1):
        for a in ANGLES:
            got = deltas(R1, R2, sign * a, nu)
            ref = literal(R1, R2, sign * a, nu)
            for g, r, scale in zip(got, ref, (R2**2, R2**3, R2**3), strict=True):
                # relative to the delta's natural size (a near-zero delta3 has no relative scale)
                assert abs(float(g) - float(r)) <= 1e-12 * scale, (a * sign, R1, R2, nu)


def test_series_of_physics_md_near_zero():
    R1, R2, nu = 0.3, 0.4, 0.5
    a = np.array([-1e-3, -1e-4, 1e-4, 1e-3])
    d0, d1, d3 = deltas(R1, R2, a, nu)
    s0 = (R2**2 - R1**2) - (1 + nu) * (R2**4 - R1**4) * a**2 / (2 * R2**2)
    s1 = (R2**3 - R1**3) - 3 * (1 + nu) * (R2**5 - R1**5) * a**2 / (5 * R2**2)
    s3 = (1 + nu) * (R2**4 - R1**4) * a / (2 * R2)
    # the series drop O(a^4) (delta0, delta1) and O(a^3) (delta3) terms: bound them
    assert np.all(np.abs(d0 - s0) <= a**4)
    assert np.all(np.abs(d1 - s1) <= a**4)
    assert np.all(np.abs(d3 - s3) <= np.abs(a) ** 3)


def test_smooth_across_uniaxial():
    """Second differences across alpha2 = 0 stay at the size of the function's curvature,
    so there is no kink or jump where the evaluation switches branches."""
    a = np.linspace(-0.3, 0.3, 6001)
    h = a[1] - a[0]
    for d in deltas(0.3, 0.4, a, 0.5):
        second = np.diff(d, 2) / h**2
        assert np.max(np.abs(np.diff(second))) < 1e-3


def test_delta2_equals_delta1_and_handedness():
    d0p, d1p, d3p = deltas(0.3, 0.4, 0.5, 0.4)
    d0m, d1m, d3m = deltas(0.3, 0.4, -0.5, 0.4)
    assert d0p == d0m and d1p == d1m and d3p == -d3m
