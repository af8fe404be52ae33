"""`twin calibrate` end to end: JSON contract, the calibrated arm that other commands accept,
the ROS 2 path, errors before work; the shipped example reads the same from CSV and bag."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from twin.cli import main
from twin.control.calibrate import apply, parameters, synthetic_run
from twin.record.measured import read_measurements, ros2_mapping, write_ros2_bag
from twin.spec.arm import load_arm
from twin.spec.measured import read_measurements_csv, write_measurements_csv

ROOT = Path(__file__).resolve().parents[2]
ARM = ROOT / "models" / "arms" / "fig2b.toml"
EXAMPLE = ROOT / "recordings" / "measured" / "si_one_ring_synthetic"


def cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def run_files(tmp_path_factory):
    """An unloaded run of fig2b with gains 1.2, 0.9, 1.05 and helix angle +0.05, as CSV and as
    a ROS 2 bag with its mapping."""
    d = tmp_path_factory.mktemp("run")
    arm = load_arm(ARM)
    G = np.random.default_rng(4).uniform(-2.0, 0.0, (10, 3))
    Z = np.linspace(2.0, 10.0, 5)
    truth = [arm.rings[0].helix_angle + 0.05, 1.2, 0.9, 1.05]
    true = apply(arm, parameters(arm, synthetic_run(arm, G[:1], Z),
                                 ["helix_angle", "gain"]), truth)[0]
    data = synthetic_run(true, G, Z, noise=0.01, seed=5, units=arm.units)
    csv = write_measurements_csv(data, d / "run.csv")
    bag = write_ros2_bag(data, d / "run.mcap")
    (d / "map.toml").write_text(ros2_mapping(data))
    return csv, bag, d / "map.toml", np.array(truth)


def test_json_contract_out_arm_and_other_commands(capsys, tmp_path, run_files):
    csv, _, _, truth = run_files
    out = tmp_path / "cal.toml"
    code, text, err = cli(capsys, "calibrate", ARM, csv, "--fit", "helix_angle,gain",
                          "--out", out, "--json", "--plot", tmp_path / "fit.png")
    assert code == 0, err
    d = json.loads(text)
    for key in ("estimates", "std_errors", "identifiable", "residual_rms", "outliers", "out"):
        assert key in d
    names = ["helix_angle[0]", "gain[0][0]", "gain[0][1]", "gain[0][2]"]
    est = np.array([d["estimates"][n] for n in names])
    se = np.array([d["std_errors"][n] for n in names])
    assert np.all(np.abs(est - truth) < 4 * se)
    assert d["out"] == str(out) and (tmp_path / "fit.png").read_bytes()[:4] == b"\x89PNG"
    cal = load_arm(out)
    assert cal.rings[0].per_sector("gain") == tuple(est[1:])
    code, text, _ = cli(capsys, "forward", out, "--gamma=-1,-0.5,-2", "--json")
    assert code == 0 and len(json.loads(text)["tip"]) == 3
    sc = tmp_path / "sc.toml"
    sc.write_text((ROOT / "models/scenarios/fig2b.toml").read_text().replace(
        'arm = "../arms/fig2b.toml"', f'arm = "{out}"'))
    code, text, _ = cli(capsys, "validate", sc, "--no-record", "--steps", "2", "--segments",
                        "10", "--json", "--quiet")
    assert json.loads(text)["arm"] == "fig2b" and code in (0, 1)


def test_ros2_bag_through_the_cli_and_human_output(capsys, run_files):
    csv, bag, mapping, _ = run_files
    code, text, err = cli(capsys, "calibrate", ARM, bag, "--mapping", mapping, "--fit",
                          "young,gain")
    assert code == 1  # young is not identifiable on an unloaded run: said, and exit 1
    assert "young[0]" in text and "NOT identifiable" in text and "per marker" in text
    assert "identified 3 of 4 parameters" in text


@pytest.mark.parametrize("argv, message", [
    (["--fit", "gian"], "unknown parameter 'gian'"),
    (["--fit", "density"], "unloaded"),
])
def test_mistakes_exit_2_before_work(capsys, run_files, argv, message):
    csv, _, _, _ = run_files
    code, out, err = cli(capsys, "calibrate", ARM, csv, *argv)
    assert code == 2 and out == "" and message in err and err.count("\n") == 1


def test_bag_without_mapping_and_wrong_arm(capsys, run_files):
    _, bag, _, _ = run_files
    code, _, err = cli(capsys, "calibrate", ARM, bag)
    assert code == 2 and "mapping" in err
    code, _, err = cli(capsys, "calibrate", ROOT / "models/arms/fig3c.toml",
                       run_files[0])
    assert code == 2 and "3 activations per sample" in err


def test_shipped_example_csv_and_bag_agree():
    csv = read_measurements_csv(EXAMPLE.with_suffix(".csv"))
    bag = read_measurements(EXAMPLE.with_suffix(".mcap"),
                            EXAMPLE.parent / (EXAMPLE.name + "_ros.toml"))
    for name in ("gamma", "Z", "positions", "payload"):
        np.testing.assert_array_equal(getattr(bag, name), getattr(csv, name), err_msg=name)
    assert csv.loaded and csv.units == "SI" and csv.n_samples == 16


def test_shipped_example_is_what_its_script_makes(tmp_path):
    # determinism: the committed example (CSV, ROS 2 bag, mapping) is byte for byte what
    # scripts/make_measured_example.py writes from its seed, on this machine and any other,
    # with the compiled kernels it was made with (the numpy kernels' loaded statics agree with
    # them within bounds, not to the bit: docs/benchmarks.md "Kernel backends")
    import importlib.util

    from twin.model import kernels

    if kernels.backend_name() != "native":
        pytest.skip("the example was made with the native kernels; numpy's statics differ "
                    "from them in the last bits")

    root = Path(__file__).resolve().parents[2]
    spec = importlib.util.spec_from_file_location("make_example",
                                                  root / "scripts" / "make_measured_example.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.main(tmp_path)
    for f in sorted((root / "recordings" / "measured").iterdir()):
        assert (tmp_path / f.name).read_bytes() == f.read_bytes(), f.name
