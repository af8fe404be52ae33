"""The loaded rod on the RKMK4 grid: the fields at the stage abscissae (start, midpoint, end of
every interval), in the layout of the compiled solver (docs/physics.md Sec. 8; the method is
described in :mod:`twin.model.statics`).

The RKMK4 step, its transfer matrices and exact tangent, Newton, the load continuation and the
Jacobi test are compiled: twin/model/_statics_core.h, one implementation, on the grid packed
by :func:`pack_stages`. tests/reference.py keeps the numpy solver (and the complex-step
tangent) it replaced and is tested against."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from twin.model.strains import NonPhysicalActivation
from twin.spec.loads import Loads

FieldFn = Callable[[np.ndarray], np.ndarray]

# 3-point Gauss-Legendre rule on [-1, 1] (exact for quintics) for the weight integral.
_GL_X = np.array([-np.sqrt(0.6), 0.0, np.sqrt(0.6)])
_GL_W = np.array([5.0, 8.0, 5.0]) / 9.0


def vec3(value: object, name: str) -> np.ndarray:
    a = np.array(value, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite 3-vector, got {value!r}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class RodFields:
    """The arm as fields of the reference coordinate ``Z in [0, L]`` (docs/physics.md Secs. 3, 8).

    Every callable is vectorised: it takes ``Z`` of shape ``(n,)``. Return values are broadcast
    to the documented shape, so constants may be returned as scalars / length-3 or 4 vectors.

    Attributes:
        length: reference length ``L``.
        zeta_hat: ``Z -> (n,)`` intrinsic (grown) stretch ``zeta_hat``; must be ``> 0``.
        u_hat: ``Z -> (n, 3)`` intrinsic body strains ``u_hat`` per unit grown length.
        stiffness: ``Z -> (n, 4)`` section stiffnesses ``K0`` (axial ``EA``), ``K1``, ``K2``
            (bending ``EI``), ``K3`` (torsion ``GJ``); all ``> 0``.
        weight: ``Z -> (n,)`` net mass per unit reference length ``(rho - rho_f) A(Z)``, of
            either sign: negative for an arm lighter than a surrounding fluid, whose weight then
            acts against gravity (buoyancy, docs/physics.md Sec. 8); it does not change with
            stretch.
    """

    length: float
    zeta_hat: FieldFn
    u_hat: FieldFn
    stiffness: FieldFn
    weight: FieldFn

    def __post_init__(self) -> None:
        if not (np.isfinite(self.length) and self.length > 0):
            raise ValueError(f"RodFields.length must be a positive number, got {self.length!r}")


def eval_field(fn: FieldFn, Z: np.ndarray, tail: tuple[int, ...], name: str) -> np.ndarray:
    value = np.asarray(fn(Z))
    if np.iscomplexobj(value):
        raise ValueError(f"RodFields.{name} returned complex values")
    try:
        value = np.broadcast_to(value.astype(float, copy=False), (len(Z), *tail))
    except ValueError:
        raise ValueError(
            f"RodFields.{name} must map Z of shape ({len(Z)},) to shape "
            f"{(len(Z), *tail)}, got {np.shape(value)}"
        ) from None
    if not np.all(np.isfinite(value)):
        raise ValueError(f"RodFields.{name} returned non-finite values")
    return value


class Stages(NamedTuple):
    """Field values at the RKMK4 stage abscissae of every interval.

    Leading axis 3: (start, midpoint, end) of the interval; then the grid axis ``n``.
    """

    zh: np.ndarray  # (3, n) zeta_hat
    uh: np.ndarray  # (3, n, 3) u_hat
    ik: np.ndarray  # (3, n, 3) 1/K1, 1/K2, 1/K3
    ik0: np.ndarray  # (3, n) 1/K0
    nw: np.ndarray  # (3, n, 3) internal force n(Z) at full load (world)


@dataclass(frozen=True)
class Grid:
    Z: np.ndarray
    h: float
    stages: Stages
    n_nodes: np.ndarray  # (n+1, 3) internal force at full load
    W_fine: np.ndarray  # (2n+1,) integral_Z^L weight at nodes and midpoints
    m_tip: np.ndarray
    m_ref: float  # moment scale max(K1, K2, K3) / L for residuals
    extensible: bool
    packed: np.ndarray  # (n, 3, 11) the stages as the compiled kernel reads them (pack_stages)

    @property
    def params(self) -> tuple:
        """The grid's scalars as the compiled kernel takes them (twin/model/_kernels.c)."""
        return (len(self.Z) - 1, self.h, self.m_ref, float(self.Z[-1]),
                tuple(float(v) for v in self.m_tip), self.extensible)


