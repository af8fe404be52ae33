"""No spec flag is silently ignored (issue 24, finding 4): every key of ``[arm]``, its rings
and sectors, ``[loads]`` and ``[twin]`` is walked, changed, and checked to change what it
should (the loaded statics, the settled twin, the twin's model or its settle) and nothing it
should not. A key added to a spec dataclass without a row here fails the walk. And the one that
was ignored: ``inextensible`` makes the twin agree with the inextensible statics to second
order in N, like the extensible arm."""

import dataclasses

import numpy as np
import pytest

from tests.conftest import ROOT
from twin.model.rod import equilibrium, loads_for_gravity_number
from twin.model.section import section
from twin.sim import Twin, TwinParams, params_from_scenario, settle, settle_options_from_scenario
from twin.sim.params import physical_params
from twin.spec.arm import Arm, RadiusProfile, Ring, Sectors
from twin.spec.loads import Loads
from twin.spec.scenario import TwinSettings, load_scenario

GAMMA = np.array([-1.0, -0.5, -2.0])
N = 8


def base():
    sc = load_scenario(ROOT / "models" / "scenarios" / "fig2b.toml")
    arm = dataclasses.replace(sc.arm, density=None)
    loads = loads_for_gravity_number(arm, 2.0, (0.0, -1.0, 0.0))
    return dataclasses.replace(sc, arm=arm, loads=loads)


def observe(sc):
    """What a key may change: the statics' tip, the settled twin's tip, the twin's model
    (its compiled numbers), the settle's options and the physical-time damping."""
    params = params_from_scenario(sc, n_segments=sc.twin.segments)
    tw = Twin(sc.arm, params, GAMMA)
    m = tw.model
    model = np.concatenate([[m.opt.timestep, m.opt.viscosity, m.opt.density], m.opt.gravity,
                            m.dof_damping,
                            m.jnt_stiffness, m.body_mass])
    res = settle(tw, GAMMA)
    assert res.settled
    phys = (physical_params(sc.arm, params).damping
            if sc.arm.retardation_time is not None else None)
    return {"statics": equilibrium(sc.arm, GAMMA, sc.loads).r[-1], "twin": res.tip,
            "model": model, "settle": settle_options_from_scenario(sc), "physical": phys,
            "name": (sc.arm.name, tuple(r.name for r in sc.arm.rings))}


def ring0(sc, **kw):
    rings = (dataclasses.replace(sc.arm.rings[0], **kw),) + sc.arm.rings[1:]
    return dataclasses.replace(sc, arm=dataclasses.replace(sc.arm, rings=rings))


def k1(sc):
    return float(section(sc.arm).K[1])


def arm_mass(sc):
    return sc.loads.density * np.pi * sc.arm.outer_radius**2 * sc.arm.length


def tip_volume(sc, fraction):
    """A payload of 0.2 arm masses in a fluid half the arm's density, displacing ``fraction``
    of its own mass of the fluid (``tip_volume``)."""
    m, rho_f = 0.2 * arm_mass(sc), 0.5 * sc.loads.density
    return loads_key(tip_mass=m, fluid_density=rho_f, tip_volume=fraction * m / rho_f)(sc)


def arm_key(**kw):
    return lambda sc: dataclasses.replace(sc, arm=dataclasses.replace(sc.arm, **kw))


def loads_key(**kw):
    return lambda sc: dataclasses.replace(sc, loads=dataclasses.replace(sc.loads, **kw))


def twin_key(**kw):
    return lambda sc: dataclasses.replace(sc, twin=dataclasses.replace(sc.twin, **kw))


