"""Issue 25's inputs that are not mistakes: a UTF-8 byte-order mark is read as the file it
prefixes, NaN never reaches the JSON encoder, worker counts are capped at the machine's cores
with a message, and a tip that overflowed is a failed sample, not a reachable point."""

import json
import math

import numpy as np
import pytest

from tests.conftest import ARMS
from twin.cli import json_safe, main

ARM = ARMS / "fig2b.toml"


def _json(capsys, argv) -> dict:
    assert main(argv) == 0
    out = capsys.readouterr().out
    return json.loads(out, parse_constant=lambda c: pytest.fail(f"{c} in the JSON"))


def test_a_byte_order_mark_is_not_content(tmp_path, capsys):
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + ARM.read_bytes())
    argv = ["forward", "--gamma=-1,-0.5,-2", "--json"]
    assert _json(capsys, [*argv, str(bom)])["tip"] == _json(capsys, [*argv, str(ARM)])["tip"]


def test_nan_and_infinity_are_null_in_json():
    data = {"a": float("nan"), "b": [1.0, float("inf"), np.float64(-np.inf)],
            "c": np.array([[0.5, np.nan]]), "d": (np.float32(2.0), 3, "x", None, True),
            "e": np.array([1, 2])}
    safe = json_safe(data)
    assert safe == {"a": None, "b": [1.0, None, None], "c": [[0.5, None]],
                    "d": [2.0, 3, "x", None, True], "e": [1, 2]}
    json.dumps(safe, allow_nan=False)  # strict JSON


def test_workers_beyond_the_cores_are_capped_with_a_message(tmp_path, capsys):
    from twin.commands._args import usable_cores

    data = _json(capsys, ["reach", str(ARM), "--samples", "64", "--workers", "1000000000",
                          "--out", str(tmp_path / "r"), "--no-plot", "--json"])
    assert data["workers"] == usable_cores()
    # the message came with the first parse (capsys was read by _json: parse once more)
    from twin.commands._args import workers

    assert workers("1000000000") == usable_cores()
    assert "more than the" in capsys.readouterr().err


def test_a_tip_that_is_not_finite_is_a_failed_sample(monkeypatch, arms):
    import twin.analysis.reach as reach

    real = reach.intrinsic_shape

    def overflowing(arm, gamma, Z, **kw):  # what activations far out of range produce
        shape = real(arm, gamma, Z, **kw)
        shape.r[0, -1, :] = np.nan
        return shape

    monkeypatch.setattr(reach, "intrinsic_shape", overflowing)
    gamma = np.array([[-1.0, -0.5, -2.0], [-0.5, -0.5, -0.5]])
    cloud = reach.reach_cloud(arms["fig2b"], 2, gamma=gamma)
    assert (cloud.count, cloud.failed, cloud.rejected) == (1, 1, 0)
    assert np.isfinite(cloud.tip).all() and np.array_equal(cloud.gamma, gamma[1:])
    m = reach.workspace_metrics(cloud, arms["fig2b"])
    assert all(math.isfinite(m[k]) for k in ("volume", "max_distance"))


def test_a_ros2_bag_directory_reads_as_its_mcap(tmp_path):
    import shutil

    from tests.conftest import ROOT
    from twin.errors import SpecError
    from twin.record.measured import read_measurements

    bag = ROOT / "recordings" / "measured" / "si_one_ring_synthetic.mcap"
    mapping = ROOT / "recordings" / "measured" / "si_one_ring_synthetic_ros.toml"
    d = tmp_path / "run"
    d.mkdir()
    shutil.copy(bag, d / "run_0.mcap")
    (d / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  storage_identifier: mcap\n")
    assert read_measurements(d, mapping).same_as(read_measurements(bag, mapping))
    shutil.copy(bag, d / "run_1.mcap")  # a split bag: named, not half read
    with pytest.raises(SpecError, match="2 .mcap files"):
        read_measurements(d, mapping)


def test_live_view_advertises_only_channels_that_carry_data(capsys):
    pytest.importorskip("foxglove")
    from types import SimpleNamespace

    from twin.commands._live import start_live

    live = start_live(SimpleNamespace(live=("127.0.0.1", 0)), "view", statics=False)
    try:
        assert {"/twin/scene", "/twin/centerline", "/tf"} <= set(live._channels)
        assert not {"/statics/centerline", "/measured/sample", "/measured/scene"} & set(
            live._channels)
    finally:
        live.stop()
