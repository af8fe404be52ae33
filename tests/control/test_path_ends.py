"""`twin path` on every shipped scenario: the last pose is the goal, or the command says the path
stops short, by how much, and exits non-zero. The claim is checked against an independent
recomputation of the last pose's goal error (the intrinsic shape at that activation)."""

import json
from pathlib import Path

import numpy as np
import pytest

from twin.cli import main
from twin.model.kinematics import intrinsic_shape
from twin.spec.scenario import ConfigurationTerm, EndpointTerm, load_scenario

SCENARIOS = sorted((Path(__file__).resolve().parents[2] / "models" / "scenarios").glob("*.toml"))


def _independent_error(sc, gamma) -> float:
    """The worst position term's error / L of the pose ``gamma``, written out here from the
    definition (endpoint distance; configuration weighted RMS distance)."""
    arm, L = sc.arm, sc.arm.length
    worst = 0.0
    for term in sc.objective.terms:
        if isinstance(term, EndpointTerm):
            tip = intrinsic_shape(arm, gamma, np.array([L])).r[-1]
            worst = max(worst, float(np.linalg.norm(tip - np.asarray(term.target))) / L)
        elif isinstance(term, ConfigurationTerm):
            Z = np.asarray(term.at, dtype=float)
            order = np.argsort(Z)
            r = np.empty((len(Z), 3))
            r[order] = intrinsic_shape(arm, gamma, Z[order]).r
            w = np.asarray(term.weights, dtype=float)
            d2 = np.sum((r - np.asarray(term.points)) ** 2, axis=1)
            worst = max(worst, float(np.sqrt(d2 @ w / w.sum())) / L)
    return worst


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_path_ends_at_its_goal_or_says_so(path, capsys):
    code = main(["path", str(path), "--json", "--quiet"])
    data = json.loads(capsys.readouterr().out)
    sc = load_scenario(path)
    last = np.asarray(data["gamma"][-1])
    err = _independent_error(sc, last)
    # the same measure; the two Magnus grids (solver plan vs default step) differ by their
    # stated accuracy, 1e-9 L (docs/physics.md Sec. 4)
    assert data["end_error"] == pytest.approx(err, rel=1e-6, abs=1e-9)
    goal_err = data["goal"]["error"]
    if data["at_goal"]:
        # the last pose is the goal solve's, or one as good (another exact hit)
        if not np.allclose(last, data["goal"]["gamma"], rtol=0, atol=1e-12):
            assert err <= max(goal_err, sc.solver.tolerance) + 1e-9
        assert not data["stops_short"]
        assert code == (0 if data["clear"] else 1)
    else:
        assert data["stops_short"] and code == 1
        assert err > goal_err  # it says it stops short, and it does
    if data["goal"]["reached"] and data["at_goal"]:
        tol = sc.solver.tolerance
        assert err <= tol
