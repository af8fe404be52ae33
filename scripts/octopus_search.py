"""Is there a command that plays si_octopus_water's path within the tolerance in a third of its
quasi-static shortest duration? (issue 28; docs/si_arms.md "Motion at speed", docs/physics.md
(11.14)-(11.16)).

Two parts, both printed:

* **Bounds on the first mode** (:func:`twin.loop.trajectory.minimum_time`, the bang-bang
  rest-to-rest transfer of the mode at the goal, continuous time): with the command on the path
  only (one-sided: the path starts on the bound ``gamma_max = 0``, braking is letting go), with
  the path's mirror below the start (the brake, (11.15)), and with the modal force bounded only
  by the activation box (an LP over the sectors: the path fraction of the static tip, linear in
  the activations about the goal, at its least and greatest over ``[gamma_min, gamma_max]^m``).
* **A search on the twin** (N = 20, the scenario's 9 waypoints, ``--under-loads``): at each
  duration, from several deterministic starts (the program of 11.1 on the mode at the goal
  with the command's range fixed to each of ``ROOMS``, path fractions, braking on the mirror
  below 0), the mode fits (11.10) and the command learned on the twin with the verdict's own
  measure and a line search ((11.14), ``--budget`` plays); for every start the verdict's
  measures of the best play: the largest deviation (waypoints and stop window), the deviation
  after the stop, the residual ringing, and ok.

Usage: python scripts/octopus_search.py [--segments 20] [--durations 0.29 0.31 0.324 0.34]
       [--budget 10] [--scenario si_octopus_water]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: the starts: the program's range of the command (path fractions; below 0 the mirror brakes)
ROOMS = ((-1.0, 2.0), (-2.0, 2.0), (-1.5, 3.0), (-3.0, 4.0))


def box_range(arm, G, lo, hi, h: float = 1e-4) -> tuple[float, float]:
    """The least and greatest path fraction of the static tip over the activation box, linear
    about the goal: ``u(gamma) = (r(gamma) - r(0)) . e / |r(G_K) - r(0)|`` with ``r`` the
    intrinsic tip (the closed-form strains, Sec. 3) and ``e`` the unit chord to the goal, its
    gradient by central differences at the goal; the LP ``min / max c . gamma`` over the box
    is separable: each sector at the bound its coefficient's sign asks for."""
    from twin.model.kinematics import intrinsic_shape

    Z = np.array([0.0, arm.length])

    def tip(g):
        return intrinsic_shape(arm, np.asarray(g, dtype=float), Z).r[-1]

    r0, rg = tip(np.zeros(G.shape[1])), tip(G[-1])
    e = (rg - r0) / np.linalg.norm(rg - r0)
    c = np.array([(tip(G[-1] + h * d) - tip(G[-1] - h * d)) @ e / (2 * h)
                  for d in np.eye(G.shape[1])]) / np.linalg.norm(rg - r0)
    u = 1.0 + c @ (np.where(c > 0, hi, lo) - G[-1]), 1.0 + c @ (np.where(c > 0, lo, hi) - G[-1])
    return float(u[1]), float(u[0])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--segments", type=int, default=20)
    ap.add_argument("--durations", type=float, nargs="*", default=[0.29, 0.31, 0.324, 0.34])
    ap.add_argument("--budget", type=int, default=10)
    ap.add_argument("--scenario", default="si_octopus_water")
    args = ap.parse_args(argv)

    from twin.loop import validate
    from twin.loop.dynamic import STOP_PERIODS, judge_play
    from twin.loop.trajectory import (
        PathActivation,
        feedforward_plays,
        first_mode,
        learn_command,
        learn_feedforward,
        minimum_time,
        optimal_command,
        play,
    )
    from twin.sim import params_from_scenario, settle_options_from_scenario
    from twin.sim.params import time_scale
    from twin.spec.scenario import load_scenario

    sc = load_scenario(ROOT / "models" / "scenarios" / f"{args.scenario}.toml")
    res = validate(sc, segments=args.segments, under_loads=True)
    params = params_from_scenario(sc, n_segments=args.segments)
    opts = settle_options_from_scenario(sc)
    arm, tol = sc.arm, float(sc.twin.tolerance)
    G = np.array([w.gamma for w in res.waypoints])
    S = np.array([w.s for w in res.waypoints])
    Q = np.array([w.tip_twin for w in res.waypoints])
    K = len(G)
    lo, hi = params.bounds(G.shape[1])
    mode = first_mode(arm, params, G[-1], opts)
    gam = PathActivation(G, lo, hi, arm.ring_slices)
    one = (gam.v_lo / (K - 1), max(gam.v_hi, gam.v_max) / (K - 1))
    brake = (gam.v_brake / (K - 1), one[1])
    box = box_range(arm, G, lo, hi)
    print(f"{sc.name}, N = {params.n_segments}, {K} waypoints ({res.verdict}); first mode at the "
          f"goal: period {mode.period:.4g} s, zeta {mode.zeta:.4g}")
    print("first-mode minimum time, rest to rest (11.16), by the command's range (path "
          "fractions):")
    for label, (a, b) in (("on the path, one-sided", one), ("with the mirror's brake", brake),
                          ("the activation box (LP over the sectors)", box)):
        T, ts = minimum_time(mode, min(a, 0.0), b)
        print(f"  {label}: [{a:.4g}, {b:.4g}] -> T* = {T:.4g} s (switch at {ts:.4g} s)")
    tau1 = time_scale(arm, params)
    stop = STOP_PERIODS * 2 * math.pi * tau1
    print("| T (s) | start: room | seed's verdict | best: largest deviation | after the stop "
          "| residual | ok | plays | wall |")
    print("|---|---|---|---|---|---|---|---|---|")
    for T in args.durations:
        for room in ROOMS:
            t0 = time.perf_counter()
            if optimal_command(mode, T, *room) is None:
                print(f"| {T:.4g} | [{room[0]:g}, {room[1]:g}] | no command on the mode | - | - |"
                      f" - | - | 0 | - |", flush=True)
                continue
            traj = learn_feedforward(arm, params, G, Q, T, stop, mode, settle_kw=opts,
                                     room=room)
            traj = learn_command(arm, params, Q, traj, iterations=args.budget, settle_kw=opts)
            v = judge_play(arm, traj, play(arm, params, traj, settle_kw=opts), S, Q, tol, tau1,
                           stop)
            plays = feedforward_plays(learning=args.budget)
            print(f"| {T:.4g} | [{room[0]:g}, {room[1]:g}] | {traj.learning[0].score:.3g} L | "
                  f"{v.max_deviation:.3g} L | {v.stop_deviation:.3g} L | {v.residual:.3g} L | "
                  f"{'yes' if v.ok else 'no'} | {plays} | {time.perf_counter() - t0:.0f} s |",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
