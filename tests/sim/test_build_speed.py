"""A new twin does not repeat the compiler's ``mj_setConst`` where nothing reads the constants
(issue 27: half the build at N = 160).

The model is compiled at the twin's first rest, where the compiler derives the constants; the
first :meth:`twin.sim.twin.Twin.reset` writes that same rest. In a model where no constraint
can become active (:func:`twin.sim.constants.constants_matter` is ``False``) the reset skips
``mj_setConst``: the constants are the compiler's but for the round-off of the bounding boxes
that :meth:`~twin.sim.twin.Twin.apply_rest` writes itself, and stepping reads none of them (the
runs are bitwise those of a twin that ran ``mj_setConst``). Where contacts can form the reset
still runs it.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from twin.sim import Twin
from twin.sim.constants import constants_matter
from twin.sim.params import params_from_scenario
from twin.spec.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "models" / "scenarios"


def numeric_arrays(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    out = {}
    for name in dir(model):
        if name.startswith("_"):
            continue
        try:
            value = getattr(model, name)
        except Exception:  # noqa: BLE001 - a property that cannot be read without more
            continue
        if isinstance(value, np.ndarray) and value.dtype.kind in "fiu":
            out[name] = value.copy()
    return out


def changed_by_set_const(tw: Twin) -> dict[str, float]:
    """``{field: largest change}`` of the model arrays that an ``mj_setConst`` now changes."""
    built = numeric_arrays(tw.model)
    mujoco.mj_setConst(tw.model, mujoco.MjData(tw.model))
    again = numeric_arrays(tw.model)
    return {k: float(np.max(np.abs(built[k] - again[k]))) for k in built
            if not np.array_equal(built[k], again[k], equal_nan=True)}


@pytest.mark.parametrize("name, gamma", [
    ("default", [-1.0, -0.5, -2.0]),  # a curved, twisted first rest
    ("si_two_ring_water", None),      # SI units, buoyancy and fluid drag
])
def test_a_free_twin_skips_the_repeat_and_steps_the_same(name, gamma):
    sc = load_scenario(SCENARIOS / f"{name}.toml")
    p = params_from_scenario(sc)
    tw = Twin(sc.arm, p, gamma=gamma)
    assert not constants_matter(tw.model)
    ref = Twin(sc.arm, p, gamma=gamma)
    changed = changed_by_set_const(ref)
    # only the segments' bounding boxes, at round-off of the arm's size
    assert set(changed) <= {"bvh_aabb"}
    assert all(v <= 1e-15 * sc.arm.length for v in changed.values())
    tw.step(30)
    ref.step(30)
    np.testing.assert_array_equal(tw.data.qpos, ref.data.qpos)
    np.testing.assert_array_equal(tw.data.qvel, ref.data.qvel)


def test_a_twin_with_contact_still_runs_set_const():
    sc = load_scenario(SCENARIOS / "fig3a_obstacle.toml")
    tw = Twin(sc.arm, params_from_scenario(sc))
    assert constants_matter(tw.model)
    assert changed_by_set_const(tw) == {}


def test_the_comparison_sees_stale_constants():
    # the check can fail: constants derived at another rest are not mj_setConst's at this one
    from twin.sim.rest import rest_configuration

    sc = load_scenario(SCENARIOS / "fig3a_obstacle.toml")
    tw = Twin(sc.arm, params_from_scenario(sc))
    g = -np.ones(sc.arm.n_gamma)
    tw.apply_rest(rest_configuration(sc.arm, g, tw.n_segments), g)
    assert "dof_invweight0" in changed_by_set_const(tw)
