"""Signed distances of the obstacles (twin/spec/obstacles.py) against independent boundary
samples, their gradients, and the one parser of obstacle tables."""

import numpy as np
import pytest

from twin.errors import SpecError
from twin.lie import quat_to_matrix
from twin.spec.obstacles import (
    Box,
    Cylinder,
    HalfSpace,
    Sphere,
    obstacle_from_dict,
    obstacle_to_dict,
)

rng = np.random.default_rng(7)
R = quat_to_matrix(np.array([0.8, 0.2, -0.4, 0.3]) / np.sqrt(0.93))
SHAPES = [
    Sphere(center=(1.0, -2.0, 0.5), radius=0.8),
    Cylinder(center=(0.5, 0.5, 0.0), axis=(0.3, -0.2, 1.0), radius=0.6),
    Cylinder(center=(0.5, 0.5, 0.0), axis=(1.0, 2.0, 0.5), radius=0.6, length=1.5),
    Box(center=(0.2, 0.1, -0.3), half_sizes=(0.4, 1.0, 0.7), rotation=tuple(map(tuple, R))),
    HalfSpace(point=(0.0, 0.0, -1.0), normal=(0.2, 0.1, 1.0)),
]


def surface_points(ob, n=4000):
    """Dense points on the obstacle's boundary, built independently of signed_distance."""
    u = rng.random((n, 2))
    if isinstance(ob, Sphere):
        v = rng.normal(size=(n, 3))
        return np.asarray(ob.center) + ob.radius * v / np.linalg.norm(v, axis=1, keepdims=True)
    if isinstance(ob, Cylinder):
        a = np.asarray(ob.axis)
        e1 = np.cross(a, [1.0, 0, 0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(a, e1)
        th = 2 * np.pi * u[:, 0]
        h = ob.length or 20.0
        side = (np.asarray(ob.center) + ob.radius * (np.cos(th)[:, None] * e1
                + np.sin(th)[:, None] * e2) + ((u[:, 1] - 0.5) * h)[:, None] * a)
        if ob.length is None:
            return side
        rr = ob.radius * np.sqrt(rng.random(n))
        caps = (np.asarray(ob.center) + rr[:, None] * (np.cos(th)[:, None] * e1
                + np.sin(th)[:, None] * e2) + (np.sign(u[:, 1] - 0.5) * h / 2)[:, None] * a)
        return np.concatenate([side, caps])
    if isinstance(ob, Box):
        h = np.asarray(ob.half_sizes)
        q = (rng.random((n, 3)) * 2 - 1) * h
        face = rng.integers(0, 3, n)
        q[np.arange(n), face] = np.sign(rng.random(n) - 0.5) * h[face]
        return np.asarray(ob.center) + q @ np.asarray(ob.rotation).T
    raise TypeError(ob)


def inside(ob, x):
    if isinstance(ob, Sphere):
        return np.linalg.norm(x - ob.center, axis=-1) < ob.radius
    if isinstance(ob, Cylinder):
        a = np.asarray(ob.axis)
        q = x - ob.center
        t = q @ a
        rad = np.linalg.norm(q - t[:, None] * a, axis=-1)
        return (rad < ob.radius) & ((ob.length is None) | (np.abs(t) < (ob.length or 0) / 2))
    if isinstance(ob, Box):
        p = (x - ob.center) @ np.asarray(ob.rotation)
        return np.all(np.abs(p) < ob.half_sizes, axis=-1)
    raise TypeError(ob)


@pytest.mark.parametrize("ob", SHAPES[:4], ids=lambda o: type(o).__name__)
def test_signed_distance_is_the_distance_to_the_boundary(ob):
    # |phi(x)| = min over the boundary of |x - y|; the dense boundary sample makes the brute
    # force an overestimate by at most its spacing (~0.05 here)
    x = rng.normal(size=(200, 3)) * 1.5 + np.asarray(ob.center)
    phi, _ = ob.signed_distance(x)
    S = surface_points(ob, 8000)
    brute = np.min(np.linalg.norm(x[:, None, :] - S[None], axis=-1), axis=1)
    assert np.all(np.abs(np.abs(phi) - brute) < 0.12)
    assert np.all(np.abs(phi) <= brute + 1e-12)  # never further than a real boundary point
    assert np.array_equal(phi < 0, inside(ob, x))


def test_halfspace_distance_is_the_plane_distance():
    ob = SHAPES[4]
    x = rng.normal(size=(50, 3))
    n = np.asarray(ob.normal)
    phi, g = ob.signed_distance(x)
    assert np.allclose(phi, (x - ob.point) @ n) and np.allclose(g, n)


@pytest.mark.parametrize("ob", SHAPES, ids=lambda o: type(o).__name__)
def test_gradient_matches_finite_differences_and_distance_is_1_lipschitz(ob):
    x = rng.normal(size=(300, 3)) * 1.5 + np.asarray(getattr(ob, "center", (0, 0, 0)))
    phi, g = ob.signed_distance(x)
    eps = 1e-6
    num = np.stack([(ob.signed_distance(x + eps * e)[0] - ob.signed_distance(x - eps * e)[0])
                    / (2 * eps) for e in np.eye(3)], axis=-1)
    ok = np.linalg.norm(num - g, axis=-1) < 1e-5
    assert np.mean(ok) > 0.97  # all but points within eps of a medial (kink) set
    assert np.allclose(np.linalg.norm(g, axis=-1), 1.0)
    y = x + rng.normal(size=x.shape) * 0.3
    assert np.all(np.abs(ob.signed_distance(y)[0] - phi) <= np.linalg.norm(y - x, axis=-1)
                  + 1e-12)


@pytest.mark.parametrize("ob", SHAPES, ids=lambda o: type(o).__name__)
def test_distance_without_gradient_is_the_same_distance_bit_for_bit(ob):
    """The certificates ask for ``phi`` alone (``gradient=False``): it is the same number as
    with the gradient, bit for bit, also on the axis and at the centre (the fallbacks), for
    one point and for a batch of any shape."""
    c = np.asarray(getattr(ob, "center", (0, 0, 0)), dtype=float)
    x = rng.normal(size=(7, 40, 3)) * 1.5 + c
    x[0, 0] = c
    if isinstance(ob, Cylinder):
        x[0, 1] = c + 0.3 * np.asarray(ob.axis)
    phi, g = ob.signed_distance(x)
    phi0, g0 = ob.signed_distance(x, gradient=False)
    assert g0 is None and g.shape == x.shape
    assert np.array_equal(phi0, phi)
    assert ob.signed_distance(x[0, 0], gradient=False)[0] == phi[0, 0]


def test_invalid_obstacles_are_rejected():
    with pytest.raises(SpecError, match="radius"):
        Sphere(center=(0, 0, 0), radius=0.0)
    with pytest.raises(SpecError, match="axis"):
        Cylinder(center=(0, 0, 0), axis=(0, 0, 0), radius=1.0)
    with pytest.raises(SpecError, match="rotation"):
        Box(center=(0, 0, 0), half_sizes=(1, 1, 1), rotation=((1, 0, 0), (0, 1, 0), (0, 0, -1)))


@pytest.mark.parametrize("ob", SHAPES)
def test_obstacle_dicts_round_trip(ob):
    assert obstacle_from_dict(obstacle_to_dict(ob)) == ob


@pytest.mark.parametrize("data,key", [
    ({"type": "sphere", "center": [0, 0, 0], "radius": 1.0, "size": 2}, "size"),
    ({"type": "cylinder", "center": [0, 0, 0], "radius": 1.0, "height": 2.0}, "height"),
    ({"kind": "sphere", "center": [0, 0, 0], "radius": 1.0}, "type"),
    ({"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]}, "type"),
    ({"type": "box", "center": [0, 0, 0], "half_sizes": [1, 1, 1], "quat": [1, 0, 0, 0],
      "rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}, "quat"),
])
def test_one_name_per_key(data, key):
    # the aliases of twin 0.1 (height, size, kind, plane) are unknown keys, not synonyms
    with pytest.raises(SpecError) as e:
        obstacle_from_dict(data, "obstacles[0]")
    assert e.value.field == f"obstacles[0].{key}"
