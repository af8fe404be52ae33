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
    """A written video: its ``path``, ``frames`` and the path's ``settled`` verdict (None for
    a recording's video: nothing was settled here)."""

    path: str
    frames: int
    settled: bool | None


@dataclass(frozen=True)
class VideoScene:
    """What a frame shows around the arm (as ``twin export --png`` does): endpoint targets
    ``(k, 3)`` and target curves (lists of ``(m, 3)`` points), in the world; the floor under
    everything and the base clamp are added from the twin. The twin's own geoms (its
    obstacles) render anyway."""

    targets: tuple = ()
    curves: tuple = ()


def _path_points(twin, gammas) -> np.ndarray:
    """World points of the whole motion: the intrinsic centerline of every waypoint (the twin
    sags under load about it, so the frame is padded), the clamp."""
    from twin.model.kinematics import intrinsic_shape

    L = twin.arm.length
    Z = np.linspace(0.0, L, 24)
    r = intrinsic_shape(twin.arm, np.asarray(gammas, dtype=float), Z, check=False).r
    p, R = twin.arm_frame()
    return np.vstack([p + r.reshape(-1, 3) @ R.T, p[None]])


def _camera(twin, points: np.ndarray, fovy: float = 45.0):
    """A free camera looking at the centre of ``points`` from above and aside, far enough that
    the sphere around them fits the vertical field of view ``fovy`` (deg) with a margin: the
    whole motion stays in the frame (a fixed camera at 1.6 L cut a curled arm at the
    bottom edge, issue 25)."""
    import mujoco

    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    c = 0.5 * (points.min(0) + points.max(0))
    radius = max(float(np.max(np.linalg.norm(points - c, axis=1))), 0.1 * twin.arm.length)
    cam.lookat[:] = c
    cam.distance = 1.25 * radius / np.sin(np.radians(fovy / 2))
    cam.azimuth, cam.elevation = 135.0, -25.0
    return cam


def _add_geom(scene, kind, size, pos, rgba, mat=None) -> None:
    import mujoco

    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, int(kind), np.asarray(size, dtype=float),
                        np.asarray(pos, dtype=float),
                        (np.eye(3) if mat is None else np.asarray(mat, float)).ravel(),
                        np.asarray(rgba, dtype=np.float32))
    scene.ngeom += 1


def _dress(scene, twin, points: np.ndarray, extra: VideoScene | None) -> None:
    """Add the floor, the clamp and the targets to a frame's scene (visual only: the model
    and its physics are untouched)."""
    import mujoco

    G = mujoco.mjtGeom
    L, R0 = twin.arm.length, twin.arm.outer_radius
    lo, hi = points.min(0), points.max(0)
    c = 0.5 * (lo + hi)
    clamp = twin.clamp_position()
    floor_z = min(float(lo[2]), float(clamp[2])) - 1.5 * R0
    half = float(np.max(hi - lo)) + L
    _add_geom(scene, G.mjGEOM_PLANE, [half, half, L / 10], [c[0], c[1], floor_z],
              [0.62, 0.65, 0.69, 1.0])
    h = max(0.5 * (float(clamp[2]) - floor_z), 1e-6)
    _add_geom(scene, G.mjGEOM_CYLINDER, [2.5 * R0, h, 0], [clamp[0], clamp[1], floor_z + h],
              [0.3, 0.3, 0.32, 1.0])
    for t in (extra.targets if extra is not None else ()):
        _add_geom(scene, G.mjGEOM_SPHERE, [1.6 * R0, 0, 0], t, [0.9, 0.1, 0.15, 0.45])
    for curve in (extra.curves if extra is not None else ()):
        for t in np.asarray(curve, dtype=float):
            _add_geom(scene, G.mjGEOM_SPHERE, [0.6 * R0, 0, 0], t, [0.9, 0.1, 0.15, 0.6])


