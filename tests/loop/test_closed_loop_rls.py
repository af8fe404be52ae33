"""The recursive-least-squares estimator of the closed loop (``--estimator rls``,
docs/control.md): its update is the exponentially weighted least squares of all measurements
and the prior (checked against the batch solution), and on a plant whose gains differ it
recovers them, closer than the EKF, whose covariance collapses on the first linearisation."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from twin.cli import main
from twin.errors import LoopError
from twin.loop.closed_loop import Controller, ControlSettings, closed_loop
from twin.loop.estimation import RLS_FORGETTING, filter_update
from twin.loop.plant import StaticsPlant
from twin.spec.scenario import load_scenario

SCENARIO = "models/scenarios/default_monte_carlo.toml"
PLANT = "models/scenarios/default_plant.toml"


@pytest.mark.parametrize("lam", [1.0, 0.8, RLS_FORGETTING])
def test_the_update_is_the_weighted_least_squares_of_everything_so_far(lam):
    """A linear model y_i = H_i x + noise: k updates from the prior (x0, P0) give the minimiser
    of sum_i lam^(k-i) |y_i - H_i x|^2 / sigma^2 + lam^k |x - x0|^2_{P0^-1} and the inverse of
    its Hessian (an independent batch solve)."""
    rng = np.random.default_rng(7)
    n, m, k, sigma = 3, 2, 5, 0.1
    x0 = rng.normal(size=n)
    L0 = rng.normal(size=(n, n))
    P0 = L0 @ L0.T + 0.5 * np.eye(n)
    Hs = [rng.normal(size=(m, n)) for _ in range(k)]
    ys = [H @ np.array([1.0, -2.0, 0.5]) + sigma * rng.normal(size=m) for H in Hs]
    x, P = x0.copy(), P0.copy()
    for H, y in zip(Hs, ys, strict=True):
        x, P = filter_update(x, P, H, y - H @ x, sigma, lam)  # linear: f(x) = H x
    info = lam**k * np.linalg.inv(P0)
    rhs = info @ x0
    for i, (H, y) in enumerate(zip(Hs, ys, strict=True), 1):
        w = lam ** (k - i) / sigma**2
        info = info + w * H.T @ H
        rhs = rhs + w * H.T @ y
    assert np.allclose(x, np.linalg.solve(info, rhs), rtol=1e-10, atol=1e-12)
    assert np.allclose(P, np.linalg.inv(info), rtol=1e-9, atol=1e-14)
    assert np.allclose(P, P.T, rtol=0, atol=1e-12 * np.abs(P).max())  # to rounding


def test_rls_recovers_the_gains_of_a_plant_that_differs_in_them():
    sc = load_scenario(SCENARIO)
    planned = Controller(sc).planned
    true_gain = np.array([1.05, 0.96, 1.02])
    ring = dataclasses.replace(sc.arm.rings[0], gain=tuple(true_gain))
    arm = dataclasses.replace(sc.arm, rings=(ring,))
    out = {}
    for est in ("ekf", "rls"):
        settings = ControlSettings(tolerance=1e-9, iterations=5, estimate=("gain",),
                                   markers=(3.0, 6.0), estimator=est)
        res = closed_loop(sc, StaticsPlant(arm, sc.loads), settings, gamma0=planned)
        e = [s.error for s in res.history]
        assert e[0] > 0.04 and e[-1] < 1e-8, (est, e)
        out[est] = np.array([res.estimates[f"gain[0][{j}]"] for j in range(3)])
        # the final command, settled again on a fresh plant, is on the goal
        tip = StaticsPlant(arm, sc.loads, n_steps=200).exact(res.gamma).tip
        miss = np.linalg.norm(tip - np.asarray(sc.objective.terms[0].target)) / sc.arm.length
        assert miss < 1e-5
    err = {k: float(np.abs(v - true_gain).max()) for k, v in out.items()}
    assert err["rls"] < 0.005 and err["rls"] < 0.5 * err["ekf"], err


def test_cli_estimator_flag_records_and_replays(tmp_path, capsys):
    rec = tmp_path / "rls.mcap"
    code = main(["control", SCENARIO, "--plant", PLANT, "--plant-model", "statics",
                 "--noise", "0.01", "--estimate", "gain,tilt", "--estimator", "rls",
                 "--markers", "5", "--record", str(rec), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["settings"]["estimator"] == "rls" and out["goal_met"] is True
    assert main(["replay", str(rec), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["verified"] is True
    with pytest.raises(SystemExit) as e:
        main(["control", SCENARIO, "--plant", PLANT, "--estimator", "ukf", "--no-record"])
    assert e.value.code == 2 and "--estimator" in capsys.readouterr().err
    with pytest.raises(LoopError, match="--estimator"):
        ControlSettings(estimator="ukf")
