"""twin: physics-informed control of fiber-reinforced soft robotic arms.

The pipeline, one subpackage per stage, each importing only the stages before it:
``spec`` (arms, obstacles, loads, scenarios) -> ``model`` (activation, strains, intrinsic
shape, loaded statics) -> ``control`` (inverse problem, paths, load-aware planning) -> ``sim``
(the MuJoCo digital twin) -> ``record`` (MCAP logs, replay) -> ``loop`` (planning and the twin
together: ``simulate``, ``validate``, twin-in-the-loop correction) -> ``analysis``
(reachability) -> ``viz`` (figures) -> ``commands`` / ``cli`` (the ``twin`` program).

This top level re-exports the specs and the model (numpy only, cheap to import); the later
stages pull in scipy.optimize and MuJoCo and are imported by name, e.g.
``from twin.control import solve``, ``from twin.loop import validate``.
"""

from importlib.metadata import PackageNotFoundError, version

from twin.errors import TwinError
from twin.model import (
    NonPhysicalActivation,
    Shape,
    curvature_torsion,
    fourier_coefficients,
    intrinsic_shape,
    intrinsic_strains,
    section,
    shape_jacobian,
    tip,
)
from twin.spec import Arm, Loads, Ring, Scenario, Sectors, SpecError, load_arm, load_scenario

try:  # one version, pyproject.toml's
    __version__ = version("twin")
except PackageNotFoundError:  # pragma: no cover - a source tree that was never installed
    __version__ = "0+unknown"

__all__ = [
    "Arm", "Loads", "NonPhysicalActivation", "Ring", "Scenario", "Sectors", "Shape",
    "SpecError", "TwinError", "__version__", "curvature_torsion", "fourier_coefficients",
    "intrinsic_shape", "intrinsic_strains", "load_arm", "load_scenario", "section",
    "shape_jacobian", "tip",
]
