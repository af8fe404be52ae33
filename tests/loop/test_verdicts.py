"""The validate verdict names the first cause that applies, and says "under load" only when
there is a load (twin.loop.validate.judge, the rule of its module docstring)."""

from types import SimpleNamespace

import pytest

from twin.loop.validate import VERDICTS, judge
from twin.sim.run import PathResult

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


def test_an_unsettled_path_names_the_waypoint_that_did_not_settle():
    """A path settles waypoint by waypoint: the cause names the first one that did not (the
    path's diagnosis), not "the last waypoint", which may well have settled."""
    def w(settled, diagnosis=""):  # the two fields of a SettleResult the path reads
        return SimpleNamespace(settled=settled, diagnosis=diagnosis)

    path = PathResult(waypoints=(w(True), w(False, "contact chatter"), w(True)))
    assert not path.settled and path.diagnosis == "waypoint 2 of 3: contact chatter"
    v, cause = judge(**{**BASE, "settled": False, "diagnosis": path.diagnosis})
    assert v == "not_settled"
    assert cause == "the twin did not settle at waypoint 2 of 3: contact chatter"


def test_verdicts_are_one_enum_with_one_message_each():
    """The JSON strings are a public contract: the enum's values are the old verdict names, in
    the order the causes are tested, serialised as plain strings; every verdict has a message,
    and a message fills in every number it names."""
    import json

    from twin.loop.verdicts import MESSAGES, Verdict, message

    assert VERDICTS == ("met", "unstable", "not_settled", "penetrated", "stops_short",
                        "unreachable", "blocked_by_contact", "missed_under_load", "twin_disagrees",
                        "unstable_equilibrium")
    assert json.dumps({"verdict": Verdict.MISSED_UNDER_LOAD}) == '{"verdict": "missed_under_load"}'
    assert {v for v, _ in MESSAGES} == set(Verdict)
    values = dict(where="", twin_error="0.05 L", tolerance=0.02, model_error="1e-09 L",
                  contacts=3, diagnosis="waypoint 1 of 2: creep", error="boom", modes=2,
                  growth=1.5, goal="goal MET", detail="inside obstacle 1", neighbour="")
    for (v, variant) in MESSAGES:
        text = message(v, variant, **values)
        assert "{" not in text and "\n" not in text and text
    assert message(Verdict.UNSTABLE, error="boom") == "the twin went unstable: boom"
