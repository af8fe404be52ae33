"""The verdicts of a validated run and their causes: one enum, one message table.

``Verdict`` values are the ``"verdict"`` strings of ``twin validate --json`` (a public contract:
they never change); :data:`MESSAGES` holds the one-line ``"cause"`` of each, as a template of
the numbers it reports, so a cause is written in one place (:func:`message`) and a test can hold
every verdict against its message.
"""

from __future__ import annotations

from enum import StrEnum


class Verdict(StrEnum):
    """What :func:`twin.loop.validate.validate` concluded, in the order the causes are tested
    (docs/physics.md Sec. 6; :mod:`twin.loop.validate`), and ``SETTLED``, the success of
    :func:`twin.loop.simulate.simulate` (whose failures are validate's:
    :data:`SIMULATE_VERDICTS`)."""

    MET = "met"
    UNSTABLE = "unstable"
    NOT_SETTLED = "not_settled"
    PENETRATED = "penetrated"
    STOPS_SHORT = "stops_short"
    UNREACHABLE = "unreachable"
    BLOCKED_BY_CONTACT = "blocked_by_contact"
    MISSED_UNDER_LOAD = "missed_under_load"
    TWIN_DISAGREES = "twin_disagrees"
    UNSTABLE_EQUILIBRIUM = "unstable_equilibrium"
    SETTLED = "settled"


#: The goal missed, the opening of every "not met" cause.
MISS = "goal NOT met: twin error {twin_error}, tolerance {tolerance:g} L"

#: ``(verdict, variant) -> template`` of the verdict's cause (:func:`message`).
MESSAGES: dict[tuple[Verdict, str], str] = {
    (Verdict.SETTLED, ""): "the twin settled",
    (Verdict.MET, ""): "goal MET{where}: error {twin_error}, tolerance {tolerance:g} L",
    (Verdict.UNSTABLE, ""): "the twin went unstable: {error}",
    (Verdict.NOT_SETTLED, ""): "the twin did not settle",
    (Verdict.NOT_SETTLED, "at"): "the twin did not settle at {diagnosis}",
    (Verdict.PENETRATED, ""): "{detail}",
    (Verdict.STOPS_SHORT, ""): MISS + "; the path stops short of the goal",
    (Verdict.UNREACHABLE, ""): MISS + "; the goal is out of reach of the plan's model (its "
                                      "error {model_error})",
    (Verdict.BLOCKED_BY_CONTACT, ""): MISS + "; {contacts} contact(s) hold the arm off the goal",
    (Verdict.MISSED_UNDER_LOAD, "planned"): (
        "goal NOT met under load: twin error {twin_error}, tolerance {tolerance:g} L, although "
        "the loaded statics plan reaches it ({model_error}): the twin settles on another "
        "equilibrium (a heavy arm past buckling, or its discretisation; docs/twin.md)"),
    (Verdict.MISSED_UNDER_LOAD, ""): (
        "goal NOT met under load: twin error {twin_error}, tolerance {tolerance:g} L (the "
        "plan's model: {model_error}); plan on the loaded statics (--under-loads)"),
    (Verdict.TWIN_DISAGREES, ""): MISS + ", though the model reaches it ({model_error}) with "
                                         "no load and no contact: the twin disagrees with the "
                                         "model (raise [twin] segments)",
    (Verdict.UNSTABLE_EQUILIBRIUM, ""): (
        "the twin rests on an UNSTABLE equilibrium{where} ({modes} growing mode(s), growth "
        "{growth:.4g} per step): a real arm falls off it (e.g. a straight column past "
        "buckling){neighbour}"),
}


def message(verdict: Verdict, variant: str = "", **values) -> str:
    """The one-line cause of ``verdict`` (its :data:`MESSAGES` template filled with
    ``values``)."""
    return MESSAGES[verdict, variant].format(**values)


#: ``validate``'s verdict strings, in the order the causes are tested.
VERDICTS = tuple(v.value for v in Verdict if v != Verdict.SETTLED)
#: ``simulate``'s verdicts, the first that applies: the twin went unstable, did not settle,
#: settled inside or through an obstacle (:mod:`twin.loop.rest_checks`), settled on an unstable
#: equilibrium; else ``settled``. Every one but ``settled`` exits 1.
SIMULATE_VERDICTS = tuple(v.value for v in (Verdict.SETTLED, Verdict.UNSTABLE,
                                            Verdict.NOT_SETTLED, Verdict.PENETRATED,
                                            Verdict.UNSTABLE_EQUILIBRIUM))

__all__ = ["MESSAGES", "MISS", "SIMULATE_VERDICTS", "VERDICTS", "Verdict", "message"]