def path_video(twin, gammas, out, *, fps: int = 30, every: int = 2, size=(480, 640),
               settle_options: dict | None = None,
               scene: VideoScene | None = None) -> VideoResult:
    """Play the path ``gammas (K, n_gamma)`` in ``twin`` (:func:`twin.sim.play_path`) and write
    a frame every ``every`` steps to ``out`` (``.mp4``; or a ``.png`` path: numbered frames
    ``out_0000.png``, ...). Each frame has a floor, the clamp and ``scene``'s targets, lit from
    the camera, which frames the whole motion."""

    from twin.sim import play_path

    out = Path(out)
    _encoder(out)  # a missing encoder is said before the path is played, not after
    out.parent.mkdir(parents=True, exist_ok=True)
    renderer = _renderer(twin.model, size)
    frames: list[np.ndarray] = []
    points = _path_points(twin, gammas)
    if scene is not None:
        points = np.vstack([points, *[np.asarray(t, float).reshape(-1, 3)
                                      for t in (*scene.targets, *scene.curves)]])
    cam = _camera(twin, points)
    # a model without lights renders black but for the headlight: make it light the scene
    head = twin.model.vis.headlight
    head.ambient[:], head.diffuse[:] = [0.35] * 3, [0.65] * 3

    def on_step(tw, k):
        if k % every == 0:
            renderer.update_scene(tw.data, cam)
            _dress(renderer.scene, tw, points, scene)
            frames.append(renderer.render().copy())

    try:
        res = play_path(twin, np.asarray(gammas, dtype=float), on_step=on_step,
                        **(settle_options or {}))
    finally:
        renderer.close()
    _write(frames, out, fps)
    return VideoResult(path=str(out), frames=len(frames), settled=res.settled)


def recording_video(run, out, *, fps: int = 30, size=(480, 640)) -> VideoResult:
    """Video of a recorded run (a :class:`twin.record.replay.RunRecording`): one frame per
    logged ``/twin/state`` (every ``record_every`` steps), the twin rebuilt from the
    recording and set to each state (its rest configuration that of the state's activation),
    with the scene of :func:`path_video` and the run's targets
    (:func:`twin.viz.recording.run_targets`)."""

    from twin.errors import RecordingError
    from twin.record.replay import restore_state, topic_messages
    from twin.viz.recording import run_targets

    out = Path(out)
    _encoder(out)
    states = [st for _t, st in topic_messages(run.recording, "/twin/state")]
    if not states:
        raise RecordingError(f"{run.path}: no /twin/state to render")
    twin = run.build_twin()

    targets = run_targets(run)
    scene = VideoScene(targets=tuple(tuple(t.points[0]) for t in targets
                                     if t.kind == "endpoint"),
                       curves=tuple(tuple(map(tuple, t.points)) for t in targets
                                    if t.kind == "curve"))
    nodes = []
    for st in states:  # the whole motion first: the camera frames all of it
        restore_state(twin, st)
        nodes.append(twin.node_positions())
    points = np.vstack([*nodes, *[np.asarray(t, float).reshape(-1, 3)
                                  for t in (*scene.targets, *scene.curves)]])
    out.parent.mkdir(parents=True, exist_ok=True)
    renderer = _renderer(twin.model, size)
    cam = _camera(twin, points)
    head = twin.model.vis.headlight
    head.ambient[:], head.diffuse[:] = [0.35] * 3, [0.65] * 3
    frames = []
    try:
        for st in states:
            restore_state(twin, st)
            renderer.update_scene(twin.data, cam)
            _dress(renderer.scene, twin, points, scene)
            frames.append(renderer.render().copy())
    finally:
        renderer.close()
    _write(frames, out, fps)
    return VideoResult(path=str(out), frames=len(frames), settled=None)


def _renderer(model, size):
    """MuJoCo's offscreen renderer of ``size = (height, width)``, or a one-line
    :class:`VideoUnavailable` where no OpenGL context can be had."""
    import mujoco

    try:
        return mujoco.Renderer(model, *size)
    except Exception as e:  # no GL context: MuJoCo raises its own error types
        raise VideoUnavailable(f"--video: no offscreen OpenGL ({e}); set MUJOCO_GL=egl or "
                               "osmesa (Mesa's libEGL / libOSMesa)") from None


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


__all__ = ["VideoResult", "VideoScene", "VideoUnavailable", "path_video", "recording_video"]
