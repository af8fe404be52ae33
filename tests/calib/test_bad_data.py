"""Bad measured data through the CLI: each is refused before any work with exit 2 and one line
naming the cause (missing topics, markers beyond the arm, NaNs, units that do not match the
arm, a broken tip orientation)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from twin.cli import main
from twin.control.calibrate import synthetic_run
from twin.errors import SpecError
from twin.record.measured import ros2_mapping, write_measured_mcap, write_ros2_bag
from twin.spec.arm import load_arm
from twin.spec.measured import Measurements, check_against, write_measurements_csv

ROOT = Path(__file__).resolve().parents[2]
ARM = ROOT / "models" / "arms" / "si_one_ring.toml"  # 0.3 m, units "SI"


@pytest.fixture(scope="module")
def good():
    arm = load_arm(ARM)
    G = np.random.default_rng(1).uniform(-0.5, 0.0, (3, 3))
    return synthetic_run(arm, G, np.array([0.1, 0.2, 0.3]), noise=5e-4, seed=1, units="SI")


def changed(d, **kw):
    return Measurements(**{**d.__dict__, **kw})


def write(kind, d, tmp_path, mapping_edit=None):
    if kind == "csv":
        return [write_measurements_csv(d, tmp_path / "m.csv")]
    if kind == "own":
        write_measured_mcap(d, tmp_path / "m.mcap")
        return [tmp_path / "m.mcap"]
    bag = write_ros2_bag(d, tmp_path / "m.mcap")
    text = ros2_mapping(d)
    (tmp_path / "map.toml").write_text(mapping_edit(text) if mapping_edit else text)
    return [bag, "--mapping", tmp_path / "map.toml"]


def nan_at(a, idx):
    a = np.array(a, dtype=float)
    a[idx] = np.nan
    return a


CASES = {  # name: (writer, change of the good run, mapping edit, the cause said)
    "missing topic": ("bag", {}, lambda t: t.replace("/mocap/markers", "/mocap/gone"),
                      "topic '/mocap/gone' is missing"),
    "missing tip topic": ("bag", {}, lambda t: t + 'tip = "/mocap/tip"\n',
                              "topic '/mocap/tip' is missing"),
    "beyond the arm": ("csv", {"Z": np.array([0.1, 0.2, 0.35])}, None,
                       "marker 'm2' at Z = 0.35 is beyond the arm"),
    "beyond the arm (bag)": ("bag", {"Z": np.array([0.1, 0.2, 0.35])}, None,
                             "beyond the arm"),
    "units named": ("csv", {"units": "mm"}, None, "the data are in 'mm', arm 'si_one_ring' in"),
    "units not named": ("csv", {"units": None, "positions": lambda p: 1000.0 * p}, None,
                        "units: the markers of a sample are typically"),
    "NaN activation (own channel)": ("own", {"gamma": lambda g: nan_at(g, (1, 0))}, None,
                                     "gamma: sample 1: got [nan, "),
    "NaN activation (bag)": ("bag", {"gamma": lambda g: nan_at(g, (1, 0))}, None,
                             "activation 0 is not finite"),
    "NaN coordinate (bag)": ("bag", {"positions": lambda p: nan_at(p, (1, 0, 1))}, None,
                             "marker 'm0' in sample 1 has a non-finite coordinate"),
    "NaN payload (own channel)": ("own", {"payload": np.array([0.0, np.nan, 0.0])}, None,
                                  "payload: sample 1"),
}


@pytest.mark.parametrize("name", CASES)
def test_bad_data_exit_2_with_one_line(capsys, tmp_path, good, name):
    kind, change, edit, said = CASES[name]
    kw = {k: v(getattr(good, k)) if callable(v) else v for k, v in change.items()}
    files = write(kind, changed(good, **kw), tmp_path, edit)
    code = main(["calibrate", str(ARM), *map(str, files), "--fit", "gain", "--json"])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and err.count("\n") == 1, (code, out, err)
    assert said in err, err


def test_nan_in_the_csv_names_row_and_column(capsys, tmp_path, good):
    p = write_measurements_csv(good, tmp_path / "m.csv")
    lines = p.read_text().splitlines()
    head = [i for i, s in enumerate(lines) if s.startswith("sample")][0]
    cells = lines[head + 2].split(",")
    cells[lines[head].split(",").index("y")] = "nan"
    lines[head + 2] = ",".join(cells)
    p.write_text("\n".join(lines) + "\n")
    code = main(["replay-measured", str(ARM), str(p), "--json"])
    _, err = capsys.readouterr()
    assert code == 2 and err.count("\n") == 1
    assert f"row {head + 3}, column y: got 'nan', expected a finite number" in err
    # a run built in code (no reader to refuse it) with a marker seen in two coordinates only
    with pytest.raises(SpecError, match="sample 1, marker 'm0': .* neither a position"):
        check_against(changed(good, positions=nan_at(good.positions, (1, 0, 1))),
                      load_arm(ARM))


def test_good_data_pass(capsys, tmp_path, good):
    """The same run unchanged calibrates (so the refusals above are the changes' doing)."""
    for kind in ("csv", "own", "bag"):
        files = write(kind, good, tmp_path)
        code = main(["calibrate", str(ARM), *map(str, files), "--fit", "gain[0][0]", "--json"])
        out, _ = capsys.readouterr()
        assert code == 0 and json.loads(out)["identifiable"]["gain[0][0]"]
