"""Slow, obvious references the fast code of twin is checked against (used by the tests and
by the scripts in scripts/). Nothing here is fast or clever on purpose.

* :func:`shape_ivp`: the intrinsic shape, paper Eq. 1 (docs/physics.md Sec. 4), integrated by a
  tight general-purpose ODE solver on the strains of :func:`twin.intrinsic_strains`.
* :func:`helix_blocks`: the closed-form helix of :mod:`twin.model.helix` and its spatial
  tangent ``eta_j = Z J_l(Z Xi) dXi_j``, written with the 6x6 SE(3) blocks at every ``Z``.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from twin.lie import exp_se3, hat, rot_z, se3_left_jacobian
from twin.model.strains import (
    intrinsic_strains,
    strain_field,
    u_hat,
    unit_coefficients,
    zeta_hat_slope,
)

_E3 = np.array([0.0, 0.0, 1.0])


def shape_ivp(arm, gamma, Z, *, rtol: float = 1e-13, atol: float = 1e-14):
    """Centerline ``(nZ, 3)`` and frames ``(nZ, 3, 3)`` of one activation at sorted ``Z``:
    ``r' = zeta_hat d3``, ``D' = zeta_hat D [u_hat]_x`` by DOP853."""
    gamma = np.asarray(gamma, dtype=float)
    Z = np.asarray(Z, dtype=float)

    def rhs(z, y):
        st = intrinsic_strains(arm, gamma, [z])
        zh = st.zeta_hat[0]
        D = y[3:].reshape(3, 3)
        return np.concatenate([zh * D[:, 2], (zh * D @ hat(st.u_hat[0])).ravel()])

    y0 = np.concatenate([np.zeros(3), np.eye(3).ravel()])
    sol = solve_ivp(rhs, (0.0, Z[-1]), y0, t_eval=Z, method="DOP853", rtol=rtol, atol=atol)
    return sol.y[:3].T, sol.y[3:].T.reshape(-1, 3, 3)


def helix_blocks(arm, gamma, Z):
    """The closed-form helix of one activation and its derivatives with respect to ``Gamma``:
    ``r (nZ, 3)``, ``D (nZ, 3, 3)``, ``eta_w``, ``eta_v (nZ, 3, n)`` (spatial tangent;
    ``dr = eta_v + eta_w x r``)."""
    field = strain_field(arm)
    k = float(field.k[0])
    gamma = np.asarray(gamma, dtype=float)
    F = unit_coefficients(arm)  # (n, M, 3)
    coef = np.tensordot(gamma, F, axes=1)  # (M, 3)
    z = 1.0 + float(zeta_hat_slope(field, coef, [0.0])[0])
    dzeta = zeta_hat_slope(field, F, [0.0])[:, 0]  # (n,)
    u0 = u_hat(field, coef, np.zeros(1))[0]  # (3,)
    dU0 = u_hat(field, F, np.zeros(1))[:, 0, :]  # (n, 3)
    w = z * u0 + k * _E3
    dw = dzeta[:, None] * u0 + z * dU0  # (n, 3)
    phi = Z[:, None] * w  # (nZ, 3)
    rho = (z * Z)[:, None] * _E3
    g = exp_se3(phi, rho)
    r = g[:, :3, 3]
    D = g[:, :3, :3] @ rot_z(-k * Z)
    J, Q = se3_left_jacobian(phi, rho)
    eta_w = Z[:, None, None] * (J @ dw.T)
    eta_v = Z[:, None, None] * (J[:, :, 2:3] * dzeta + Q @ dw.T)
    return r, D, eta_w, eta_v


__all__ = ["helix_blocks", "shape_ivp"]
