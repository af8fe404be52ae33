"""A refused warm start leaves the twin exactly as its reset did (issue 27).

:func:`twin.sim.warm.static_equilibrium` evaluates the chain's forces at each iterate, which
overwrites ``data``'s kinematics; where it refuses (the iteration does not contract, here
fig2b at gravity number 60) it restores ``qpos`` and recomputes the rest, so a hook that reads
positions at step 0 of a settle (recordings do) sees the intrinsic shape, not the last,
diverged iterate.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from twin.sim import Twin, params_for_gravity_number
from twin.sim.run import reset_twin
from twin.spec.arm import load_arm

ARM = Path(__file__).resolve().parents[2] / "models" / "arms" / "fig2b.toml"
GAMMA = np.array([-1.0, -0.5, -2.0])


def data_arrays(twin: Twin) -> dict[str, np.ndarray]:
    d = twin.data
    return {k: getattr(d, k).copy() for k in ("qpos", "qvel", "xpos", "xquat", "xipos",
                                              "geom_xpos", "qfrc_passive", "qfrc_bias",
                                              "qacc", "energy", "cinert", "subtree_com")}


def test_a_refused_warm_start_leaves_the_reset_state():
    arm = load_arm(ARM)
    p = params_for_gravity_number(arm, 60.0, n_segments=20)
    cold = Twin(arm, p)
    assert reset_twin(cold, GAMMA, warm_start=False) == 0
    warm = Twin(arm, p)
    assert reset_twin(warm, GAMMA, warm_start=True) == 0  # refused: it does not contract
    a, b = data_arrays(cold), data_arrays(warm)
    for k in a:
        np.testing.assert_array_equal(b[k], a[k], err_msg=k)
    np.testing.assert_array_equal(warm.node_positions(), cold.node_positions())


def test_an_accepted_warm_start_moves_the_arm():
    # the comparison can fail: where the warm start is taken the state is another
    arm = load_arm(ARM)
    p = params_for_gravity_number(arm, 5.0, n_segments=20)
    cold, warm = Twin(arm, p), Twin(arm, p)
    reset_twin(cold, GAMMA, warm_start=False)
    assert reset_twin(warm, GAMMA, warm_start=True) > 0
    assert not np.array_equal(data_arrays(warm)["qpos"], data_arrays(cold)["qpos"])


def test_an_accepted_warm_start_skips_no_bit_of_the_reset():
    """reset_twin skips the reset's mj_forward before a warm start (the iteration computes its
    own kinematics; issue 27). The state it reaches and the steps after it are those of a
    reset that ran mj_forward first, bit for bit: the iteration reads nothing that forward
    would have computed. It would fail if the skipped call fed the iteration or the steps
    (e.g. velocities or the warm start of the accelerations)."""
    from twin.sim.warm import static_equilibrium

    arm = load_arm(ARM)
    p = params_for_gravity_number(arm, 5.0, n_segments=20)
    new, old = Twin(arm, p), Twin(arm, p)
    it = reset_twin(new, GAMMA, warm_start=True)
    old.reset(GAMMA, set_const=False)  # with its mj_forward, as before
    assert it > 0 and static_equilibrium(old) == it
    np.testing.assert_array_equal(new.data.qpos, old.data.qpos)
    new.step(5)
    old.step(5)
    a, b = data_arrays(old), data_arrays(new)
    for k in a:
        np.testing.assert_array_equal(b[k], a[k], err_msg=k)
