"""Figures (matplotlib, imported lazily: plotting is the optional ``plot`` extra)."""


def pyplot():
    """``matplotlib.pyplot`` on the headless Agg backend, or an ImportError saying which extra
    installs it. Every figure in twin goes through here."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("plotting needs matplotlib: pip install 'twin[plot]'") from e
    return plt


def save_figure(fig, path, *, dpi: int, **savefig):
    """Write ``fig`` to ``path`` (its folder made if needed) and close it; returns the path.
    Every figure file twin writes goes through here."""
    from pathlib import Path

    plt = pyplot()
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=dpi, **savefig)
    finally:
        plt.close(fig)
    return path
