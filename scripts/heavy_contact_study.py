"""Heavy SI arms on thin props at the old statics step (tau1 / 2) and at the default step
(docs/contact.md, "Heavy arms on thin props")::

    python scripts/heavy_contact_study.py [--segments 40]

si_one_ring (R0 = 15 mm, L = 0.3 m) held sideways (gravity -y, 9.81 m/s^2) at Young's moduli
0.6 / 0.2 / 0.1 MPa (gravity numbers 8.5 / 25 / 51), straight (gamma = 0), over a cylinder along
x touching its underside at Z = 0.2 m or 0.28 m. Each settle is watched by
twin.loop.rest_checks.PenetrationWatch (the verdict's own check: the settled pose against the
spec's signed distance, and each step's motion swept for a pass through the prop). Prints a
markdown table; about 30 s.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from twin.loop.rest_checks import PenetrationWatch
from twin.model.rod import gravity_number
from twin.sim import Twin, TwinParams, settle
from twin.sim.params import resolved
from twin.spec.arm import load_arm
from twin.spec.loads import Loads
from twin.spec.obstacles import Cylinder

ROOT = Path(__file__).resolve().parents[1]


def run(arm, loads, prop, N, timestep):
    p = TwinParams(n_segments=N, loads=loads, obstacles=(prop,), timestep=timestep)
    tw = Twin(arm, p, np.zeros(3))
    watch = PenetrationWatch(tw)
    res = settle(tw, np.zeros(3), on_step=watch)
    pen = watch.close()
    verdict = ("not settled" if not res.settled else "settled" if pen is None else
               "passed through" if pen.passed_through else "inside")
    return tw, res, verdict


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--segments", type=int, default=40)
    a = ap.parse_args()
    arm0 = load_arm(ROOT / "models" / "arms" / "si_one_ring.toml")
    loads = Loads(gravity=(0.0, -9.81, 0.0))
    R0 = arm0.outer_radius
    print("| E (MPa) | G | prop r (mm) | Z (m) | tau1/2: verdict, steps, tip y (mm) | "
          "default h/tau1 | default: verdict, steps, tip y (mm), contacts, penetration/R0 |")
    print("|---|---|---|---|---|---|---|")
    for E in (6e5, 2e5, 1e5):
        arm = dataclasses.replace(arm0, rings=tuple(dataclasses.replace(r, young=E)
                                                    for r in arm0.rings))
        tau1 = resolved(arm, TwinParams(loads=loads))["tau1"]
        for radius, Z in ((0.02, 0.2), (0.005, 0.2), (0.005, 0.28)):
            prop = Cylinder(center=(0.0, -R0 - radius, Z), axis=(1.0, 0.0, 0.0),
                            radius=radius, name="prop")
            _, old, v_old = run(arm, loads, prop, a.segments, tau1 / 2)
            tw, new, v_new = run(arm, loads, prop, a.segments, None)
            print(f"| {E / 1e6:g} | {gravity_number(arm, loads):.1f} | {radius * 1e3:g} | {Z:g} "
                  f"| {v_old}, {old.steps}, {old.tip[1] * 1e3:.1f} | {tw.timestep / tau1:.3f} "
                  f"| {v_new}, {new.steps}, {new.tip[1] * 1e3:.1f}, {new.contacts.count}, "
                  f"{new.contacts.max_penetration / R0:.1e} |", flush=True)


if __name__ == "__main__":
    main()
