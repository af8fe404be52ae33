"""Contact in the twin is right and settles at any units (docs/contact.md).

The cases are those of scripts/contact_study.py at small N: the straight Fig. 2(b) arm in the
paper's units (density 1: accelerations ~1e-10, where MuJoCo's absolute default solver tolerance
stopped the solver after 0-1 iterations) and the same arm scaled to SI. Tolerances are the
measured values (docs/contact.md) with a safety factor.
"""

import importlib.util
from pathlib import Path

import mujoco
import numpy as np
import pytest

from twin.sim import Twin, settle
from twin.sim.balance import force_balance
from twin.sim.build import inertia_trace, solver_tolerance
from twin.sim.objects import object_outcomes

_spec = importlib.util.spec_from_file_location(
    "contact_study", Path(__file__).resolve().parents[2] / "scripts" / "contact_study.py")
study = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(study)


@pytest.mark.parametrize("friction", [0.0, 0.5])
def test_propped_cantilever_beam_theory_both_units(friction):
    """The support force of a propped cantilever (linear theory, G = 0.1) is met within 1.5%
    (measured 0.9% / 1.2% without / with friction at N = 20, the linear theory's own error at
    this load), in a few tens of steps, and both unit systems give the same shape (to round-off:
    measured 5e-14 L)."""
    tips = []
    for units in study.UNITS:
        row = study.run("cylinder", units, 20, friction)
        assert row["settled"] and row["steps"] < 200  # measured 33 / 51
        assert abs(row["beam"]) < 0.015
        assert row["penetration_R0"] < 5e-3  # measured 3e-6 / 1.8e-3 (friction: pyramidal cone)
        assert row["reloaded"] < 1e-6  # the reported forces hold the arm
        tips.append(row["tip_L"])
    assert np.max(np.abs(tips[0] - tips[1])) < 1e-9


def test_tip_contact_matches_statics_second_order():
    """A sphere under the tip: the loaded statics with the twin's contact forces as the tip
    load reproduces the twin's centerline to its discretisation error, which falls by about 4
    when N doubles (second order; measured 2.3e-4 L at N = 20)."""
    err = []
    for N in (10, 20):
        arm, p, _ = study.case("sphere", "SI", N, 0.0)
        tw = Twin(arm, p)
        res = settle(tw, np.zeros(3), tol=1e-9)
        assert res.settled and res.contacts.count >= 1
        fb = force_balance(tw, tol=1e-9)
        assert fb.statics_error is not None and fb.reloaded_error < 1e-7
        err.append(fb.statics_error)
    assert err[1] < 1e-3 and 3.0 < err[0] / err[1] < 5.0


def test_inertia_trace_estimate_is_mujocos():
    """The solver tolerance is scaled by an estimate of MuJoCo's own ``tr M`` (the quantity its
    termination criteria are divided by): it must match the compiled model's trace in both unit
    systems (measured within 0.7%), where the trace is dominated by rotational (nondim, L = 10)
    or by translational (SI, L = 0.3 m) inertia."""
    for units in study.UNITS:
        arm, p, _ = study.case("sphere", units, 20, 0.0)
        tw = Twin(arm, p)
        M = np.zeros((tw.model.nv, tw.model.nv))
        mujoco.mj_fullM(tw.model, tw.data, M)
        assert inertia_trace(arm, p) / np.trace(M) == pytest.approx(1.0, abs=0.02)
        assert tw.model.opt.tolerance == solver_tolerance(arm, p)


def test_free_object_resting_on_the_arm():
    """A free box resting on the arm near the tip (friction 0.8): the contact forces on the arm
    sum to the box's weight (measured to 1e-9), the forces hold the arm (the obstacle-free twin
    loaded by them: measured 8e-10 L), and the statics with them as a tip load matches to the
    twin's discretisation error, second order (measured 2.4e-3 / 5.9e-4 L at N = 8 / 16)."""
    err = []
    for N in (8, 16):
        arm, p, ex = study.case("object", "SI", N, 0.8)
        tw = Twin(arm, p)
        res = settle(tw, np.zeros(3), tol=1e-9)
        assert res.settled
        fb = force_balance(tw, tol=1e-9)
        weight = np.array([0.0, -ex["weight"], 0.0])
        assert np.max(np.abs(fb.total_force - weight)) < 1e-6 * ex["weight"]
        assert fb.reloaded_error < 1e-8
        err.append(fb.statics_error)
        # the reported pose: the box sits on the arm, R0 + its half height above the
        # centerline below its centre, within the slope there (~0.17): it rests on its upslope
        # edge (+0.17 x half length 0.02 L) and tilts (cos 0.17 = 0.986); measured 1.035
        (out,) = object_outcomes(tw)
        assert out.reached is None and out.target is None  # no target: nothing checked
        x = res.centerline
        y_arm = np.interp(out.position[2], x[:, 2], x[:, 1])
        lift = out.position[1] - y_arm
        assert 0.98 < lift / (arm.outer_radius + 0.01 * arm.length) < 1.08
    assert err[1] < 1e-3 and 3.0 < err[0] / err[1] < 5.0
