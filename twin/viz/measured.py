"""Measured vs predicted shapes of a calibration (``twin calibrate --plot``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from twin.viz import pyplot, save_figure


def save_fit_figure(path, measured: np.ndarray, predicted: np.ndarray, curves: np.ndarray,
                    outliers: np.ndarray, *, title: str = "") -> Path:
    """Three projections (x-z, y-z, x-y) of every sample: the predicted centrelines
    ``curves (S, N, 3)`` as lines, the predicted markers ``predicted (S, K, 3)`` as crosses,
    the measured ones ``measured (S, K, 3)`` as dots (rejected outliers ``(S, K)`` red)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.6))
    cmap = plt.get_cmap("viridis")
    S = len(curves)
    ok = np.all(np.isfinite(measured), axis=-1)
    for ax, (a, b), lab in zip(axes, ((0, 2), (1, 2), (0, 1)), ("x-z", "y-z", "x-y"),
                               strict=True):
        for i in range(S):
            c = cmap(i / max(S - 1, 1))
            ax.plot(curves[i, :, a], curves[i, :, b], color=c, lw=1.0)
            ax.plot(predicted[i, :, a], predicted[i, :, b], "x", color=c, ms=4)
            good = ok[i] & ~outliers[i]
            ax.plot(measured[i, good, a], measured[i, good, b], ".", color=c, ms=6)
            bad = ok[i] & outliers[i]
            ax.plot(measured[i, bad, a], measured[i, bad, b], "o", mfc="none", color="red",
                    ms=7)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"{lab}: lines/x predicted, dots measured, red rejected", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)
