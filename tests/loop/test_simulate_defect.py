"""``twin simulate`` with ``[twin] defect_correction = true`` (issue 24, finding 8;
twin/sim/defect.py, docs/twin.md "Heavy arms"): a heavy arm (gravity number 20 and 50, sideways,
N = 40) is 2.7 / 4.8e-4 L from the exact statics uncorrected, within 1e-4 L corrected (the
correction's residual, 1e-9 L), with the uncorrected number still in the JSON; a recorded
corrected run replays bitwise; a host model is refused before any work."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from twin.cli import main
from twin.model.rod import loads_for_gravity_number
from twin.record.replay import load_run
from twin.sim.defect import TOL
from twin.spec.arm import load_arm

ROOT = Path(__file__).resolve().parents[2]
ARM = ROOT / "models" / "arms" / "fig2b.toml"
GAMMA = "--gamma=-1,-0.5,-2"


def scenario(tmp_path, G: float, correct: bool, host: str = "") -> Path:
    """Fig. 2(b)'s scenario at gravity number ``G`` sideways, N = 40."""
    loads = loads_for_gravity_number(load_arm(ARM), G, (0.0, -1.0, 0.0))
    host_keys = f'host = "{host}"\nmount = "arm_mount"\n' if host else ""
    path = tmp_path / f"heavy_{G:g}_{int(correct)}.toml"
    path.write_text(
        f'name = "heavy"\narm = "{ARM.as_posix()}"\n'
        '[objective]\ntype = "endpoint"\ntarget = [3.0, 3.0, 3.0]\n'
        '[constraints]\ngamma_min = -8.0\ngamma_max = 0.0\n'
        f'[loads]\ngravity = [0.0, -1.0, 0.0]\ndensity = {loads.density!r}\n'
        f'[twin]\nsegments = 40\ndefect_correction = {str(correct).lower()}\n{host_keys}')
    return path


def run(capsys, *argv) -> tuple[int, dict]:
    code = main([*argv, "--json"])
    out = capsys.readouterr().out
    return code, (json.loads(out) if out.strip() else {})


@pytest.mark.parametrize("G", [20.0, 50.0])
def test_corrected_heavy_arm_meets_the_target(tmp_path, capsys, G):
    """Uncorrected > 2e-4 L (2.72e-4 / 4.77e-4 L measured, docs/twin.md's table); corrected
    <= 1e-4 L (the residual, ~1e-9 L); the JSON's uncorrected number is the uncorrected run's
    (the correction's first step is that chain's equilibrium: the same rest to the settle's
    tolerance, 1e-6 L a step)."""
    code, plain = run(capsys, "simulate", str(scenario(tmp_path, G, False)), GAMMA,
                      "--no-record")
    assert code == 0 and plain["verdict"] == "settled", plain
    assert plain["defect_correction"] is None
    assert plain["twin_vs_statics_over_L"] > 2e-4
    code, corr = run(capsys, "simulate", str(scenario(tmp_path, G, True)), GAMMA, "--no-record")
    assert code == 0 and corr["verdict"] == "settled", corr
    assert set(plain) <= set(corr)  # every key kept
    dc = corr["defect_correction"]
    assert corr["twin_vs_statics_over_L"] <= 1e-4
    assert dc["residual_over_L"] <= TOL and 1 <= dc["steps"] <= 60
    assert corr["twin_vs_statics_over_L"] <= 2 * TOL + 1e-6 * 10
    assert dc["uncorrected_twin_vs_statics_over_L"] == pytest.approx(
        plain["twin_vs_statics_over_L"], abs=1e-6)


def test_corrected_run_replays_bitwise(tmp_path, capsys):
    """The replay rebuilds the corrected rest from the recorded params and gamma (the reset
    record says it was corrected) and steps the same states, bitwise."""
    rec = tmp_path / "run.mcap"
    code, out = run(capsys, "simulate", str(scenario(tmp_path, 20.0, True)), GAMMA,
                    "--record", str(rec), "--record-every", "1")
    assert code == 0 and out["defect_correction"] is not None
    r = load_run(rec)
    assert r.params.defect_correction is True and r.corrected == (True,)
    code, rep = run(capsys, "replay", str(rec))
    assert code == 0, rep
    assert rep["verified"] is True and rep["bitwise"] is True
    assert rep["max_state_error"] == 0.0 and rep["states_compared"] == out["steps"] + 1


def test_hosted_twin_is_refused(tmp_path, capsys):
    host = (ROOT / "models" / "hosts" / "gantry.xml").as_posix()
    code = main(["simulate", str(scenario(tmp_path, 20.0, True, host)), GAMMA, "--no-record"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and "defect_correction" in err[0] and "host" in err[0]


def test_the_key_is_validated(tmp_path, capsys):
    path = scenario(tmp_path, 20.0, True)
    path.write_text(path.read_text().replace("defect_correction = true",
                                             'defect_correction = "yes"'))
    code = main(["simulate", str(path), GAMMA, "--no-record"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "defect_correction" in err[0]
