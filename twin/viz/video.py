"""Video of a twin run: offscreen-rendered frames (``mujoco.Renderer``; headless with
``MUJOCO_GL=egl`` or ``osmesa`` set before MuJoCo is imported; measured here: EGL on Mesa's
CPU renderer, ~0.1 s per 640x480 frame) of a quasi-static path, encoded to MP4 with
``imageio`` and its ffmpeg plugin (``imageio-ffmpeg``), or written as PNG frames for a ``.png``
pattern.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from twin.errors import TwinError


class VideoUnavailable(TwinError):
    """No offscreen OpenGL context or no encoder: one line says what to install or set."""


@dataclass(frozen=True)
class VideoResult:
    """A written video: its ``path``, ``frames`` and the path's ``settled`` verdict."""

    path: str
    frames: int
    settled: bool


def _camera(twin):
    import mujoco

    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    L = twin.arm.length
    cam.lookat[:] = twin.clamp_position() + twin.arm_frame()[1] @ np.array([0.0, 0.0, L / 2])
    cam.distance, cam.azimuth, cam.elevation = 1.6 * L, 135.0, -20.0
    return cam


def path_video(twin, gammas, out, *, fps: int = 30, every: int = 2, size=(480, 640),
               settle_options: dict | None = None) -> VideoResult:
    """Play the path ``gammas (K, n_gamma)`` in ``twin`` (:func:`twin.sim.play_path`) and write
    a frame every ``every`` steps to ``out`` (``.mp4``; or a ``.png`` path: numbered frames
    ``out_0000.png``, ...)."""
    import mujoco

    from twin.sim import play_path

    out = Path(out)
    _encoder(out)  # a missing encoder is said before the path is played, not after
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        renderer = mujoco.Renderer(twin.model, *size)
    except Exception as e:  # no GL context: MuJoCo raises its own error types
        raise VideoUnavailable(f"--video: no offscreen OpenGL ({e}); set MUJOCO_GL=egl or "
                               "osmesa (Mesa's libEGL / libOSMesa)") from None
    frames: list[np.ndarray] = []
    cam = _camera(twin)

    def on_step(tw, k):
        if k % every == 0:
            renderer.update_scene(tw.data, cam)
            frames.append(renderer.render().copy())

    try:
        res = play_path(twin, np.asarray(gammas, dtype=float), on_step=on_step,
                        **(settle_options or {}))
    finally:
        renderer.close()
    _write(frames, out, fps)
    return VideoResult(path=str(out), frames=len(frames), settled=res.settled)


def _encoder(out: Path):
    """``imageio.v2``, and for an MP4 its ffmpeg plugin, or :class:`VideoUnavailable`."""
    try:
        import imageio.v2 as imageio

        if out.suffix != ".png":
            import imageio_ffmpeg  # noqa: F401  (the MP4 writer's backend)
    except ImportError as e:
        raise VideoUnavailable(f'--video needs {e.name}: pip install -e ".[video]"') from None
    return imageio


def _write(frames, out: Path, fps: int) -> None:
    imageio = _encoder(out)

    if out.suffix == ".png":
        for i, f in enumerate(frames):
            imageio.imwrite(out.with_name(f"{out.stem}_{i:04d}.png"), f)
        return
    try:
        with imageio.get_writer(out, fps=fps, codec="libx264", quality=7,
                                macro_block_size=16) as w:
            for f in frames:
                w.append_data(f)
    except (ImportError, ValueError) as e:
        raise VideoUnavailable(f"--video: cannot encode MP4 ({e}); pip install -e \".[video]\", "
                               "or give a .png path for frames") from None


__all__ = ["VideoResult", "VideoUnavailable", "path_video"]
