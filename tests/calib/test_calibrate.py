"""Calibration on synthetic runs from a known perturbed arm (twin/control/calibrate.py):
recovery within the reported standard errors, honest standard errors over noise seeds,
outliers rejected and reported, unidentifiable parameters flagged."""

from __future__ import annotations

import numpy as np
import pytest

from twin.control.calibrate import apply, calibrate, parameters, synthetic_run
from twin.spec.arm import load_arm

ARM = "models/arms/si_one_ring.toml"  # 0.3 m SI arm
NOISE = 5e-4  # 0.5 mm marker noise (the figure)
Z = np.linspace(0.05, 0.3, 6)


def perturbed(arm, fit, truth, data):
    return apply(arm, parameters(arm, data, fit), truth)[0]


@pytest.fixture(scope="module")
def setup():
    arm = load_arm(ARM)
    G = np.random.default_rng(0).uniform(-0.6, 0.0, (12, 3))
    fit = ["helix_angle", "gain", "base_pose"]
    # helix angle +0.06 rad (3.4 deg), gains +-15 %, a tilted and shifted base
    truth = [arm.rings[0].helix_angle + 0.06, 1.15, 0.85, 1.1,
             0.01, -0.02, 0.005, 0.001, 0.002, -0.001]
    true = perturbed(arm, fit, truth, synthetic_run(arm, G[:1], Z))
    return arm, G, fit, np.array(truth), true


def test_recovery_and_honest_standard_errors(setup):
    """Over 6 noise seeds (5 % outliers each): every estimate within 3 of its standard errors
    of the truth (the issue's bar), and the spread of the estimates within a factor 2 of the
    reported standard error (the sample standard deviation of 6 draws is within [0.5, 1.5]
    sigma with probability ~0.97)."""
    arm, G, fit, truth, true = setup
    est, se = [], []
    for seed in range(6):
        d = synthetic_run(true, G, Z, noise=NOISE, seed=seed, outliers=0.05,
                          base_rotation=truth[4:7], base_translation=truth[7:])
        r = calibrate(arm, d, fit, noise=NOISE)
        assert all(r.identifiable)
        assert 0.7 * NOISE < r.sigma < 1.3 * NOISE  # the noise, estimated on the inliers
        est.append(r.estimates)
        se.append(r.std_errors)
    est, se = np.array(est), np.array(se, dtype=float)
    assert np.all(np.abs(est - truth) < 3 * se), (est - truth) / se
    ratio = est.std(axis=0, ddof=1) / se.mean(axis=0)
    assert np.all((ratio > 0.4) & (ratio < 2.0)), ratio


def test_a_lost_marker_is_rejected_and_reported(setup):
    arm, G, fit, truth, true = setup
    d = synthetic_run(true, G, Z, noise=NOISE, seed=7, base_rotation=truth[4:7],
                      base_translation=truth[7:])
    pos = d.positions.copy()
    pos[3, 2] += (0.04, -0.03, 0.02)  # marker m2 swapped with a reflection in sample 3
    d = type(d)(**{**d.__dict__, "positions": pos})
    r = calibrate(arm, d, fit, noise=NOISE)
    assert [(o.sample, o.marker) for o in r.outliers] == [(3, "m2")]
    assert r.outliers[0].residual == pytest.approx(np.linalg.norm([0.04, 0.03, 0.02]),
                                                   rel=0.05)
    assert np.all(np.abs(np.array(r.estimates) - truth) < 4 * np.array(r.std_errors))
    # without rejection the least-squares fit is dragged far off (so the test can fail)
    assert r.residual_rms < 2 * NOISE


