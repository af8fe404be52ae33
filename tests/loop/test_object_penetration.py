"""The settled arm checked against free objects at their poses (twin/loop/rest_checks.py,
:func:`object_penetration`; issue 24 finding 1 for ``[[objects]]``): the depth of the arm's
surface inside an object moved (and turned) to where it rests, against hand computations on
the straight Fig. 2(b) arm (``R0 = 0.4``, ``L = 10``, axis along z)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from twin.loop.rest_checks import (
    PENETRATION_LIMIT,
    PenetrationWatch,
    object_penetration,
    object_shapes,
)
from twin.sim import Twin, TwinParams
from twin.spec.arm import load_arm

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def arm():
    return load_arm(ROOT / "models" / "arms" / "fig2b.toml")


def _twin(arm, shape: dict) -> Twin:
    return Twin(arm, TwinParams(n_segments=20, objects=({**shape, "mass": 0.1},)))


def _move(twin: Twin, pos, quat=(1.0, 0.0, 0.0, 0.0)) -> None:
    """Put free object 0 at ``pos`` turned by ``quat`` (its free joint), at rest."""
    adr = int(twin.model.jnt_qposadr[twin.model.joint("object0").id])
    twin.data.qpos[adr:adr + 7] = [*pos, *quat]
    twin.forward()


def test_an_object_clear_of_the_arm_is_no_penetration(arm):
    tw = _twin(arm, {"type": "sphere", "center": [3.0, 0.0, 5.0], "radius": 0.5,
                     "name": "ball"})
    assert object_penetration(tw) is None
    assert PenetrationWatch(tw).verdict() is None


def test_a_sphere_moved_into_the_arm(arm):
    """Sphere r = 0.5 moved from x = 3 to 0.6 from the axis at z = 5 (a node, Z = 5): the
    surface is R0 + r - 0.6 = 0.3 inside it, at Z = 5; the watch of a settle (no static
    obstacles) reports it as a free object."""
    tw = _twin(arm, {"type": "sphere", "center": [3.0, 0.0, 5.0], "radius": 0.5,
                     "name": "ball"})
    _move(tw, (0.6, 0.0, 5.0))
    pen = object_penetration(tw)
    assert pen is not None and pen.kind == "object" and pen.obstacle == "ball"
    assert pen.index == 0
    assert pen.depth == pytest.approx(0.3, abs=1e-12)
    assert pen.Z == pytest.approx(5.0, abs=1e-12)
    watch = PenetrationWatch(tw)
    assert watch.watching and watch.verdict() == pen
    assert pen.to_dict()["kind"] == "object"
    assert "free object 'ball'" in pen.describe(arm.outer_radius, arm.length)
    # just inside the contact model's limit: not a penetration
    r = 0.5 + arm.outer_radius - 0.5 * PENETRATION_LIMIT * arm.outer_radius
    _move(tw, (r, 0.0, 5.0))
    assert object_penetration(tw) is None


def test_a_box_is_judged_at_its_turned_pose(arm):
    """Box half sizes (1, 0.1, 0.1) centred 0.45 from the axis at z = 5. Unturned it spans x
    in [-0.55, 1.45]: the centreline is inside, 0.1 from its nearest face, the surface R0 + 0.1
    = 0.5 deep. Turned 90 degrees about z its long side lies along y and it spans x in [0.35,
    0.55]: the surface is R0 - 0.35 = 0.05 deep (0.125 R0, beyond the 0.05 R0 limit), at
    4.9 <= Z <= 5.1; the shape is the object's at its pose."""
    tw = _twin(arm, {"type": "box", "center": [4.0, 0.0, 5.0], "half_sizes": [1.0, 0.1, 0.1],
                     "name": "crate"})
    _move(tw, (0.45, 0.0, 5.0))
    assert object_penetration(tw).depth == pytest.approx(0.5, abs=1e-12)
    c = math.cos(math.pi / 4)
    _move(tw, (0.45, 0.0, 5.0), (c, 0.0, 0.0, c))
    (box,) = object_shapes(tw)
    assert np.allclose(np.asarray(box.rotation)[:, 0], [0.0, 1.0, 0.0], atol=1e-12)
    pen = object_penetration(tw)
    assert pen.depth == pytest.approx(0.05, abs=1e-12)
    assert 4.9 - 1e-12 <= pen.Z <= 5.1 + 1e-12


def test_a_turned_cylinder_takes_its_axis_along(arm):
    """A log (radius 0.1, length 2) along x at 0.45 from the axis: turned 90 degrees about z
    its axis lies along y, its surface 0.35 from the centreline (depth R0 - 0.35 = 0.05);
    unturned the centreline runs through it (depth R0 + 0.1 = 0.5)."""
    tw = _twin(arm, {"type": "cylinder", "center": [4.0, 0.0, 5.0], "axis": [1.0, 0.0, 0.0],
                     "radius": 0.1, "length": 2.0})
    _move(tw, (0.45, 0.0, 5.0))
    assert object_penetration(tw).depth == pytest.approx(0.5, abs=1e-12)
    c = math.cos(math.pi / 4)
    _move(tw, (0.45, 0.0, 5.0), (c, 0.0, 0.0, c))
    pen = object_penetration(tw)
    assert pen.obstacle == "objects[0]"
    assert pen.depth == pytest.approx(0.05, abs=1e-12)
