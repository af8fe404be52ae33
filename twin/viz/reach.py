"""Figures of reachability clouds (:mod:`twin.analysis.reach`): the tips in three projections."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from twin.analysis.reach import Cloud
from twin.viz import pyplot, save_figure

PLOT_MAX_POINTS = 200_000


def _subsample(n: int, max_points: int) -> np.ndarray:
    if n <= max_points:
        return np.arange(n)
    return np.sort(np.random.default_rng(0).choice(n, max_points, replace=False))


_PROJ = (("x", "y", 0, 1), ("x", "z", 0, 2), ("y", "z", 1, 2))


def _style_projections(axes, L: float) -> None:
    """Labels, equal aspect and the +-L box on the three projection axes."""
    for ax, (a, b, _, _) in zip(axes, _PROJ, strict=True):
        ax.set_xlabel(a)
        ax.set_ylabel(b)
        ax.set_aspect("equal")
        ax.set_xlim(-L, L)
        ax.set_ylim(-L, L)
        ax.set_title(f"{a}{b} projection")


def plot_cloud(cloud: Cloud, path: str | Path, *, color_by: str = "zeta_hat",
               max_points: int = PLOT_MAX_POINTS) -> Path:
    """Three projections (xy, xz, yz) of the tips, coloured by ``zeta_hat`` or ``gamma_<j>``."""
    plt = pyplot()
    sel = _subsample(cloud.count, max_points)
    if color_by == "zeta_hat":
        c, label = cloud.zeta_hat[sel], "zeta_hat"
    elif color_by.startswith("gamma_"):
        j = int(color_by.split("_", 1)[1])
        c, label = cloud.gamma[sel, j], color_by
    else:
        raise ValueError(f"color_by must be 'zeta_hat' or 'gamma_<j>', got {color_by!r}")
    tip = cloud.tip[sel]
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.4), constrained_layout=True)
    L = cloud.length
    sc = None
    for ax, (_, _, i, j) in zip(axes, _PROJ, strict=True):
        sc = ax.scatter(tip[:, i], tip[:, j], c=c, s=0.3, lw=0, cmap="viridis", rasterized=True)
    _style_projections(axes, L)
    fig.colorbar(sc, ax=axes, label=label, shrink=0.8)
    shown = f" (showing {len(sel):,})" if len(sel) < cloud.count else ""
    fig.suptitle(f"arm {cloud.arm}: {cloud.count:,} tips{shown}, {cloud.rejected:,} rejected "
                 f"(zeta_hat <= 0)" + (", loaded" if cloud.loaded else ""))
    return save_figure(fig, path, dpi=130)


def plot_clouds(clouds: list[Cloud], path: str | Path, *, max_points: int = 100_000,
                title: str | None = None) -> Path:
    """Overlay several clouds (one colour each) in the three projections."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.6), constrained_layout=True)
    L = max(c.length for c in clouds)
    per = max(1, max_points // max(1, len(clouds)))
    for k, cl in enumerate(clouds):
        tip = cl.tip[_subsample(cl.count, per)]
        for ax, (_, _, i, j) in zip(axes, _PROJ, strict=True):
            ax.scatter(tip[:, i], tip[:, j], s=0.3, lw=0, alpha=0.35, color=f"C{k}",
                       rasterized=True, label=cl.arm if ax is axes[0] else None)
    _style_projections(axes, L)
    leg = axes[0].legend(markerscale=20, fontsize=8, loc="lower left")
    for h in leg.legend_handles:
        h.set_alpha(1)
    fig.suptitle(title or "reachability clouds: " + ", ".join(c.arm for c in clouds))
    return save_figure(fig, path, dpi=130)


__all__ = ["PLOT_MAX_POINTS", "plot_cloud", "plot_clouds"]
