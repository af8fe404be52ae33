"""Replay of a measured run (twin/loop/measured.py): on data the statics made, the statics
error is zero and the twin's is its discretisation error, which shrinks with segments; the
recording holds one valid foxglove.SceneUpdate per sample."""

from __future__ import annotations

import json

import numpy as np
from mcap.reader import make_reader

from twin.cli import main
from twin.control.calibrate import synthetic_run
from twin.loop.measured import SCENE_TOPIC, replay_measured
from twin.record.measured import SAMPLE_TOPIC, read_measurements
from twin.record.schemas import schema_for_topic, validate
from twin.spec.arm import load_arm
from twin.spec.measured import write_measurements_csv

ARM = "models/arms/si_one_ring.toml"


def test_statics_exact_twin_converges_with_segments(tmp_path):
    arm = load_arm(ARM)
    G = np.random.default_rng(0).uniform(-0.5, 0.0, (3, 3))
    d = synthetic_run(arm, G, np.linspace(0.1, 0.3, 3), gravity=(-9.81, 0.0, 0.0),
                      payload=[0.0, 0.01, 0.0], base_rotation=(0.0, 0.1, 0.0),
                      base_translation=(0.01, 0.0, 0.0))
    kw = dict(base_rotation=(0.0, 0.1, 0.0), base_translation=(0.01, 0.0, 0.0))
    coarse = replay_measured(arm, d, segments=10, record=str(tmp_path / "r.mcap"), **kw)
    fine = replay_measured(arm, d, segments=20, **kw)
    assert coarse.model == "statics" and all(coarse.settled) and all(fine.settled)
    assert np.max(coarse.statics_error) < 1e-12 * arm.length  # the same model, same numbers
    # the twin's error is discretisation: below 1 % of L and ~1/N^2 (ratio 4 per doubling)
    e10, e20 = np.max(coarse.twin_error), np.max(fine.twin_error)
    assert e10 < 0.01 * arm.length and 3.0 < e10 / e20 < 5.0
    with open(tmp_path / "r.mcap", "rb") as f:
        msgs = [(ch.topic, json.loads(m.data)) for _, ch, m in make_reader(f).iter_messages()]
    assert sorted(t for t, _ in msgs) == [SAMPLE_TOPIC] * 3 + [SCENE_TOPIC] * 3
    for t, m in msgs:
        validate(m, schema_for_topic(t))
        if t == SCENE_TOPIC:
            assert len(m["entities"][0]["spheres"]) == 3 * 3  # measured, twin, statics markers
    # the recording is itself the measured run
    assert read_measurements(tmp_path / "r.mcap").same_as(d)


def test_cli_json_and_exit_code(tmp_path, capsys):
    arm = load_arm(ARM)
    d = synthetic_run(arm, np.array([[-0.3, 0.0, 0.0], [0.0, -0.3, 0.0]]), [0.15, 0.3])
    csv = write_measurements_csv(d, tmp_path / "run.csv")
    code = main(["replay-measured", ARM, str(csv), "--segments", "10", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["model"] == "intrinsic" and out["settled"]
    assert out["statics_error_max"] < 1e-12 and 0 < out["twin_error_max"] < 0.01 * arm.length
    assert set(out["twin_error_per_marker"]) == {"m0", "m1"}
    code = main(["replay-measured", ARM, str(csv), "--base-pose=1,2"])
    assert code == 2 and "6 numbers" in capsys.readouterr().err


def test_gravity_per_sample_reaches_statics_and_twin():
    """The same command with the base turned: sample 1's gravity along -y is sample 0's along
    -x rotated by 90 degrees about z, and so are the predictions (statics and twin)."""
    arm = load_arm(ARM)
    g = np.array([[-9.81, 0.0, 0.0], [0.0, -9.81, 0.0]])
    G = np.zeros((2, 3))  # an axisymmetric command: the shape turns with gravity
    d = synthetic_run(arm, G, [0.15, 0.3], gravity=g)
    Rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(d.positions[1], d.positions[0] @ Rz.T, atol=1e-12)
    assert np.linalg.norm(d.positions[0, 1, :2]) > 0.01  # it does sag
    r = replay_measured(arm, d, segments=10)
    assert np.max(r.statics_error) < 1e-12 and np.max(r.twin_error) < 0.01 * arm.length
