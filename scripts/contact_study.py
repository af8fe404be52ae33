"""Contact in the twin at two unit systems: settle steps, penetration, force balance, beam theory.

Cases (the straight Fig. 2(b) arm, clamped along +z, gravity along -y at gravity number G):

* ``cylinder``: a horizontal cylinder props the arm at Z = 0.6 L (interior contact, G = 0.1):
  the support force against linear propped-cantilever theory,
  ``R = (delta_free(a) - gap - penetration) 3 EI / a^3``;
* ``sphere``: a sphere under the tip (tip contact, G = 1): the loaded statics with the contact
  forces as a tip load;
* ``floor``: a half-space under the drooping arm (tip contact);
* ``object``: a free flat box (0.2 x the arm's weight, friction 0.8) resting on the arm near the
  tip: the contact forces against its weight, and the statics with them as a tip load;
* with friction 0 and 0.5, in the paper's nondimensional units (L = 10, E = 1, density 1) and in
  SI (the same arm scaled to L = 0.3 m, E = 0.6 MPa, density 1080 kg/m^3; the gravity is the
  one that gives the same G).

Each run is checked by :func:`twin.sim.balance.force_balance`. ``--old`` also runs MuJoCo's
default absolute solver tolerance (1e-8) for comparison. Writes docs/contact.md's table::

    python scripts/contact_study.py [--old] [--out docs/contact_table.md]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from twin.model.section import section
from twin.sim import Twin, TwinParams, TwinUnstable, settle
from twin.sim.balance import force_balance
from twin.spec.arm import arm_from_dict, read_toml
from twin.spec.loads import Loads

ROOT = Path(__file__).resolve().parents[1]
UNITS = {"nondim": (1.0, 1.0, 1.0), "SI": (0.03, 6.0e5, 1080.0)}  # length x, young x, density


def scaled_arm(units: str):
    """Fig. 2(b) in ``units``: lengths times ``s``, Young's modulus times ``e``, density."""
    s, e, rho = UNITS[units]
    t = read_toml(ROOT / "models" / "arms" / "fig2b.toml")["arm"]
    t["length"] *= s
    t["density"] = rho
    t["units"] = units
    for r in t["rings"]:
        r["inner_radius"] *= s
        r["outer_radius"] *= s
        r["young"] *= e
    return arm_from_dict(t)


def case(name: str, units: str, N: int, friction: float):
    """``(arm, params, extra)`` of one case; ``extra`` holds what the checks need."""
    arm = scaled_arm(units)
    EI, L, R0 = float(section(arm).K[1]), arm.length, arm.outer_radius
    rho_A = arm.density * section(arm).area
    G = 0.1 if name == "cylinder" else 1.0  # the propped case in the linear range of beam theory
    g = G * EI / (rho_A * L**3)
    w = rho_A * g
    extra = {"w": w, "L": L, "R0": R0, "EI": EI}
    if name == "cylinder":
        a, Rc = 0.6 * L, 0.05 * L
        delta_free = w * a**2 * (6 * L**2 - 4 * L * a + a**2) / (24 * EI)
        gap = 0.3 * delta_free
        ob = {"type": "cylinder", "center": (0.0, -(R0 + Rc + gap), a), "axis": (1, 0, 0),
              "radius": Rc}
        extra.update(a=a, gap=gap, delta_free=delta_free)
    elif name == "sphere":
        Rs = 0.05 * L
        gap = 0.5 * w * L**4 / (8 * EI)
        ob = {"type": "sphere", "center": (0.0, -(R0 + Rs + gap), L), "radius": Rs}
    elif name == "floor":
        gap = 0.5 * w * L**4 / (8 * EI)
        ob = {"type": "halfspace", "point": (0.0, -(R0 + gap), 0.0), "normal": (0, 1, 0)}
    else:  # object: a flat box of 0.2 x the arm's weight resting on the arm near the tip
        m = 0.2 * rho_A * L
        half = (0.1 * L, 0.01 * L, 0.02 * L)
        obj = {"type": "box", "center": (0.0, R0 + half[1] + 1e-3 * L, L - 0.025 * L),
               "half_sizes": half, "mass": m}
        extra["weight"] = m * g
        return arm, TwinParams(loads=Loads(gravity=(0.0, -g, 0.0), density=arm.density),
                               n_segments=N, objects=(obj,), friction=friction), extra
    p = TwinParams(loads=Loads(gravity=(0.0, -g, 0.0), density=arm.density), n_segments=N,
                   obstacles=(ob,), friction=friction)
    return arm, p, extra


