"""twin: physics-informed control of fiber-reinforced soft robotic arms.

The pipeline, one subpackage per stage, each importing only the stages before it:
``spec`` (arms, obstacles, loads, scenarios) -> ``model`` (activation, strains, intrinsic
shape, loaded statics) -> ``control`` (inverse problem, paths, load-aware planning) -> ``sim``
(the MuJoCo digital twin) -> ``record`` (MCAP logs, replay) -> ``loop`` (planning and the twin
together: ``simulate``, ``validate``, twin-in-the-loop correction) -> ``analysis``
(reachability) -> ``viz`` (figures) -> ``commands`` / ``cli`` (the ``twin`` program).

This top level re-exports the specs and the model, each imported on first use; the later
stages pull in scipy.optimize and MuJoCo and are imported by name, e.g.
``from twin.control import solve``, ``from twin.loop import validate``.
"""

from twin._lazy import exports
from twin.errors import TwinError

#: Each exported name and the module that defines it, imported on first use (twin._lazy):
#: ``twin --help`` and the specs' users pay for numpy and the model only when they use them.
_EXPORTS = {
    "__version__": "twin._version",
    **dict.fromkeys(["NonPhysicalActivation", "Shape", "curvature_torsion",
                     "fourier_coefficients", "intrinsic_shape", "intrinsic_strains",
                     "shape_jacobian", "tip"], "twin.model"),
    "section": "twin.model.section",
    **dict.fromkeys(["Arm", "Loads", "Ring", "Scenario", "Sectors", "SpecError", "load_arm",
                     "load_scenario"], "twin.spec"),
}
__getattr__, __dir__ = exports(__name__, _EXPORTS, globals())

__all__ = ["TwinError", *sorted(_EXPORTS)]
