"""``twin view SCENARIO.toml|RECORDING.mcap [--live [HOST:]PORT] [--gamma=...] [--mjcf OUT.xml]
[--video OUT.mp4] [--viewer] [--hold S]``: look at a twin.

* a scenario: the twin settled at ``--gamma`` (default zero) under the scenario's loads
  (:func:`twin.loop.simulate`, not recorded), streamed live with ``--live`` (then the final
  scene is kept on the stream for ``--hold`` seconds, default until Ctrl-C), its model saved
  with ``--mjcf`` (the rest shape of that activation), the path from zero to it rendered with
  ``--video`` (:mod:`twin.viz.video`; ``MUJOCO_GL=egl`` headless), and with ``--viewer`` (needs
  a display)
  MuJoCo's passive viewer, where the actuator sliders (``data.ctrl``, one per fiber sector)
  bend the arm live: the twin steps and writes the rest shape of the sliders' activation;
* a recording: its channels streamed again with ``--live``, paced at ``--speed`` x simulated
  time.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from twin.commands import CommandResult, add_option, command_parser
from twin.commands._args import input_file, number, output_file
from twin.commands._live import add_live_flag, start_live
from twin.errors import UsageError


def register(sub) -> None:
    p = command_parser(sub, "view", run,
                       help="look at a twin: stream a scenario or a recording live to Foxglove, "
                            "save its MJCF, or open MuJoCo's viewer",
                       description=__doc__.split("\n\n", 1)[1])
    p.add_argument("source", type=input_file, help="scenario spec (TOML) or twin recording "
                                                   "(MCAP)")
    add_option(p, "--gamma", more_help="; scenario: default zero activation")
    add_option(p, "--segments")
    p.add_argument("--mjcf", metavar="OUT.xml", type=output_file(".xml"),
                   help="scenario: save the twin's model (rest shape of the activation)")
    p.add_argument("--video", metavar="OUT.mp4", type=output_file(),
                   help="scenario: render the path from zero to the activation offscreen "
                        "(MUJOCO_GL=egl or osmesa) to an MP4, or PNG frames for a .png path")
    p.add_argument("--viewer", action="store_true",
                   help="scenario: open MuJoCo's passive viewer (needs a display); the "
                        "actuator sliders bend the arm")
    p.add_argument("--hold", type=number(ge=0.0), default=None, metavar="S",
                   help="with --live: keep the final scene on the stream S seconds "
                        "(default: until Ctrl-C)")
    p.add_argument("--speed", type=number(gt=0.0), default=1.0, metavar="X",
                   help="recording: replay at X times simulated time (default 1)")
    add_live_flag(p)


def run(args: argparse.Namespace) -> CommandResult:
    is_recording = args.source.endswith(".mcap")
    if is_recording and (args.viewer or args.mjcf or args.gamma is not None):
        raise UsageError("--viewer, --mjcf and --gamma apply to a scenario, not a recording")
    if args.video and not args.video.endswith((".mp4", ".png")):
        raise UsageError(f"--video: got {args.video!r}, expected an .mp4 file or a .png "
                         "frame pattern")
    if args.viewer and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise UsageError("--viewer: no display (DISPLAY is not set); use --live PORT "
                         "and Foxglove on a headless machine")
    if not (args.live or args.viewer or args.mjcf or args.video):
        raise UsageError("nothing to do; give --live [HOST:]PORT, --mjcf OUT.xml, "
                         "--video OUT.mp4 or --viewer")
    if is_recording:
        return _recording(args)
    return _scenario(args)


def _hold(live, seconds) -> float:
    """Keep the latest messages on the stream; returns the time held (Ctrl-C ends it)."""
    t0 = time.perf_counter()
    try:
        while seconds is None or time.perf_counter() - t0 < seconds:
            live.republish_latest()
            time.sleep(0.5 if seconds is None else min(0.5, seconds))
    except KeyboardInterrupt:
        pass
    return time.perf_counter() - t0


def _scenario(args) -> CommandResult:
    from twin.loop import simulate
    from twin.spec.scenario import load_scenario

    sc = load_scenario(args.source)
    gamma = args.gamma if args.gamma is not None else [0.0] * sc.arm.n_gamma
    live = start_live(args, "view", statics=False)  # the statics are not solved here
    try:
        res = simulate(sc, gamma, segments=args.segments, statics=False, record=None,
                       live=live, mjcf=args.mjcf)
        held = 0.0
        if live is not None:
            if args.hold is None:
                print("twin view: holding the final scene; Ctrl-C to stop", file=sys.stderr,
                      flush=True)
            held = _hold(live, args.hold)
    finally:
        if live is not None:
            live.stop()
    if args.viewer:
        _viewer(sc, res.gamma, args.segments)
    video = _video(sc, res.gamma, args) if args.video else None
    s = res.settle
    data = {"source": args.source, "kind": "scenario", "gamma": list(map(float, res.gamma)),
            "settled": None if s is None else s.settled, "mjcf": res.mjcf,
            "live": None if live is None else live.url, "held_s": held,
            "video": None if video is None else {"path": video.path, "frames": video.frames,
                                                 "settled": video.settled}}
    text = [f"twin view {sc.name}: settled {data['settled']} at gamma {data['gamma']}"]
    if res.mjcf:
        text.append(f"  model {res.mjcf}")
    if live is not None:
        text.append(f"  streamed on {live.url}")
    if video is not None:
        text.append(f"  video {video.path} ({video.frames} frames)")
    return CommandResult(data=data, text="\n".join(text))


#: Waypoints of the path a video shows (zero activation to the target one).
VIDEO_WAYPOINTS = 8


def _video(sc, gamma, args):
    import numpy as np

    from twin.sim import Twin, params_from_scenario, settle_options_from_scenario
    from twin.viz.video import VideoScene, path_video

    kw = {} if args.segments is None else {"n_segments": args.segments}
    twin = Twin(sc.arm, params_from_scenario(sc, **kw))
    path = np.linspace(0.0, 1.0, VIDEO_WAYPOINTS)[:, None] * np.asarray(gamma)[None, :]
    terms = sc.objective.terms
    scene = VideoScene(
        targets=tuple(tuple(t.target) for t in terms if type(t).__name__ == "EndpointTerm"),
        curves=tuple(tuple(map(tuple, t.points)) for t in terms
                     if type(t).__name__ == "ConfigurationTerm"))
    return path_video(twin, path, args.video, settle_options=settle_options_from_scenario(sc),
                      scene=scene)


def _viewer(sc, gamma, segments) -> None:  # pragma: no cover - needs a display
    import mujoco.viewer

    from twin.sim import Twin, params_from_scenario

    kw = {} if segments is None else {"n_segments": segments}
    twin = Twin(sc.arm, params_from_scenario(sc, **kw), gamma)
    with mujoco.viewer.launch_passive(twin.model, twin.data) as v:
        while v.is_running():
            t0 = time.perf_counter()
            with v.lock():
                twin.step()  # reads the sliders' ctrl and writes its rest shape
            v.sync()
            time.sleep(max(0.0, 1 / 60 - (time.perf_counter() - t0)))


def _recording(args) -> CommandResult:
    from twin.commands.replay import open_run
    from twin.record.live import stream_recording

    run_ = open_run(args.source)
    video = None
    if args.video:  # one frame per logged state, the export's scene
        from twin.viz.video import recording_video

        v = recording_video(run_, args.video)
        video = {"path": v.path, "frames": v.frames, "settled": None}
        if not args.live:
            return CommandResult(
                data={"source": args.source, "kind": "recording", "live": None,
                      "video": video},
                text=f"twin view {args.source}: video {v.path} ({v.frames} frames)")
    from twin.record.schemas import TOPIC_SCHEMAS

    live = start_live(args, "view", topics=[t for t in TOPIC_SCHEMAS  # the recording's only
                                            if t in run_.recording.channels])
    try:
        n = stream_recording(run_.recording, live, speed=args.speed)
        held = _hold(live, args.hold)
    finally:
        live.stop()
    data = {"source": args.source, "kind": "recording", "messages": n, "live": live.url,
            "held_s": held, "video": video}
    return CommandResult(data=data, text=f"twin view {args.source}: streamed {n} messages on "
                                         f"{live.url}")
