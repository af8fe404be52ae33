"""Planning and the twin together: the verdicts of ``twin simulate`` and ``twin validate`` as
library calls returning frozen results, and the twin-in-the-loop correction of a plan.

This stage comes after the planner (``twin.control``), the twin (``twin.sim``) and the
recordings (``twin.record``): it is the only one that needs all three. The closed loop
(:mod:`twin.loop.closed_loop`) puts the model inside a controller of a plant
(:mod:`twin.loop.plant`) that is not the model: docs/control.md.
"""

from twin.loop.closed_loop import ClosedLoopResult, Controller, ControlSettings, closed_loop
from twin.loop.correct import CorrectionResult, correct_in_twin
from twin.loop.plant import (
    CallablePlant,
    LivePlant,
    Measurement,
    Plant,
    PlantError,
    StaticsPlant,
    TwinPlant,
)
from twin.loop.recording import RecordOptions
from twin.loop.simulate import SimulateResult, simulate
from twin.loop.validate import ValidateResult, Waypoint, validate

__all__ = ["CallablePlant", "ClosedLoopResult", "ControlSettings", "Controller",
           "CorrectionResult", "LivePlant", "Measurement", "Plant", "PlantError", "RecordOptions",
           "SimulateResult", "StaticsPlant", "TwinPlant", "ValidateResult", "Waypoint",
           "closed_loop", "correct_in_twin", "simulate", "validate"]
