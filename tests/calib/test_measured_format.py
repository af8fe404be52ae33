"""The measured-run format: CSV and ROS 2 bags (written by mcap_ros2's own writer) read back
the same run; bad data fail with one line naming the row and column, or the topic."""

from __future__ import annotations

import numpy as np
import pytest

from twin.errors import RecordingError, SpecError
from twin.record.measured import (
    read_measurements,
    ros2_mapping,
    write_measured_mcap,
    write_ros2_bag,
)
from twin.spec.arm import load_arm
from twin.spec.measured import (
    Measurements,
    check_against,
    read_measurements_csv,
    write_measurements_csv,
)


def run(payload=True):
    rng = np.random.default_rng(3)
    pos = rng.normal(size=(4, 3, 3))
    pos[2, 1] = np.nan  # a marker lost in one sample
    return Measurements(gamma=rng.uniform(-1, 0, (4, 3)), markers=("a", "b", "tip"),
                        Z=np.array([2.5, 5.0, 10.0]), positions=pos,
                        payload=rng.uniform(0, 1, 4) if payload else None,
                        t=np.arange(4) * 0.1, gravity=(-1e-4, 0.0, 0.0),
                        units="nondimensional")


def test_csv_round_trip_bit_for_bit(tmp_path):
    d = run()
    back = read_measurements_csv(write_measurements_csv(d, tmp_path / "m.csv"))
    assert back.same_as(d)
    assert back.observed.sum() == 11


@pytest.mark.parametrize("points", [False, True])
def test_ros2_bag_reads_back_equal_to_the_csv(tmp_path, points):
    d = run()
    csv = read_measurements_csv(write_measurements_csv(d, tmp_path / "m.csv"))
    bag = write_ros2_bag(d, tmp_path / "m.mcap", points=points)
    mapping = tmp_path / "map.toml"
    mapping.write_text(ros2_mapping(d, points=points))
    ros = read_measurements(bag, mapping)
    assert ros.tip_orientation is None
    # the bag's clock is its own (t from log times); everything else is the same run
    np.testing.assert_array_equal(ros.t, np.arange(4) * 0.1)
    for name in ("gamma", "Z", "positions", "payload"):
        np.testing.assert_array_equal(getattr(ros, name), getattr(csv, name), err_msg=name)
    assert (ros.markers, ros.gravity, ros.units) == (csv.markers, csv.gravity, csv.units)


def test_twin_mcap_channel_round_trip(tmp_path):
    """twin's own /measured/sample channel reads back the very run, no mapping needed."""
    d = run()
    write_measured_mcap(d, tmp_path / "m.mcap")
    assert read_measurements(tmp_path / "m.mcap").same_as(d)


def test_ros2_bag_missing_topic_is_named(tmp_path):
    d = run(payload=False)
    bag = write_ros2_bag(d, tmp_path / "m.mcap")
    mapping = tmp_path / "map.toml"
    mapping.write_text(ros2_mapping(d).replace("/mocap/markers", "/mocap/nothing"))
    with pytest.raises(RecordingError, match="'/mocap/nothing' is missing"):
        read_measurements(bag, mapping)
    with pytest.raises(SpecError, match="mapping"):
        read_measurements(bag)


GOOD = "sample,gamma_0,gamma_1,gamma_2,marker,Z,x,y,z\n0,-1,0,0,m,5,0.1,0,4.9\n"


@pytest.mark.parametrize("text, where", [
    (GOOD + "1,-1,0,0,m,5,nan,0,4.9\n", "row 3, column x: got 'nan'"),
    (GOOD + "1,-1,0,0,m,5,abc,0,4.9\n", "row 3, column x: got 'abc'"),
    (GOOD + "0,-1,0,0,n,5,0,0,1\n" + "0,-2,0,0,k,5,0,0,1\n", "row 4: sample 0"),
    (GOOD + "1,-1,0,0,m,6,0,0,1\n", "row 3, column Z: marker 'm'"),
    (GOOD.replace("marker", "mark"), "columns: missing marker"),
    (GOOD + "1,-1,0\n", "row 3: wrong number of fields"),
    ("# units = 3 4\n" + GOOD, "header"),
    ("# free comment\n# units = \"si\"\n" + GOOD.replace(",5,", ",x,"), "row 4, column Z"),
])
def test_csv_errors_name_row_and_column(tmp_path, text, where):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(SpecError, match=where.replace("(", r"\(")):
        read_measurements_csv(p)


def test_data_checked_against_the_arm(tmp_path):
    arm = load_arm("models/arms/fig2b.toml")
    p = tmp_path / "m.csv"
    p.write_text(GOOD.replace(",5,", ",10.5,"))
    with pytest.raises(SpecError, match="beyond the arm"):
        check_against(read_measurements_csv(p), arm)
    p.write_text('# units = "si"\n' + GOOD)
    with pytest.raises(SpecError, match="units: the data are in 'si'"):
        check_against(read_measurements_csv(p), arm)
    p.write_text(GOOD.replace("gamma_2,", "").replace("-1,0,0", "-1,0"))
    with pytest.raises(SpecError, match="2 activations per sample, arm 'fig2b' has 3"):
        check_against(read_measurements_csv(p), arm)


def test_ros2_bag_bad_numbers_and_missing_extra(tmp_path, monkeypatch):
    import sys

    d = run(payload=False)
    pos = d.positions.copy()
    pos[1, 0, 1] = np.nan  # one coordinate lost: not a missing marker, a broken one
    bad = Measurements(**{**d.__dict__, "positions": pos})
    bag = write_ros2_bag(bad, tmp_path / "m.mcap")
    (tmp_path / "map.toml").write_text(ros2_mapping(bad))
    with pytest.raises(RecordingError, match="marker 'a' in sample 1 has a non-finite"):
        read_measurements(bag, tmp_path / "map.toml")
    monkeypatch.setitem(sys.modules, "mcap_ros2.decoder", None)  # the extra not installed
    with pytest.raises(RecordingError, match=r"\[ros\] extra"):
        read_measurements(bag, tmp_path / "map.toml")


def test_gravity_sample_by_sample_round_trips(tmp_path):
    """The base turned between samples: gravity per sample in the base frame, in CSV columns
    gravity_x..z and on twin's channel."""
    d = run()
    g = np.array([[-1e-4, 0, 0], [0, -1e-4, 0], [0, 0, -1e-4], [-1e-4, 0, 0]])
    d = Measurements(**{**d.__dict__, "gravity": (0.0, 0.0, 0.0), "sample_gravity": g})
    assert d.gravity_of(1) == (0.0, -1e-4, 0.0) and d.loaded
    back = read_measurements_csv(write_measurements_csv(d, tmp_path / "m.csv"))
    assert back.same_as(d)
    write_measured_mcap(d, tmp_path / "m.mcap")
    assert read_measurements(tmp_path / "m.mcap").same_as(d)
    p = tmp_path / "bad.csv"
    p.write_text(GOOD.replace(",z\n", ",z,gravity_x\n").replace("4.9\n", "4.9,0\n"))
    with pytest.raises(SpecError, match="all of gravity_x, gravity_y, gravity_z"):
        read_measurements_csv(p)
