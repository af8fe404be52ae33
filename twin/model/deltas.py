"""The geometric factors ``delta_0..3`` of one ring (docs/physics.md Secs. 3 and 5, paper Eqs. 3-6).

The closed forms of the paper divide by powers of ``tan(alpha2)`` and cancel catastrophically
near uniaxial fibers. Rewritten with ``t = tan(alpha2)``, ``rho = R1/R2`` and the entire
functions

    f(x) = log1p(x) / x,   h(x) = (log1p(x) - x) / x^2,   g(x) = (atan(x) - x) / x^3,

they become, exactly,

    delta0 = (1+nu) R2^2 (f(t^2) - rho^2 f(rho^2 t^2)) + nu (R1^2 - R2^2)
    delta1 = 3 (1+nu) R2^3 (rho^3 g(rho t) - g(t)) + nu (R1^3 - R2^3)
    delta3 = -(1+nu) R2^3 t (h(t^2) - rho^4 h(rho^2 t^2))

(using ``sec^2 = 1 + t^2`` and ``cos 2a = (1 - t^2)/(1 + t^2)``), which need only a Taylor series
for ``h`` and ``g`` at small argument. They are smooth through ``alpha2 = 0`` and accurate to a
few ulps everywhere; ``tests/model/test_deltas.py`` checks them against the paper's literal
formulas in 50-digit arithmetic.

Tapered rings (docs/physics.md Sec. 5): with the local radii ``R1(Z)``, ``R2(Z)``,
``ca = tan(alpha2~)/R2``, ``cp = tan(phi2)/R2 = -R2'(Z)/R2`` (taper angle ``phi2 = atan(-R2')``),
``s = sin(beta~)``, the closed forms of Sec. 5 are differences ``F(R1) - F(R2)`` of one
antiderivative, so they are the radial integrals (derived symbolically from the printed
formulas, checked against them in 50-digit arithmetic by tests/model/test_taper.py)

    delta0 = int_R1^R2 4 R   W(R) dR,        delta1 = delta2 = int_R1^R2 6 R^2 W(R) dR,
    delta3 = cos(beta~) int_R1^R2 6 R^3 ca (1 + s ca cp R^2)
             / ((1 + R^2 ca^2) sqrt(1 + R^2 cp^2)) dR,
    W(R)   = (1 - nu R^2 (ca^2 + cp^2) + 2 (1+nu) s ca cp R^2 + ((1+nu) s^2 - nu) ca^2 cp^2 R^4)
             / ((1 + R^2 ca^2) (1 + R^2 cp^2)).

The printed forms divide by ``cp^3 ca^3 (cp^2 - ca^2)`` and cancel catastrophically as
``cp -> 0``, ``ca -> 0`` or ``cp -> +-ca``; the integrands are smooth (analytic on the real
line, poles at ``R = +-i/ca, +-i/cp``), so composite Gauss-Legendre quadrature on ``[R1, R2]``
(:func:`tapered_deltas`) evaluates all four deltas to ~1e-15 relative in every regime, with the
axial and untapered limits (``2 (R2^2 - R1^2)``, ``2 (R2^3 - R1^3)``; ``2x, 2x, 3/(1+nu) x`` the
constant-section deltas) included exactly: no switching.
"""

from __future__ import annotations

import math

import numpy as np

from twin.lie import polyval

# Below these arguments the direct forms lose more than ~1e-14 relative to cancellation; the
# truncated series there is exact to below 1e-17.
_H_SERIES_BELOW = 0.1
_G_SERIES_BELOW = 0.25
_H_TERMS = np.array([(-1.0) ** (k + 1) / (k + 2) for k in range(18)])  # h = sum c_k x^k
_G_TERMS = np.array([(-1.0) ** (k + 1) / (2 * k + 3) for k in range(16)])  # g = sum c_k x^(2k)
_GL_NODES = 20  # Gauss-Legendre nodes per radial panel of the tapered deltas
_GL_X, _GL_W = np.polynomial.legendre.leggauss(_GL_NODES)
#: A radial panel of width ``w`` keeps the integrand's poles ``+-i/c`` (``c = max(|ca|, |cp|)``)
#: at least ``w`` away (Bernstein ellipse ``rho >= 2.4``): 20 nodes give < 1e-15 per panel.
_PANEL_RATE = 1.0


