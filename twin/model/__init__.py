"""The active filament physics: pure functions over arrays, no MuJoCo, no files.

The modules follow the model: ``activation`` (sector activations -> Fourier coefficients, paper
Eq. 2) -> ``deltas`` and ``section`` (geometric factors and section integrals) -> ``strains``
(``zeta_hat``, ``u_hat`` as fields of ``Z``, Eqs. 3-6) -> ``helix`` / ``magnus`` (the shape,
Eq. 1) -> ``kinematics`` (the shape and its Jacobian, whichever evaluator fits) -> ``statics``
and ``rod`` (the loaded rod, docs/physics.md Sec. 8).
"""

from twin.model.activation import amplitude_phase, fourier_coefficients, fourier_matrix
from twin.model.deltas import deltas, tapered_deltas
from twin.model.kinematics import (
    Shape,
    ShapeJacobian,
    current_length,
    curvature_torsion,
    intrinsic_shape,
    reference_grid,
    shape_jacobian,
    tip,
)
from twin.model.rod import equilibrium, gravity_number, loads_for_gravity_number, rod_fields
from twin.model.section import Section, section
from twin.model.statics import StaticsError, StaticsResult, solve_statics
from twin.model.strains import (
    NonPhysicalActivation,
    StrainField,
    Strains,
    intrinsic_strains,
    strain_field,
)

__all__ = [
    "NonPhysicalActivation", "Section", "Shape", "ShapeJacobian", "StaticsError",
    "StaticsResult", "StrainField", "Strains", "amplitude_phase", "current_length",
    "curvature_torsion", "deltas", "equilibrium", "fourier_coefficients", "fourier_matrix",
    "gravity_number", "intrinsic_shape", "intrinsic_strains", "loads_for_gravity_number",
    "reference_grid", "rod_fields", "section", "shape_jacobian", "solve_statics",
    "strain_field", "tapered_deltas", "tip",
]
