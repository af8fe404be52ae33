"""Warm-started ``twin simulate`` and ``twin validate`` (the defaults) record their warm start
and replay bit for bit."""

import dataclasses
import json
from pathlib import Path

import numpy as np

from twin.loop.recording import RecordOptions
from twin.loop.simulate import simulate
from twin.loop.validate import validate
from twin.record.replay import load_run, replay
from twin.sim import Twin, settle
from twin.sim.params import params_from_scenario, settle_options_from_scenario

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = ROOT / "models" / "scenarios" / "default.toml"


def test_warm_started_simulate_replays_bitwise(tmp_path):
    """The default settle starts from the chain's static equilibrium; the reset record says so
    (``"warm": true``) and the replay repeats it: every logged state (one per step) matches bit
    for bit. Replayed as a cold reset, the same recording does not verify, so the field is what
    makes it pass; the cold run (no field) replays too, and both settle to the same tip within
    the scenario's settle tolerance (the warm one is the closer to the true rest, docs/twin.md)."""
    warm = simulate(DEFAULT, gamma=[-0.9, -0.3, -1.2],
                    record=RecordOptions(path=tmp_path / "warm.mcap", every=1), statics=False)
    assert warm.settled and warm.settle.warm_iterations > 0
    run = load_run(warm.recording)
    assert run.warm == (True,)
    resets = {json.loads(v)["log_time_ns"]: json.loads(v)
              for v in run.recording.metadata["twin.resets"].values()}
    assert [r.get("warm") for r in resets.values()] == [True]
    res = replay(run)
    assert res.bitwise and res.verified, res.message
    assert res.max_state_error == 0.0 and res.steps == warm.settle.steps
    assert res.states_compared == warm.settle.steps + 1
    cold_replay = replay(dataclasses.replace(run, warm=(False,)))
    assert not cold_replay.verified and cold_replay.max_state_error > 0

    cold = simulate(DEFAULT, gamma=[-0.9, -0.3, -1.2], warm_start=False, statics=False,
                    record=RecordOptions(path=tmp_path / "cold.mcap", every=5))
    crun = load_run(cold.recording)
    assert cold.settle.warm_iterations == 0 and crun.warm == (False,)
    assert "warm" not in next(iter(crun.recording.metadata["twin.resets"].values()))
    assert replay(crun).verified
    sc = warm.scenario
    tol = sc.twin.settle_speed * sc.arm.length
    assert np.max(np.abs(warm.settle.centerline - cold.settle.centerline)) < tol
    assert warm.settle.steps < cold.settle.steps


def test_validate_starts_its_path_warm_and_replays_bitwise(tmp_path):
    """``twin validate`` starts the first waypoint from its static equilibrium (the rest pose
    under the scenario's gravity) and records so: one reset, marked warm, and the replay
    reproduces every logged state bit for bit. The first waypoint then needs only the settle's
    confirmation steps, fewer than the cold start's from the straight intrinsic shape."""
    out = validate(DEFAULT, steps=2, record=RecordOptions(path=tmp_path / "v.mcap", every=1))
    run = load_run(out.recording)
    assert run.warm == (True,)
    res = replay(run)
    assert res.verified and res.bitwise and res.max_state_error == 0.0
    sc = out.scenario
    g0 = out.waypoints[0].gamma
    cold = settle(Twin(sc.arm, params_from_scenario(sc), g0), g0,
                  **settle_options_from_scenario(sc))
    assert out.waypoints[0].settled and out.waypoints[0].steps < cold.steps
    tol = sc.twin.settle_speed * sc.arm.length
    assert np.max(np.abs(out.waypoints[0].tip_twin - cold.tip)) < tol
