"""The defect correction of the twin's rest from the exact statics (twin/sim/defect.py; issue
24, finding 8): the corrected chain's loaded equilibrium is the discretised statics (within the
issue's 1e-4 L at N = 40 for a heavy arm in every orientation; that is the correction's
residual, 1e-9 L), and the independent check, an extra tip force the correction never saw: the
corrected twin stays within 5e-5 L of the statics of the new loads in every orientation, at
least 4x closer than the uncorrected twin (scripts/heavy_accuracy_study.py --defect-correction
40; docs/twin.md)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from twin.model.rod import equilibrium, loads_for_gravity_number
from twin.sim import Twin, TwinParams, settle
from twin.sim.defect import (
    TOL,
    apply_defect_correction,
    defect_correction,
    remove_defect_correction,
    statics_steps,
)
from twin.spec.arm import load_arm

ROOT = Path(__file__).resolve().parents[2]
GAMMA = np.array([-1.0, -0.5, -2.0])
N = 40
ORIENTATIONS = {"hanging": (0.0, 0.0, 1.0), "sideways": (0.0, -1.0, 0.0),
                "upright": (0.0, 0.0, -1.0)}


@pytest.fixture(scope="module")
def arm():
    return load_arm(ROOT / "models" / "arms" / "fig2b.toml")


def _errors(centerline, statics, L):
    every = (len(statics.r) - 1) // (len(centerline) - 1)
    return np.linalg.norm(centerline - statics.r[::every], axis=1) / L


@pytest.mark.parametrize("orientation", list(ORIENTATIONS))
def test_corrected_heavy_arm_is_the_statics_at_n40(arm, orientation):
    """G = 50, N = 40: uncorrected 3.9-4.8e-4 L at the tip (second order, large constants);
    corrected, every node within the correction's tolerance (1e-9 L) of the statics it was
    built from, so within the issue's 1e-4 L; the rest moved by a few mrad at most."""
    loads = loads_for_gravity_number(arm, 50.0, ORIENTATIONS[orientation])
    st = equilibrium(arm, GAMMA, loads, n_steps=statics_steps(N))
    plain = settle(Twin(arm, TwinParams(n_segments=N, loads=loads), GAMMA), GAMMA,
                   warm_start=True)
    assert plain.settled and _errors(plain.centerline, st, arm.length)[-1] > 1e-4
    tw = Twin(arm, TwinParams(n_segments=N, loads=loads), GAMMA)
    corr = defect_correction(tw, GAMMA, st)
    assert corr.residual <= TOL and 0 < corr.size < 1e-2
    apply_defect_correction(tw, corr)
    res = settle(tw, GAMMA, reset=False)
    assert res.settled
    err = _errors(res.centerline, st, arm.length)
    assert err.max() <= 2 * TOL
    assert err[-1] <= 1e-4


@pytest.mark.parametrize("orientation", list(ORIENTATIONS))
def test_correction_carries_over_to_a_load_it_never_saw(arm, orientation):
    """G = 20, N = 40, plus a tip force of 5% of the weight along (1, 1/2, 0) after the
    correction: the corrected twin is within 5e-5 L of the statics of the new loads at every
    node (measured 1.3 / 2.3 / 1.8e-5 L hanging / sideways / upright) and at least 4x closer
    than the uncorrected twin (3.2 / 2.4 / 3.3e-4 L)."""
    loads = loads_for_gravity_number(arm, 20.0, ORIENTATIONS[orientation])
    st = equilibrium(arm, GAMMA, loads, n_steps=statics_steps(N))
    F = 0.05 * float(np.linalg.norm(st.base_force)) * np.array([1.0, 0.5, 0.0]) / math.hypot(1, .5)
    loads2 = dataclasses.replace(loads, tip_force=tuple(F))
    st2 = equilibrium(arm, GAMMA, loads2, n_steps=statics_steps(N))
    tw = Twin(arm, TwinParams(n_segments=N, loads=loads), GAMMA)
    apply_defect_correction(tw, defect_correction(tw, GAMMA, st))
    tw.data.xfrc_applied[tw.layout.tip, :3] += F
    corrected = settle(tw, GAMMA, reset=False)
    plain = settle(Twin(arm, TwinParams(n_segments=N, loads=loads2), GAMMA), GAMMA,
                   warm_start=True)
    assert corrected.settled and plain.settled
    e_corr = _errors(corrected.centerline, st2, arm.length).max()
    e_plain = _errors(plain.centerline, st2, arm.length).max()
    assert e_corr <= 5e-5
    assert e_corr < 0.25 * e_plain


def test_removing_the_correction_gives_the_uncorrected_twin_back(arm):
    """After remove_defect_correction the twin settles bitwise as a fresh one does."""
    loads = loads_for_gravity_number(arm, 20.0, ORIENTATIONS["sideways"])
    tw = Twin(arm, TwinParams(n_segments=20, loads=loads), GAMMA)
    apply_defect_correction(tw, defect_correction(tw, GAMMA))
    remove_defect_correction(tw)
    a = settle(tw, GAMMA, warm_start=True)
    b = settle(Twin(arm, TwinParams(n_segments=20, loads=loads), GAMMA), GAMMA, warm_start=True)
    assert np.array_equal(a.centerline, b.centerline)
