"""Fixed-activation segments through mujoco.rollout (twin.sim.segments, issue 16 item 6): the
same states bit for bit as the serial loop (reset, then Twin.step), with tip loads and
buoyancy as constant inputs and an obstacle in contact (the solver's warm start carried in)."""

import dataclasses

import numpy as np
import pytest

from twin.sim import Twin, TwinParams, params_for_gravity_number
from twin.sim.segments import rollout_segments, state_parts
from twin.spec.loads import Loads

G = np.array([[-1.0, -0.5, -2.0], [0.0, 0.0, 0.0], [-0.3, -1.5, 0.0]])


def _serial(tw, gammas, n):
    out = []
    for g in gammas:
        c = tw.clone()
        c.reset(g)
        states = []
        for _ in range(n):
            c.step()
            states.append(np.concatenate([[c.data.time], c.data.qpos, c.data.qvel]))
        out.append(states)
    return np.array(out)


@pytest.mark.parametrize("case", ["gravity", "tip_load_and_buoyancy", "obstacle"])
def test_rollout_segments_are_the_serial_loop_bit_for_bit(arms, case):
    arm = arms["fig2b"]
    p = params_for_gravity_number(arm, 5.0, n_segments=8)
    if case == "tip_load_and_buoyancy":
        p = dataclasses.replace(p, loads=Loads(gravity=p.loads.gravity, density=p.loads.density,
                                               fluid_density=0.3 * p.loads.density,
                                               tip_force=(0.0, 0.02, 0.0)))
    if case == "obstacle":  # the straight arm sags onto a sphere below its middle
        p = dataclasses.replace(p, obstacles=({"type": "sphere", "center": (0.0, -1.5, 5.0),
                                               "radius": 1.0},))
    tw = Twin(arm, p)
    n = 40
    s = state_parts(tw, rollout_segments(tw, G, n, nthread=2))
    got = np.concatenate([s["time"][..., None], s["qpos"], s["qvel"]], axis=-1)
    ref = _serial(tw, G, n)
    assert np.array_equal(got, ref)
    assert np.ptp(ref[:, -1, 1:], axis=0).max() > 0  # the runs differ (not one run three times)
    if case == "obstacle":
        c = tw.clone()
        c.reset(G[1])
        c.step(n)
        assert c.data.ncon > 0  # the contact was made within the segment


def test_rollout_segments_refuse_activation_dynamics(arms):
    tw = Twin(arms["fig2b"], TwinParams(n_segments=4, activation_timeconst=0.2))
    with pytest.raises(ValueError, match="activation dynamics"):
        rollout_segments(tw, G, 3)
