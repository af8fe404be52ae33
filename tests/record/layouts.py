"""What the Foxglove layout tests share (tests/record/test_control_layout.py,
test_timed_layout.py): walking a layout's panels and plot series, and regenerating a layout with
the script in scripts/ that writes it."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def load_layout(path: Path) -> dict:
    return json.loads(path.read_text())


def panels(node):
    """Every panel of a layout's ``content`` tree (splits and tabs walked)."""
    if node.get("type") == "panel":
        yield node
    for item in node.get("items", []) + node.get("tabs", []):
        yield from panels(item["content"])


def plot_series(layout: dict):
    """The message paths every Plot panel of ``layout`` plots."""
    for p in panels(layout["content"]):
        if p["panelType"] == "Plot":
            yield from p["config"]["paths"]


def script_text(name: str) -> str:
    """The layout text ``scripts/NAME.py`` writes (its ``text()``, with the Foxglove SDK)."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    return script.text()
