"""Every shape kind goes through every stage: its signed distance (against MuJoCo's own
collision code, an independent computation), its MuJoCo geom, its scene entity in a recording,
its figure (surfaces on the shape's surface). The capsule obstacle in particular: exact
signed distance and MJCF (the support force of a propped cantilever resting on one is in
tests/sim/test_twin.py, with the cylinder's)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from twin.record import foxglove as fg
from twin.record import run_log
from twin.sim import Twin
from twin.sim.build import build_spec, shape_geom, to_mjcf
from twin.sim.params import TwinParams
from twin.spec.obstacles import (
    FREE_KINDS,
    KINDS,
    Capsule,
    FreeObject,
    by_kind,
    obstacle_from_dict,
    obstacle_to_dict,
)
from twin.viz import paths
from twin.viz import recording as viz

#: One obstacle of every kind, clear of the clamp (the arms are 10 long along +z).
EXAMPLES = {
    "sphere": {"type": "sphere", "center": (2.0, 0.5, 6.0), "radius": 0.8},
    "cylinder": {"type": "cylinder", "center": (-2.0, 1.0, 4.0), "axis": (1.0, 1.0, 0.0),
                 "radius": 0.5, "length": 3.0},
    "box": {"type": "box", "center": (3.0, -2.0, 2.0), "half_sizes": (0.5, 1.0, 1.5),
            "quat": (0.9, 0.1, 0.3, -0.2)},
    "halfspace": {"type": "halfspace", "point": (0.0, 0.0, -1.0), "normal": (0.2, 0.0, 1.0)},
    "capsule": {"type": "capsule", "center": (0.0, -2.5, 6.0), "axis": (1.0, 0.0, 0.3),
                "radius": 0.6, "length": 4.0, "name": "table edge"},
}
GEOM_TYPES = {"sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
              "box": mujoco.mjtGeom.mjGEOM_BOX, "halfspace": mujoco.mjtGeom.mjGEOM_PLANE,
              "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE}


def test_every_kind_has_an_example():
    assert set(EXAMPLES) == set(KINDS) == set(GEOM_TYPES)


def _probe_model(ob, L: float = 10.0):
    """The shape's geom and a tiny probe sphere on a mocap body, for mj_geomDistance."""
    spec = mujoco.MjSpec()
    spec.option.ccd_tolerance = 1e-12
    spec.worldbody.add_geom(name="shape", **shape_geom(ob, L))
    probe = spec.worldbody.add_body(name="probe", mocap=True)
    probe.add_geom(name="probe", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[1e-3, 0, 0])
    m = spec.compile()
    return m, mujoco.MjData(m)


@pytest.mark.parametrize("kind", sorted(EXAMPLES))
def test_signed_distance_is_mujocos(kind):
    """Outside, MuJoCo's distance between the geom and a probe ball of radius eps is
    ``phi - eps``; ``phi`` is 1-Lipschitz and its gradient matches finite differences."""
    ob = obstacle_from_dict(EXAMPLES[kind])
    assert obstacle_from_dict(obstacle_to_dict(ob)) == ob  # the recordings' round trip
    m, d = _probe_model(ob)
    rng = np.random.default_rng(3)
    anchor = np.asarray(getattr(ob, "center", None) or ob.point)
    x = anchor + rng.uniform(-3.5, 3.5, size=(300, 3))
    phi, grad = ob.signed_distance(x)
    phi_only, none = ob.signed_distance(x, gradient=False)
    assert none is None and np.array_equal(phi, phi_only)
    checked = 0
    for xi, p in zip(x, phi, strict=True):
        if not 0.05 < p < 2.0:  # MuJoCo's distance is searched up to distmax
            continue
        d.mocap_pos[0] = xi
        mujoco.mj_kinematics(m, d)
        dist = mujoco.mj_geomDistance(m, d, 0, 1, 5.0, None)
        assert abs(dist - (p - 1e-3)) < 1e-6, (kind, xi, p, dist)
        checked += 1
    assert checked > 50
    h = 1e-6
    for e in np.eye(3):
        fd = (ob.signed_distance(x + h * e, gradient=False)[0]
              - ob.signed_distance(x - h * e, gradient=False)[0]) / (2 * h)
        smooth = np.abs(fd - grad @ e) < 1e-5
        assert smooth.mean() > 0.97  # all but points within h of the medial set
    y = x + rng.normal(size=x.shape)
    lip = np.abs(ob.signed_distance(y, gradient=False)[0] - phi)
    assert np.all(lip <= np.linalg.norm(y - x, axis=1) * (1 + 1e-12))


