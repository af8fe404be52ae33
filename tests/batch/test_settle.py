"""Batch settles on the execution layer: each settle is the single settle of the sim stage,
bitwise, whatever the chunking or executor; Monte Carlo in the twin agrees with the loaded
statics within the twin's discretisation error."""

from pathlib import Path

import numpy as np

from twin.analysis.monte_carlo import monte_carlo
from twin.batch import ChunkStore, process_pool
from twin.batch.settle import SettleJob, batch_settle
from twin.sim.params import params_from_scenario, settle_options_from_scenario
from twin.sim.run import settle
from twin.sim.twin import Twin
from twin.spec.arm import read_toml
from twin.spec.loads import Loads
from twin.spec.scenario import load_scenario, scenario_from_dict

ROOT = Path(__file__).resolve().parents[2]
MC = ROOT / "models" / "scenarios" / "default_monte_carlo.toml"
PLAN = np.array([-1.72, -0.35, -1.32])  # near the default scenario's loaded plan
G = np.array([[-1.72, -0.35, -1.32], [-1.0, 0.0, -0.5], [-2.0, -1.0, 0.0]])


def _jobs(sc, n=12):
    p = params_from_scenario(sc, n_segments=n)
    light = params_from_scenario(sc, n_segments=n, loads=Loads())  # activations x two loads
    return [SettleJob(sc.arm, p, G), SettleJob(sc.arm, light, G[:2])]


def test_batch_settles_are_single_settles_on_any_executor(tmp_path):
    sc = load_scenario(MC)
    opts = settle_options_from_scenario(sc)
    jobs = _jobs(sc)
    ref = batch_settle(jobs, chunk=2, **opts)
    assert ref.n == 5 and list(ref.job) == [0, 0, 0, 1, 1] and ref.settled.all()
    for k, (j, i) in enumerate([(0, 0), (0, 1), (0, 2), (1, 0), (1, 1)]):
        one = settle(Twin(jobs[j].arm, jobs[j].params), jobs[j].gammas[i], **opts)
        assert np.array_equal(ref.centerline[k], one.centerline)
        assert np.array_equal(ref.tip_frame[k], one.tip_frame) and ref.steps[k] == one.steps
    # gravity bends the loaded job away from the weightless one at the same activations
    assert np.linalg.norm(ref.tip[0] - ref.tip[3]) > 1e-3 * sc.arm.length
    store = ChunkStore(tmp_path)
    with process_pool(2) as ex:
        on_pool = batch_settle(jobs, chunk=1, executor=ex, store=store, **opts)
    again = batch_settle(jobs, chunk=1, store=store, **opts)  # every chunk read back
    assert store.hits == 5
    for r in (on_pool, again):
        assert np.array_equal(r.centerline, ref.centerline) and np.array_equal(r.tip, ref.tip)
        assert np.array_equal(r.settled, ref.settled) and np.array_equal(r.cause, ref.cause)


def test_monte_carlo_in_the_twin_agrees_with_the_statics():
    """Small perturbations around a plan that meets the goal under load: both modes meet it in
    every sample, and their errors differ by the twin's discretisation error, which shrinks
    like 1/N^2 (observed 3.2e-5 L at N = 20, 8.2e-6 L at N = 40, 2.1e-6 L at N = 80)."""
    doc = read_toml(MC)
    doc["monte_carlo"] = {"payload": [0.0, 0.005], "modulus_spread": 0.005,
                          "gain_spread": 0.003, "gravity_direction_spread": 0.5}
    sc = scenario_from_dict(doc, base=MC.parent)
    statics, _ = monte_carlo(sc, 3, gamma=PLAN)
    twin, _ = monte_carlo(sc, 3, gamma=PLAN, in_twin=True, segments=20)
    fine, _ = monte_carlo(sc, 3, gamma=PLAN, in_twin=True, segments=40)
    assert statics.mode == "statics" and twin.mode == "twin"
    assert statics.met == twin.met == fine.met == 3
    d20 = np.abs(twin.errors - statics.errors).max()
    d40 = np.abs(fine.errors - statics.errors).max()
    assert d40 < 1e-4 and d40 < 0.4 * d20  # second order: 0.25 expected
    assert abs(fine.nominal_error - statics.nominal_error) < 1e-4
    assert twin.to_dict()["mode"] == "twin"


def test_an_unstable_settle_is_a_result_not_an_error():
    """Explicit Euler at far beyond its stability limit (as tests/sim/test_settle_diagnosis.py):
    that job's settles are reported unstable with NaN poses; the stable job's are unaffected."""
    from twin.batch.settle import CAUSES
    from twin.sim.params import params_for_gravity_number

    sc = load_scenario(MC)
    bad = params_for_gravity_number(sc.arm, 5.0, n_segments=10, integrator="euler",
                                    damping=0.0, representation="hinges", timestep=5.0)
    good = params_from_scenario(sc, n_segments=10)
    res = batch_settle([SettleJob(sc.arm, good, G[:1]), SettleJob(sc.arm, bad, G[:2])],
                       max_steps=100)
    assert res.causes() == ["", "unstable", "unstable"] and CAUSES[res.cause[1]] == "unstable"
    assert list(res.settled) == [True, False, False]
    assert np.isfinite(res.tip[0]).all() and np.isnan(res.tip[1:]).all()
