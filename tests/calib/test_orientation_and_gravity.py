"""Tip orientations in the fit (twin/control/calibrate.py) and gravity sample by sample from a
ROS 2 bag (twin/record/measured.py): the orientations shrink the standard error of the twist
parameter (the helix angle) and the estimates stay within 3 of them of the truth; a wrong
orientation is rejected and reported; a bag's Vector3Stamped gravity topic reads equal to the
CSV's gravity_x..z columns."""

from __future__ import annotations

import numpy as np
import pytest

from twin.control.calibrate import apply, calibrate, parameters, synthetic_run
from twin.errors import RecordingError, SpecError
from twin.record.measured import read_measurements, ros2_mapping, write_ros2_bag
from twin.spec.arm import load_arm
from twin.spec.measured import Measurements, read_measurements_csv, write_measurements_csv

ARM = "models/arms/si_one_ring.toml"  # 0.3 m SI arm
NOISE, TIP_NOISE = 5e-4, 0.01  # 0.5 mm markers, 0.01 rad (0.6 deg) tip orientation
Z = np.linspace(0.05, 0.3, 6)
FIT = ["helix_angle", "gain", "base_pose"]


@pytest.fixture(scope="module")
def setup():
    arm = load_arm(ARM)
    G = np.random.default_rng(0).uniform(-0.6, 0.0, (12, 3))
    truth = np.array([arm.rings[0].helix_angle + 0.06, 1.15, 0.85, 1.1,
                      0.01, -0.02, 0.005, 0.001, 0.002, -0.001])
    true = apply(arm, parameters(arm, synthetic_run(arm, G[:1], Z), FIT), truth)[0]
    return arm, G, truth, true


def run(setup, seed, tip_noise):
    arm, G, truth, true = setup
    return synthetic_run(true, G, Z, noise=NOISE, seed=seed, outliers=0.05,
                         base_rotation=truth[4:7], base_translation=truth[7:],
                         tip_noise=tip_noise)


@pytest.mark.parametrize("seed", [0, 1])
def test_tip_orientations_shrink_the_helix_angle_error(setup, seed):
    """Same markers, same noise draws (the orientations' are drawn after them): adding tip
    orientations at 0.01 rad cuts the helix angle's standard error by more than half (it
    twists the arm: the tip frame sees it directly), every estimate within 3 standard errors
    of the truth, and the angular noise is estimated within 30 %."""
    arm, _, truth, _ = setup
    without = calibrate(arm, run(setup, seed, None), FIT, noise=NOISE)
    d = run(setup, seed, TIP_NOISE)
    np.testing.assert_array_equal(d.positions, run(setup, seed, None).positions)
    r = calibrate(arm, d, FIT, noise=NOISE)
    assert all(r.identifiable) and without.orientation_rms is None
    assert r.std_errors[0] < 0.5 * without.std_errors[0]
    assert all(a <= 1.0001 * b for a, b in zip(r.std_errors, without.std_errors, strict=True))
    assert np.all(np.abs(np.array(r.estimates) - truth) < 3 * np.array(r.std_errors))
    assert 0.7 * TIP_NOISE < r.orientation_sigma < 1.3 * TIP_NOISE
    fixed = calibrate(arm, d, FIT, noise=NOISE, orientation_noise=TIP_NOISE)
    assert fixed.orientation_sigma == TIP_NOISE
    assert np.all(np.abs(np.array(fixed.estimates) - truth) < 3 * np.array(fixed.std_errors))


def test_a_wrong_tip_orientation_is_rejected_and_reported(setup):
    arm, _, truth, _ = setup
    d = run(setup, 3, TIP_NOISE)
    q = d.tip_orientation.copy()
    q[5] = (np.cos(0.2), np.sin(0.2), 0.0, 0.0)  # a rigid body swapped: 0.4 rad off or more
    d = Measurements(**{**d.__dict__, "tip_orientation": q})
    r = calibrate(arm, d, FIT, noise=NOISE)
    tip = [o for o in r.outliers if o.marker == "tip_orientation"]
    assert [o.sample for o in tip] == [5] and tip[0].residual > 0.3
    assert np.all(np.abs(np.array(r.estimates) - truth) < 3 * np.array(r.std_errors))


