"""Rest configuration of the discrete rod: the intrinsic shape mapped onto a chain of segments.

Pure functions over arrays (no MuJoCo): :mod:`twin.sim.build` compiles a model from a
:class:`RestConfig` and :mod:`twin.sim.twin` writes new ones into a running model.

The discrete rod (docs/physics.md Sec. 9 (9.1)-(9.6), docs/twin.md "Mapping")
--------------------------------------------------------------------------
``N`` segments on the uniform reference grid ``Z_k = k dZ``, ``dZ = L / N``, nodes ``k = 0..N``.

* Nodes lie on the intrinsic centerline (docs/physics.md Sec. 4): ``x_k = r(Z_k)``. Segment ``k``
  is the rigid chord from ``x_k`` to ``x_{k+1}``: rest length ``l_k = |x_{k+1} - x_k|`` (the
  chord, not the arc ``zeta_hat dZ``, so that the unloaded chain passes exactly through the
  intrinsic nodes).
* Its body frame ``F_k`` is the material frame at the segment's midpoint, ``D(Z_{k+1/2})``, turned
  by the smallest rotation that takes ``d3`` onto the chord direction (an ``O(dZ^2)`` tilt, zero
  for planar arcs). The body's ``e3`` is therefore the chord, and its ``e1, e2`` carry the twist of
  the material frame.
* The joint at node ``k`` couples ``F_{k-1}`` to ``F_k`` (``F_{-1}`` = the clamp frame). Its rest
  rotation ``Q_k = F_{k-1}^T F_k = exp([phi_k]_x)`` goes into the body frame (``body_quat``), and
  the joint's springs measure the deviation from it (``springref = 0``). Their axes are those of
  the *mid-frame* ``exp(-[phi_k]_x / 2)`` (in the child's frame: the frame halfway between the
  two segments, which approximates the material frame at the node): a slide along its ``e3``,
  and either a ball joint in series with a twist hinge about its ``e3`` (``"ball_twist"``) or
  three hinges about its axes (``"hinges"``); see :func:`joint_springs`.
* Stiffness (docs/physics.md Sec. 8): a joint stands for the rod between the two segment midpoints,
  the grown length ``c_k = zeta_hat dZ`` (``zeta_hat dZ / 2`` at the clamp, whose cell runs from
  ``Z = 0`` to the first midpoint): hinge stiffnesses ``(K1, K2, K3) / c_k``, slide stiffness
  ``K0 / c_k``.
* A tip body sits at ``x_N`` with the frame ``D(L)``, joined to the last segment by joint ``N``
  of the same kind, whose cell is the last half segment (``zeta_hat dZ / 2``, like the clamp's);
  it carries the tip mass and the tip loads. So every material length of the arm belongs to
  exactly one joint: cells ``1/2, 1, ..., 1, 1/2`` (the trapezoidal rule).

Along a tapered arm (docs/physics.md Sec. 5, docs/taper.md) ``zeta_hat`` and the section vary:
the cell of joint ``k`` is ``zeta_hat(Z_k) dZ`` (halved at both ends), its stiffness uses the
local section ``K(Z_k)``, each segment's capsule radius is the local outer radius ``R0`` at its
midpoint, and its mass and rotary inertia scale with the local area and polar moment there
(:attr:`RestConfig.radii`, :attr:`RestConfig.area_scale`, :attr:`RestConfig.polar_scale`; all
constant on a uniform arm).

Unloaded, every joint is at its spring's rest, so the chain reproduces the intrinsic nodes and
the tip frame ``D(L)`` to round-off at any ``N``. Under load the discrete equilibrium converges
to the Kirchhoff rod at second order in ``dZ`` (measured in docs/twin.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from twin.model.kinematics import intrinsic_shape
from twin.model.magnus import _kernels
from twin.model.section import section
from twin.model.strains import as_coefficients
from twin.sim.errors import TwinBuildError
from twin.spec.arm import Arm


@dataclass(frozen=True)
class RestConfig:
    """Rest configuration of the ``N``-segment chain for one activation.

    Body ``k`` (``k = 0..N-1``) is segment ``k``; body ``N`` is the tip body. Joint ``k``
    (``k = 0..N``) sits at node ``k`` in body ``k``. Lengths are in the arm's units.

    Attributes:
        Z: ``(N+1,)`` reference coordinates of the nodes.
        nodes: ``(N+1, 3)`` intrinsic centerline at the nodes (world frame).
        frames: ``(N, 3, 3)`` segment body frames ``F_k`` (columns ``e1 e2 e3``, ``e3`` along the
            chord), world frame.
        tip_frame: ``(3, 3)`` intrinsic frame ``D(L)``.
        lengths: ``(N,)`` chord lengths ``l_k``.
        body_pos: ``(N+1, 3)`` body origin in its parent's frame (body 0: the clamp point).
        body_quat: ``(N+1, 4)`` body rest rotation relative to its parent, ``(w, x, y, z)``.
        hinge_axes: ``(N+1, 3, 3)``: ``hinge_axes[k, i]`` is axis ``i`` of joint ``k``'s
            mid-frame in body ``k``'s frame (bend about d1, bend about d2, twist about d3).
        slide_axes: ``(N+1, 3)``: slide of joint ``k`` in body ``k``'s frame (the mid-frame
            tangent).
        stiffness: ``(N+1, 4)``: section stiffness per cell ``K / c_k`` of joint ``k``
            ``(axial, bend1, bend2, twist)`` (force/length and moment/rad).
        zeta_hat: intrinsic stretch of this activation (tapered arms: its maximum along the
            arm; :attr:`zeta_nodes` has it at the nodes).
        radii: ``(N,)`` capsule radius of each segment: the local outer radius ``R0`` at its
            midpoint (all ``R0`` for an untapered arm).
        area_scale: ``(N,)`` load-bearing area at each segment's midpoint over that at ``Z = 0``
            (mass per length scales with it; ones for an untapered arm).
        polar_scale: ``(N,)`` the same ratio for the polar moment of area (rotary inertia).
        zeta_nodes: ``(N+1,)`` ``zeta_hat`` at the nodes.
    """

    Z: np.ndarray
    nodes: np.ndarray
    frames: np.ndarray
    tip_frame: np.ndarray
    lengths: np.ndarray
    body_pos: np.ndarray
    body_quat: np.ndarray
    hinge_axes: np.ndarray
    slide_axes: np.ndarray
    stiffness: np.ndarray
    zeta_hat: float
    radii: np.ndarray
    area_scale: np.ndarray
    polar_scale: np.ndarray
    zeta_nodes: np.ndarray

    @property
    def n_segments(self) -> int:
        return len(self.lengths)


#: The axial springs of an ``inextensible`` arm are this many times ``K0``'s: the statics'
#: ``zeta = zeta_hat`` (docs/physics.md (8.3)) to a relative stretch ``|n| / (1e6 K0)``, below
#: 1e-8 for the shipped arms at gravity number 50, far under the chain's discretisation error;
#: the 'discrete' integrator is implicit in the springs, so it stays stable at any timestep.
INEXTENSIBLE_AXIAL = 1.0e6


def rest_configuration(
    arm: Arm,
    gamma=None,
    n_segments: int = 40,
    *,
    coefficients=None,
) -> RestConfig:
    """The chain's rest configuration for activations ``gamma (n_gamma,)`` (or Fourier
    ``coefficients (M, 3)``), with ``n_segments`` segments.

    Raises :class:`~twin.model.strains.NonPhysicalActivation` if ``zeta_hat <= 0``.
    """
    if int(n_segments) != n_segments or n_segments < 1:
        raise ValueError(f"n_segments must be an integer >= 1, got {n_segments!r}")
    N = int(n_segments)
    coef = as_coefficients(arm, gamma, coefficients)
    if coef.ndim != 2:
        raise ValueError(
            f"rest_configuration takes one activation: gamma ({arm.n_gamma},) or coefficients "
            f"({len(arm.rings)}, 3); got coefficients of shape {coef.shape}"
        )
    Zs, cell_weight = _grid(arm, N)
    shape = intrinsic_shape(arm, coefficients=coef, Z=Zs, strains=False)
    zh_nodes = np.array(shape.zeta_hat[0::2])
    zh = float(np.max(zh_nodes))
    nodes = shape.r[0::2]
    tip_frame = shape.D[-1]
    lengths, frames, body_quat, hinge_axes, slide_axes = rest_geometry(shape.r, shape.D)
    body_pos = np.zeros((N + 1, 3))
    body_pos[1:, 2] = lengths

    K_nodes, radii, area_scale, polar_scale = _sections(arm, N)
    stiffness = K_nodes / (zh_nodes * cell_weight)[:, None]
    if arm.inextensible:  # zeta = zeta_hat (docs/physics.md (8.3)): stiff axial springs
        stiffness[:, 0] *= INEXTENSIBLE_AXIAL
    return RestConfig(
        Z=shape.Z[0::2], nodes=nodes, frames=frames, tip_frame=tip_frame, lengths=lengths,
        body_pos=body_pos, body_quat=body_quat, hinge_axes=hinge_axes, slide_axes=slide_axes,
        stiffness=stiffness, zeta_hat=zh, radii=radii, area_scale=area_scale,
        polar_scale=polar_scale, zeta_nodes=zh_nodes,
    )


def rest_geometry(r: np.ndarray, D: np.ndarray) -> tuple[np.ndarray, ...]:
    """The chain's geometry from the intrinsic centerline ``r (2N+1, 3)`` and frames
    ``D (2N+1, 3, 3)`` at the nodes (even) and segment midpoints (odd), as the module
    docstring states it: chord lengths ``(N,)``, body frames ``F_k = align_rotation(D_mid e3,
    t_k) D_mid (N, 3, 3)``, and of each joint's rest rotation ``Q_k = F_{k-1}^T F_k`` the
    quaternion ``(N+1, 4)``, the mid-frame axes ``exp(-phi_k / 2)^T (N+1, 3, 3)`` and the slide
    axes ``(N+1, 3)`` (``phi_k = log Q_k``, :mod:`twin.lie`).

    Compiled (``rest_frames`` and ``rest_joints`` in twin/model/_kernels.c, around numpy's
    ``arctan2``): the numpy composition of :mod:`twin.lie` it reproduces is
    ``rest_geometry_reference`` in tests/reference.py (bitwise the same here,
    tests/sim/test_rest_geometry.py)."""
    r = np.ascontiguousarray(r, dtype=float)
    D = np.ascontiguousarray(D, dtype=float)
    N = (len(r) - 1) // 2
    nodes = np.ascontiguousarray(r[0::2])
    lengths, frames = np.empty(N), np.empty((N, 3, 3))
    w, s, c = np.empty((N + 1, 3)), np.empty(N + 1), np.empty(N + 1)
    if _kernels.rest_frames(N, nodes, D, lengths, frames, w, s, c) <= -1 + 1e-12:
        raise ValueError("align_rotation: vectors are antiparallel")
    th = np.arctan2(s, c)
    phi, axes, slide = np.empty((N + 1, 3)), np.empty((N + 1, 3, 3)), np.empty((N + 1, 3))
    quat = np.empty((N + 1, 4))
    _kernels.rest_joints(N + 1, w, s, th, phi, axes, slide, quat)
    return lengths, frames, quat, axes, slide


#: Joint representations: the springs of one node of the chain (docs/twin.md, "Representation").
REPRESENTATIONS = ("ball_twist", "ball", "hinges")


@lru_cache(maxsize=32)
def _grid(arm: Arm, N: int) -> tuple[np.ndarray, np.ndarray]:
    """What the rest update needs of the grid (once per arm and ``N``): the nodes (even) and
    midpoints (odd) ``Z (2N+1,)``, and the cell of each joint per unit ``zeta_hat``: ``dZ``,
    halved at the clamp and the tip (a factor 1/2 is exact, so ``zeta_hat`` times it is
    bitwise ``zeta_hat dZ`` halved). Read-only arrays."""
    Zs = np.linspace(0.0, arm.length, 2 * N + 1)
    weight = np.full(N + 1, arm.length / N)
    weight[[0, -1]] *= 0.5
    for a in (Zs, weight):
        a.setflags(write=False)
    return Zs, weight


@lru_cache(maxsize=32)
def _sections(arm: Arm, N: int) -> tuple[np.ndarray, ...]:
    """The section along the chain (it does not depend on the activation: computed once per
    arm and ``N``): ``K`` at the nodes, and at the segment midpoints the outer radius and the
    area and polar moment over those at ``Z = 0``. Read-only arrays."""
    local = section(arm, np.linspace(0.0, arm.length, 2 * N + 1))  # constant if uniform
    out = (local.K[0::2], local.outer[1::2], local.area[1::2] / local.area[0],
           local.polar[1::2] / local.polar[0])
    for a in out:
        a.setflags(write=False)
    return out


def choose_representation(K: np.ndarray, representation: str = "auto") -> str:
    """``"auto"``: ``"ball_twist"`` when torsion is softer than bending (``K3 < K1``, i.e.
    ``nu > 0``), ``"ball"`` when they are equal (``nu = 0``), ``"hinges"`` otherwise (``nu < 0``:
    a series spring cannot make torsion stiffer than the ball)."""
    if representation != "auto":
        if representation not in REPRESENTATIONS:
            raise TwinBuildError(f"representation must be 'auto' or one of {REPRESENTATIONS}, "
                                 f"got {representation!r}")
        if representation == "ball_twist" and not K[3] < K[1]:
            raise TwinBuildError("representation 'ball_twist' needs torsion softer than bending "
                                 f"(K3 < K1), got K = {K}; use 'hinges'")
        if representation == "ball" and not np.isclose(K[1], K[3], rtol=1e-12):
            raise TwinBuildError(f"representation 'ball' needs K1 = K2 = K3, got K = {K}")
        return representation
    # K1 = K2 always (a circular section): only torsion against bending decides
    if np.isclose(K[3], K[1], rtol=1e-12):
        return "ball"
    return "ball_twist" if K[3] < K[1] else "hinges"


def joint_springs(stiffness: np.ndarray, representation: str) -> dict[str, np.ndarray]:
    """Spring constants of each joint kind from the cell stiffnesses ``(N+1, 4)`` of
    :attr:`RestConfig.stiffness`.

    * ``"ball_twist"``: a ball joint (isotropic, its spring energy is exactly ``k |phi|^2 / 2`` in
      the rotation vector ``phi``) of bending stiffness ``k_b = K1 / c`` in series with a hinge
      about the mid-frame tangent of stiffness ``k_t = K1 K3 / (c (K1 - K3))``, so the twist
      compliance adds up to ``c / K3``. Bending and twist then couple only at fourth order in the
      joint rotation, which keeps the loaded chain second-order accurate (docs/twin.md).
    * ``"ball"``: ``K1 = K3``, the ball joint alone.
    * ``"hinges"``: three hinges (bend about d1, d2, twist about d3 of the mid-frame), stiffness
      ``K_i / c``. Their Euler-angle composition couples bend and twist at third order, which
      makes the loaded error first order in ``dZ`` (small for small loads: the energy error is
      cubic in the load-induced rotation of each joint).

    Returns ``slide`` and ``ball``, ``twist`` or ``bend1``, ``bend2``, ``twist``, each ``(N+1,)``.
    """
    k = stiffness
    out = {"slide": stiffness[:, 0].copy()}
    if representation == "hinges":
        out.update(bend1=k[:, 1].copy(), bend2=k[:, 2].copy(), twist=k[:, 3].copy())
    elif representation == "ball":
        out.update(ball=k[:, 1].copy())
    elif representation == "ball_twist":
        out.update(ball=k[:, 1].copy(), twist=k[:, 1] * k[:, 3] / (k[:, 1] - k[:, 3]))
    else:
        raise ValueError(f"unknown representation {representation!r}")
    return out
