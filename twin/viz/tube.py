"""The arm drawn as a tube with its activated fiber sectors highlighted (the paper's style).

The surface point at material angle ``theta`` of the section at ``Z`` is
``r(Z) + R0(Z) (cos theta d1(Z) + sin theta d2(Z))`` (``R0(Z)`` the local outer radius:
constant unless the arm is tapered); a face is coloured by the activation of the sectors
covering its ``theta`` (summed over rings), and the outer ring's fibers are drawn as helices
``theta = theta_f + Theta2(Z)`` (:func:`twin.model.strains.fiber_phase`; ``Theta2 = k Z``,
``k = tan(alpha2)/R2``, on a uniform arm).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from twin.model.kinematics import Shape, intrinsic_shape
from twin.model.section import section
from twin.model.strains import strain_field
from twin.spec.arm import Arm
from twin.viz import pyplot, save_figure

DEFAULT_VIEW = (22.0, -60.0)  # (elevation, azimuth) in degrees


def sector_activation(arm: Arm, gamma: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Sum over rings of the sector activation covering material angle ``theta`` ``(n,)``."""
    gamma = np.asarray(gamma, dtype=float)
    out = np.zeros_like(theta)
    for ring, sl in zip(arm.rings, arm.ring_slices, strict=True):
        s = ring.sectors
        for g, c in zip(gamma[sl], s.centers, strict=True):
            d = np.angle(np.exp(1j * (theta - c)))
            out += np.where(np.abs(d) <= s.width / 2, g, 0.0)
    return out


def tube_surface(arm: Arm, shape: Shape, n_theta: int = 48):
    """Surface points ``(nZ, n_theta+1, 3)`` of the tube around one shape (no batch dims)."""
    theta = np.linspace(0, 2 * np.pi, n_theta + 1)
    ring = np.cos(theta)[:, None] * shape.D[:, None, :, 0] + np.sin(theta)[:, None] * shape.D[
        :, None, :, 1
    ]
    R0 = section(arm, shape.Z).outer[:, None, None]
    return shape.r[:, None, :] + R0 * ring, theta


def plot_arm(
    ax,
    arm: Arm,
    gamma,
    *,
    n_z: int = 80,
    alpha: float = 1.0,
    gamma_scale: float | None = None,
    fibers: int = 6,
    color=(0.80, 0.82, 0.86),
    active_color=(0.85, 0.15, 0.10),
):
    """Draw the intrinsic shape of ``gamma`` on a 3D axis; returns the :class:`Shape`."""
    gamma = np.asarray(gamma, dtype=float)
    Z = np.linspace(0, arm.length, n_z + 1)
    shape = intrinsic_shape(arm, gamma, Z)
    pts, theta = tube_surface(arm, shape)
    mid = 0.5 * (theta[1:] + theta[:-1])
    act = np.abs(sector_activation(arm, gamma, mid))
    scale = gamma_scale or max(float(np.max(np.abs(gamma))), 1e-12)
    w = np.clip(act / scale, 0, 1)[None, :, None]
    base, hot = np.asarray(color), np.asarray(active_color)
    rgb = (1 - w) * base + w * hot
    # simple shading so the tube reads as 3D without a light source
    shade = 0.75 + 0.25 * np.cos(mid - np.pi / 4)[None, :, None]
    face = np.concatenate([np.clip(rgb * shade, 0, 1), np.full(rgb.shape[:-1] + (1,), alpha)],
                          axis=-1)
    face = np.broadcast_to(face, (n_z, len(mid), 4))
    ax.plot_surface(pts[..., 0], pts[..., 1], pts[..., 2], facecolors=face, linewidth=0,
                    antialiased=False, shade=False, rstride=1, cstride=1)
    ax.plot(*shape.r.T, color="k", lw=0.8, alpha=alpha)
    ax.scatter(*shape.r[0], color="k", marker="s", s=25, depthshade=False)  # the clamp
    phase = strain_field(arm).factors(Z).theta[-1]  # the outer ring's fiber phase Theta2(Z)
    R0 = section(arm, Z).outer[:, None]
    for j in range(fibers):
        th = 2 * np.pi * j / fibers + phase
        line = shape.r + 1.01 * R0 * (
            np.cos(th)[:, None] * shape.D[..., 0] + np.sin(th)[:, None] * shape.D[..., 1]
        )
        ax.plot(line[:, 0], line[:, 1], line[:, 2], color=(0.2, 0.2, 0.25), lw=0.5, alpha=alpha)
    return shape


def set_equal_3d(ax, points: np.ndarray, pad: float = 0.5) -> None:
    """Equal aspect box around ``points (n, 3)`` (matplotlib has no true equal 3D axes)."""
    lo, hi = points.min(axis=0) - pad, points.max(axis=0) + pad
    c, half = (lo + hi) / 2, float(np.max(hi - lo)) / 2
    ax.set_xlim(c[0] - half, c[0] + half)
    ax.set_ylim(c[1] - half, c[1] + half)
    ax.set_zlim(c[2] - half, c[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")


def save_arm_figure(
    path: str | Path,
    arm: Arm,
    gamma,
    *,
    view: tuple[float, float] = DEFAULT_VIEW,
    title: str | None = None,
    targets: np.ndarray | None = None,
    dpi: int = 120,
) -> Path:
    """Write a PNG of the arm's intrinsic shape for ``gamma`` seen from ``view``."""
    plt = pyplot()
    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")
    shape = plot_arm(ax, arm, gamma)
    pts = [shape.r, np.zeros((1, 3))]
    if targets is not None:
        t = np.atleast_2d(targets)
        ax.scatter(t[:, 0], t[:, 1], t[:, 2], color="tab:blue", s=30, depthshade=False)
        pts.append(t)
    set_equal_3d(ax, np.concatenate(pts), pad=arm.outer_radius * 2)
    ax.view_init(elev=view[0], azim=view[1])
    ax.set_title(title or f"{arm.name}: gamma = {np.round(np.asarray(gamma), 3).tolist()}",
                 fontsize=9)
    return save_figure(fig, path, dpi=dpi, bbox_inches="tight")
