"""Fiber activation -> first Fourier coefficients per ring (docs/physics.md Sec. 2).

Only ``a0, a1, b1`` of each ring's activation field ``gamma(theta)`` enter the strains, and they
are linear in the sector activations, so the whole map is one matrix per arm.
Coefficient arrays are batch-first: ``(..., M, 3)`` with the last axis ``(a0, a1, b1)``.

The effective activation. Each sector of a real arm responds to its command with its own gain
and offset (``[[arm.rings]] gain``, ``offset``): the fibers see ``gain * gamma + offset``. This
module is the one place that map enters the model, as ``gain * (gamma + offset / gain)``:

* :func:`fourier_matrix` carries the gains (so every Jacobian built from it, or from
  :func:`twin.model.strains.unit_coefficients`, is already the derivative with respect to the
  *commanded* gamma: the chain rule's factor ``gain``);
* :func:`model_input` adds the shift ``offset / gain`` to the commanded gamma; every caller that
  hands gamma to the model (:func:`fourier_coefficients`, and the closed-form helix in gamma
  space) goes through it.

With the defaults (gain 1, offset 0) both are skipped, so the outputs are unchanged bit for bit.
Activation bounds (:func:`check_bounds`) apply to the commanded gamma.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from twin.errors import ModelError
from twin.spec.arm import Arm, Sectors


def sector_fourier_matrix(sectors: Sectors) -> np.ndarray:
    """``(3, N)`` matrix taking sector activations ``gamma_j`` to ``(a0, a1, b1)``.

    Piecewise-uniform activation on ``N`` sectors of width ``sigma`` centred at ``theta_j``:
    ``a0 = sigma/pi sum gamma_j``, ``a1 = 2 sin(sigma/2)/pi sum gamma_j cos theta_j``,
    ``b1 = 2 sin(sigma/2)/pi sum gamma_j sin theta_j``.
    """
    theta = np.asarray(sectors.centers)
    s = 2.0 * np.sin(sectors.width / 2.0) / np.pi
    return np.stack(
        [np.full_like(theta, sectors.width / np.pi), s * np.cos(theta), s * np.sin(theta)]
    )


def sector_values(arm: Arm, name: str) -> np.ndarray:
    """Every sector's ``gain`` or ``offset`` ``(n_gamma,)``, in the order of ``Gamma``."""
    return np.array([v for ring in arm.rings for v in ring.per_sector(name)], dtype=float)


@lru_cache(maxsize=256)
def activation_shift(arm: Arm) -> np.ndarray | None:
    """``offset / gain (n_gamma,)``, or None when every offset is 0 (the default)."""
    offset = sector_values(arm, "offset")
    if not np.any(offset):
        return None
    shift = offset / sector_values(arm, "gain")
    shift.setflags(write=False)
    return shift


def model_input(arm: Arm, gamma):
    """The commanded ``gamma (..., n_gamma)`` shifted by ``offset / gain`` (:func:`fourier_matrix`
    applies the gains): ``gamma`` itself, untouched, when every offset is 0."""
    shift = activation_shift(arm)
    return gamma if shift is None else gamma + shift


@lru_cache(maxsize=256)
def fourier_matrix(arm: Arm) -> np.ndarray:
    """``(M, 3, n_gamma)`` map from the control vector ``Gamma`` to every ring's coefficients,
    each sector's column scaled by its ``gain`` (the derivative with respect to the command)."""
    F = np.zeros((len(arm.rings), 3, arm.n_gamma))
    for i, (ring, sl) in enumerate(zip(arm.rings, arm.ring_slices, strict=True)):
        F[i, :, sl] = sector_fourier_matrix(ring.sectors)
    gain = sector_values(arm, "gain")
    if np.any(gain != 1.0):
        F *= gain
    F.setflags(write=False)
    return F


def fourier_coefficients(arm: Arm, gamma: np.ndarray) -> np.ndarray:
    """Coefficients ``(..., M, 3)`` of the activations ``gamma`` of shape ``(..., n_gamma)``."""
    gamma = np.asarray(gamma)
    if gamma.shape[-1:] != (arm.n_gamma,):
        raise ValueError(
            f"gamma must have shape (..., {arm.n_gamma}) for arm {arm.name!r} "
            f"({' + '.join(str(r.sectors.count) for r in arm.rings)} sectors), got {gamma.shape}"
        )
    return np.einsum("mcg,...g->...mc", fourier_matrix(arm), model_input(arm, gamma))


def check_activation(arm: Arm, gamma) -> np.ndarray:
    """One activation ``gamma`` as a float array ``(n_gamma,)``, or a ``ValueError`` that names
    the arm's sector count (callers check user input before; this guards the library)."""
    g = np.asarray(gamma, dtype=float)
    if g.shape != (arm.n_gamma,):
        raise ValueError(
            f"gamma must have shape ({arm.n_gamma},) for arm {arm.name!r} "
            f"({' + '.join(str(r.sectors.count) for r in arm.rings)} sectors), got {g.shape}")
    if not np.all(np.isfinite(g)):
        raise ValueError(f"gamma must be finite, got {g}")
    return g


def amplitude_phase(coefficients: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``A = sqrt(a1^2 + b1^2)`` and ``phi = -atan2(b1, a1)`` (so ``a1 = A cos phi``,
    ``b1 = -A sin phi``)."""
    a1, b1 = coefficients[..., 1], coefficients[..., 2]
    return np.hypot(a1, b1), -np.arctan2(b1, a1)


class ActivationOutOfBounds(ModelError):
    """An activation outside its bounds: twin refuses it everywhere (forward, solve, simulate,
    validate, the twin's controls) rather than clamping it in one stage and not another."""


def check_bounds(gamma, lower, upper, *, source: str = "the activation bounds") -> np.ndarray:
    """``gamma (n,)`` unchanged if ``lower <= gamma <= upper`` (scalars or ``(n,)``), else
    :class:`ActivationOutOfBounds` naming the first offending sector, its bounds and where the
    bounds come from (``source``)."""
    g = np.asarray(gamma, dtype=float)
    lo = np.broadcast_to(np.asarray(lower, dtype=float), g.shape)
    hi = np.broadcast_to(np.asarray(upper, dtype=float), g.shape)
    bad = np.flatnonzero((g < lo) | (g > hi))
    if bad.size:
        i = int(bad[0])
        raise ActivationOutOfBounds(
            f"gamma[{i}] = {g[i]:g} is outside [{lo[i]:g}, {hi[i]:g}] ({source}); "
            f"{bad.size} of {g.size} sectors out of bounds")
    return g
