"""Export a twin run recording as CSV files (docs/formats.md)."""

from __future__ import annotations

import csv
import os
from pathlib import Path

from twin.record.errors import EmptyRecording
from twin.record.replay import RunRecording, topic_messages

CENTERLINE_TOPICS = ("/twin/centerline", "/model/centerline", "/statics/centerline")


def export_csv(run: RunRecording, directory: str | os.PathLike) -> list[str]:
    """Write ``twin_centerline.csv``, ``model_centerline.csv``, ``statics_centerline.csv``
    (long format: log_time_ns, sim_time, point, x, y, z) and ``activation.csv`` (log_time_ns,
    sim_time, s, gamma0, ...) for the topics present; ``sim_time`` is the simulated time in the
    arm's time unit (the log time over 1e9). Returns the paths written.

    Raises:
        EmptyRecording: none of these topics has a message; nothing is written (not even the
            directory).
    """
    tables = {topic: topic_messages(run.recording, topic) for topic in CENTERLINE_TOPICS}
    tables = {topic: msgs for topic, msgs in tables.items() if msgs}
    acts = topic_messages(run.recording, "/twin/activation")
    if not tables and not acts:  # checked before creating anything: an empty export is no export
        raise EmptyRecording(f"{run.path}: nothing to export as CSV: no centerline or "
                             "/twin/activation messages")
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for topic, msgs in tables.items():
        path = out / (topic.strip("/").replace("/", "_") + ".csv")
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["log_time_ns", "sim_time", "point", "x", "y", "z"])
            for t, m in msgs:
                for i, pt in enumerate(m["points"]):
                    w.writerow([t, repr(t / 1e9), i, repr(pt["x"]), repr(pt["y"]),
                                repr(pt["z"])])
        written.append(str(path))
    if acts:
        path = out / "activation.csv"
        n = len(acts[0][1]["gamma"])
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["log_time_ns", "sim_time", "s", *(f"gamma{i}" for i in range(n))])
            for t, a in acts:
                w.writerow([t, repr(t / 1e9), repr(a["s"]), *(repr(g) for g in a["gamma"])])
        written.append(str(path))
    return written


__all__ = ["CENTERLINE_TOPICS", "export_csv"]
