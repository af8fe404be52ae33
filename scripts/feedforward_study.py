"""The shortest duration within tolerance with and without --feedforward (issue 28; the table in
docs/si_arms.md "Motion at speed").

For every SI scenario (models/scenarios/si_*.toml) and a few held-out arms built here, plan the
path on the loaded statics (``twin validate --under-loads``), then bracket the shortest duration
within ``[twin] tolerance`` (``--max-speed``, resolution 5%) of the quasi-static play and of the
feedforward (docs/physics.md Sec. 11.1-11.2: the modal command, its mode fitted and the command
learned on the twin), and play the feedforward at its shortest duration to report the deviation
after the stop and the residual ringing, and the shortest durations at which the first mode has a
command within the activation bounds at all, on the path and with the brake on its mirror
(:func:`command_limit`). The same as

    twin validate SCENARIO --under-loads --max-speed [--feedforward]

Usage: python scripts/feedforward_study.py [--segments N] [--steps K] [--only NAME ...]
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ["si_one_ring_water", "si_two_ring_water", "si_octopus_water", "si_two_ring_air",
           "si_one_ring_air", "si_octopus_air", "si_gantry"]


def held_out(directory: Path) -> dict[str, Path]:
    """Scenarios of arms that the method was not tuned on: the issue's 0.22 m arm (E 0.4 MPa,
    tau 0.01 s) in air and in water, and si_two_ring with a 10 g payload and tau 0.025 s in
    water."""
    arms = ROOT / "models" / "arms"
    one = (arms / "si_one_ring.toml").read_text()
    one = re.sub(r"(?m)^name = .*$", 'name = "held_out_022"', one, count=1)
    one = re.sub(r"(?m)^length = [0-9.]+", "length = 0.22", one)
    one = re.sub(r"(?m)^young = [0-9.e+]+", "young = 4.0e5", one)
    one = re.sub(r"(?m)^retardation_time = [0-9.]+", "retardation_time = 0.01", one)
    (directory / "held_out_022.toml").write_text(one)
    two = (arms / "si_two_ring.toml").read_text()
    two = re.sub(r"(?m)^name = .*$", 'name = "held_out_two_ring"', two, count=1)
    two = re.sub(r"(?m)^retardation_time = [0-9.]+", "retardation_time = 0.025", two)
    (directory / "held_out_two_ring.toml").write_text(two)

    from twin.model.kinematics import intrinsic_shape
    from twin.spec.arm import load_arm

    arm = load_arm(directory / "held_out_022.toml")
    target = intrinsic_shape(arm, np.array([-0.1, -0.03, 0.0]),
                             np.array([0.0, arm.length])).r[-1].tolist()
    water = "fluid_density = 998.0\nfluid_viscosity = 1.0e-3\n"
    common = ('[constraints]\ngamma_min = -8.0\ngamma_max = 0.0\nu_max = 2.2\nu_max_at = 11\n'
              '[solver]\nstarts = 32\nseed = 0\n')
    out = {}
    for name, arm_file, tgt, loads in (
            ("held_out_022_air", "held_out_022.toml", target, ""),
            ("held_out_022_water", "held_out_022.toml", target, water),
            ("held_out_two_ring_water", "held_out_two_ring.toml",
             [-0.0063874366616315315, 0.01038660294088538, 0.2456394241383596],
             water + "tip_mass = 0.01\n")):
        path = directory / f"{name}.toml"
        path.write_text(f'name = "{name}"\narm = "{directory / arm_file}"\n'
                        f'[objective]\ntype = "endpoint"\ntarget = {tgt}\n{common}'
                        f'[loads]\ngravity = [0.0, 0.0, -9.81]\n{loads}[twin]\nsegments = 40\n')
        out[name] = path
    return out


def study(path: Path, segments: int | None, steps: int | None) -> dict:
    from twin.loop import validate
    from twin.loop.dynamic import max_speed, play_timed
    from twin.loop.trajectory import first_mode
    from twin.sim import params_from_scenario, settle_options_from_scenario
    from twin.spec.scenario import load_scenario

    sc = load_scenario(path)
    t0 = time.perf_counter()
    res = validate(sc, steps=steps, segments=segments, under_loads=True)
    params = params_from_scenario(sc, **({} if segments is None else {"n_segments": segments}))
    opts = settle_options_from_scenario(sc)
    G = np.array([w.gamma for w in res.waypoints])
    S = np.array([w.s for w in res.waypoints])
    Q = np.array([w.tip_twin for w in res.waypoints])
    arm, tol = sc.arm, float(sc.twin.tolerance)
    mode = first_mode(arm, params, G[-1], opts)
    limit = command_limit(arm, params, G, mode)
    # both searches start from the first period (the CLI's quasi-static search starts from
    # (K - 1) of them: long plays on the way down to the same bracket)
    plain = max_speed(arm, params, G, S, Q, tolerance=tol, settle_kw=opts, start=mode.period)
    ff = max_speed(arm, params, G, S, Q, tolerance=tol, settle_kw=opts, feedforward=mode)
    end = (play_timed(arm, params, G, S, Q, ff.duration, tolerance=tol, settle_kw=opts,
                      feedforward=mode) if ff.found else None)
    return dict(name=sc.name, verdict=res.verdict, waypoints=len(S), mode=mode, plain=plain,
                ff=ff, end=end, wall=time.perf_counter() - t0, segments=params.n_segments,
                limit=limit)


def command_limit(arm, params, G, mode) -> tuple[float, float]:
    """The shortest durations (to 1%) at which the program of docs/physics.md 11.1 has a command
    on the first mode at the goal within the activation bounds: on the path only (up to
    ``v_max``, the sectors held at their bounds past the tangent range; the start on a bound, so
    the arm can be braked only by letting it go back: the one-sided bang-bang limit, about a
    quarter period), and with the brake on the path's mirror below the start ((11.15), all the
    room the bounds allow)."""
    from twin.loop.trajectory import PathActivation, optimal_command

    K = len(G)
    b = params.bounds(G.shape[1])
    lo, hi = b if b is not None else (np.full(G.shape[1], -np.inf), np.full(G.shape[1], np.inf))
    gam = PathActivation(G, lo, hi, arm.ring_slices)
    top = max(gam.v_hi, gam.v_max) / (K - 1)
    out = []
    for v_lo in (gam.v_lo / (K - 1), min(gam.v_lo, gam.v_brake) / (K - 1)):
        a, b = 0.02 * mode.period, mode.period
        while b / a > 1.01:
            mid = (a * b) ** 0.5
            a, b = (a, mid) if optimal_command(mode, mid, v_lo, top) is not None else (mid, b)
        out.append(b)
    return out[0], out[1]


def row(r: dict) -> str:
    p, f, e, m = r["plain"], r["ff"], r["end"], r["mode"]

    def d(ms):
        return (f"{ms.duration:.3g} s ({ms.too_fast:.3g})" if ms.found
                else f"not found ({ms.cause})")

    ratio = f"{p.duration / f.duration:.2f}x" if p.found and f.found else "-"
    tail = (f"{e.stop_deviation:.2g} L | {e.residual:.2g} L" if e is not None else "- | -")
    return (f"| {r['name']} ({r['verdict']}) | {m.period:.3g} s, {m.zeta:.3f} | {d(p)} | "
            f"{d(f)} | {ratio} | {tail} | {r['limit'][0]:.3g} s | {r['limit'][1]:.3g} s |")


HEADER = ("| scenario (verdict) | first mode at the goal: period, zeta | shortest without (too "
          "fast) | with --feedforward (too fast) | ratio | ff at its shortest: deviation after "
          "the stop | residual ringing | no command below: on the path | with the brake |\n"
          "|---|---|---|---|---|---|---|---|---|")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--segments", type=int, default=None)
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--only", nargs="*", default=None)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        paths = {n: ROOT / "models" / "scenarios" / f"{n}.toml" for n in SHIPPED}
        paths.update(held_out(Path(tmp)))
        rows = []
        for name in args.only or list(paths):  # in the order asked
            path = paths[name]
            r = study(path, args.segments, args.steps)
            rows.append(row(r))
            print(rows[-1], f"  [{r['wall']:.0f} s, N = {r['segments']}, "
                  f"{r['waypoints']} waypoints]", file=sys.stderr, flush=True)
            for label, ms in (("plain", r["plain"]), ("ff", r["ff"])):
                print(f"    {label}: " + ", ".join(f"{t:.3g}: {dv:.3g}" for t, dv in ms.trials),
                      file=sys.stderr, flush=True)
    print(HEADER)
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())