def test_tip_orientation_in_csv_and_bag(tmp_path, setup):
    """The CSV's qw..qz columns and a bag's PoseStamped tip read the same orientations; a
    sample without one has empty cells (NaN); a quaternion far from unit norm is refused."""
    d = run(setup, 0, TIP_NOISE)
    q = d.tip_orientation.copy()
    q[2] = np.nan
    d = Measurements(**{**d.__dict__, "tip_orientation": q})
    back = read_measurements_csv(write_measurements_csv(d, tmp_path / "m.csv"))
    assert back.same_as(d)
    bag = write_ros2_bag(d, tmp_path / "m.mcap")
    (tmp_path / "map.toml").write_text(ros2_mapping(d))
    ros = read_measurements(bag, tmp_path / "map.toml")
    np.testing.assert_array_equal(ros.tip_orientation, back.tip_orientation)
    text = [s for s in (tmp_path / "m.csv").read_text().splitlines() if not s.startswith("#")]
    bad = text[1].rsplit(",", 4)[0] + ",1.0,0.5,0.0,0.0"  # the first row's quaternion
    (tmp_path / "bad.csv").write_text("\n".join([text[0], bad]) + "\n")
    with pytest.raises(SpecError, match="row 2, columns qw..qz: norm 1.118"):
        read_measurements_csv(tmp_path / "bad.csv")


def test_gravity_topic_of_a_bag_equals_the_csv_columns(tmp_path, setup):
    """The base turned between samples: gravity per sample on a Vector3Stamped topic (written
    by mcap_ros2's writer) reads the same as the CSV's gravity_x..z, and calibrates the same."""
    arm, G, _, _ = setup
    true = apply(arm, parameters(arm, synthetic_run(arm, G[:1], Z), ["gain[0][0]"]), [1.15])[0]
    rot = np.random.default_rng(5).normal(size=(4, 3))
    g = -9.81 * rot / np.linalg.norm(rot, axis=1, keepdims=True)
    d = synthetic_run(true, G[:4], Z[2:], gravity=g, units="SI", noise=NOISE, seed=6)
    csv = read_measurements_csv(write_measurements_csv(d, tmp_path / "m.csv"))
    bag = write_ros2_bag(d, tmp_path / "m.mcap")
    (tmp_path / "map.toml").write_text(ros2_mapping(d))
    assert 'gravity = "/arm/gravity"' in (tmp_path / "map.toml").read_text()
    ros = read_measurements(bag, tmp_path / "map.toml")
    for name in ("gamma", "Z", "positions", "sample_gravity"):
        np.testing.assert_array_equal(getattr(ros, name), getattr(csv, name), err_msg=name)
    assert ros.loaded and ros.gravity_of(2) == csv.gravity_of(2)
    a, b = (calibrate(arm, x, ["gain[0][0]"]) for x in (csv, ros))
    assert a.model == "statics" and a.estimates == b.estimates
    assert abs(a.estimates[0] - 1.15) < 3 * a.std_errors[0] < 0.05


def test_gravity_topic_missing_or_late_is_named(tmp_path, setup):
    """A gravity topic the bag lacks, and one first published after sample 0 ended (its
    gravity unknown), are errors naming the topic; a state published once before serves every
    sample after it."""
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer

    from twin.record.measured import MSGDEFS

    arm, G, _, true = setup
    d = synthetic_run(true, G[:2], Z[4:], gravity=np.array([[-9.81, 0, 0], [0, -9.81, 0]]))
    bag = write_ros2_bag(d, tmp_path / "m.mcap")
    (tmp_path / "map.toml").write_text(ros2_mapping(d).replace("/arm/gravity", "/imu/g"))
    with pytest.raises(RecordingError, match="'/imu/g' is missing"):
        read_measurements(bag, tmp_path / "map.toml")
    (tmp_path / "map.toml").write_text(ros2_mapping(d))
    for first, ok in ((150_000_000, False), (0, True)):  # samples open at 0 and 0.1 s
        with open(tmp_path / "late.mcap", "wb") as f:
            w = Writer(f, compression=CompressionType.NONE)
            sch = {k: w.register_msgdef(k, v) for k, v in MSGDEFS.items()}
            for i in range(2):
                w.write_message("/arm/gamma", sch["std_msgs/msg/Float64MultiArray"],
                                {"layout": {"dim": [], "data_offset": 0},
                                 "data": d.gamma[i].tolist()}, log_time=i * 10**8)
                w.write_message("/mocap/markers", sch["geometry_msgs/msg/PoseArray"],
                                {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
                                 "poses": [{"position": dict(zip("xyz", p, strict=True)),
                                            "orientation": {"w": 1.0}}
                                           for p in d.positions[i].tolist()]},
                                log_time=i * 10**8 + 10**6)
            w.write_message("/arm/gravity", sch["geometry_msgs/msg/Vector3Stamped"],
                            {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
                             "vector": {"x": 0.0, "y": 0.0, "z": -9.81}}, log_time=first)
            w.finish()
        if ok:
            got = read_measurements(tmp_path / "late.mcap", tmp_path / "map.toml")
            np.testing.assert_array_equal(got.sample_gravity, [[0, 0, -9.81]] * 2)
        else:
            with pytest.raises(RecordingError, match="/arm/gravity has no message before "
                               "sample 0's end"):
                read_measurements(tmp_path / "late.mcap", tmp_path / "map.toml")
