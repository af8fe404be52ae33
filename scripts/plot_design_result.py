"""The figure of docs/sweeps.md "A design result": one score of several sweep tables (the CSVs
`twin sweep` writes) against one parameter, overlaid.

    python scripts/plot_design_result.py OUT.png PARAM COLUMN LABEL=TABLE.csv [LABEL=TABLE.csv ...]
"""

from __future__ import annotations

import sys

import numpy as np

from twin.viz import pyplot


def main(argv: list[str]) -> None:
    out, param, column, *tables = argv
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.0, 3.8))
    for item in tables:
        label, path = item.rsplit("=", 1)
        with open(path) as f:
            header = f.readline().strip().split(",")
        data = np.loadtxt(path, delimiter=",", skiprows=1)
        x, y = data[:, header.index(param)], data[:, header.index(column)]
        order = np.argsort(x, kind="stable")
        ax.plot(x[order], y[order], "o-", ms=4, label=label)
    ax.set_xlabel(param)
    ax.set_ylabel(column)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    print(out)


if __name__ == "__main__":
    main(sys.argv[1:])
