"""The closed loop playing a trajectory against perturbed plants (docs/control.md, "Playing a
trajectory"): the open-loop play of the trajectory (no feedback, no correction at rest) against
`twin control --trajectory` on the MuJoCo twins of Monte Carlo perturbations of the scenario's
arm (twin.analysis.monte_carlo.draw / perturbed).

    python scripts/control_trajectory_study.py [--scenario S] [--method feedforward]
        [--duration 0.45] [--samples 12] [--segments 10] [--steps 2]
        [--modulus 0.2] [--gain 0.1] [--payload 0.01] [--tilt 5] [--seed 0]

Per sample: the open loop's largest goal error / L over the last first period, whether it is
within the tolerance; the closed loop's verdict, measurements at rest, the same largest error;
and the final command settled again on a fresh twin of the plant (an independent check). Prints
a Markdown table and the totals.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time


def main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="models/scenarios/si_one_ring_water.toml")
    p.add_argument("--method", default="feedforward", choices=("feedforward", "quasi-static"))
    p.add_argument("--duration", type=float, default=0.45)
    p.add_argument("--samples", type=int, default=12)
    p.add_argument("--segments", type=int, default=10)
    p.add_argument("--steps", type=int, default=2)
    p.add_argument("--modulus", type=float, default=0.2)
    p.add_argument("--gain", type=float, default=0.1)
    p.add_argument("--payload", type=float, default=0.01)
    p.add_argument("--tilt", type=float, default=5.0)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)

    from twin.analysis.monte_carlo import draw, perturbed
    from twin.control.problem import Problem
    from twin.loop.closed_loop import ControlSettings, closed_loop
    from twin.loop.correct import twin_residuals
    from twin.loop.plant import TwinPlant
    from twin.loop.tracking import plan_trajectory
    from twin.spec.scenario import MonteCarloSettings, load_scenario

    sc = load_scenario(a.scenario)
    t0 = time.perf_counter()
    pt = plan_trajectory(sc, a.method, a.duration, segments=a.segments, steps=a.steps)
    ps = pt.settings()
    print(f"{sc.name}: {a.method} trajectory in {a.duration:g}, N = {a.segments}, "
          f"{a.steps + 1} waypoints; period {ps.period:.4g}, integral gain {ps.gain:.4g}, "
          f"first period {ps.mode_period:.4g} (planned in {time.perf_counter() - t0:.1f} s)")
    mc = MonteCarloSettings(modulus_spread=a.modulus, gain_spread=a.gain,
                            gravity_direction_spread=a.tilt,
                            payload=None if a.payload <= 0 else (0.0, a.payload))
    d = draw(dataclasses.replace(sc, monte_carlo=mc), a.samples, a.seed)
    print("\n| sample | open loop: error over the last period / L | met | closed loop: met "
          "| measurements at rest | error over the last period / L | final command settled "
          "anew / L |")
    print("|---|---|---|---|---|---|---|")
    n_ol = n_cl = n_check = 0
    causes = []
    for k in range(a.samples):
        problem, loads = perturbed(sc, d.young[k], d.tip_mass[k], d.gravity[k], d.gain[k])
        psc = dataclasses.replace(sc, arm=problem.arm, loads=loads)
        ol = closed_loop(sc, TwinPlant(psc, segments=a.segments), ControlSettings(iterations=1),
                         trajectory=pt.trajectory, period=ps.period, gain=0.0)
        cl = closed_loop(sc, TwinPlant(psc, segments=a.segments), trajectory=pt.trajectory,
                         period=ps.period, gain=ps.gain)
        check = TwinPlant(psc, segments=a.segments)
        check.exact(cl.gamma)
        st = check.last
        # the settled plant's worst position error over L, against the plant's own plan
        e = twin_residuals(Problem.from_scenario(psc), st.centerline, st.tip_frame)[1]
        if not cl.goal_met:
            causes.append(f"sample {k}: {cl.cause}")
        n_ol += ol.goal_met
        n_cl += cl.goal_met
        n_check += bool(cl.goal_met and st.settled and e <= cl.tolerance)
        print(f"| {k} | {ol.play.window_error:.4f} | {'yes' if ol.goal_met else 'no'} | "
              f"{'yes' if cl.goal_met else 'no'} | {cl.iterations} | "
              f"{cl.play.window_error:.4f} | {e:.4f} |", flush=True)
    print(f"\nopen loop met {n_ol}/{a.samples}; closed loop met {n_cl}/{a.samples} (its final "
          f"command within the tolerance settled anew: {n_check}); "
          f"{time.perf_counter() - t0:.0f} s")
    for c in causes:
        print(f"  closed loop not met, {c}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
