"""The decay rate the fluid's viscosity adds to the first bending mode of si_one_ring in water,
against N and slender-body theory (docs/physics.md Sec. 10.2)::

    python scripts/drag_study.py [--segments 20 40 80] [--raw]

The rate is exact at small amplitude: the modulus of the first bending mode's eigenvalue of one
step's linearised transition (``mjd_transitionFD``) of the physical-time twin, with the fluid's
viscosity less without it (the quadratic drag vanishes at rest). ``--raw`` uses MuJoCo's own
Stokes drag (the fluid's viscosity unscaled: what the twin did before). Theory: ``c_n / (2 rho
A)``, ``c_n = 4 pi beta / (ln(L/R0) + 1/2)``. About 20 s at N = 40, 60 s at N = 80.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

import mujoco
import numpy as np

from twin.model.section import section
from twin.sim import Twin, TwinParams
from twin.sim.build import slender_body_drag
from twin.sim.params import physical_params
from twin.spec.arm import load_arm
from twin.spec.loads import Loads

ROOT = Path(__file__).resolve().parents[1]
RHO_F, BETA = 998.0, 1.0e-3


def first_mode_decay(arm, N: int, beta: float, raw: bool) -> float:
    p = physical_params(arm, TwinParams(n_segments=N, loads=Loads(fluid_density=RHO_F,
                                                                  fluid_viscosity=beta)))
    tw = Twin(arm, p, np.zeros(arm.n_gamma))
    m, d = tw.model, tw.data
    if raw:
        m.opt.viscosity = beta
    A = np.zeros((2 * m.nv + m.na,) * 2)
    mujoco.mjd_transitionFD(m, d, 1e-6, False, A, None, None, None)
    lam = np.linalg.eigvals(A)
    ang = np.abs(np.angle(lam))
    i = int(np.argmin(np.where(ang > 1e-6, ang, np.inf)))  # the slowest oscillation
    return -math.log(abs(lam[i])) / m.opt.timestep


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--segments", type=int, nargs="+", default=[20, 40, 80])
    ap.add_argument("--raw", action="store_true", help="MuJoCo's Stokes drag, unscaled")
    a = ap.parse_args()
    arm = dataclasses.replace(load_arm(ROOT / "models" / "arms" / "si_one_ring.toml"))
    theory = slender_body_drag(arm, BETA) / (2 * arm.density * section(arm).area)
    print(f"| N | added decay rate (1/s) | / slender-body theory ({theory:.5f} 1/s) |")
    print("|---|---|---|")
    for N in a.segments:
        s = (first_mode_decay(arm, N, BETA, a.raw) - first_mode_decay(arm, N, 0.0, a.raw))
        print(f"| {N} | {s:.5f} | {s / theory:.3f} |", flush=True)


if __name__ == "__main__":
    main()