def run(name, units, N, friction, old=False) -> dict:
    arm, p, ex = case(name, units, N, friction)
    tw = Twin(arm, p)
    if old:  # MuJoCo's defaults: absolute tolerances
        tw.model.opt.tolerance = 1e-8
        tw.model.opt.ccd_tolerance = 1e-6
    t0 = time.perf_counter()
    try:
        res = settle(tw, np.zeros(arm.n_gamma), max_steps=20000)
        wall = time.perf_counter() - t0
        if res.settled and not old:  # tighter, so that the check is not limited by the settle
            settle(tw, np.zeros(arm.n_gamma), reset=False, tol=1e-9, max_steps=20000)
        fb = force_balance(tw, tol=1e-9)
    except TwinUnstable as e:  # MuJoCo's default tolerance: forces so wrong it blows up
        return {"case": name, "units": units, "N": N, "friction": friction, "old": old,
                "settled": "unstable", "steps": e.step, "wall_s": time.perf_counter() - t0,
                "penetration_R0": None, "force_wL": None, "reloaded": None, "statics": None,
                "tip_L": None, "beam": None}
    wL = ex["w"] * ex["L"]
    row = {"case": name, "units": units, "N": N, "friction": friction, "old": old,
           "settled": res.settled, "steps": res.steps, "wall_s": wall,
           "penetration_R0": res.contacts.max_penetration / ex["R0"],
           "force_wL": float(np.linalg.norm(fb.total_force)) / wL,
           "reloaded": fb.reloaded_error, "statics": fb.statics_error,
           "tip_L": res.tip / ex["L"], "beam": None}
    if name == "object":  # what the arm carries is the object's weight
        row["beam"] = float(np.linalg.norm(fb.total_force)) / ex["weight"] - 1
    if name == "cylinder":
        # the arm sinks into the soft contact by the penetration: its deflection at the prop
        # is gap + penetration
        support = (ex["delta_free"] - ex["gap"] - res.contacts.max_penetration) * 3 * ex["EI"]
        support /= ex["a"] ** 3
        row["beam"] = res.contacts.total_normal_force / support - 1
    return row


def fmt(x, spec=".2e"):
    return "-" if x is None else format(x, spec)


def table(rows) -> str:
    head = ("| case | units | friction | N | solver tol | settled | steps | penetration / R0 | "
            "force / (w L) | vs beam theory (object: vs its weight) | reloaded twin / L | "
            "statics / L |")
    out = [head, "|" + "---|" * 12]
    for r in rows:
        out.append(f"| {r['case']} | {r['units']} | {r['friction']} | {r['N']} | "
                   f"{'MuJoCo 1e-8' if r['old'] else 'scaled'} | {r['settled']} | {r['steps']} | "
                   f"{fmt(r['penetration_R0'])} | {fmt(r['force_wL'], '.4f')} | "
                   f"{fmt(r['beam'], '+.2e')} | {fmt(r['reloaded'])} | {fmt(r['statics'])} |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", action="store_true", help="also run MuJoCo's default tolerance")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "contact_table.md")
    ap.add_argument("--segments", default="20,40,80")
    args = ap.parse_args(argv)
    rows = []
    for name in ("cylinder", "sphere", "floor", "object"):
        for friction in ((0.8,) if name == "object" else (0.0, 0.5)):
            for units in UNITS:
                for N in (int(x) for x in args.segments.split(",")):
                    for old in ((False, True) if args.old and N <= 40 else (False,)):
                        rows.append(run(name, units, N, friction, old))
                        r = rows[-1]
                        print(f"{name} {units} mu={friction} N={N} old={old}: settled "
                              f"{r['settled']} in {r['steps']} ({r['wall_s']:.2f} s)",
                              flush=True)
    inv = []
    for a in rows:
        for b in rows:
            if (a["units"], b["units"]) == ("nondim", "SI") and all(
                    a[k] == b[k] for k in ("case", "N", "friction", "old")) and not a["old"] and (
                    a["tip_L"] is not None and b["tip_L"] is not None):
                inv.append(float(np.max(np.abs(a["tip_L"] - b["tip_L"]))))
    text = table(rows) + (f"\n\nLargest difference of the tip position / L between the two unit "
                          f"systems, same case: {max(inv):.2e}\n")
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
