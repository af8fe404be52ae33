"""Specs a user writes by hand: arms, obstacles, loads and scenarios, validated at load time.

The first stage of the pipeline: plain frozen dataclasses read from TOML, with every field
checked where it is read (the error names the dotted field, the value and the allowed range).
"""

from twin.errors import SpecError
from twin.spec.arm import Arm, RadiusProfile, Ring, Sectors, arm_from_dict, load_arm
from twin.spec.loads import Loads, density_of
from twin.spec.obstacles import Box, Capsule, Cylinder, HalfSpace, Obstacle, Sphere
from twin.spec.scenario import Scenario, load_scenario, scenario_from_dict

__all__ = ["Arm", "Box", "Capsule", "Cylinder", "HalfSpace", "Loads", "Obstacle", "RadiusProfile",
           "Ring", "Scenario", "Sectors", "SpecError", "Sphere", "arm_from_dict", "density_of",
           "load_arm", "load_scenario", "scenario_from_dict"]
