"""``twin view --video`` frames have the scene of ``twin export --png`` (issue 25): a lit floor,
the clamp, the target, and a camera that keeps the whole motion in the frame (a curled arm
is not cut at an edge). Headless EGL in a subprocess (MuJoCo picks its GL when imported)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_video_frames_show_floor_target_and_the_whole_motion(tmp_path):
    imageio = pytest.importorskip("imageio.v2")
    out = tmp_path / "f.png"
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-m", "twin", "view",
                           str(ROOT / "models/scenarios/default.toml"), "--gamma=-4,-1,-6",
                           "--segments", "12", "--video", str(out), "--json"],
                          capture_output=True, text=True, env=env, cwd=tmp_path, timeout=180)
    if done.returncode == 2 and "no offscreen OpenGL" in done.stderr:
        pytest.skip("no EGL on this machine")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["video"]["frames"] >= 8
    files = sorted(tmp_path.glob("f_*.png"))
    for f in (files[0], files[len(files) // 2], files[-1]):
        img = np.asarray(imageio.imread(f), dtype=float)[..., :3]
        h, w, _ = img.shape
        # lit: the floor fills most of the lower half (not the black of an unlit scene)
        assert np.mean(img[h // 2:].max(axis=-1) > 60) > 0.8
        # the arm (orange: red well above blue) never touches the frame's edges
        arm = (img[..., 0] > 150) & (img[..., 0] - img[..., 2] > 80) & (img[..., 1] > 60)
        assert arm.mean() > 0.002
        edge = np.concatenate([arm[0], arm[-1], arm[:, 0], arm[:, -1]])
        assert not edge.any()
        # the target: a translucent red sphere (red, little green)
        target = (img[..., 0] > 150) & (img[..., 1] < 110) & (img[..., 2] < 130)
        assert target.sum() > 20


def test_a_recording_renders_one_frame_per_logged_state(tmp_path):
    imageio = pytest.importorskip("imageio.v2")
    from twin.record.replay import load_run, topic_messages

    sample = ROOT / "recordings" / "sample_default.mcap"
    states = len(topic_messages(load_run(sample).recording, "/twin/state"))
    out = tmp_path / "r.png"
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-m", "twin", "view", str(sample), "--video",
                           str(out), "--json"], capture_output=True, text=True, env=env,
                          cwd=tmp_path, timeout=180)
    if done.returncode == 2 and "no offscreen OpenGL" in done.stderr:
        pytest.skip("no EGL on this machine")
    assert done.returncode == 0, done.stderr
    video = json.loads(done.stdout)["video"]
    assert video["frames"] == states == len(list(tmp_path.glob("r_*.png")))
    assert video["settled"] is None  # nothing was settled here: no verdict
    img = np.asarray(imageio.imread(sorted(tmp_path.glob("r_*.png"))[-1]), float)[..., :3]
    assert np.mean(img[img.shape[0] // 2:].max(axis=-1) > 60) > 0.8  # the lit floor
