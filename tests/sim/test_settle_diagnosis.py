"""A twin that does not settle says why, and MuJoCo's warnings go through twin's diagnostics
(docs/twin.md Sec. 4; twin/sim/run.py "Diagnosis").

The numbers are measured on fig2b (N = 40 unless said) and checked against what actually
happens when the run is continued or the suggested remedy is applied, so each diagnosis is
tested by its consequence, not by its wording alone.
"""

from __future__ import annotations

import re
import threading

import mujoco
import numpy as np
import pytest

from twin.sim import (
    Twin,
    TwinParams,
    TwinUnstable,
    params_for_gravity_number,
    settle,
    settle_batch,
    time_scale,
)
from twin.sim.errors import MujocoWarning, capture_mujoco_warnings

GAMMA = np.array([-1.0, -0.5, -2.0])


@pytest.fixture(scope="module")
def fig2b(arms):
    return arms["fig2b"]


def tau1_of(arm, G):
    return time_scale(arm, params_for_gravity_number(arm, G))


def test_thrashing_twin_stops_early_and_blames_the_timestep(fig2b):
    """The issue's case: gravity number 50, user timestep 2 tau1. MuJoCo's 'discrete'
    integrator is implicit only in the springs; gravity is explicit and 2 tau1 is beyond its
    limit (measured at G = 50: settles at 1.0 tau1, thrashes at 1.2), so the arm thrashes. It
    used to do so for all of max_steps; now it stops after three windows (3 x 200 steps) with
    a diagnosis that names the timestep, and the timestep it suggests does settle."""
    tau1 = tau1_of(fig2b, 50.0)
    p = params_for_gravity_number(fig2b, 50.0, timestep=2 * tau1)
    res = settle(Twin(fig2b, p), GAMMA, max_steps=60000)
    assert not res.settled and res.stopped_early and res.cause == "timestep"
    assert res.steps <= 700  # measured 602: 3 windows of 200 steps and a quarter window
    assert "timestep" in res.diagnosis and f"h = {2 * tau1:.3g}" in res.diagnosis
    assert "tau1" in res.diagnosis and res.more_steps is None
    suggested = float(re.search(r"reduce it below about ([0-9.e+-]+)", res.diagnosis).group(1))
    assert suggested < tau1  # 0.41 tau1: half of 2 / omega_load = 0.81 tau1
    fixed = settle(Twin(fig2b, params_for_gravity_number(fig2b, 50.0, timestep=suggested)),
                   GAMMA, max_steps=2000)
    assert fixed.settled and fixed.cause == "" and fixed.diagnosis == ""


def test_load_timestep_limit_is_the_explicit_pendulum_limit(fig2b):
    """2 / omega_load with omega_load^2 = 1.5 |g| / L for self-weight (a uniform bar swinging
    about its clamp): with tau1^2 = (0.24267 / 3) rho A L^4 / EI that is 5.74 tau1 / sqrt(G).
    Measured thrash thresholds lie above it: G = 50 settles at 1.0 tau1 (limit 0.81),
    thrashes at 1.2; G = 100 settles at 0.6 (limit 0.57), thrashes at 0.8."""
    for G in (5.0, 50.0, 100.0):
        tw = Twin(fig2b, params_for_gravity_number(fig2b, G, n_segments=4))
        expected = 2.0 / np.sqrt(1.5 * 0.24267 / 3.0 * G)
        assert tw.load_timestep_limit() / tw.tau1 == pytest.approx(expected, rel=1e-9)
    assert Twin(fig2b, TwinParams(n_segments=4)).load_timestep_limit() == np.inf


def test_slow_creep_says_how_many_more_steps(fig2b):
    """Cut short at 20 steps (it settles at 32), the run is still converging: cause 'creep'
    and an estimate of the steps still needed, from the decay rate, within a factor 2 of
    what continuing takes (measured 10 against 12)."""
    tw = Twin(fig2b, params_for_gravity_number(fig2b, 5.0))
    short = settle(tw, GAMMA, max_steps=20)
    assert not short.settled and not short.stopped_early and short.cause == "creep"
    assert "more steps" in short.diagnosis and str(short.more_steps) in short.diagnosis
    full = settle(tw, GAMMA, max_steps=2000)
    assert full.settled
    needed = full.steps - short.steps
    assert 0.5 <= short.more_steps / needed <= 2.0


