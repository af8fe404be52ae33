"""On a real ``distributed.LocalCluster`` (two worker processes): reach, a sweep and a Monte
Carlo validation give exactly the local pool's results, also when a worker is killed mid-run."""

import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from twin.analysis.monte_carlo import monte_carlo
from twin.analysis.reach import reach_cloud
from twin.analysis.sweep import sweep
from twin.batch import process_pool
from twin.spec.design import load_design
from twin.spec.scenario import load_scenario

distributed = pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "models" / "scenarios"


@pytest.fixture(scope="module")
def client():
    import logging

    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=logging.ERROR)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def _same_cloud(a, b):
    assert np.array_equal(a.tip, b.tip) and np.array_equal(a.tip_direction, b.tip_direction)
    assert np.array_equal(a.gamma, b.gamma) and np.array_equal(a.zeta_hat, b.zeta_hat)
    assert (a.rejected, a.failed, a.count) == (b.rejected, b.failed, b.count)


def test_reach_on_the_cluster_is_the_local_pools(client, arms):
    arm = arms["fig3c"]
    with process_pool(2) as ex:
        local = reach_cloud(arm, 6000, chunk=1000, executor=ex)
    _same_cloud(reach_cloud(arm, 6000, chunk=1000, executor=client.get_executor()), local)
    loads = load_scenario(SCENARIOS / "default.toml").loads
    arm = arms["fig2b"]
    _same_cloud(reach_cloud(arm, 24, chunk=8, loads=loads, executor=client.get_executor()),
                reach_cloud(arm, 24, chunk=8, loads=loads))


def test_sweep_and_monte_carlo_on_the_cluster(client, tmp_path):
    design = tmp_path / "d.toml"
    design.write_text(f'arm = "{ROOT}/models/arms/fig3c.toml"\n[sample]\nmethod = "sobol"\n'
                      'count = 4\nseed = 3\n[[parameters]]\nname = "helix_angle[1]"\n'
                      'range = [-0.8, 0.8]\n[[parameters]]\nname = "young[0]"\n'
                      'range = [0.5, 2.0]\n[reach]\nsamples = 256\n')
    d = load_design(design)
    ref = sweep(d)
    on = sweep(d, executor=client.get_executor())
    assert np.array_equal(ref.values, on.values) and np.array_equal(ref.scores, on.scores)
    sc = load_scenario(SCENARIOS / "default_monte_carlo.toml")
    gamma = np.array([-1.72, -0.35, -1.32])  # a plan near the loaded one (the solve is not
    # what is tested here)
    a, _ = monte_carlo(sc, 24, gamma=gamma)
    b, _ = monte_carlo(sc, 24, gamma=gamma, executor=client.get_executor())
    assert np.array_equal(a.errors, b.errors) and a.met == b.met
    a, _ = monte_carlo(sc, 4, gamma=gamma, in_twin=True, segments=8)  # settled in the twin
    b, _ = monte_carlo(sc, 4, gamma=gamma, in_twin=True, segments=8,
                       executor=client.get_executor())
    assert np.array_equal(a.errors, b.errors) and np.isfinite(a.errors).all()


def test_batch_settles_on_the_cluster_are_the_local_ones(client):
    from twin.batch.settle import SettleJob, batch_settle
    from twin.sim.params import params_from_scenario, settle_options_from_scenario

    sc = load_scenario(SCENARIOS / "default_monte_carlo.toml")
    G = np.array([[-1.72, -0.35, -1.32], [-1.0, 0.0, -0.5], [-2.0, -1.0, 0.0]])
    jobs = [SettleJob(sc.arm, params_from_scenario(sc, n_segments=12), G)]
    opts = settle_options_from_scenario(sc)
    ref = batch_settle(jobs, chunk=1, **opts)
    on = batch_settle(jobs, chunk=1, executor=client.get_executor(), **opts)
    assert ref.settled.all()
    assert np.array_equal(on.centerline, ref.centerline) and np.array_equal(on.steps, ref.steps)


def test_a_killed_worker_costs_only_a_retry(client, arms):
    loads = load_scenario(SCENARIOS / "default.toml").loads
    arm = arms["fig2b"]
    ref = reach_cloud(arm, 64, chunk=4, loads=loads)
    pids = client.run(os.getpid)  # worker address -> pid
    victim = sorted(pids.values())[0]
    killed = []

    def kill_after_first(done, total):
        if not killed:
            os.kill(victim, signal.SIGKILL)
            killed.append(done)

    cloud = reach_cloud(arm, 64, chunk=4, loads=loads, executor=client.get_executor(),
                        progress=kill_after_first)
    assert killed and killed[0] < 64  # killed after the first chunk, mid-run
    _same_cloud(cloud, ref)
    t0 = time.monotonic()  # the nanny replaces the worker: the cluster is whole again
    while time.monotonic() - t0 < 20 and len(client.run(os.getpid)) < 2:
        time.sleep(0.2)
    assert victim not in client.run(os.getpid).values()


def test_cli_scheduler_local(tmp_path, arms):
    """``--scheduler local:2`` starts and closes its own cluster; the cloud is the local one."""
    import json
    import subprocess
    import sys

    run = subprocess.run([sys.executable, "-m", "twin", "reach", str(ROOT / "models" / "arms"
                          / "fig3c.toml"), "--samples", "4000", "--chunk", "1000", "--no-plot",
                          "--quiet", "--json", "--out", str(tmp_path), "--scheduler", "local:2"],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    assert out["scheduler"] == "local:2" and out["workers"] == 2
    ref = reach_cloud(arms["fig3c"], 4000, chunk=1000)
    with np.load(out["cloud"]) as a:
        assert np.array_equal(a["tip"], ref.tip) and np.array_equal(a["gamma"], ref.gamma)
