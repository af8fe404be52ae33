"""Design files and sweeps: names are checked, the grid and Sobol layouts, the scores are
the reach and solver results of each design's arm, and a rerun reads finished designs back."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twin.analysis.reach import reach_cloud, workspace_metrics
from twin.analysis.sweep import REACH_COLUMNS, design_points, sweep, write_table
from twin.batch import ChunkStore
from twin.errors import SpecError
from twin.spec.design import load_design

ROOT = Path(__file__).resolve().parents[2]
ARM = ROOT / "models" / "arms" / "fig3c.toml"
GOAL = ROOT / "models" / "scenarios" / "fig2b.toml"


def _design(tmp_path, body: str, arm=ARM) -> Path:
    p = tmp_path / "design.toml"
    p.write_text(f'arm = "{arm}"\n' + body)
    return p


GRID = ('[[parameters]]\nname = "helix_angle[1]"\nrange = [0.0, 0.6]\npoints = 3\n'
        '[[parameters]]\nname = "sectors.count[0]"\nvalues = [3, 4]\n[reach]\nsamples = 128\n')


@pytest.mark.parametrize("name,fragment", [
    ("helix_angel[1]", "unknown parameter 'helix_angel[1]'"),
    ("helix_angle[2]", "ring 2 out of range"),
    ("sectors.count", "unknown parameter"),
])
def test_unknown_names_are_one_line_errors(tmp_path, name, fragment):
    p = _design(tmp_path, f'[[parameters]]\nname = "{name}"\nrange = [0.1, 0.2]\npoints = 2\n'
                '[reach]\n')
    with pytest.raises(SpecError, match="parameters") as e:
        load_design(p)
    assert fragment in str(e.value) and "\n" not in str(e.value)


def test_ranges_are_checked(tmp_path):
    p = _design(tmp_path, '[[parameters]]\nname = "helix_angle[0]"\nrange = [0.0, 2.0]\n'
                'points = 2\n[reach]\n')
    with pytest.raises(SpecError, match="outside its range"):
        load_design(p)


def test_grid_and_sobol_layouts(tmp_path):
    d = load_design(_design(tmp_path, GRID))
    pts = design_points(d)
    # every combination, the first parameter slowest
    assert pts.tolist() == [[0.0, 3], [0.0, 4], [0.3, 3], [0.3, 4], [0.6, 3], [0.6, 4]]
    s = _design(tmp_path, '[sample]\nmethod = "sobol"\ncount = 8\nseed = 1\n[[parameters]]\n'
                'name = "young[1]"\nrange = [0.5, 2.0]\n[[parameters]]\nname = "length"\n'
                'range = [5.0, 10.0]\n[reach]\n')
    a, b = design_points(load_design(s)), design_points(load_design(s))
    assert np.array_equal(a, b)  # seeded
    assert np.all((a[:, 0] >= 0.5) & (a[:, 0] <= 2.0) & (a[:, 1] >= 5.0) & (a[:, 1] <= 10.0))
    # a scrambled Sobol set of 8 points has one point in each eighth of every axis
    assert sorted(np.floor((a[:, 0] - 0.5) / 1.5 * 8).astype(int)) == list(range(8))


def test_scores_are_each_designs_reach_and_goal(tmp_path, arms):
    p = _design(tmp_path, '[[parameters]]\nname = "helix_angle[0]"\nvalues = [0.0, '
                '0.39269908169872414]\n[reach]\nsamples = 256\nvoxel = 0.5\n[[goals]]\n'
                f'scenario = "{GOAL}"\nstarts = 4\n', arm=ROOT / "models" / "arms" / "fig2b.toml")
    res = sweep(load_design(p))
    # design 1 is fig2b itself (alpha2 = pi/8): its row is twin reach's metrics and the
    # Fig. 2(b) goal is reached (the paper's result)
    m = workspace_metrics(reach_cloud(arms["fig2b"], 256), arms["fig2b"], voxel=0.5)
    row = dict(zip(res.header, res.table()[1], strict=True))
    for c in REACH_COLUMNS:
        assert row[c] == pytest.approx(m[c], rel=1e-12)
    assert row["goal0_reached"] == 1.0 and row["goal0_error"] < 1e-3
    # the uniaxial arm (alpha2 = 0) cannot twist out of its bending plane: its tips lie
    # in the planes of the sectors, so its cloud has fewer voxels than the helical arm's
    assert res.column("volume")[0] < res.column("volume")[1]


def test_interrupted_sweep_resumes_without_recomputing(tmp_path, monkeypatch):
    import twin.analysis.sweep as sw

    d = load_design(_design(tmp_path, GRID))
    calls = []
    real = sw.evaluate_design

    def counted(*args):
        calls.append(args[0].name)
        return real(*args)

    monkeypatch.setattr(sw, "evaluate_design", counted)
    store = ChunkStore(tmp_path / "chunks")

    def stop_after(done, total):
        if done == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweep(d, store=store, progress=stop_after)
    assert len(calls) == 4
    calls.clear()
    res = sweep(d, store=ChunkStore(tmp_path / "chunks"))
    assert len(calls) == 2 and res.computed == 2  # only the two missing designs
    ref = sw.sweep(d)
    assert np.array_equal(res.scores, ref.scores)
    out = write_table(res, tmp_path / "t.csv")
    back = np.loadtxt(out, delimiter=",", skiprows=1)
    assert np.allclose(back, res.table(), rtol=1e-9, atol=0)  # %.10g round trip


def test_cli_sweep_json_and_figure(tmp_path):
    p = _design(tmp_path, GRID)
    run = subprocess.run([sys.executable, "-m", "twin", "sweep", str(p), "--json", "--quiet",
                          "--out", str(tmp_path / "s.csv")], capture_output=True, text=True,
                         cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    data = json.loads(run.stdout)
    assert data["designs"] == 6 and Path(data["table"]).is_file()
    assert Path(data["plot"]).stat().st_size > 0 and data["computed"] == 6
    bad = subprocess.run([sys.executable, "-m", "twin", "sweep", str(p), "--out",
                          str(tmp_path / "s.txt")], capture_output=True, text=True)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1


def test_gravity_number_scales_the_loads_to_that_number(tmp_path, arms):
    """``gravity_number`` is a load parameter: each design's goal and reach loads have exactly
    that G of its arm (both ways of getting there), and the arm itself is unchanged."""
    import dataclasses

    from twin.analysis.sweep import gravity_loads, sweep_chunks
    from twin.model.rod import gravity_number
    from twin.spec.loads import Loads

    arm = arms["fig2b"]
    base = Loads(gravity=(-4e-5, 0.0, 0.0), density=1.0, tip_mass=0.01, fluid_density=0.3)
    for G in (0.5, 7.84, 30.0):
        scaled = gravity_loads(arm, G, base)  # gravity scaled, the rest kept
        assert gravity_number(arm, scaled) == pytest.approx(G, rel=1e-12)
        assert dataclasses.replace(scaled, gravity=base.gravity) == base
        assert np.allclose(np.cross(scaled.gravity, base.gravity), 0.0)
        fresh = gravity_loads(arm, G)  # from no gravity: |g| = 1 along -y
        assert gravity_number(arm, fresh) == pytest.approx(G, rel=1e-12)
    goal = ROOT / "models" / "designs" / "fig2b_goals" / "goal1.toml"
    p = _design(tmp_path, '[[parameters]]\nname = "gravity_number"\nvalues = [0.5, 16.0]\n'
                f'[reach]\nsamples = 8\n[[goals]]\nscenario = "{goal}"\nunder_loads = true\n',
                arm=ROOT / "models" / "arms" / "fig2b.toml")
    d = load_design(p)
    points, chunks = sweep_chunks(d)
    for G, (a, _, loads, goals) in zip(points[:, 0], chunks, strict=True):
        assert a.rings == arm.rings
        assert gravity_number(a, loads) == pytest.approx(G, rel=1e-12)
        assert gravity_number(a, goals[0][0].loads) == pytest.approx(G, rel=1e-12)
    res = sweep(d)
    reached, err = res.column("goal0_reached"), res.column("goal0_error")
    # the light arm reaches the goal on the loaded statics; sixteen times heavier it cannot
    assert list(reached) == [1.0, 0.0] and err[0] < 1e-6 < 1e-3 < err[1]
    bad = _design(tmp_path, '[[parameters]]\nname = "gravity_number"\nrange = [-1.0, 2.0]\n'
                  'points = 2\n[reach]\n')
    with pytest.raises(SpecError, match="outside its range"):
        load_design(bad)


def test_parquet_table_is_the_csv(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    res = sweep(load_design(_design(tmp_path, GRID)))
    csv = np.loadtxt(write_table(res, tmp_path / "t.csv"), delimiter=",", skiprows=1)
    t = pq.read_table(write_table(res, tmp_path / "t.parquet"))
    assert t.column_names == list(res.header)
    assert t.column("design").type == "int64"
    back = np.column_stack([t.column(h).to_numpy().astype(float) for h in res.header])
    assert np.array_equal(back, res.table())  # exact: Parquet keeps the doubles
    assert np.allclose(back, csv, rtol=1e-9, atol=0)  # the CSV's %.10g


def test_cli_progress_shows_completed_chunks_and_an_estimate(tmp_path, monkeypatch, capsys):
    """``--quiet`` off: the sweep and the Monte Carlo CLIs print done/total and the time left
    as chunks complete (the reporting delays set to zero so a small run shows them)."""
    import re

    import twin.commands._work as work
    from twin.cli import main

    monkeypatch.setattr(work, "QUIET_S", 0.0)
    monkeypatch.setattr(work, "EVERY_S", 0.0)
    assert main(["sweep", str(_design(tmp_path, GRID)), "--out", str(tmp_path / "s.csv"),
                 "--no-plot"]) == 0
    lines = re.findall(r"(\d+)/6 designs \(\d+%\)[^\n]*", capsys.readouterr().err)
    done = [int(k) for k in lines]
    # the estimate's probes (designs 0, 3 and 5) are computed first and read back: the count
    # starts there and goes up one design at a time to the end
    assert done == list(range(done[0], 7)) and done[0] <= 3
    mc = ROOT / "models" / "scenarios" / "default_monte_carlo.toml"
    code = main(["validate", str(mc), "--monte-carlo", "16", "--in-twin", "--segments", "8"])
    err = capsys.readouterr().err
    assert code in (0, 1)
    done = [int(k) for k in re.findall(r"(\d+)/16 samples", err)]
    assert done == sorted(done) and done[-1] == 16 and len(done) >= 2
    assert "left" in err

