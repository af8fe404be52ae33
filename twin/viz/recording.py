"""Pictures of a twin run recording: the final centerlines (matplotlib) and MuJoCo's offscreen
render of the last logged state (EGL or OSMesa, headless)."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import mujoco
import numpy as np

from twin.errors import RecordingError
from twin.record.replay import RunRecording, load_run, topic_messages
from twin.viz import pyplot


def _final(run: RunRecording, topic: str) -> np.ndarray | None:
    msgs = topic_messages(run.recording, topic)
    if not msgs:
        return None
    return np.array([[p["x"], p["y"], p["z"]] for p in msgs[-1][1]["points"]], dtype=float)


def export_png(run: RunRecording, directory: str | os.PathLike, *, render: bool = True,
               width: int = 640, height: int = 480) -> list[str]:
    """Write ``centerlines.png`` (matplotlib: final twin, intrinsic and statics centerlines) and,
    if ``render`` and offscreen OpenGL works (``MUJOCO_GL=egl``), ``render_final.png``: MuJoCo's
    render of the last logged state. Returns the paths written."""
    plt = pyplot()
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")
    styles = {"/twin/centerline": ("twin (loaded)", "C0", "-"),
              "/model/centerline": ("intrinsic model", "0.5", "--"),
              "/statics/centerline": ("loaded statics", "C3", ":")}
    pts = []
    for topic, (label, color, ls) in styles.items():
        x = _final(run, topic)
        if x is not None:
            ax.plot(x[:, 0], x[:, 1], x[:, 2], ls, color=color, label=label)
            pts.append(x)
    if pts:
        allp = np.vstack(pts)
        c, r = allp.mean(0), 0.55 * float(np.max(np.ptp(allp, axis=0))) or 1.0
        ax.set(xlim=(c[0] - r, c[0] + r), ylim=(c[1] - r, c[1] + r), zlim=(c[2] - r, c[2] + r))
    ax.set(xlabel="x", ylabel="y", zlabel="z", title=f"{run.arm.name}: final centerlines")
    ax.legend(loc="upper left")
    path = out / "centerlines.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    written.append(str(path))
    if render:
        try:
            written.append(str(render_final(run, out / "render_final.png", width, height)))
        except Exception as e:  # no OpenGL here: the matplotlib figure stands alone
            warnings.warn(f"offscreen MuJoCo render not available ({e}); wrote the matplotlib "
                          "figure only", stacklevel=2)
    return written


def render_final(run: RunRecording, path: str | os.PathLike, width: int = 640,
                 height: int = 480) -> Path:
    """Render the last logged state offscreen to ``path`` (PNG).

    MuJoCo picks its OpenGL backend when it is imported (``MUJOCO_GL``); unless that was
    ``egl`` or ``osmesa``, the render runs in a child process with ``MUJOCO_GL=egl``
    (headless)."""
    if os.environ.get("MUJOCO_GL") in ("egl", "osmesa"):
        return _render_final(run, Path(path), width, height)
    cmd = [sys.executable, "-m", "twin.viz.recording", "render", str(run.recording.path),
           str(path), str(width), str(height)]
    done = subprocess.run(cmd, env={**os.environ, "MUJOCO_GL": "egl"}, capture_output=True,
                          text=True, timeout=120)
    if done.returncode != 0:
        lines = (done.stderr or done.stdout).strip().splitlines()
        raise RuntimeError(lines[-1] if lines else f"exit code {done.returncode}")
    return Path(path)


def _render_final(run: RunRecording, path: Path, width: int, height: int) -> Path:
    states = topic_messages(run.recording, "/twin/state")
    if not states:
        raise RecordingError("no /twin/state to render")
    st = states[-1][1]
    twin = run.build_twin()
    twin.data.ctrl[:] = st["ctrl"]
    twin.sync()  # the rest configuration of the logged activation
    twin.data.qpos[:] = st["qpos"]
    twin.data.qvel[:] = st["qvel"]
    if twin.model.na:
        twin.data.act[:] = st["act"]
    twin.forward()
    m = twin.model
    w = min(width, int(m.vis.global_.offwidth))
    h = min(height, int(m.vis.global_.offheight))
    with mujoco.Renderer(m, h, w) as r:
        cam = mujoco.MjvCamera()
        nodes = twin.node_positions()
        cam.lookat[:] = nodes.mean(0)
        cam.distance = 1.5 * run.arm.length
        cam.azimuth, cam.elevation = 135.0, -25.0
        r.update_scene(twin.data, camera=cam)
        img = r.render()
    pyplot().imsave(path, img)
    return path


def _main(argv: list[str]) -> int:
    """``python -m twin.viz.recording render IN.mcap OUT.png W H`` (used by render_final)."""
    if len(argv) != 5 or argv[0] != "render":
        print("usage: python -m twin.viz.recording render IN.mcap OUT.png WIDTH HEIGHT",
              file=sys.stderr)
        return 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = load_run(argv[1])
    _render_final(run, Path(argv[2]), int(argv[3]), int(argv[4]))
    return 0


__all__ = ["export_png", "render_final"]


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
