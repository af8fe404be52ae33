"""Twin vs the loaded statics for heavy activated arms (issue 24, finding 8; docs/twin.md,
"Heavy arms: discretisation error")::

    python scripts/heavy_accuracy_study.py [--segments 20 40 80]

The Fig. 2(b) arm at gamma = (-1, -0.5, -2), gravity numbers 20 and 50, hanging (gravity along
the clamp's +z), sideways (-y) and upright (-z; past Greenhill's 7.84 the statics' stable
equilibrium is the one compared); the twin settled from its warm start at the default settings;
the tip distance over L, and the observed order between the last two N. Prints a markdown
table; about 10 s.

With ``--defect-correction N`` a second table at that N (twin/sim/defect.py): the uncorrected
twin, the corrected twin's residual (its loaded equilibrium is the discretised statics by
construction), and the independent check: an extra tip force of ``--extra`` (default 5% and
30%) of the arm's weight along (1, 1/2, 0)/|.|, which the correction never saw, against the
statics of the new loads, for the uncorrected and the corrected twin (the largest node distance
over L). About 30 s at N = 40.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

import numpy as np

from twin.model.rod import equilibrium, loads_for_gravity_number
from twin.sim import Twin, TwinParams, settle
from twin.sim.defect import apply_defect_correction, defect_correction, statics_steps
from twin.spec.arm import load_arm

ROOT = Path(__file__).resolve().parents[1]
GAMMA = np.array([-1.0, -0.5, -2.0])
ORIENTATIONS = {"hanging": (0.0, 0.0, 1.0), "sideways": (0.0, -1.0, 0.0),
                "upright": (0.0, 0.0, -1.0)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--segments", type=int, nargs="+", default=[20, 40, 80])
    ap.add_argument("--defect-correction", type=int, default=0, metavar="N",
                    help="also the defect-corrected twin at N segments (0: not)")
    ap.add_argument("--extra", type=float, nargs="+", default=[0.05, 0.3],
                    help="the independent check's extra tip forces, fractions of the weight")
    a = ap.parse_args()
    arm = load_arm(ROOT / "models" / "arms" / "fig2b.toml")
    if a.defect_correction:
        corrected_table(arm, a.defect_correction, a.extra)
        return
    print("| G | orientation | " + " | ".join(f"N = {n}" for n in a.segments) + " | order |")
    print("|---|---|" + "---|" * (len(a.segments) + 1))
    for G in (20.0, 50.0):
        for name, d in ORIENTATIONS.items():
            loads = loads_for_gravity_number(arm, G, d)
            st = equilibrium(arm, GAMMA, loads)
            errs = []
            for n in a.segments:
                res = settle(Twin(arm, TwinParams(n_segments=n, loads=loads), GAMMA), GAMMA,
                             warm_start=True)
                errs.append(np.linalg.norm(res.tip - st.r[-1]) / arm.length
                            if res.settled else math.nan)
            order = math.log(errs[-2] / errs[-1]) / math.log(a.segments[-1] / a.segments[-2])
            print(f"| {G:g} | {name} | " + " | ".join(f"{e:.2e}" for e in errs)
                  + f" | {order:.2f} |", flush=True)


def node_error(centerline: np.ndarray, statics, L: float) -> np.ndarray:
    """``|x_k - r(Z_k)| / L`` at the chain's nodes (the statics grid a multiple of ``N``)."""
    every = (len(statics.r) - 1) // (len(centerline) - 1)
    return np.linalg.norm(centerline - statics.r[::every], axis=1) / L


def corrected_table(arm, n: int, extras) -> None:
    """The defect-corrected twin at ``n`` segments (module docstring)."""
    L = arm.length
    print("| G | orientation | uncorrected tip | corrected tip (residual) | "
          + " | ".join(f"+{e:g} W tip force: uncorrected | corrected" for e in extras) + " |")
    print("|---|---|---|---|" + "---|---|" * len(extras))
    direction = np.array([1.0, 0.5, 0.0]) / math.hypot(1.0, 0.5)
    for G in (20.0, 50.0):
        for name, d in ORIENTATIONS.items():
            loads = loads_for_gravity_number(arm, G, d)
            st = equilibrium(arm, GAMMA, loads, n_steps=statics_steps(n))
            plain = settle(Twin(arm, TwinParams(n_segments=n, loads=loads), GAMMA), GAMMA,
                           warm_start=True)
            tw = Twin(arm, TwinParams(n_segments=n, loads=loads), GAMMA)
            correction = defect_correction(tw, GAMMA, st)
            apply_defect_correction(tw, correction)
            corr = settle(tw, GAMMA, reset=False)
            cells = [node_error(plain.centerline, st, L)[-1],
                     node_error(corr.centerline, st, L)[-1]]
            runs = [plain, corr]
            for extra in extras:
                F = extra * float(np.linalg.norm(st.base_force)) * direction
                loads2 = dataclasses.replace(loads, tip_force=tuple(F))
                st2 = equilibrium(arm, GAMMA, loads2, n_steps=statics_steps(n))
                apply_defect_correction(tw, correction)
                tw.data.xfrc_applied[tw.layout.tip, :3] += F  # the correction never saw it
                corr2 = settle(tw, GAMMA, reset=False)
                plain2 = settle(Twin(arm, TwinParams(n_segments=n, loads=loads2), GAMMA),
                                GAMMA, warm_start=True)
                cells += [node_error(plain2.centerline, st2, L).max(),
                          node_error(corr2.centerline, st2, L).max()]
                runs += [plain2, corr2]
            ok = all(r.settled for r in runs)
            print(f"| {G:g} | {name} | " + " | ".join(f"{e:.2e}" for e in cells)
                  + (" |" if ok else " | (not settled)"), flush=True)

if __name__ == "__main__":
    main()
