"""Twin vs the loaded statics for heavy activated arms (issue 24, finding 8; docs/twin.md,
"Heavy arms: discretisation error")::

    python scripts/heavy_accuracy_study.py [--segments 20 40 80]

The Fig. 2(b) arm at gamma = (-1, -0.5, -2), gravity numbers 20 and 50, hanging (gravity along
the clamp's +z), sideways (-y) and upright (-z; past Greenhill's 7.84 the statics' stable
equilibrium is the one compared); the twin settled from its warm start at the default settings;
the tip distance over L, and the observed order between the last two N. Prints a markdown
table; about 10 s.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from twin.model.rod import equilibrium, loads_for_gravity_number
from twin.sim import Twin, TwinParams, settle
from twin.spec.arm import load_arm

ROOT = Path(__file__).resolve().parents[1]
GAMMA = np.array([-1.0, -0.5, -2.0])
ORIENTATIONS = {"hanging": (0.0, 0.0, 1.0), "sideways": (0.0, -1.0, 0.0),
                "upright": (0.0, 0.0, -1.0)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--segments", type=int, nargs="+", default=[20, 40, 80])
    a = ap.parse_args()
    arm = load_arm(ROOT / "models" / "arms" / "fig2b.toml")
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


if __name__ == "__main__":
    main()
