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
