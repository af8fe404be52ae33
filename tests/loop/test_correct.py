"""The twin-in-the-loop correction (twin.loop.correct): it must close the gap the continuous
plan leaves on the discrete twin, and report the error the twin really has."""

from __future__ import annotations

import numpy as np

from twin.control.loaded import solve_loaded
from twin.control.problem import Problem
from twin.loop import correct_in_twin
from twin.model.rod import loads_for_gravity_number
from twin.sim import Twin, TwinParams, settle
from twin.spec.scenario import load_scenario


def test_correction_closes_the_discretisation_gap():
    sc = load_scenario("models/scenarios/fig2b.toml")
    prob = Problem.from_scenario(sc)
    loads = loads_for_gravity_number(sc.arm, 0.3)
    plan = solve_loaded(prob, loads=loads)
    twin = Twin(sc.arm, TwinParams(n_segments=20, loads=loads), plan.gamma)
    target = np.asarray(sc.objective.terms[0].target)
    L = sc.arm.length
    start = np.linalg.norm(settle(twin, plan.gamma).tip - target) / L
    corr = correct_in_twin(prob, twin, plan.gamma, loads=loads, tolerance=1e-7,
                           max_iterations=4)
    # the plan is exact on the continuous rod: what is left is the twin's discretisation error
    # (~1e-4 L at N = 20); Broyden steps seeded by the statics Jacobian remove most of it
    assert corr.error_start == start
    assert corr.iterations >= 1
    assert corr.error < 0.1 * start
    # the reported error is the twin's, measured afresh (not a residual of the iteration)
    again = np.linalg.norm(settle(twin, corr.gamma).tip - target) / L
    assert abs(again - corr.error) <= 1e-12
