"""The spec's defaults and choices that the ``twin`` parser offers before any spec is read.

numpy-free on purpose: every command's parser is built at start-up (``twin --help``), and
these are all it needs of the specs (twin.spec.scenario, which uses them, imports the arm's
numpy).
"""

#: The paper's activation box (RA-L 2023, Figs. 2-3): ``Constraints.DEFAULT_GAMMA_MIN/MAX``.
GAMMA_MIN = -8.0
GAMMA_MAX = 0.0

#: The inverse solvers: SLSQP with analytic Jacobians, and the paper's Nelder-Mead baseline.
METHODS = ("gradient", "nelder-mead")
