"""The validate verdict names the first cause that applies, and says "under load" only when
there is a load (twin.loop.validate.judge, the rule of its module docstring)."""

import pytest

from twin.loop.validate import VERDICTS, judge

BASE = dict(settled=True, twin_error=0.05, tolerance=0.02, path_at_goal=True,
            model_error=1e-9, contacts=0, loaded=False)


@pytest.mark.parametrize("change,verdict", [
    ({"twin_error": 0.01}, "met"),
    ({"twin_error": 0.01, "loaded": True}, "met"),
    ({"settled": False}, "not_settled"),
    ({"path_at_goal": False}, "stops_short"),
    ({"model_error": 0.05}, "unreachable"),
    ({"contacts": 3}, "blocked_by_contact"),
    ({"loaded": True}, "missed_under_load"),
    ({"loaded": True, "planned_under_load": True}, "missed_under_load"),
    ({}, "twin_disagrees"),
    # the order of the causes: a path that stops short is named before an unreachable goal
    ({"path_at_goal": False, "model_error": 0.05, "contacts": 2}, "stops_short"),
    ({"model_error": 0.05, "contacts": 2, "loaded": True}, "unreachable"),
])
def test_first_cause_that_applies(change, verdict):
    v, cause = judge(**{**BASE, **change})
    assert v == verdict and v in VERDICTS
    assert ("under load" in cause) == (verdict in ("met", "missed_under_load")
                                       and {**BASE, **change}["loaded"])
    assert "\n" not in cause and cause


def test_a_loaded_plan_that_misses_does_not_suggest_planning_under_load():
    _, cause = judge(**{**BASE, "loaded": True, "planned_under_load": True})
    assert "--under-loads" not in cause and "loaded statics plan reaches it" in cause
    _, cause = judge(**{**BASE, "loaded": True})
    assert "--under-loads" in cause
