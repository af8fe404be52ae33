"""A timed play of an arm in a host (models/scenarios/si_gantry.toml: si_one_ring hanging in
water from a servo-held carriage). The play writes only the twin's own ``ctrl`` entries (the
carriage's servo keeps its command) and judges the tips in the arm's frame, where the path's
tips are; before, the play wrote the whole ``ctrl`` (a crash: 3 activations into 4 entries)
and would have compared world positions with the mount-frame path."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from twin.loop import validate
from twin.loop.dynamic import play_timed
from twin.sim import params_from_scenario, settle_options_from_scenario
from twin.spec.scenario import load_scenario

SCENARIO = Path(__file__).resolve().parents[2] / "models" / "scenarios" / "si_gantry.toml"


def test_a_slow_play_in_a_host_ends_at_the_path_in_the_arm_frame():
    sc = load_scenario(SCENARIO)
    res = validate(sc, under_loads=True, steps=3)
    G = np.array([w.gamma for w in res.waypoints])
    S = np.array([w.s for w in res.waypoints])
    Q = np.array([w.tip_twin for w in res.waypoints])
    params = params_from_scenario(sc)
    tol = float(sc.twin.tolerance)
    seen = {}

    def watch(tw, k):
        if "hosted" not in seen:  # the first step (on_step follows every step)
            host = np.ones(tw.model.nu, bool)
            host[tw.ctrl_index] = False
            seen["host_ctrl"] = tw.data.ctrl[host].copy()
            seen["hosted"] = tw.hosted
        seen["last_ctrl"] = tw.data.ctrl.copy()
        seen["index"] = tw.ctrl_index

    # 3 s: about three first periods of this arm in water (0.94 s), so the play is nearly
    # quasi-static and must end where the settled path ends
    play = play_timed(sc.arm, params, G, S, Q, 3.0, tolerance=tol,
                      settle_kw=settle_options_from_scenario(sc), on_step=watch)
    assert seen["hosted"]
    host = np.ones(len(seen["last_ctrl"]), bool)
    host[seen["index"]] = False
    # the carriage's command is untouched, the arm's is the path's last activation
    np.testing.assert_array_equal(seen["last_ctrl"][host], seen["host_ctrl"])
    np.testing.assert_array_equal(seen["last_ctrl"][seen["index"]], G[-1])
    tips = play.response.tips
    L = sc.arm.length
    # the start is the first waypoint's loaded rest, in the mount's frame (a world frame
    # would be the gantry's mount height off: metres, not a fraction of L)
    assert np.max(np.abs(tips[0] - Q[0])) < tol * L
    assert np.max(np.abs(tips[-1] - Q[-1])) < tol * L
    assert play.within_tolerance and play.at_rest


def test_the_hosted_twin_plant_in_time_is_the_open_loop_play():
    """``twin control`` playing a trajectory on a hosted arm: the twin plant's ``move``
    measures in the arm's frame, as its rest measurements and the trajectory's expected tips
    are, so commanded at the trajectory's own steps with no feedback (gain 0) it is the
    open-loop play (before, the world's positions: 0.48 L off at rest, and the loop drove the
    activation to zero chasing the mount's offset). Not bit for bit on a quasi-static
    trajectory: the play takes the springs' rest from a spline through the path's rest
    configurations (docs/physics.md (11.6)), the plant each step's own (measured: 1.4e-7 L
    apart; the standalone feedforward case is bitwise, tests/loop/test_control_trajectory.py)."""
    from twin.loop.closed_loop import ControlSettings, closed_loop
    from twin.loop.plant import TwinPlant
    from twin.loop.tracking import plan_trajectory
    from twin.loop.trajectory import play

    sc = load_scenario(SCENARIO)
    traj = plan_trajectory(sc, "quasi-static", 1.0, steps=2).trajectory
    ol = play(sc.arm, params_from_scenario(sc), traj, settle_kw=settle_options_from_scenario(sc))
    res = closed_loop(sc, TwinPlant(sc), ControlSettings(iterations=1), trajectory=traj,
                      period=traj.timestep, gain=0.0)
    tips = np.array([s.measured.tip for s in res.play.steps])
    assert np.max(np.abs(tips - ol.tips)) < 1e-6 * sc.arm.length
    assert np.max(np.abs(ol.tips[-1] - ol.tips[0])) > 0.02 * sc.arm.length  # it moved
