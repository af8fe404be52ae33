"""Summarise a twin run recording: channels, duration, activations, settle metrics, logs."""

from __future__ import annotations

from typing import Any

from twin.record.replay import RunRecording, topic_messages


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
    levels: dict[str, int] = {}
    names = {0: "unknown", 1: "debug", 2: "info", 3: "warning", 4: "error", 5: "fatal"}
    for m in logs:
        key = names.get(m.get("level"), str(m.get("level")))
        levels[key] = levels.get(key, 0) + 1
    md = rec.metadata
    return {
        "path": rec.path, "complete": rec.complete, "problem": rec.problem,
        "command": run.command, "arm": run.arm.name,
        "scenario": md.get("twin.scenario", {}).get("name"),
        "versions": run.versions, "outcome": run.outcome,
        "segments": run.params.n_segments, "record_every": run.record_every,
        "message_count": rec.message_count,
        "channels": {t: {"schema": c.schema_name, "messages": c.message_count,
                         "first_time_ns": c.first_time_ns, "last_time_ns": c.last_time_ns}
                     for t, c in sorted(rec.channels.items())},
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


__all__ = ["inspect_run"]
