"""Planning and the twin together: the verdicts of ``twin simulate`` and ``twin validate`` as
library calls returning frozen results, and the twin-in-the-loop correction of a plan.

This stage comes after the planner (``twin.control``), the twin (``twin.sim``) and the
recordings (``twin.record``): it is the only one that needs all three.
"""

from twin.loop.correct import CorrectionResult, correct_in_twin
from twin.loop.recording import RecordOptions
from twin.loop.simulate import SimulateResult, simulate
from twin.loop.validate import ValidateResult, Waypoint, validate

__all__ = ["CorrectionResult", "RecordOptions", "SimulateResult", "ValidateResult", "Waypoint",
           "correct_in_twin", "simulate", "validate"]