def test_unidentifiable_parameters_are_flagged(setup):
    """young has no effect on an unloaded one-ring arm (only modulus ratios shape the
    intrinsic strains); gain and offset of a sector are not separable from one activation
    level: both are reported as not identifiable, with no standard error."""
    arm, G, fit, truth, true = setup
    d = synthetic_run(true, G, Z, noise=NOISE, seed=1)
    r = calibrate(arm, d, ["young", "gain"], noise=NOISE)
    res = dict(zip(r.names, zip(r.identifiable, r.std_errors, r.why_not, strict=True),
                   strict=True))
    assert res["young[0]"][:2] == (False, None)
    assert "no effect" in res["young[0]"][2]
    assert all(res[f"gain[0][{j}]"][0] for j in range(3))
    one = np.zeros((6, 3))
    one[:, 0] = -0.5  # one level on sector 0 only
    d = synthetic_run(true, one, Z, noise=NOISE, seed=2)
    r = calibrate(arm, d, ["gain[0][0]", "offset[0][0]"], noise=NOISE)
    assert r.identifiable == (False, False)
    assert "not separable" in r.why_not[0] and "offset[0][0]" in r.why_not[0]


def test_loaded_run_identifies_the_modulus():
    """Under gravity the sag depends on E: young is identified (within 4 standard errors)
    together with the gains, on the loaded statics."""
    arm = load_arm(ARM)
    G = np.random.default_rng(0).uniform(-0.6, 0.0, (5, 3))
    Zm = np.linspace(0.1, 0.3, 3)
    fit = ["young", "gain"]
    grav = (-9.81, 0.0, 0.0)
    truth = np.array([1.3 * arm.rings[0].young, 1.15, 0.85, 1.1])
    true = perturbed(arm, fit, truth, synthetic_run(arm, G[:1], Zm, gravity=grav))
    d = synthetic_run(true, G, Zm, noise=NOISE, seed=3, gravity=grav)
    r = calibrate(arm, d, fit, noise=NOISE)
    assert r.model == "statics" and all(r.identifiable)
    assert np.all(np.abs(np.array(r.estimates) - truth) < 4 * np.array(r.std_errors))
    assert r.std_errors[0] < 0.02 * truth[0]  # a real measurement of E, not a shrug


def test_an_unstated_payload_is_found():
    """A 10 g mount at the tip that the data do not state: ``payload`` finds it (the arm
    weighs 229 g; the bound keeps the total tip mass >= 0)."""
    arm = load_arm(ARM)
    G = np.random.default_rng(0).uniform(-0.5, 0.0, (5, 3))
    grav = (-9.81, 0.0, 0.0)
    d = synthetic_run(arm, G, np.linspace(0.1, 0.3, 3), noise=NOISE, seed=3, gravity=grav,
                      payload=0.01)
    d = type(d)(**{**d.__dict__, "payload": np.zeros(5)})
    r = calibrate(arm, d, ["payload"], noise=NOISE)
    assert r.identifiable == (True,)
    assert abs(r.estimates[0] - 0.01) < 4 * r.std_errors[0] < 0.001


def test_an_underdetermined_calibration_is_never_identified(setup):
    """One sample with one marker is 3 numbers; gain (3 sectors) and helix_angle are 4
    parameters: at least one direction of parameter space leaves the 3 positions unchanged,
    so not all 4 can be identified, and with as many numbers as identified parameters there
    is no residual to estimate the noise from (issue 25: "identified 4 of 4", SE 1e-10)."""
    arm, G, fit, truth, true = setup
    d = synthetic_run(true, G[:1], Z[-1:], noise=NOISE, seed=3)
    assert d.positions.size == 3
    r = calibrate(arm, d, ["gain", "helix_angle"])
    assert len(r.names) == 4 and sum(r.identifiable) < 3  # rank <= 3, and one residual left
    for ok, se, why in zip(r.identifiable, r.std_errors, r.why_not, strict=True):
        assert (se is not None) == ok and bool(why) != ok
    # 3 numbers for the 3 gains: even if the rank allowed it, no residual is left for sigma
    r = calibrate(arm, d, ["gain"])
    assert not any(r.identifiable) and all(se is None for se in r.std_errors)
    assert all("no residual" in w or "not separable" in w for w in r.why_not)
    # the same identifiability test on an exactly rank-3 Jacobian of 3 rows and 4 columns
    from twin.control.calibrate import identifiability

    J = np.random.default_rng(0).normal(size=(3, 4))
    ok, why = identifiability(J, list("abcd"))
    assert ok.sum() <= 3
    assert all(w.startswith("not separable") for w, o in zip(why, ok, strict=True) if not o)