def _h(x: np.ndarray) -> np.ndarray:
    """``(log1p(x) - x) / x^2`` for ``x >= 0``; ``h(0) = -1/2``."""
    small = x < _H_SERIES_BELOW
    xs = np.where(small, 1.0, x)
    direct = (np.log1p(xs) - xs) / xs**2
    return np.where(small, polyval(_H_TERMS, np.where(small, x, 0.0)), direct)


def _g(x: np.ndarray) -> np.ndarray:
    """``(atan(x) - x) / x^3``; even in ``x``, ``g(0) = -1/3``."""
    small = np.abs(x) < _G_SERIES_BELOW
    xs = np.where(small, 1.0, x)
    direct = (np.arctan(xs) - xs) / xs**3
    xx = np.where(small, x, 0.0) ** 2
    return np.where(small, polyval(_G_TERMS, xx), direct)


def deltas(R1, R2, alpha2, nu) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(delta0, delta1, delta3)`` of rings ``R1 <= R <= R2`` with fiber angle ``alpha2`` at
    ``R2`` and Poisson ratio ``nu``; broadcasts over its arguments. ``delta2 = delta1``."""
    R1, R2, alpha2, nu = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in
                                               (R1, R2, alpha2, nu)))
    t = np.tan(alpha2)
    rho = R1 / R2
    t2 = t * t
    # f(x) = 1 + x h(x); the constant parts of f(t^2) - rho^2 f(rho^2 t^2) are kept exact.
    h_t, h_rt = _h(t2), _h(rho**2 * t2)
    f_diff = (1.0 - rho**2) + t2 * (h_t - rho**4 * h_rt)
    delta0 = (1 + nu) * R2**2 * f_diff + nu * (R1**2 - R2**2)
    delta1 = 3 * (1 + nu) * R2**3 * (rho**3 * _g(rho * t) - _g(t)) + nu * (R1**3 - R2**3)
    delta3 = -(1 + nu) * R2**3 * t * (h_t - rho**4 * h_rt)
    return delta0, delta1, delta3


def tapered_deltas(R1, R2, ca, cp, beta, nu) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(delta0, delta1, delta3)`` of docs/physics.md Sec. 5 (``delta2 = delta1``) for rings
    ``R1 <= R <= R2`` with ``ca = tan(alpha2~)/R2``, ``cp = tan(phi2)/R2``, out-of-plane fiber
    angle ``beta`` and Poisson ratio ``nu``; broadcasts over its arguments. Cancellation-free at
    ``cp = 0``, ``ca = 0`` and ``cp = +-ca`` (module docstring)."""
    R1, R2, ca, cp, beta, nu = np.broadcast_arrays(
        *(np.asarray(a, dtype=float) for a in (R1, R2, ca, cp, beta, nu)))
    s = np.sin(beta)
    reach = float(np.max(np.maximum(np.abs(ca), np.abs(cp)) * R2, initial=0.0))
    panels = max(1, math.ceil(reach / _PANEL_RATE))
    # nodes on [R1, R2]: (..., panels * nodes)
    t = ((np.arange(panels)[:, None] + (_GL_X[None, :] + 1) / 2) / panels).reshape(-1)
    w = np.tile(_GL_W / 2, panels) / panels
    width = (R2 - R1)[..., None]
    R = R1[..., None] + width * t
    x = R * R
    ca_, cp_, s_, nu_ = (a[..., None] for a in (ca, cp, s, nu))
    a2, p2 = ca_ * ca_, cp_ * cp_
    den_a = 1.0 + x * a2
    W = (1.0 - nu_ * x * (a2 + p2) + 2 * (1 + nu_) * s_ * ca_ * cp_ * x
         + ((1 + nu_) * s_ * s_ - nu_) * a2 * p2 * x * x) / (den_a * (1.0 + x * p2))
    d0 = np.sum(w * 4 * R * W, axis=-1) * width[..., 0]
    d1 = np.sum(w * 6 * x * W, axis=-1) * width[..., 0]
    f3 = 6 * x * R * ca_ * (1.0 + s_ * ca_ * cp_ * x) / (den_a * np.sqrt(1.0 + x * p2))
    d3 = np.cos(beta) * np.sum(w * f3, axis=-1) * width[..., 0]
    return d0, d1, d3
