"""A sampled centreline (a camera's reconstruction) instead of markers: points without a
reference arc length (an empty ``Z``), matched to the nearest point of the predicted
centreline (twin/control/calibrate.py). Calibrating from them recovers the truth like markers
do; CSV, twin's channel and a ROS 2 PoseArray topic carry them; the replay compares them."""

from __future__ import annotations

import numpy as np
import pytest

from twin.control.calibrate import apply, calibrate, parameters, synthetic_run
from twin.loop.measured import replay_measured
from twin.record.measured import (
    read_measurements,
    ros2_mapping,
    write_measured_mcap,
    write_ros2_bag,
)
from twin.spec.arm import load_arm
from twin.spec.measured import Measurements, read_measurements_csv, write_measurements_csv

ARM = "models/arms/si_one_ring.toml"  # 0.3 m SI arm
NOISE = 5e-4
FIT = ["helix_angle", "gain", "base_pose"]
ZC = np.linspace(0.02, 0.28, 14)  # where the camera's points happen to lie (unknown to the fit)


@pytest.fixture(scope="module")
def setup():
    arm = load_arm(ARM)
    G = np.random.default_rng(0).uniform(-0.6, 0.0, (8, 3))
    truth = np.array([arm.rings[0].helix_angle + 0.06, 1.15, 0.85, 1.1,
                      0.01, -0.02, 0.005, 0.001, 0.002, -0.001])
    true = apply(arm, parameters(arm, synthetic_run(arm, G[:1], ZC), FIT), truth)[0]
    return arm, G, truth, true


def centreline(d: Measurements, k: int) -> Measurements:
    """The first ``k`` markers of ``d`` made centreline points (their Z forgotten)."""
    Z = d.Z.copy()
    Z[:k] = np.nan
    return Measurements(**{**d.__dict__, "Z": Z})


@pytest.mark.parametrize("seed, tip", [(0, False), (1, True)])
def test_calibration_from_a_centreline_recovers_the_truth(setup, seed, tip):
    """14 points along the arm with 0.5 mm noise in all three directions and 5 % outliers,
    alone or with a tip marker at Z = L: every estimate within 3 standard errors of the truth,
    and the noise estimated within 20 % from the two normal components of each point (the
    one along the curve is matched away, and not counted)."""
    arm, G, truth, true = setup
    Z = np.r_[ZC, arm.length] if tip else ZC
    names = [f"c{k}" for k in range(len(ZC))] + (["tip"] if tip else [])
    d = centreline(synthetic_run(true, G, Z, markers=names, noise=NOISE, seed=seed,
                                 outliers=0.05, base_rotation=truth[4:7],
                                 base_translation=truth[7:]), len(ZC))
    r = calibrate(arm, d, FIT, noise=NOISE)
    assert all(r.identifiable)
    assert np.all(np.abs(np.array(r.estimates) - truth) < 3 * np.array(r.std_errors))
    assert 0.8 * NOISE < r.sigma < 1.2 * NOISE
    assert r.residual_rms < 2 * NOISE  # outliers rejected


def test_centreline_points_match_the_nearest_point_exactly(setup):
    """Noise-free points of the true arm are matched to themselves (residual ~ round-off),
    wherever on the arm they lie."""
    from twin.control.calibrate import MeasurementModel

    arm, G, truth, true = setup
    d = centreline(synthetic_run(true, G[:3], ZC, base_rotation=truth[4:7],
                                 base_translation=truth[7:]), len(ZC))
    pose = parameters(true, d, ["base_pose"])
    pred = MeasurementModel(true, d, pose).predict(truth[4:])
    assert np.abs(pred - d.positions).max() < 1e-7 * arm.length  # Hermite O(h^4)


def test_centreline_in_csv_channel_and_bag(tmp_path, setup):
    arm, G, truth, true = setup
    d = centreline(synthetic_run(true, G[:3], np.r_[ZC, 0.3], noise=NOISE, seed=2,
                                 units="SI"), len(ZC))
    pos = d.positions.copy()
    pos[1, 3] = np.nan  # a point not reconstructed in sample 1
    d = Measurements(**{**d.__dict__, "positions": pos})
    back = read_measurements_csv(write_measurements_csv(d, tmp_path / "m.csv"))
    assert back.same_as(d) and np.isnan(back.Z[:len(ZC)]).all()
    assert ",m0,," in (tmp_path / "m.csv").read_text()  # the empty Z
    write_measured_mcap(d, tmp_path / "own.mcap")
    assert read_measurements(tmp_path / "own.mcap").same_as(d)
    bag = write_ros2_bag(d, tmp_path / "m.mcap")
    (tmp_path / "map.toml").write_text(ros2_mapping(d))
    ros = read_measurements(bag, tmp_path / "map.toml")
    # the bag's centreline has no gap: sample 1's points after the lost one move up by one
    assert ros.markers[0] == "m14" and ros.markers[1:] == tuple(f"c{k}" for k in range(14))
    np.testing.assert_array_equal(ros.positions[:, 0], d.positions[:, -1])
    np.testing.assert_array_equal(ros.positions[[0, 2], 1:], d.positions[[0, 2], :-1])
    np.testing.assert_array_equal(ros.positions[1, 1:4], d.positions[1, :3])
    np.testing.assert_array_equal(ros.positions[1, 4:-1], d.positions[1, 4:-1])
    assert np.isnan(ros.positions[1, -1]).all()


def test_replay_of_a_centreline(setup):
    """On noise-free points the statics error is round-off, the twin's its discretisation
    error (the chain's polyline, 20 segments: below 2 mm as for markers)."""
    arm, G, truth, true = setup
    d = centreline(synthetic_run(arm, G[:2], ZC, gravity=(-9.81, 0.0, 0.0)), len(ZC))
    r = replay_measured(arm, d, segments=20)
    assert np.nanmax(r.statics_error) < 1e-7 * arm.length
    assert 0 < np.nanmax(r.twin_error) < 2e-3
