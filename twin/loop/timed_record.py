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
METADATA = "twin.timed_trajectory"


def record_timed_play(logger, timed) -> None:
    """Write ``timed`` (a :class:`twin.loop.dynamic.TimedPlay` with its trajectory and
    response) to the run's recording (``logger`` a :class:`twin.record.run_log.RunLogger`)."""
    traj, resp = timed.trajectory, timed.response
    if traj is None or resp is None:
        return
    rec, t0 = logger.recorder, logger.time_ns()
    write_trajectory(rec, traj, t0)
    rec.channel(RESPONSE_TOPIC, "twin.TimedResponse")
    L = logger.twin.arm.length
    dev = np.linalg.norm(resp.tips - traj.expected_tips, axis=1) / L
    for k, t in enumerate(traj.times):
        rec.write_plain(RESPONSE_TOPIC, {
            "t": float(t), "tip": resp.tips[k].tolist(), "tip_speed": float(resp.tip_speed[k]),
            "deviation": float(dev[k]), "contacts": int(resp.contacts[k])},
            t0 + time_ns(float(t)))


def write_trajectory(rec, traj: Trajectory, t0: int) -> None:
    """``/timed/trajectory`` (every step of ``traj``, log time ``t0 + t``) and the metadata
    ``twin.timed_trajectory`` into the recorder ``rec`` (a
    :class:`twin.record.writer.Recorder`): what :func:`recorded_trajectory` rebuilds the
    trajectory from, bit for bit (a timed play of ``twin validate``, a play of ``twin
    control --trajectory``)."""
    from twin.record.metadata import encode_metadata

    rec.channel(TRAJECTORY_TOPIC, "twin.TimedTrajectory")
    for k, t in enumerate(traj.times):
        rec.write_plain(TRAJECTORY_TOPIC, {
            "t": float(t), "gamma": traj.activations[k].tolist(),
            "commanded": float(traj.commanded[k]), "expected": float(traj.expected[k]),
            "expected_tip": traj.expected_tips[k].tolist()}, t0 + time_ns(float(t)))
    md = {"method": traj.method, "duration": traj.duration, "timestep": traj.timestep,
          "gammas": traj.gammas.tolist(), "waypoint_times": traj.waypoint_times.tolist(),
          "mode": traj.mode.to_dict() if traj.mode is not None else None,
          "within_bounds": traj.within_bounds}
    rec.add_metadata(METADATA, {k: v if k == "method" else encode_metadata(v)
                                for k, v in md.items()})


@dataclass(frozen=True)
class TimedReplay:
    """What :func:`replay_timed_play` found: the recorded and replayed tips, bit for bit (or,
    under other versions of twin, MuJoCo or numpy, within a tolerance relative to
    ``max(1, |tip|)``, as :func:`twin.record.replay.replay` compares states)."""

    steps: int
    bitwise: bool  # every replayed tip has the recorded bits
    max_difference: float  # largest |replayed - recorded| tip distance
    verified: bool = True  # bitwise where required, else within the tolerance
    tolerance: float = 0.0  # the relative tolerance applied (0: bitwise required)

    def to_dict(self) -> dict:
        return {"steps": self.steps, "bitwise": self.bitwise,
                "max_difference": self.max_difference, "verified": self.verified,
                "tolerance": self.tolerance}


def read_trajectory(run) -> Trajectory:
    """The :class:`Trajectory` of a recording (``run`` from
    :func:`twin.record.reader.open_recording`: ``/timed/trajectory`` and its metadata, written
    by :func:`write_trajectory`), bit for bit."""
    import json

    if METADATA not in run.metadata:
        raise ValueError(f"the recording has no timed play ({METADATA} metadata)")
    md = dict(run.metadata[METADATA])  # strings as written, the rest JSON
    md = {k: v if k == "method" else json.loads(v) for k, v in md.items()}
    msgs = [m for _, m in _messages(run, TRAJECTORY_TOPIC)]
    if not msgs:
        raise ValueError(f"the recording has no {TRAJECTORY_TOPIC} messages")
    mode = md["mode"]
    return Trajectory(
        times=np.array([m["t"] for m in msgs]),
        activations=np.array([m["gamma"] for m in msgs]),
        expected_tips=np.array([m["expected_tip"] for m in msgs]),
        commanded=np.array([m["commanded"] for m in msgs]),
        expected=np.array([m["expected"] for m in msgs]),
        waypoint_times=np.array(md["waypoint_times"]), gammas=np.array(md["gammas"]),
        duration=float(md["duration"]), timestep=float(md["timestep"]), method=md["method"],
        mode=None if mode is None else Mode(mode["omega"], mode["zeta"], mode["method"]),
        within_bounds=bool(md["within_bounds"]))


def recorded_trajectory(run) -> tuple[Trajectory, np.ndarray]:
    """The :class:`Trajectory` and the response's tips ``(n + 1, 3)`` of a recording
    (``run`` from :func:`twin.record.reader.open_recording`)."""
    traj = read_trajectory(run)
    resp_msgs = [m for _, m in _messages(run, RESPONSE_TOPIC)]
    if len(traj.times) != len(resp_msgs):
        raise ValueError("the recording has no complete timed play")
    return traj, np.array([m["tip"] for m in resp_msgs])


def _messages(run, topic):
    return [(m.log_time_ns, m.data) for m in run.messages([topic])]


def replay_timed_play(run, arm, params, settle_kw: dict | None = None, *,
                      tolerance: float = 0.0) -> TimedReplay:
    """Play the recorded trajectory again on the twin of ``arm, params`` (the scenario's) and
    compare its tips with the recorded ones: bit for bit with ``tolerance`` 0 (the
    recording's versions), else every component within ``tolerance`` relative to
    ``max(1, |tip|)``."""
    traj, tips = recorded_trajectory(run)
    again = play(arm, params, traj, settle_kw=settle_kw).tips
    diff = float(np.max(np.linalg.norm(again - tips, axis=1)))
    same = bool(np.array_equal(again, tips))
    rel = float(np.max(np.abs(again - tips) / np.maximum(1.0, np.abs(tips))))
    return TimedReplay(steps=len(tips) - 1, bitwise=same, max_difference=diff,
                       verified=same if tolerance == 0 else bool(rel <= tolerance),
                       tolerance=float(tolerance))


__all__ = ["METADATA", "RESPONSE_TOPIC", "TRAJECTORY_TOPIC", "TimedReplay", "read_trajectory",
           "record_timed_play", "recorded_trajectory", "replay_timed_play", "write_trajectory"]
