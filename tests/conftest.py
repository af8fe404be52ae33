from pathlib import Path

import pytest

from twin.spec.arm import load_arm

ROOT = Path(__file__).resolve().parents[1]
ARMS = ROOT / "models" / "arms"


@pytest.fixture(scope="session")
def arms():
    """The paper's Fig. 2 and Fig. 3 arms by name (fig2a ... fig3d)."""
    return {p.stem: load_arm(p) for p in sorted(ARMS.glob("fig*.toml"))}


@pytest.fixture(autouse=True)
def _recordings_in_tmp(tmp_path, monkeypatch):
    """Commands record by default into recordings/; tests keep theirs out of the work tree."""
    monkeypatch.setenv("TWIN_RECORD_DIR", str(tmp_path / "recordings"))

