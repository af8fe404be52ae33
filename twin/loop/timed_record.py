"""A timed play in the run's recording (docs/physics.md Sec. 11.1; docs/formats.md): the
activation trajectory, the twin's response and the deviation over time, on channels of their own
after the run's quasi-static part, and its bitwise replay.

Channels (JSON; every field plots in Foxglove's Plot panel, e.g. ``/timed/response.deviation``):

* ``/timed/trajectory``: per step ``t`` (s from the start of the play), ``gamma`` (the
  activation), ``commanded`` and ``expected`` (the path parameters ``v``, ``p``),
  ``expected_tip``;
* ``/timed/response``: per step ``t``, ``tip``, ``tip_speed``, ``deviation`` (``|tip -
  expected_tip| / L``), ``contacts``.

The log time of step ``k`` is the end of the quasi-static run plus ``k h``. Floats are written
by Python's ``repr`` (exact), so :func:`replay_timed_play` rebuilds the trajectory bit for bit,
plays it again and compares every tip.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.loop.trajectory import Mode, Trajectory, play
from twin.record.metadata import time_ns

TRAJECTORY_TOPIC = "/timed/trajectory"
RESPONSE_TOPIC = "/timed/response"


def record_timed_play(logger, timed) -> None:
    """Write ``timed`` (a :class:`twin.loop.dynamic.TimedPlay` with its trajectory and
    response) to the run's recording (``logger`` a :class:`twin.record.run_log.RunLogger`)."""
    traj, resp = timed.trajectory, timed.response
    if traj is None or resp is None:
        return
    rec, t0 = logger.recorder, logger.time_ns()
    rec.channel(TRAJECTORY_TOPIC, "twin.TimedTrajectory")
    rec.channel(RESPONSE_TOPIC, "twin.TimedResponse")
    L = logger.twin.arm.length
    dev = np.linalg.norm(resp.tips - traj.expected_tips, axis=1) / L
    for k, t in enumerate(traj.times):
        stamp = t0 + time_ns(float(t))
        rec.write_plain(TRAJECTORY_TOPIC, {
            "t": float(t), "gamma": traj.activations[k].tolist(),
            "commanded": float(traj.commanded[k]), "expected": float(traj.expected[k]),
            "expected_tip": traj.expected_tips[k].tolist()}, stamp)
        rec.write_plain(RESPONSE_TOPIC, {
            "t": float(t), "tip": resp.tips[k].tolist(), "tip_speed": float(resp.tip_speed[k]),
            "deviation": float(dev[k]), "contacts": int(resp.contacts[k])}, stamp)
    logger.summary("twin.timed_trajectory", {
        "method": traj.method, "duration": traj.duration, "timestep": traj.timestep,
        "gammas": traj.gammas.tolist(), "waypoint_times": traj.waypoint_times.tolist(),
        "mode": traj.mode.to_dict() if traj.mode is not None else None,
        "within_bounds": traj.within_bounds})


@dataclass(frozen=True)
class TimedReplay:
    """What :func:`replay_timed_play` found: the recorded and replayed tips, bit for bit."""

    steps: int
    bitwise: bool  # every replayed tip has the recorded bits
    max_difference: float  # largest |replayed - recorded| tip distance

    def to_dict(self) -> dict:
        return {"steps": self.steps, "bitwise": self.bitwise,
                "max_difference": self.max_difference}


def recorded_trajectory(run) -> tuple[Trajectory, np.ndarray]:
    """The :class:`Trajectory` and the response's tips ``(n + 1, 3)`` of a recording
    (``run`` from :func:`twin.record.reader.open_recording`)."""
    import json

    md = dict(run.metadata["twin.timed_trajectory"])  # strings as written, the rest JSON
    md = {k: v if k == "method" else json.loads(v) for k, v in md.items()}
    traj_msgs = [m for _, m in _messages(run, TRAJECTORY_TOPIC)]
    resp_msgs = [m for _, m in _messages(run, RESPONSE_TOPIC)]
    if not traj_msgs or len(traj_msgs) != len(resp_msgs):
        raise ValueError("the recording has no complete timed play")
    mode = md["mode"]
    traj = Trajectory(
        times=np.array([m["t"] for m in traj_msgs]),
        activations=np.array([m["gamma"] for m in traj_msgs]),
        expected_tips=np.array([m["expected_tip"] for m in traj_msgs]),
        commanded=np.array([m["commanded"] for m in traj_msgs]),
        expected=np.array([m["expected"] for m in traj_msgs]),
        waypoint_times=np.array(md["waypoint_times"]), gammas=np.array(md["gammas"]),
        duration=float(md["duration"]), timestep=float(md["timestep"]), method=md["method"],
        mode=None if mode is None else Mode(mode["omega"], mode["zeta"], mode["method"]),
        within_bounds=bool(md["within_bounds"]))
    return traj, np.array([m["tip"] for m in resp_msgs])


def _messages(run, topic):
    return [(m.log_time_ns, m.data) for m in run.messages([topic])]


def replay_timed_play(run, arm, params, settle_kw: dict | None = None) -> TimedReplay:
    """Play the recorded trajectory again on the twin of ``arm, params`` (the scenario's) and
    compare its tips with the recorded ones, bit for bit."""
    traj, tips = recorded_trajectory(run)
    again = play(arm, params, traj, settle_kw=settle_kw).tips
    diff = float(np.max(np.linalg.norm(again - tips, axis=1)))
    return TimedReplay(steps=len(tips) - 1, bitwise=bool(np.array_equal(again, tips)),
                       max_difference=diff)


__all__ = ["RESPONSE_TOPIC", "TRAJECTORY_TOPIC", "TimedReplay", "record_timed_play",
           "recorded_trajectory", "replay_timed_play"]
