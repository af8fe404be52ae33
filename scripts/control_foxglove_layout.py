"""Write docs/foxglove/control_layout.json, the Foxglove layout for `twin control` recordings
(docs/control.md, "Recordings"), with the Foxglove SDK's own layout model (`foxglove.layouts`,
layout format version 1; `pip install 'twin[live]'` installs the SDK).

    python scripts/control_foxglove_layout.py [OUT.json]

Panels: a 3D scene of `/control/scene` (the target, the commanded and the measured tips and
markers of each measurement); a Plot of the measured goal error / L over the measurements; a
Plot of the tip, commanded (the model's prediction, `/control/command.predicted_tip`) against
measured (`/control/measurement.tip`); a Plot of every estimate over the measurements (one
series per `/control/estimate.estimates[]` entry, labelled by its `name`); the `/log`. A
control recording's log time is the measurement's number in seconds, so a timestamp x axis
counts measurements. tests/record/test_control_layout.py regenerates the file and checks every
topic and field it names against the control schemas.
"""

from __future__ import annotations

import sys
from pathlib import Path

OUT = Path(__file__).resolve().parents[1] / "docs" / "foxglove" / "control_layout.json"
X_LABEL = "measurement (log time, s)"


def build():
    """The layout (a :class:`foxglove.layouts.Layout`)."""
    import foxglove.layouts as fl

    def plot(title, series, y_label):
        return fl.PlotPanel(title=title, config=fl.PlotConfig(
            paths=series, x_axis_val="timestamp", x_axis_label=X_LABEL,
            y_axis_label=y_label, show_legend=True, legend_display="top"))

    error = plot("goal error / L over the measurements", [
        fl.PlotSeries(value="/control/measurement.error", label="measured goal error / L",
                      color="#ff8000")], "goal error / L")
    tip = plot("tip: commanded (model) against measured (plant)", [
        fl.PlotSeries(value=f"/control/{topic}.{field}.{axis}", label=f"{what} {axis}",
                      line_style=style)
        for axis in "xyz"
        for topic, field, what, style in (("measurement", "tip", "measured", "solid"),
                                          ("command", "predicted_tip", "commanded", "dashed"))],
        "tip position")
    estimates = plot("estimates over the measurements", [
        fl.PlotSeries(value="/control/estimate.estimates", label="estimates",
                      dynamic_label_field="name", dynamic_value_field="value")], "value")
    scene = fl.ThreeDeePanel(title="target (green), commanded (blue), measured (orange)",
                             config=fl.ThreeDeeConfig(follow_tf="world", topics={
                                 "/control/scene": fl.BaseRendererSceneUpdateTopicSettings(
                                     visible=True)}))
    log = fl.LogPanel(title="log", config=fl.LogConfig(topic_to_render="/log"))
    left = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=3, content=scene), fl.SplitItem(proportion=1, content=log)])
    right = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=error), fl.SplitItem(content=tip),
        fl.SplitItem(content=estimates)])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=1, content=left), fl.SplitItem(proportion=1, content=right)]))


def text() -> str:
    """The file's text: the SDK's JSON, indented for review, with a final newline."""
    import json

    return json.dumps(json.loads(build().to_json()), indent=2) + "\n"


def main(argv) -> int:
    out = Path(argv[0]) if argv else OUT
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text())
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
