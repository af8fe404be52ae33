"""Quasi-static paths in the paper's style: translucent tube poses, the target, the obstacles.

The arm poses come from :func:`twin.viz.tube.plot_arm` (a tube with the activated sectors
coloured); poses before the goal are drawn translucent. Obstacles are drawn at their true size
(the solver grows them by ``R0``; the tube drawn here has radius ``R0``, so "touching" in the
picture is the constraint's boundary).
"""

from __future__ import annotations

from pathlib import Path as FilePath

import numpy as np

from twin.control.problem import Problem
from twin.lie import frame_with_z
from twin.spec.obstacles import by_kind
from twin.viz import pyplot, save_figure
from twin.viz.tube import DEFAULT_VIEW, plot_arm, set_equal_3d

#: Where the paper draws its path poses.
PAPER_POSES = (0.0, 0.25, 0.5, 0.75, 1.0)
OBSTACLE_COLOR = (0.35, 0.45, 0.60)
TARGET_COLOR = "tab:blue"


def pose_at(s_way: np.ndarray, gamma_way: np.ndarray, s: float) -> np.ndarray:
    """Activation of the piecewise-linear path through ``(s_way (K+1,), gamma_way (K+1, n))``."""
    s_way = np.asarray(s_way, dtype=float)
    gamma_way = np.asarray(gamma_way, dtype=float)
    return np.array([np.interp(s, s_way, gamma_way[:, j]) for j in range(gamma_way.shape[1])])


_TH = np.linspace(0, 2 * np.pi, 40)


def _tube(ax, c, a, radius, t, alpha):
    """The side of a cylinder of ``radius`` about the axis ``a`` through ``c``, from ``t[0]``
    to ``t[-1]`` along it."""
    e1, e2 = frame_with_z(a)[:, :2].T
    ring = radius * (np.cos(_TH)[:, None] * e1 + np.sin(_TH)[:, None] * e2)
    P = c + ring[None, :, :] + t[:, None, None] * a
    ax.plot_surface(P[..., 0], P[..., 1], P[..., 2], color=OBSTACLE_COLOR, alpha=alpha,
                    linewidth=0, shade=True)


def _ball(ax, c, radius, alpha):
    u, v = np.meshgrid(_TH, np.linspace(0, np.pi, 20))
    ax.plot_surface(c[0] + radius * np.cos(u) * np.sin(v), c[1] + radius * np.sin(u) * np.sin(v),
                    c[2] + radius * np.cos(v), color=OBSTACLE_COLOR, alpha=alpha, linewidth=0)


def _draw_cylinder(ax, ob, corners, lo, hi, alpha):
    a = np.asarray(ob.axis)
    c = np.asarray(ob.center)
    if ob.length is None:
        proj = (corners - c) @ a
        t = np.linspace(proj.min(), proj.max(), 2)
    else:
        t = np.linspace(-ob.length / 2, ob.length / 2, 2)
    _tube(ax, c, a, ob.radius, t, alpha)


def _draw_box(ax, ob, corners, lo, hi, alpha):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    R = np.asarray(ob.rotation)
    h = np.asarray(ob.half_sizes)
    c = np.asarray(ob.center)
    faces = []
    for axis in range(3):
        for sign in (-1, 1):
            i, j = [k for k in range(3) if k != axis]
            quad = []
            for a_, b_ in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                q = np.zeros(3)
                q[axis], q[i], q[j] = sign * h[axis], a_ * h[i], b_ * h[j]
                quad.append(c + R @ q)
            faces.append(quad)
    ax.add_collection3d(Poly3DCollection(faces, facecolor=OBSTACLE_COLOR, alpha=alpha,
                                         edgecolor=(0.2, 0.2, 0.3, 0.5)))


