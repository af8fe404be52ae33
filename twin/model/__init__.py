"""The active filament physics: pure functions over arrays, no MuJoCo, no files.

The modules follow the model: ``activation`` (sector activations -> Fourier coefficients, paper
Eq. 2) -> ``deltas`` and ``section`` (geometric factors and section integrals) -> ``strains``
(``zeta_hat``, ``u_hat`` as fields of ``Z``, Eqs. 3-6) -> ``helix`` / ``magnus`` (the shape,
Eq. 1) -> ``kinematics`` (the shape and its Jacobian, whichever evaluator fits) -> ``statics``
and ``rod`` (the loaded rod, docs/physics.md Sec. 8).
"""

from twin._lazy import exports

# ``deltas`` and ``section`` are also submodules' names: bound eagerly, so ``twin.model.section``
# is the function whatever was imported first (a lazy name would be the module after an
# ``import twin.model.section``; twin._lazy)
from twin.model.deltas import deltas, tapered_deltas
from twin.model.section import Section, section

#: The other exported names and their modules, imported on first use (twin._lazy):
#: ``twin --version`` reaches twin.model.kernels without the whole model.
_EXPORTS = {
    **dict.fromkeys(["amplitude_phase", "fourier_coefficients", "fourier_matrix"],
                    "twin.model.activation"),
    **dict.fromkeys(["Shape", "ShapeJacobian", "current_length", "curvature_torsion",
                     "intrinsic_shape", "reference_grid", "shape_jacobian", "tip"],
                    "twin.model.kinematics"),
    **dict.fromkeys(["equilibrium", "gravity_number", "loads_for_gravity_number",
                     "rod_fields"], "twin.model.rod"),
    **dict.fromkeys(["StaticsError", "StaticsResult", "solve_statics"], "twin.model.statics"),
    **dict.fromkeys(["NonPhysicalActivation", "StrainField", "Strains", "intrinsic_strains",
                     "strain_field"], "twin.model.strains"),
}
__getattr__, __dir__ = exports(__name__, _EXPORTS, globals())

__all__ = ["Section", "deltas", "section", "tapered_deltas", *sorted(_EXPORTS)]
