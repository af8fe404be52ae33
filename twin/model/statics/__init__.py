"""Loaded statics of the clamped morphoelastic Kirchhoff rod (docs/physics.md Sec. 8).

The arm's intrinsic strains (``zeta_hat``, ``u_hat``, docs/physics.md Secs. 3-4) act like
growth: they set the grown length element ``zeta_hat dZ`` and the intrinsic curvatures per unit
grown length.
Elasticity acts on top of them (the ActiveFilaments.jl convention)::

    zeta = zeta_hat * (1 + (n . d3) / K0)        (inextensible: zeta = zeta_hat)
    u    = u_hat + m_b / (K1, K2, K3),           m_b = D^T m
    r'   = zeta d3,        D' = zeta_hat D [u]_x
    n'   = -f,  f = weight(Z) * gravity,         m' = -r' x n

clamped at ``Z = 0`` (``r = base_position``, ``D = base_frame``) and loaded at ``Z = L`` by
``n(L) = tip_force + tip_net_mass * gravity``, ``m(L) = tip_moment``. All loads are dead loads, so
``n(Z) = n(L) + gravity * integral_Z^L weight`` is known in closed form; only ``D`` and ``m`` have
to be found (``r`` and the elastic energy are quadratures along the solution).

Method
------
* Discretisation: a 4th-order Runge-Kutta-Munthe-Kaas step (RKMK4, classical RK4 tableau) on
  ``SO(3) x R^3`` with a uniform grid of ``n_steps`` intervals. The frame is advanced by
  ``D exp(Theta)`` (Rodrigues), so it stays orthonormal to round-off; ``m``, ``r`` and the energy
  use the same stages. Global error ``O(h^4)``; the tests measure the order (about 4.0).
* Solution: the shooting problem (3 unknown support moments ``m(0)``, residual
  ``m(L) - tip_moment``) is solved in its *multiple-shooting* form: the unknowns are ``D`` and
  ``m`` at every grid node, the residuals the per-interval defects of the RKMK4 map plus the tip
  condition. Every interval is evaluated at once (numpy vectorised over the grid, no Python loop
  along ``Z``); the Newton system is condensed to the 3x3 shooting Jacobian ``dm(L)/dm(0)`` by a
  parallel-prefix product of the 6x6 interval transfer matrices. The transfer matrices are the
  midpoint exponentials of the variational equations, ``O(h^3)`` from the exact Jacobians of the
  RKMK4 map, so Newton converges linearly with a contraction factor ``O(h^2)`` (~1e-3 at 200
  steps) on top of the quadratic term: in practice 3-6 iterations from the predictor, at a
  sixth of the cost of exact (complex-step) Jacobians. The converged nodes are exactly the
  single-shooting RKMK4 trajectory (defects below ``tol``).
* Robustness: continuation in the load factor ``lambda`` (all loads scaled together) from 0 to 1
  with warm starts (secant predictor), adaptive halving of the increment when Newton fails, and a
  backtracking line search on the residual.
* Stability: Newton finds *an* equilibrium; past a buckling load it can be the unstable one
  (an upright arm heavier than Greenhill's ``rho g A L^3 / EI = 7.84``). Every accepted state
  gets the Jacobi conjugate-point test (:func:`~twin.model.statics.stability.unstable_modes`),
  and load steps that lose stability are refined so the continuation follows the stable
  branch. A perfectly symmetric rod cannot leave its unstable branch by load steps (the
  straight column is an equilibrium at every load): then the solver perturbs the equilibrium
  along its unstable mode, re-solves and returns the stable neighbour, marked
  ``left_unstable_branch``; if there is none the result is returned with ``stable = False``
  and a ``note`` that says so. The verdict is part of every result (``unstable_modes``,
  ``stable``, ``note``).
* Failures raise :class:`StaticsError` with the cause (:mod:`.report`: loads too large for the
  continuation or the grid, a residual at round-off); numpy's floating-point warnings of the
  rejected trial states are silenced.
* Sensitivities: :func:`statics_sensitivity` solves the same linear system with the derivative
  of the discrete map along given perturbations of ``zeta_hat``, ``u_hat`` and the loads, i.e. the
  exact tangent of the discrete solution (for a load-aware inverse solver: the strains are affine
  in the activations, so one perturbation per activation gives the full Jacobian).

Elastic energy (per unit reference length, consistent with the constitutive law: its
derivatives with respect to the reference-length strains ``zeta_hat u`` and ``zeta`` are ``m_b``
and ``n . d3``)::

    psi = zeta_hat * ( sum_i K_i (u_i - u_hat_i)^2 / 2 + K0 (zeta / zeta_hat - 1)^2 / 2 )

The package splits along its concerns: :mod:`.grid` (the arm as fields on the RKMK4 grid, the
step and its transfer matrices), :mod:`.solve` (multiple shooting, Newton, load continuation,
the stable neighbour), :mod:`.stability` (the Jacobi conjugate-point test and the unstable
mode), :mod:`.report` (load number, failure messages), :mod:`.sensitivity` (the exact
tangent), :mod:`.batch` (many solves at once, compiled and threaded).
"""

from twin.model.statics.batch import BatchResult, solve_statics_batch
from twin.model.statics.grid import FieldFn, RodFields
from twin.model.statics.sensitivity import Perturbation, Sensitivity, statics_sensitivity
from twin.model.statics.solve import StaticsError, StaticsResult, solve_statics

__all__ = ["BatchResult", "FieldFn", "Perturbation", "RodFields", "Sensitivity", "StaticsError",
           "StaticsResult", "solve_statics", "solve_statics_batch", "statics_sensitivity"]
