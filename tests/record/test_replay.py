"""Replaying, inspecting and exporting recordings; bad files give clear errors."""

import csv
import dataclasses
import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from twin.cli import main
from twin.record.export import export_csv
from twin.record.inspect import inspect_run
from twin.record.replay import load_run, replay
from twin.record.run_log import RunLogger
from twin.sim import Twin, TwinParams, settle
from twin.spec.arm import load_arm
from twin.spec.loads import Loads
from twin.viz.recording import export_png

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "recordings" / "sample_default.mcap"


def test_committed_sample_replays_and_verifies(capsys):
    assert SAMPLE.stat().st_size < 2 * 1024 * 1024
    code = main(["replay", str(SAMPLE), "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code == 0, data
    assert data["verified"] is True and data["complete"] is True
    # the rebuilt MJCF is the attached one with the versions the sample was made with; a newer
    # MuJoCo may change the last bits of derived numbers (the timestep from the model's modes)
    if data["bitwise"]:
        assert data["model_matches_attachment"] is True
    # a warm-started settle (twin simulate's default): 5 steps confirm rest, a state logged at
    # the (warm) reset and after every step (--record-every 1); the reset record says it was warm
    assert data["steps"] == 5 and data["states_compared"] == 6
    assert load_run(SAMPLE).warm == (True,)
    if data["bitwise"]:  # the versions the sample was made with
        assert data["max_state_error"] == 0.0
    else:
        assert data["max_relative_error"] <= data["tolerance"]


def small_recording(path, *, record_every=4):
    arm = load_arm(ROOT / "models" / "arms" / "fig2b.toml")
    gamma = np.array([-1.0, -0.5, -2.0])
    loads = Loads(density=2e-4, gravity=(0.0, -1.0, 0.0))
    tw = Twin(arm, TwinParams(n_segments=5, loads=loads), gamma)
    with RunLogger(path, tw, record_every=record_every, command="test") as log:
        log.describe(build_gamma=gamma)
        log.settle_results([settle(tw, gamma, on_step=log.on_step)])
    return tw


def test_replay_detects_a_different_model(tmp_path):
    path = tmp_path / "run.mcap"
    small_recording(path)
    run = load_run(path)
    assert replay(run).verified
    other = dataclasses.replace(run, params=dataclasses.replace(run.params, damping=1.0))
    res = replay(other)
    assert not res.verified and res.max_state_error > 0 and res.message
    assert res.model_matches_attachment is False


def test_replay_tolerance_mode(tmp_path):
    path = tmp_path / "run.mcap"
    small_recording(path)
    res = replay(path, tolerance=1e-12)  # as under other versions: not bitwise, tolerance
    assert res.verified and not res.bitwise and res.tolerance == 1e-12


def test_inspect_summarises(capsys):
    assert main(["inspect", str(SAMPLE), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["command"] == "simulate" and info["scenario"] == "default"
    assert info["steps"] == 5 and len(info["activations"]) == 1
    assert info["channels"]["/twin/activation"]["messages"] == 6  # the reset and each step
    assert info["settle"][0]["settled"] is True and info["outcome"]["status"] == "completed"
    assert info["sim_duration"] == info["duration_s"] > 0 and info["segments"] == 40
    assert main(["inspect", str(SAMPLE)]) == 0
    assert "/twin/scene" in capsys.readouterr().out


def test_export_csv_and_png(tmp_path):
    path = tmp_path / "run.mcap"
    tw = small_recording(path)
    run = load_run(path)
    files = export_csv(run, tmp_path / "csv")
    names = {Path(f).name for f in files}
    assert names == {"twin_centerline.csv", "model_centerline.csv", "activation.csv"}
    with open(tmp_path / "csv" / "twin_centerline.csv") as f:
        rows = list(csv.DictReader(f))
    states = run.recording.channels["/twin/centerline"].message_count
    assert len(rows) == states * (tw.n_segments + 1)
    # log times are integer nanoseconds of the arm's time unit: 1e-9 resolution
    assert float(rows[-1]["sim_time"]) == pytest.approx(tw.time, abs=1e-9)
    last = np.array([[float(r[k]) for k in "xyz"] for r in rows[-(tw.n_segments + 1):]])
    assert np.array_equal(last, tw.node_positions())
    pngs = export_png(run, tmp_path / "png", render=False)
    assert [Path(p).name for p in pngs] == ["centerlines.png"]
    assert Path(pngs[0]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_truncated_recording_warns_or_fails_in_one_line(tmp_path, capsys):
    full = tmp_path / "full.mcap"
    small_recording(full, record_every=1)
    data = full.read_bytes()
    cut = tmp_path / "cut.mcap"
    # cut inside the summary: every message is recovered, with one warning line
    cut.write_bytes(data[: len(data) - 200])
    code = main(["replay", str(cut), "--json"])
    out, err = capsys.readouterr()
    assert code == 0 and json.loads(out)["verified"] and json.loads(out)["complete"] is False
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("twin replay: warning: ") and \
        "truncated" in lines[0]
    # cut inside the only chunk: nothing to replay; one error line that names the cut
    cut.write_bytes(data[: len(data) // 2])
    assert main(["replay", str(cut)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("twin replay: error: ") and \
        "truncated" in lines[0]


def test_truncated_between_chunks_recovers(tmp_path, capsys):
    arm = load_arm(ROOT / "models" / "arms" / "fig2b.toml")
    gamma = np.array([-1.0, -0.5, -2.0])
    loads = Loads(density=2e-4, gravity=(0.0, -1.0, 0.0))
    tw = Twin(arm, TwinParams(n_segments=5, loads=loads), gamma)
    buf = io.BytesIO()
    with RunLogger(buf, tw, record_every=1, chunk_size=2048) as log:  # many small chunks
        log.describe(build_gamma=gamma)
        settle(tw, gamma, on_step=log.on_step)
    data = buf.getvalue()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    code = main(["replay", str(cut), "--json"])
    out, err = capsys.readouterr()
    assert "warning" in err and "truncated" in err and len(err.strip().splitlines()) == 1
    res = json.loads(out)
    assert code == 0 and res["verified"] and res["complete"] is False and res["steps"] > 0


@pytest.mark.parametrize("content", [b"", b"garbage, not an mcap file at all",
                                     b"\x89MCAP0\r\n\x01\xff\xff\xff\xff\xff\xff\xff\x7f"])
def test_bad_files_are_one_line_errors(tmp_path, capsys, content):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(content)
    for command in ("replay", "inspect"):
        assert main([command, str(bad)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"twin {command}: error: "), err


def test_mcap_that_is_not_a_run(tmp_path, capsys, sample_writer):
    path = tmp_path / "other.mcap"
    sample_writer(path)  # the record tests' generic sample: no twin run metadata
    assert main(["replay", str(path)]) == 2
    assert "not a twin run recording" in capsys.readouterr().err
    missing = tmp_path / "missing.mcap"
    try:  # refused by the parser (SystemExit) or by the reader (exit code): both say so
        code = main(["replay", str(missing)])
    except SystemExit as e:
        code = e.code
    assert code == 2
    err = capsys.readouterr().err
    assert "missing.mcap" in err and ("cannot read" in err or "no such file" in err)


def test_sample_copy_is_read_from_anywhere(tmp_path):
    copy = tmp_path / "copy.mcap"
    shutil.copy(SAMPLE, copy)
    assert inspect_run(load_run(copy))["complete"]