def test_unfinished_activation_dynamics_is_named(fig2b):
    """A ctrl step filtered with a time constant of 5 tau1 is not done after 40 steps of
    tau1 / 2: the estimate tau_a ln(gap / tol) / h is the exact filter's (measured 99 more
    steps, settled 101 steps later)."""
    tau1 = tau1_of(fig2b, 5.0)
    tw = Twin(fig2b, params_for_gravity_number(fig2b, 5.0, n_segments=10,
                                               activation_timeconst=5 * tau1))
    settle(tw, np.zeros(3))
    res = settle(tw, GAMMA, max_steps=40, reset=False)
    assert res.cause == "activation" and "activation" in res.diagnosis
    done = settle(tw, GAMMA, max_steps=5000, reset=False)
    assert done.settled
    assert res.more_steps <= done.steps <= res.more_steps + 10


def test_settled_runs_carry_no_diagnosis(fig2b):
    res = settle(Twin(fig2b, params_for_gravity_number(fig2b, 5.0, n_segments=10)), GAMMA)
    assert res.settled and (res.cause, res.diagnosis, res.more_steps) == ("", "", None)
    assert res.warnings == () and not res.stopped_early


def unstable_twin(arm):
    """Explicit Euler at 500x its stability limit: MuJoCo flags a bad acceleration."""
    p = params_for_gravity_number(arm, 5.0, n_segments=10, integrator="euler", damping=0.0,
                                  representation="hinges", timestep=5.0)
    return Twin(arm, p)


def test_mujoco_warnings_write_no_log_file_and_name_the_warning(fig2b, tmp_path, monkeypatch,
                                                                 capfd):
    """MuJoCo's default handler appends warnings to MUJOCO_LOG.TXT in the current directory and
    prints them; twin routes them into the run's diagnosis instead."""
    monkeypatch.chdir(tmp_path)
    before = mujoco.get_mju_user_warning()
    with pytest.raises(TwinUnstable) as e:
        settle(unstable_twin(fig2b), GAMMA, max_steps=100)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert list(tmp_path.iterdir()) == []
    err = e.value
    assert "QACC" in err.warnings[0] and "QACC" in str(err) and "QACC" in err.diagnosis
    assert "mjWARN_BADQACC" in err.reason
    out, errout = capfd.readouterr()
    assert "QACC" not in out + errout  # nothing printed by MuJoCo
    assert mujoco.get_mju_user_warning() is before  # the hook is restored


def test_a_users_warning_handler_is_kept_and_not_fed_twins_warnings(fig2b, tmp_path,
                                                                    monkeypatch):
    monkeypatch.chdir(tmp_path)
    mine: list[str] = []

    def handler(message):
        mine.append(message)

    mujoco.set_mju_user_warning(handler)
    try:
        with pytest.raises(TwinUnstable):
            settle(unstable_twin(fig2b), GAMMA, max_steps=100)
        assert mine == []
        assert mujoco.get_mju_user_warning() is handler
    finally:
        mujoco.set_mju_user_warning(None)


def test_warnings_on_batch_threads_go_to_their_own_run(fig2b, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(TwinUnstable) as e:
        settle_batch(unstable_twin(fig2b), np.stack([GAMMA, 0.5 * GAMMA]), nthread=2,
                     max_steps=100)
    assert "QACC" in e.value.warnings[0]
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_a_warning_outside_a_twin_run_is_a_python_warning(tmp_path, monkeypatch):
    """While twin's hook is installed, a warning raised on a thread that runs no twin is not
    swallowed: it becomes a MujocoWarning (no previous handler to forward it to)."""
    monkeypatch.chdir(tmp_path)
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>")
    data = mujoco.MjData(model)
    data.qpos[0] = np.nan
    caught: list = []

    def other_thread():
        import warnings
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            mujoco.mj_checkPos(model, data)
        caught.extend(w)

    mine: list[str] = []
    with capture_mujoco_warnings(mine):
        t = threading.Thread(target=other_thread)
        t.start()
        t.join()
    assert mine == []
    assert [w.category for w in caught] == [MujocoWarning] and "QPOS" in str(caught[0].message)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
