"""The figure of a design sweep: each key score against each parameter, with its rank
correlation (which parameters matter)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from twin.analysis.sweep import KEY_SCORES, SweepResult, rank_correlation
from twin.viz import pyplot, save_figure


def plot_sweep(result: SweepResult, path: str | Path) -> Path:
    """One panel per (key score, parameter): the designs as points (a line for a one-parameter
    grid), titled with Spearman's rho (:func:`twin.analysis.sweep.rank_correlation`)."""
    plt = pyplot()
    scores = [c for c in KEY_SCORES if c in result.columns]
    params = result.parameters
    rho = rank_correlation(result)
    fig, axes = plt.subplots(len(scores), len(params), squeeze=False,
                             figsize=(3.6 * len(params) + 0.6, 2.8 * len(scores) + 0.6))
    for i, c in enumerate(scores):
        y = result.column(c)
        for j, p in enumerate(params):
            ax = axes[i][j]
            x = result.values[:, j]
            if len(params) == 1:
                order = np.argsort(x, kind="stable")
                ax.plot(x[order], y[order], "o-", ms=4)
            else:
                ax.scatter(x, y, s=14)
            r = rho[c][p]
            ax.set_title(f"rho = {r:+.2f}" if r is not None else "rho n/a", fontsize=9)
            ax.set_xlabel(p)
            if j == 0:
                ax.set_ylabel(c)
            ax.grid(alpha=0.3)
    fig.suptitle(f"sweep {result.design}: {result.values.shape[0]} designs", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path, dpi=130)


__all__ = ["plot_sweep"]
