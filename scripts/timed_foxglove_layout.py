"""Write docs/foxglove/timed_layout.json, the Foxglove layout for timed plays: `twin validate
--duration T [--feedforward]` recordings (`/timed/trajectory`, `/timed/response`) and `twin
control --trajectory` recordings (`/timed/trajectory`, and every control period on
`/control/command` and `/control/measurement`), with the Foxglove SDK's own layout model
(`foxglove.layouts`, layout format version 1; `pip install 'twin[live]'` installs the SDK).

    python scripts/timed_foxglove_layout.py [OUT.json] [--activations M]

Panels (x axis: the log time, the play's clock in the arm's time unit, after the quasi-static
run's in a validate recording): the deviation over time (`/timed/response.deviation`, the
twin's tip from the expected pose / L; a control play's `/control/measurement.deviation` and
its goal error); the commanded against the expected path parameter (`/timed/trajectory.
commanded`, `.expected`: the feedforward's command runs ahead of the pose and comes back); the
activations (`/timed/trajectory.gamma[i]`, and a control play's commands
`/control/command.gamma[i]`, the trajectory's plus the loop's correction), for the first M
(default 6, the shipped SI arms' largest count; a recording with fewer leaves the rest empty);
the tip, twin against expected (x, y, z); the tip speed; the `/log`.
tests/record/test_timed_layout.py regenerates the file and checks every topic and field it
names against the schemas and recordings.
"""

from __future__ import annotations

import sys
from pathlib import Path

OUT = Path(__file__).resolve().parents[1] / "docs" / "foxglove" / "timed_layout.json"
X_LABEL = "time (log time, s)"
ACTIVATIONS = 6
COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b")


def build(activations: int = ACTIVATIONS):
    """The layout (a :class:`foxglove.layouts.Layout`)."""
    import foxglove.layouts as fl

    def plot(title, series, y_label):
        return fl.PlotPanel(title=title, config=fl.PlotConfig(
            paths=series, x_axis_val="timestamp", x_axis_label=X_LABEL,
            y_axis_label=y_label, show_legend=True, legend_display="top"))

    def colour(i):
        return COLOURS[i % len(COLOURS)]

    deviation = plot("deviation from the expected pose / L over time", [
        fl.PlotSeries(value="/timed/response.deviation", label="twin (validate)",
                      color="#ff8000"),
        fl.PlotSeries(value="/control/measurement.deviation", label="plant (control play)",
                      color="#1f77b4"),
        fl.PlotSeries(value="/control/measurement.error", label="plant goal error / L",
                      color="#2ca02c", line_style="dashed")], "deviation / L")
    parameter = plot("path parameter: commanded v against expected p", [
        fl.PlotSeries(value="/timed/trajectory.commanded", label="commanded v",
                      color="#d62728"),
        fl.PlotSeries(value="/timed/trajectory.expected", label="expected p", color="#1f77b4",
                      line_style="dashed")], "waypoint index")
    acts = plot("activations: trajectory (solid), control commands (dashed)", [
        fl.PlotSeries(value=f"/{topic}.gamma[{i}]", label=f"{what} gamma[{i}]",
                      color=colour(i), line_style=style)
        for i in range(activations)
        for topic, what, style in (("timed/trajectory", "trajectory", "solid"),
                                   ("control/command", "command", "dashed"))], "activation")
    tip = plot("tip: twin (solid) against expected (dashed)", [
        fl.PlotSeries(value=f"/timed/{topic}.{field}[{j}]", label=f"{what} {axis}",
                      color=colour(j), line_style=style)
        for j, axis in enumerate("xyz")
        for topic, field, what, style in (("response", "tip", "twin", "solid"),
                                          ("trajectory", "expected_tip", "expected",
                                           "dashed"))], "tip position")
    speed = plot("tip speed", [fl.PlotSeries(value="/timed/response.tip_speed",
                                             label="twin tip speed", color="#9467bd")],
                 "speed (length / time)")
    log = fl.LogPanel(title="log", config=fl.LogConfig(topic_to_render="/log"))
    left = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=2, content=deviation), fl.SplitItem(content=parameter),
        fl.SplitItem(content=log)])
    right = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=2, content=acts), fl.SplitItem(content=tip),
        fl.SplitItem(content=speed)])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=1, content=left), fl.SplitItem(proportion=1, content=right)]))


def text(activations: int = ACTIVATIONS) -> str:
    """The file's text: the SDK's JSON, indented for review, with a final newline."""
    import json

    return json.dumps(json.loads(build(activations).to_json()), indent=2) + "\n"


def main(argv) -> int:
    import argparse

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", nargs="?", default=str(OUT))
    p.add_argument("--activations", type=int, default=ACTIVATIONS)
    a = p.parse_args(argv)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text(a.activations))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
