"""Export a recording as CSV files (docs/formats.md): a twin run's centerlines and activations
(:func:`export_csv`), a closed-loop run's history (:func:`export_control_csv`)."""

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


def control_history_rows(run) -> tuple[list[str], list[list]]:
    """Header and rows of ``control_history.csv``: one row per measurement of a closed-loop
    run (a :class:`twin.record.control_log.ControlRun`): ``seq``, the plant's time stamp
    ``t``, the measured goal ``error`` / L, the command ``gamma0..``, the model's predicted
    (commanded) tip and the measured one, ``cut_backs``, ``certified``, ``settled`` and the
    estimates after it by their plot names (``gain_0_1``). Floats as ``repr``: bit for bit."""
    cmds, meas = run.command_messages, run.measurement_messages
    n = len(cmds[0]["gamma"]) if cmds else 0
    names = list(run.estimates[0]) if run.estimates else []
    head = ["seq", "t", "error", *(f"gamma{i}" for i in range(n)),
            "predicted_x", "predicted_y", "predicted_z", "measured_x", "measured_y",
            "measured_z", "cut_backs", "certified", "settled", *names]
    rows = []
    for k, (c, m) in enumerate(zip(cmds, meas, strict=False)):
        est = run.estimates[k] if k < len(run.estimates) else {}
        rows.append([m["seq"], repr(m["t"]), repr(m["error"]), *(repr(g) for g in c["gamma"]),
                     *(repr(c["predicted_tip"][a]) for a in "xyz"),
                     *(repr(m["tip"][a]) for a in "xyz"), c["cut_backs"],
                     int(c["certified"]), int(m["settled"]),
                     *(repr(est[n]) if n in est else "" for n in names)])
    return head, rows


def export_control_csv(run, directory: str | os.PathLike) -> list[str]:
    """Write ``control_history.csv`` (:func:`control_history_rows`) and, when markers were
    measured, ``control_markers.csv`` (long format: seq, Z, x, y, z) for a closed-loop run.
    Returns the paths written.

    Raises:
        EmptyRecording: the run has no measurement (e.g. its plan was not certified, or it was
            cut before the first); nothing is written.
    """
    head, rows = control_history_rows(run)
    if not rows:
        raise EmptyRecording(f"{run.path}: nothing to export as CSV: the control run has no "
                             "measurement")
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "control_history.csv"
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(head)
        w.writerows(rows)
    written = [str(path)]
    meas = run.measurement_messages[:len(rows)]
    if any(m["markers"] for m in meas):
        path = out / "control_markers.csv"
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["seq", "Z", "x", "y", "z"])
            for m in meas:
                for p in m["markers"]:
                    w.writerow([m["seq"], *(repr(p[a]) for a in ("Z", "x", "y", "z"))])
        written.append(str(path))
    return written


__all__ = ["CENTERLINE_TOPICS", "control_history_rows", "export_control_csv", "export_csv"]