def _draw_halfspace(ax, ob, corners, lo, hi, alpha):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    n = np.asarray(ob.normal)
    p = np.asarray(ob.point)
    e1, e2 = frame_with_z(n)[:, :2].T
    half = float(np.max(hi - lo)) / 2
    quad = [p + half * (a_ * e1 + b_ * e2) for a_, b_ in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    ax.add_collection3d(Poly3DCollection([quad], facecolor=OBSTACLE_COLOR, alpha=alpha * 0.6))


def _draw_capsule(ax, ob, corners, lo, hi, alpha):
    a = np.asarray(ob.axis)
    _tube(ax, np.asarray(ob.center), a, ob.radius, np.linspace(-ob.length / 2, ob.length / 2, 2),
          alpha)
    for end in ob.ends():
        _ball(ax, end, ob.radius, alpha)


#: Each obstacle kind's drawing (:func:`twin.spec.obstacles.by_kind`).
_DRAW = {"sphere": lambda ax, ob, corners, lo, hi, alpha: _ball(ax, np.asarray(ob.center),
                                                                 ob.radius, alpha),
         "cylinder": _draw_cylinder, "box": _draw_box, "halfspace": _draw_halfspace,
         "capsule": _draw_capsule}


def draw_obstacles(ax, obstacles, lo: np.ndarray, hi: np.ndarray, *, alpha: float = 0.35):
    """Draw obstacles clipped to the box ``[lo, hi]`` (infinite ones span it)."""
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    for ob in obstacles:
        by_kind(_DRAW, ob, "twin.viz.paths")(ax, ob, corners, lo, hi, alpha)


def draw_targets(ax, problem: Problem, tip: np.ndarray | None = None) -> list[np.ndarray]:
    """Endpoint targets (stars), target configurations (points on a dashed line) and target
    directions (an arrow at ``tip``); returns the points drawn."""
    pts = []
    L = problem.arm.length
    for term in problem.objective.terms:
        kind = type(term).__name__
        if kind == "EndpointTerm":
            t = np.asarray(term.target)
            ax.scatter(*t, color=TARGET_COLOR, marker="*", s=120, depthshade=False, zorder=10)
            pts.append(t[None])
        elif kind == "ConfigurationTerm":
            t = np.asarray(term.points)
            ax.plot(t[:, 0], t[:, 1], t[:, 2], "--", color=TARGET_COLOR, lw=1.0)
            ax.scatter(t[:, 0], t[:, 1], t[:, 2], color=TARGET_COLOR, s=10, depthshade=False)
            pts.append(t)
        elif kind == "DirectionTerm" and tip is not None:
            d = np.asarray(term.direction) * 0.2 * L
            ax.quiver(*tip, *d, color=TARGET_COLOR, lw=1.5)
            pts.append(np.stack([tip, tip + d]))
    return pts


def plot_path(ax, problem: Problem, s_way, gamma_way, *, at=PAPER_POSES, view=DEFAULT_VIEW,
              title: str | None = None, n_z: int = 60):
    """Draw the poses of a piecewise-linear path at ``at`` (the last opaque), the targets and
    the obstacles on a 3D axis."""
    arm = problem.arm
    gammas = [pose_at(s_way, gamma_way, s) for s in at]
    scale = max(float(np.max(np.abs(gamma_way))), 1e-12)
    pts = [np.zeros((1, 3))]
    shape = None
    for k, g in enumerate(gammas):
        final = k == len(gammas) - 1
        shape = plot_arm(ax, arm, g, n_z=n_z, alpha=1.0 if final else 0.22, gamma_scale=scale,
                         fibers=6 if final else 0)
        pts.append(shape.r)
    pts += draw_targets(ax, problem, tip=shape.r[-1] if shape is not None else None)
    allp = np.concatenate(pts)
    pad = 2 * arm.outer_radius
    lo, hi = allp.min(axis=0) - pad, allp.max(axis=0) + pad
    draw_obstacles(ax, problem.obstacles, lo, hi)
    set_equal_3d(ax, allp, pad=pad)
    ax.view_init(elev=view[0], azim=view[1])
    if title:
        ax.set_title(title, fontsize=9)
    return gammas


def save_path_figure(path, problem: Problem, s_way, gamma_way, *, at=PAPER_POSES,
                     view=DEFAULT_VIEW, title: str | None = None) -> FilePath:
    """PNG of a path: poses at ``at`` (default the paper's ``s = 0, 0.25, 0.5, 0.75, 1``)."""
    plt = pyplot()
    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")
    plot_path(ax, problem, s_way, gamma_way, at=at, view=view, title=title)
    return save_figure(fig, path, dpi=120, bbox_inches="tight")


def save_solution_figure(path, problem: Problem, gamma, *, view=DEFAULT_VIEW,
                         title: str | None = None) -> FilePath:
    """PNG of a solution with its scaling path ``s Gamma`` at the paper's ``s`` values."""
    g = np.asarray(gamma, dtype=float)
    return save_path_figure(path, problem, np.array([0.0, 1.0]), np.stack([np.zeros_like(g), g]),
                            view=view, title=title)


__all__ = ["PAPER_POSES", "draw_obstacles", "draw_targets", "plot_path", "pose_at",
           "save_path_figure", "save_solution_figure"]