def pack_stages(st: Stages) -> np.ndarray:
    """``(n, 3, 11)`` C-contiguous: per interval and stage ``zeta_hat, u_hat (3), 1/K1..1/K3,
    1/K0, n (3)``, the layout of twin/model/_statics_core.h."""
    out = np.concatenate([st.zh[..., None], st.uh, st.ik, st.ik0[..., None], st.nw], axis=-1)
    return np.ascontiguousarray(np.swapaxes(out, 0, 1))


def with_stages(grid: Grid, stages: Stages) -> Grid:
    """The grid with other stage fields (e.g. an imperfect ``u_hat``)."""
    return replace(grid, stages=stages, packed=pack_stages(stages))


def fine_abscissae(L: float, n_steps: int) -> np.ndarray:
    return np.linspace(0.0, L, 2 * n_steps + 1)


def weight_integral(fields: RodFields, n_steps: int) -> np.ndarray:
    """``integral_Z^L weight`` ``(2n+1,)`` at every node and midpoint: Gauss-Legendre on each
    half-interval (exact for quintic weight profiles), then a reverse cumulative sum. The weight
    may be negative (a buoyant arm): ``n(Z)`` then points against gravity, nothing else changes."""
    fine = fine_abscissae(float(fields.length), n_steps)
    half = 0.5 * (fine[1] - fine[0])
    centres = 0.5 * (fine[:-1] + fine[1:])
    pts = (centres[:, None] + half * _GL_X[None, :]).ravel()
    w_pts = eval_field(fields.weight, pts, (), "weight").reshape(-1, 3)
    pieces = half * (w_pts @ _GL_W)
    return np.concatenate([np.cumsum(pieces[::-1])[::-1], [0.0]])


def build_grid(fields: RodFields, loads: Loads, n_steps: int, inextensible: bool) -> Grid:
    L = float(fields.length)
    fine = fine_abscissae(L, n_steps)
    zh = eval_field(fields.zeta_hat, fine, (), "zeta_hat")
    uh = eval_field(fields.u_hat, fine, (3,), "u_hat")
    K = eval_field(fields.stiffness, fine, (4,), "stiffness")
    if np.any(zh <= 0):
        raise NonPhysicalActivation(
            f"zeta_hat = {float(np.min(zh)):.6g} <= 0 on the statics grid: the arm would "
            "contract to zero length (docs/physics.md Sec. 3)")
    if np.any(K <= 0):
        raise ValueError("RodFields.stiffness K0..K3 must be > 0 on [0, L]")

    W_fine = weight_integral(fields, n_steps)
    n_fine = loads.tip_load[None, :] + W_fine[:, None] * np.asarray(loads.gravity)[None, :]

    # The fields at nodes and midpoints side by side, then per interval (start, mid, end): the
    # kernel's layout (pack_stages); the Stages are views of it.
    fine_all = np.empty((len(fine), 11))
    fine_all[:, 0] = zh
    fine_all[:, 1:4] = uh
    fine_all[:, 4:7] = 1.0 / K[:, 1:]
    fine_all[:, 7] = 1.0 / K[:, 0]
    fine_all[:, 8:] = n_fine
    packed = fine_all[stage_index(n_steps)]
    return Grid(
        Z=fine[::2].copy(),
        h=L / n_steps,
        stages=stages_of(packed),
        n_nodes=n_fine[::2].copy(),
        W_fine=W_fine,
        m_tip=np.array(loads.tip_moment, dtype=float),
        m_ref=float(np.max(K[:, 1:])) / L,
        extensible=not inextensible,
        packed=packed,
    )


@lru_cache(maxsize=16)
def stage_index(n_steps: int) -> np.ndarray:
    """``(n, 3)`` fine-grid indices of (start, mid, end) of every interval."""
    return 2 * np.arange(n_steps)[:, None] + np.arange(3)[None, :]


def stages_of(packed: np.ndarray) -> Stages:
    """The :class:`Stages` as views of the kernel's ``(n, 3, 11)`` layout."""
    p = np.swapaxes(packed, 0, 1)
    return Stages(zh=p[..., 0], uh=p[..., 1:4], ik=p[..., 4:7], ik0=p[..., 7], nw=p[..., 8:])


def node_stiffness(grid: Grid) -> np.ndarray:
    """``(n+1, 3)`` ``K1, K2, K3`` at the nodes (interval starts and the last end)."""
    ik = grid.stages.ik
    return 1.0 / np.concatenate([ik[0], ik[2][-1:]])
