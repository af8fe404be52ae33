"""The active filament physics: pure functions over arrays, no MuJoCo, no files.

The modules follow the model: ``activation`` (sector activations -> Fourier coefficients, paper
Eq. 2) -> ``deltas`` and ``section`` (geometric factors and section integrals) -> ``strains``
(``zeta_hat``, ``u_hat`` as fields of ``Z``, Eqs. 3-6) -> ``helix`` / ``magnus`` (the shape,
Eq. 1) -> ``kinematics`` (the shape and its Jacobian, whichever evaluator fits) -> ``statics``
and ``rod`` (the loaded rod, docs/physics.md Sec. 8).
"""

from twin._lazy import exports

#: Exported names and their modules, imported on first use (twin._lazy): ``twin --version``
#: reaches twin.model.kernels without the whole model. ``twin.model.section`` and
#: ``twin.model.deltas`` are the modules (their functions are ``twin.section`` and
#: ``twin.model.section.section``): a lazily exported function of a submodule's name would be
#: the function or the module depending on what was imported first.
_EXPORTS = {
    **dict.fromkeys(["amplitude_phase", "fourier_coefficients", "fourier_matrix"],
                    "twin.model.activation"),
    "tapered_deltas": "twin.model.deltas",
    **dict.fromkeys(["Shape", "ShapeJacobian", "current_length", "curvature_torsion",
                     "intrinsic_shape", "reference_grid", "shape_jacobian", "tip"],
                    "twin.model.kinematics"),
    **dict.fromkeys(["equilibrium", "gravity_number", "loads_for_gravity_number",
                     "rod_fields"], "twin.model.rod"),
    "Section": "twin.model.section",
    **dict.fromkeys(["StaticsError", "StaticsResult", "solve_statics"], "twin.model.statics"),
    **dict.fromkeys(["NonPhysicalActivation", "StrainField", "Strains", "intrinsic_strains",
                     "strain_field"], "twin.model.strains"),
}
__getattr__, __dir__ = exports(__name__, _EXPORTS, globals())

__all__ = sorted(_EXPORTS)
