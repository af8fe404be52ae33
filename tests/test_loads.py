"""Every field of :class:`~twin.spec.loads.Loads` acts in the statics and in the twin as physics
says: each case switches one field on, and the change of the tip is the linear cantilever's
(docs/physics.md Sec. 8) in sign and size, in the loaded Kirchhoff rod and in the MuJoCo twin.
The list of cases is checked against the dataclass's fields, so a new load that a stage
silently ignores fails here."""

from __future__ import annotations

import dataclasses
import functools

import mujoco
import numpy as np
import pytest

from twin.model.rod import equilibrium
from twin.model.section import section
from twin.sim import Twin, TwinParams, settle
from twin.spec.loads import FIELDS as LOAD_FIELDS
from twin.spec.loads import Loads

N = 20  # twin segments: discretisation error ~1e-3 of the deflection (second order)
EZ = np.array([0.0, 0.0, 1.0])


def linear_tip(arm, loads: Loads) -> np.ndarray:
    """The straight cantilever's tip deflection in linear theory: the distributed weight
    ``w = (rho - rho_f) A g`` gives ``w L^4 / (8 EI)``, the tip force (with the payload's net
    weight ``(m_t - rho_f V) g``) ``F L^3 / (3 EI)``, the tip moment ``(M x e_z) L^2 / (2 EI)``."""
    EI, A, L = float(section(arm).K[1]), section(arm).area, arm.length
    g = np.asarray(loads.gravity)
    rho = loads.density if loads.density is not None else (arm.density or 1.0)
    w = (rho - loads.fluid_density) * A * g
    F = loads.tip_load  # tip_force + tip_net_mass * gravity
    M = np.asarray(loads.tip_moment)
    return w * L**4 / (8 * EI) + F * L**3 / (3 * EI) + np.cross(M, EZ) * L**2 / (2 * EI)


def _cases(arm):
    """``{field: (loads without it, loads with it)}``, each deflecting the tip by ~2e-3 L."""
    EI, A, L = float(section(arm).K[1]), section(arm).area, arm.length
    rho = 2e-3 * 8 * EI / (A * L**3)  # weight alone: 2e-3 L under |g| = 1
    grav = Loads(density=rho, gravity=(0.0, -1.0, 0.0))
    m_t = 2e-3 * 3 * EI / L**2  # a payload of weight 2e-3 L of tip deflection
    wet = dataclasses.replace(grav, fluid_density=0.3 * rho, tip_mass=m_t)
    return {
        "gravity": (Loads(density=rho), grav),
        "density": (grav, dataclasses.replace(grav, density=1.5 * rho)),
        "tip_mass": (grav, dataclasses.replace(grav, tip_mass=m_t)),
        "tip_force": (Loads(), Loads(tip_force=(2e-3 * 3 * EI / L**2, 0.0, 0.0))),
        "tip_moment": (Loads(), Loads(tip_moment=(2e-3 * 2 * EI / L, 0.0, 0.0))),
        "fluid_density": (grav, dataclasses.replace(grav, fluid_density=0.3 * rho)),
        "tip_volume": (wet, dataclasses.replace(wet, tip_volume=0.5 * m_t / (0.3 * rho))),
        # a kinematic viscosity nu = mu / rho_f of 0.01 L^2 / tau1-ish: drag, no stiff damping
        "fluid_viscosity": (grav, dataclasses.replace(grav, fluid_viscosity=1e-2 * rho)),
    }


def test_the_cases_are_every_field(arms):
    fields = [f.name for f in dataclasses.fields(Loads)]
    assert set(_cases(arms["fig2b"])) == set(fields)
    assert list(LOAD_FIELDS) == fields  # the scenario reads every field, in their order


def _statics_tip(arm, loads):
    return equilibrium(arm, np.zeros(arm.n_gamma), loads, n_steps=200).r[-1]


@functools.cache
def _settled(arm, loads) -> tuple[np.ndarray, Twin]:
    """The twin settled under ``loads`` (cached: several cases share their baseline)."""
    tw = Twin(arm, TwinParams(n_segments=N, loads=loads))
    res = settle(tw, np.zeros(arm.n_gamma), tol=1e-9, max_steps=20000)
    assert res.settled, res.diagnosis
    return res.centerline[-1], tw


def _twin_tip(arm, loads):
    return _settled(arm, loads)


@pytest.mark.parametrize("field", ["gravity", "density", "tip_mass", "tip_force", "tip_moment",
                                   "fluid_density", "tip_volume"])
def test_each_load_moves_the_tip_as_a_cantilever(arms, field):
    """The tip's change is the linear prediction's: statics within 1% (the geometric
    nonlinearity, ~ the deflection 2e-3 L), the twin within 2% (its discretisation at N = 20
    on top)."""
    arm = arms["fig2b"]
    without, with_ = _cases(arm)[field]
    predicted = linear_tip(arm, with_) - linear_tip(arm, without)
    size = float(np.linalg.norm(predicted))
    assert size > 5e-4 * arm.length  # the case does load the arm
    statics = _statics_tip(arm, with_) - _statics_tip(arm, without)
    assert np.linalg.norm(statics - predicted) < 0.01 * size, (statics, predicted)
    twin = _twin_tip(arm, with_)[0] - _twin_tip(arm, without)[0]
    assert np.linalg.norm(twin - predicted) < 0.02 * size, (twin, predicted)


def test_viscosity_drags_the_moving_twin_and_leaves_the_equilibrium(arms):
    """The viscosity is drag: the statics do not see it (bit for bit), the settled twin is where
    it is without it (to the settle tolerance), and moving, MuJoCo's fluid force opposes the
    motion (negative power)."""
    arm = arms["fig2b"]
    without, with_ = _cases(arm)["fluid_viscosity"]
    assert np.array_equal(_statics_tip(arm, with_), _statics_tip(arm, without))
    tip0, _ = _twin_tip(arm, without)
    tip1, tw = _twin_tip(arm, with_)
    assert np.linalg.norm(tip1 - tip0) < 1e-6 * arm.length
    assert tw.model.opt.viscosity == with_.fluid_viscosity
    rng = np.random.default_rng(0)
    tw.data.qvel[:] = rng.normal(size=tw.model.nv)
    mujoco.mj_forward(tw.model, tw.data)
    assert float(tw.data.qfrc_fluid @ tw.data.qvel) < 0