PHYSICS = {"statics", "twin", "model"}
# key -> ([the start,] the change, what it must change; everything else must stay the same)
ARM = {
    "length": (arm_key(length=11.0), PHYSICS),
    "rings": (lambda sc: ring0(sc, young=1.2), PHYSICS),
    "filled": (arm_key(filled=False), PHYSICS),
    "name": (arm_key(name="other"), {"name"}),
    "inextensible": (arm_key(inextensible=True), PHYSICS),
    "density": (lambda sc: dataclasses.replace(sc, arm=dataclasses.replace(
        sc.arm, density=2 * sc.loads.density), loads=dataclasses.replace(sc.loads,
                                                                          density=None)),
                PHYSICS),
    "core_young": (arm_key(core_young=0.5), PHYSICS),
    "core_poisson": (arm_key(core_poisson=0.3), PHYSICS),
    "units": (arm_key(units="SI"), set()),  # a label, recorded with runs
    "retardation_time": (arm_key(retardation_time=0.5), {"physical"}),
}
RING = {
    "inner_radius": (lambda sc: ring0(sc, inner_radius=0.25), PHYSICS),
    "outer_radius": (lambda sc: ring0(sc, outer_radius=0.45), PHYSICS),
    "helix_angle": (lambda sc: ring0(sc, helix_angle=0.5), PHYSICS),
    "young": (lambda sc: ring0(sc, young=1.2), PHYSICS),
    "poisson": (lambda sc: ring0(sc, poisson=0.3), PHYSICS),
    "sectors": (lambda sc: ring0(sc, sectors=Sectors(count=3, width=0.6)), PHYSICS),
    "name": (lambda sc: ring0(sc, name="outer"), {"name"}),
    "inner_radius_tip": (lambda sc: ring0(sc, inner_radius_tip=0.2), PHYSICS),
    "outer_radius_tip": (lambda sc: ring0(sc, outer_radius_tip=0.35), PHYSICS),
    "profile": (lambda sc: ring0(sc, profile=RadiusProfile(Z=(0.0, 5.0, 10.0),
                                                           inner=(0.3, 0.28, 0.25),
                                                           outer=(0.4, 0.38, 0.35))), PHYSICS),
    "fiber_angle_out_of_plane": (lambda sc: ring0(sc, fiber_angle_out_of_plane=0.2), PHYSICS),
    "gain": (lambda sc: ring0(sc, gain=1.3), PHYSICS),
    "offset": (lambda sc: ring0(sc, offset=-0.5), PHYSICS),
}
SECTORS = {
    "count": (lambda sc: ring0(sc, sectors=Sectors(count=3, width=0.5)), PHYSICS),
    "width": (lambda sc: ring0(sc, sectors=Sectors(width=0.6)), PHYSICS),
    "offset": (lambda sc: ring0(sc, sectors=Sectors(offset=0.3)), PHYSICS - {"model"}),
}
LOADS = {
    "gravity": (loads_key(gravity=(0.0, 0.0, -1.0)), PHYSICS),
    "density": (lambda sc: loads_key(density=1.5 * sc.loads.density)(sc), PHYSICS),
    "tip_mass": (lambda sc: loads_key(tip_mass=0.2 * arm_mass(sc))(sc), PHYSICS),
    # load numbers 0.5 and 0.3 (tip force L^2 / K1, moment L / K1): moderate bends
    "tip_force": (lambda sc: loads_key(tip_force=(0.5 * k1(sc) / sc.arm.length**2, 0.0,
                                                  0.0))(sc), {"statics", "twin"}),
    "tip_moment": (lambda sc: loads_key(tip_moment=(0.3 * k1(sc) / sc.arm.length, 0.0,
                                                    0.0))(sc), {"statics", "twin"}),
    # buoyancy: half the weight, in both; the fluid's density also sets MuJoCo's drag
    "fluid_density": (lambda sc: loads_key(fluid_density=0.5 * sc.loads.density)(sc), PHYSICS),
    # drag only: the rest is the same (to the settle tolerance), the model is not
    "fluid_viscosity": (loads_key(fluid_viscosity=1e-4), {"model"}),
    "tip_volume": (lambda sc: tip_volume(sc, 0.0), lambda sc: tip_volume(sc, 1.0),
                   {"statics", "twin"}),  # buoyancy is an applied force, not the model
}
TWIN = {
    "segments": (twin_key(segments=10), {"twin", "model"}),
    "timestep": (twin_key(timestep=0.3), {"model"}),
    "damping": (twin_key(damping=2.0), {"model"}),
    "tolerance": (twin_key(tolerance=0.05), set()),  # the verdicts' (tests/loop)
    "settle_speed": (twin_key(settle_speed=1e-7), {"settle"}),
    "settle_max_steps": (twin_key(settle_max_steps=500), {"settle"}),
    "host": (None, None),  # tests/sim/test_host.py: the arm in a host model
    "mount": (None, None),
    # twin simulate's (tests/loop/test_simulate_defect.py); the model and a plain settle: not
    "defect_correction": (twin_key(defect_correction=True), set()),
}
TABLES = [(Arm, ARM), (Ring, RING), (Sectors, SECTORS), (Loads, LOADS), (TwinSettings, TWIN)]


def test_every_key_has_a_row():
    for cls, table in TABLES:
        assert set(table) == {f.name for f in dataclasses.fields(cls)}, cls.__name__


def _same(a, b, what):
    if what in ("statics", "twin"):
        # the twin's settle tolerance is 1e-6 L a step: same rest within a few of them
        return np.linalg.norm(np.asarray(a) - np.asarray(b)) <= 3e-5 * 10
    if what == "model":
        return a.shape == b.shape and np.array_equal(a, b)
    return a == b


@pytest.mark.parametrize("table, key", [(t, k) for t, (_, rows) in
                                        zip(("arm", "ring", "sectors", "loads", "twin"),
                                            TABLES, strict=True)
                                        for k in rows])
def test_each_key_changes_what_it_should(table, key):
    row = dict(zip(("arm", "ring", "sectors", "loads", "twin"),
                   (t for _, t in TABLES), strict=True))[table][key]
    start, (change, expect) = (row[0], row[1:]) if len(row) == 3 else (None, row)
    if change is None:
        pytest.skip("covered by tests/sim/test_host.py")
    sc0 = base()
    sc0 = dataclasses.replace(sc0, twin=dataclasses.replace(sc0.twin, segments=N))
    if key in ("fiber_angle_out_of_plane",):  # needs a taper to mean anything: compare tapered
        sc0 = ring0(sc0, outer_radius_tip=0.35)
    a, b = observe(sc0 if start is None else start(sc0)), observe(change(sc0))
    for what in a:
        changed = not _same(a[what], b[what], what)
        assert changed == (what in expect), (
            f"{table}.{key}: {what} {'changed' if changed else 'did not change'}")


@pytest.mark.parametrize("inextensible", [False, True])
def test_inextensible_twin_converges_to_its_statics(arms, inextensible):
    """Fig. 2(b) at gravity number 5 sideways: twin vs statics drops 4x per doubling of N
    (second order) for the inextensible arm too (it was stuck at 5e-4 L, the extensible
    twin's answer)."""
    arm = dataclasses.replace(arms["fig2b"], inextensible=inextensible)
    loads = loads_for_gravity_number(arm, 5.0, (0.0, -1.0, 0.0))
    st = equilibrium(arm, GAMMA, loads).r[-1]
    err = []
    for n in (20, 40):
        res = settle(Twin(arm, TwinParams(n_segments=n, loads=loads), GAMMA), GAMMA)
        assert res.settled
        err.append(np.linalg.norm(res.tip - st) / arm.length)
    assert 3.5 < err[0] / err[1] < 4.5
    assert err[1] < 2.5e-4
