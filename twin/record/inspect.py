"""Summarise a recording: a twin run's channels, duration, activations, settle metrics and
logs (:func:`inspect_run`), or a closed-loop run's commands, measurements, estimates and
verdict (:func:`inspect_control_run`, ``twin control``, docs/control.md)."""

from __future__ import annotations

from typing import Any

from twin.record.replay import RunRecording, topic_messages

_LEVELS = {0: "unknown", 1: "debug", 2: "info", 3: "warning", 4: "error", 5: "fatal"}


def _channels(rec) -> dict[str, dict]:
    return {t: {"schema": c.schema_name, "messages": c.message_count,
                "first_time_ns": c.first_time_ns, "last_time_ns": c.last_time_ns}
            for t, c in sorted(rec.channels.items())}


def _log_levels(logs) -> dict[str, int]:
    levels: dict[str, int] = {}
    for m in logs:
        key = _LEVELS.get(m.get("level"), str(m.get("level")))
        levels[key] = levels.get(key, 0) + 1
    return levels


def inspect_run(run: RunRecording) -> dict[str, Any]:
    """A JSON-able summary: channels, duration, activations, settle metrics, logs, outcome."""
    rec = run.recording
    start, end = rec.start_time_ns, rec.end_time_ns
    acts = topic_messages(rec, "/twin/activation")
    waypoints: list[dict[str, Any]] = []
    for _t, a in acts:
        if not waypoints or a["gamma"] != waypoints[-1]["gamma"] or a["s"] != waypoints[-1]["s"]:
            waypoints.append({"s": a["s"], "gamma": a["gamma"]})
    settle = [dict(m, log_time_ns=t) for t, m in topic_messages(rec, "/twin/settle")]
    contacts = [m for _t, m in topic_messages(rec, "/twin/contacts")]
    logs = [m for _t, m in topic_messages(rec, "/log")]
    levels = _log_levels(logs)
    md = rec.metadata
    return {
        "path": rec.path, "complete": rec.complete, "problem": rec.problem,
        "command": run.command, "arm": run.arm.name,
        "scenario": md.get("twin.scenario", {}).get("name"),
        "versions": run.versions, "outcome": run.outcome,
        "segments": run.params.n_segments, "record_every": run.record_every,
        "message_count": rec.message_count,
        "channels": _channels(rec),
        "start_time_ns": start, "end_time_ns": end,
        # Simulated span of the log in the arm's time unit; "duration_s" is the same number
        # under its format-1 name, kept because JSON keys are a contract.
        "sim_duration": None if start is None else (end - start) / 1e9,
        "duration_s": None if start is None else (end - start) / 1e9,
        "steps": int(run.outcome["steps"]) if "steps" in run.outcome else max(
            0, len(acts) - len(waypoints)),
        "activations": waypoints,
        "settle": settle,
        "max_contacts": max((c["count"] for c in contacts), default=0),
        "max_penetration": max((c["max_penetration"] for c in contacts), default=0.0),
        "logs": levels,
        "errors": [m["message"] for m in logs if m.get("level", 0) >= 4],
        "attachments": [{"name": a.name, "media_type": a.media_type, "bytes": len(a.data)}
                        for a in rec.attachments],
        "metadata": sorted(md),
    }


def inspect_control_run(run) -> dict[str, Any]:
    """A JSON-able summary of a closed-loop run (a
    :class:`twin.record.control_log.ControlRun`): its settings and plan, one row per
    measurement (command, predicted and measured tip, goal error / L, cut-backs, estimates),
    the estimates' first and last values, and the recorded verdict, checked against the
    recorded errors (``verdict_checked``: the last measured error is within the recorded
    threshold exactly when the run says met; ``None`` when the run has no verdict, e.g. it was
    cut short)."""
    import json

    rec = run.recording
    md = run.metadata
    rows = []
    for k, (c, m) in enumerate(zip(run.command_messages, run.measurement_messages,
                                   strict=False)):
        rows.append({"seq": m["seq"], "gamma": c["gamma"], "predicted_tip": c["predicted_tip"],
                     "tip": m["tip"], "markers": len(m["markers"]), "t": m["t"],
                     "settled": m["settled"], "error": m["error"],
                     "cut_backs": c["cut_backs"], "certified": c["certified"],
                     "estimates": run.estimates[k] if k < len(run.estimates) else {}})
    names = list(run.estimates[0]) if run.estimates else []
    estimates = {n: {"first": run.estimates[0][n], "last": run.estimates[-1][n]}
                 for n in names}
    res = run.result
    verdict = checked = None
    if res is not None:
        verdict = "met" if res["goal_met"] else "not_met"
        thr = res.get("met_threshold")
        if thr is not None:
            met_by_errors = bool(rows) and rows[-1]["error"] <= thr
            checked = met_by_errors == bool(res["goal_met"])
    logs = [msg.data for msg in rec.messages(["/log"])]
    play = None
    if run.play is not None:  # a trajectory play: every control period is a measurement
        track = [m for m in run.measurement_messages if m.get("phase") == "track"]
        devs = [m["deviation"] for m in track if "deviation" in m]
        play = {"settings": run.play, "periods": len(run.measurement_messages),
                "track_periods": len(track), "max_deviation": max(devs) if devs else None,
                "end_error": track[-1]["error"] if track else None}
    return {
        "path": run.path, "kind": "control", "complete": rec.complete, "problem": rec.problem,
        "scenario": md.get("name"), "plant": md.get("plant", ""),
        "command": md.get("command", ""),
        "versions": json.loads(md["versions"]) if "versions" in md else {},
        "settings": run.settings, "planned": run.planned.tolist(),
        "tolerance": json.loads(md["tolerance"]) if "tolerance" in md else None,
        "markers": json.loads(md["markers"]) if "markers" in md else [],
        "message_count": rec.message_count, "channels": _channels(rec),
        "commands": len(run.commands), "measurements": len(run.measurements),
        "estimate_messages": len(run.estimates),
        "history": rows,
        # a play's first period is no open-loop answer: its errors are under "play"
        "open_loop_error": rows[0]["error"] if rows and play is None else None,
        "play": play,
        "error": rows[-1]["error"] if rows else None,
        "estimates": estimates,
        "verdict": verdict, "goal_met": None if res is None else bool(res["goal_met"]),
        "cause": None if res is None else res.get("cause", ""),
        "met_threshold": None if res is None else res.get("met_threshold"),
        "verdict_checked": checked,
        "logs": _log_levels(logs),
        "errors": [m["message"] for m in logs if m.get("level", 0) >= 4],
        "metadata": sorted(rec.metadata),
    }


__all__ = ["inspect_control_run", "inspect_run"]
