"""What a twin of ``N`` segments costs, for refusing or announcing long runs up front.

MuJoCo's model compile and each step grow about as ``N^3`` for the clamped chain (its mass
matrix is dense: every joint carries every body beyond it). Measured on the project's 2-core
reference machine (MuJoCo 4.0.1; ``Twin`` of models/arms/fig2b.toml, ``ball_twist`` joints):

    N      build (s)   step (ms)
    50     0.038       1.26
    100    0.209       8.9
    200    1.59        88.7
    300    5.31        326

so ``build ~ 2.0e-7 N^3`` s and ``step ~ 1.2e-8 N^3`` s above ``N ~ 100`` (re-measure with
``scripts/bench_twin.py``). These are estimates for a verdict on "minutes or seconds", not a
timing model.
"""

from __future__ import annotations

#: Seconds per N^3 of a model compile and of one step (see the module docstring).
BUILD_S_PER_N3 = 2.0e-7
STEP_S_PER_N3 = 1.2e-8
#: Floors for small N (Python and MuJoCo overheads).
BUILD_FLOOR_S = 0.02
STEP_FLOOR_S = 5e-5


def build_seconds(n_segments: int) -> float:
    """Estimated wall time of building a twin of ``n_segments`` segments."""
    return max(BUILD_FLOOR_S, BUILD_S_PER_N3 * float(n_segments) ** 3)


def step_seconds(n_segments: int) -> float:
    """Estimated wall time of one ``mj_step`` of that twin."""
    return max(STEP_FLOOR_S, STEP_S_PER_N3 * float(n_segments) ** 3)


def run_seconds(n_segments: int, steps: int, builds: int = 1) -> float:
    """Estimated wall time of ``builds`` model builds and ``steps`` steps."""
    return builds * build_seconds(n_segments) + steps * step_seconds(n_segments)


__all__ = ["build_seconds", "run_seconds", "step_seconds"]
