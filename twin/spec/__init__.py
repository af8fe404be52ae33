"""Specs a user writes by hand: arms, obstacles, loads and scenarios, validated at load time.

The first stage of the pipeline: plain frozen dataclasses read from TOML, with every field
checked where it is read (the error names the dotted field, the value and the allowed range).
"""

from twin._lazy import exports
from twin.errors import SpecError

#: Exported names and their modules, imported on first use (twin._lazy): the CLI's parser
#: reads numpy-free spec modules (twin.spec.defaults) without importing the arm's numpy.
_EXPORTS = {
    **dict.fromkeys(["Arm", "RadiusProfile", "Ring", "Sectors", "arm_from_dict", "load_arm"],
                    "twin.spec.arm"),
    **dict.fromkeys(["Loads", "density_of"], "twin.spec.loads"),
    **dict.fromkeys(["Box", "Capsule", "Cylinder", "HalfSpace", "Obstacle", "Sphere"],
                    "twin.spec.obstacles"),
    **dict.fromkeys(["Scenario", "load_scenario", "scenario_from_dict"], "twin.spec.scenario"),
}
__getattr__, __dir__ = exports(__name__, _EXPORTS, globals())

__all__ = ["SpecError", *sorted(_EXPORTS)]