def test_capsule_signed_distance_is_the_distance_to_its_segment():
    """Inside and out: ``phi`` is the distance to the segment (brute force over 2e4 points of
    it, error <= (l / 2e4)^2 / (8 phi)) less the radius; on the caps' side MuJoCo's
    penetration depth of a probe ball is ``eps - phi``."""
    ob = obstacle_from_dict(EXAMPLES["capsule"])
    a, b = ob.ends()
    s = np.linspace(0.0, 1.0, 20001)
    seg = a + s[:, None] * (b - a)
    rng = np.random.default_rng(5)
    x = np.asarray(ob.center) + rng.uniform(-3.5, 3.5, size=(400, 3))
    brute = np.min(np.linalg.norm(x[:, None, :] - seg[None], axis=-1), axis=1) - ob.radius
    phi, _ = ob.signed_distance(x)
    assert np.any(phi < 0) and np.any(phi > 0)
    np.testing.assert_allclose(phi, brute, atol=1e-7)
    m, d = _probe_model(ob)
    for xi, p in zip(x, phi, strict=True):
        if -0.3 < p < -0.01:  # a probe inside: MuJoCo's capsule-sphere penetration
            d.mocap_pos[0] = xi
            mujoco.mj_kinematics(m, d)
            assert abs(mujoco.mj_geomDistance(m, d, 0, 1, 1.0, None) - (p - 1e-3)) < 1e-9
    assert ob.volume == pytest.approx(np.pi * 0.36 * 4.0 + 4 / 3 * np.pi * 0.6**3, rel=1e-15)


@pytest.mark.parametrize("kind", sorted(EXAMPLES))
def test_every_kind_goes_through_every_stage(kind, arms):
    ob = obstacle_from_dict(EXAMPLES[kind])
    arm = arms["fig2b"]
    # MJCF: the twin's model holds the obstacle as a geom of the kind's MuJoCo type
    spec = build_spec(arm, TwinParams(n_segments=4, obstacles=(ob,)))
    m = mujoco.MjModel.from_xml_string(to_mjcf(spec))
    g = m.geom("obstacle0")
    assert g.type[0] == GEOM_TYPES[kind]
    # scene entity: valid foxglove primitives, all on or inside the shape
    prims = run_log._obstacle_primitives(ob, 3 * arm.length)
    entity = fg.scene_entity("obstacles", run_log.WORLD, 0, **prims)
    assert sum(len(v) for k, v in entity.items() if isinstance(v, list)) >= 1
    centres = np.array([[p["pose"]["position"][c] for c in "xyz"]
                        for items in prims.values() for p in items])
    assert np.all(ob.signed_distance(centres, gradient=False)[0] <= 1e-12)
    # figure: the recording's surfaces lie on the surface; the path figure draws it
    lo, hi = np.full(3, -8.0), np.full(3, 12.0)
    grids = viz._surfaces(ob, lo, hi)
    pts = np.vstack([gr.reshape(-1, 3) for gr in grids])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    assert len(pts) > 50
    np.testing.assert_allclose(ob.signed_distance(pts, gradient=False)[0], 0.0, atol=1e-9)
    assert ob.label in viz._obstacle_label(0, ob, True)
    plt = pytest.importorskip("matplotlib.pyplot")
    fig = plt.figure()
    ax = fig.add_subplot(projection="3d")
    before = len(ax.collections)
    paths.draw_obstacles(ax, [ob], lo, hi)
    assert len(ax.collections) > before
    plt.close(fig)


@pytest.mark.parametrize("kind", FREE_KINDS)
def test_every_free_kind_goes_through_every_stage(kind, arms):
    """A free object of every kind: a body with the kind's geom and the object's mass in the
    model (its volume the shape's), and scene primitives on or inside the shape at its pose."""
    shape = obstacle_from_dict({**EXAMPLES[kind], "center": (0.0, 3.0, 6.0)})
    ob = FreeObject(shape, mass=0.01)
    assert ob.volume == shape.volume and 0 < ob.volume < np.inf
    tw = Twin(arms["fig2b"], TwinParams(n_segments=4, objects=(ob,)))
    body = tw.model.body("object0")
    assert body.mass[0] == pytest.approx(0.01, rel=1e-12)
    assert tw.model.geom("object0").type[0] == GEOM_TYPES[kind]
    tw.forward()
    prims = run_log._object_primitives(tw)
    centres = np.array([[p["pose"]["position"][c] for c in "xyz"]
                        for items in prims.values() for p in items])
    assert len(centres) and np.all(shape.signed_distance(centres, gradient=False)[0] <= 1e-12)


def test_a_kind_without_a_translation_names_the_stage():
    class Torus:
        kind = "torus"

    with pytest.raises(TypeError, match="twin.sim.build.*Torus"):
        shape_geom(Torus(), 1.0)
    with pytest.raises(TypeError, match="here"):
        by_kind({}, Capsule((0, 0, 5), (1, 0, 0), 1.0, 2.0), "here")
