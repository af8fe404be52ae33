"""Reachability clouds (twin/analysis/reach.py) and the reach / compare-arms commands."""

from __future__ import annotations

import json
import math
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from twin.analysis.reach import (
    Cloud,
    load_cloud,
    nonphysical_mask,
    reach_cloud,
    sample_activations,
    save_cloud,
    workspace_metrics,
)
from twin.cli import main
from twin.spec.loads import Loads

ROOT = Path(__file__).resolve().parents[2]
ARMS = ROOT / "models" / "arms"


def _same(a: Cloud, b: Cloud) -> None:
    for name in ("gamma", "tip", "tip_direction", "zeta_hat"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert (a.rejected, a.failed, a.requested) == (b.rejected, b.failed, b.requested)


@pytest.mark.parametrize("method", ["sobol", "uniform"])
def test_sampling_is_seeded_and_in_the_box(arms, method):
    arm = arms["fig3c"]
    g = sample_activations(arm, 1000, gamma_min=-8, gamma_max=0, method=method, seed=3)
    assert g.shape == (1000, 6)
    assert g.min() >= -8 and g.max() <= 0
    np.testing.assert_array_equal(g, sample_activations(arm, 1000, method=method, seed=3))
    assert not np.array_equal(g, sample_activations(arm, 1000, method=method, seed=4))


def test_same_seed_same_cloud_and_workers_do_not_matter(arms):
    for name in ("fig2b", "fig3c"):
        arm = arms[name]
        a = reach_cloud(arm, 3000, seed=1, chunk=500)
        _same(a, reach_cloud(arm, 3000, seed=1, chunk=500))
        with ProcessPoolExecutor(2) as ex:
            _same(a, reach_cloud(arm, 3000, seed=1, chunk=500, executor=ex))


def _delta0_closed(R1, R2, a, nu):
    """docs/physics.md Sec. 3, written out independently of twin.model.deltas."""
    if a == 0:
        return R2**2 - R1**2
    cot = 1 / math.tan(a)
    return ((1 + nu) * R2**2 * cot**2
            * math.log(R2**2 / math.cos(a) ** 2 / (R1**2 * math.tan(a) ** 2 + R2**2))
            + nu * (R1**2 - R2**2))


def test_rejection_count_matches_an_independent_count(arms):
    arm = arms["fig2b"]  # uniform E, filled: zeta_hat = 1 + a0 delta0 / (2 R0^2) (Eq. 3)
    ring = arm.rings[0]
    d0 = _delta0_closed(ring.inner_radius, ring.outer_radius, ring.helix_angle, ring.poisson)
    cloud = reach_cloud(arm, 4000, seed=2, chunk=700)
    g = sample_activations(arm, 4000, seed=2)
    a0 = ring.sectors.width / math.pi * g.sum(axis=1)
    zeta = 1 + a0 * d0 / (2 * arm.outer_radius**2)
    expected = int(np.sum(zeta <= 0))
    assert expected > 0  # the paper's box does contain non-physical activations
    assert cloud.rejected == expected == int(nonphysical_mask(arm, g).sum())
    assert cloud.count == 4000 - expected
    np.testing.assert_allclose(cloud.zeta_hat, zeta[zeta > 0], rtol=1e-12)
    np.testing.assert_array_equal(cloud.gamma, g[zeta > 0])


def test_uniaxial_reach_is_bounded_by_the_grown_length(arms):
    arm = arms["fig2a"]  # alpha2 = 0
    cloud = reach_cloud(arm, 4000, seed=0)
    dist = np.linalg.norm(cloud.tip, axis=1)
    assert np.all(dist <= cloud.zeta_hat * arm.length * (1 + 1e-12))
    np.testing.assert_allclose(np.linalg.norm(cloud.tip_direction, axis=1), 1, atol=1e-12)
    m = workspace_metrics(cloud, arm)
    assert m["max_distance"] <= arm.length
    assert m["voxel"] == pytest.approx(arm.length / 50)


def _synthetic(points: np.ndarray, L: float = 10.0) -> Cloud:
    n = len(points)
    return Cloud(arm="cube", gamma=np.zeros((n, 1)), tip=points, tip_direction=np.zeros((n, 3)),
                 zeta_hat=np.ones(n), rejected=0, requested=n, time_s=0.0, length=L)


def test_metrics_of_a_filled_cube():
    s, h = 2.0, 0.1
    rng = np.random.default_rng(0)
    pts = np.array([0.03, -1.01, 0.57]) + s * rng.random((200_000, 3))
    m = workspace_metrics(_synthetic(pts), voxel=h)
    # a dense cube of side s touches ceil(s/h) or ceil(s/h) + 1 voxels per axis
    assert s**3 - 1e-9 <= m["volume"] <= (s + h) ** 3
    assert m["voxel"] == h
    assert m["ball_fraction"] == pytest.approx(m["volume"] / (4 / 3 * math.pi * 10.0**3))
    assert m["reach_+x"] == pytest.approx(2.03, abs=1e-3)
    assert m["reach_-x"] == pytest.approx(-0.03, abs=1e-3)
    assert m["reach_-y"] == pytest.approx(1.01, abs=1e-3)
    assert m["max_distance"] == pytest.approx(np.linalg.norm([2.03, 1.01, 2.57]), abs=0.1)


def test_loaded_cloud_is_deterministic_and_sags(arms, tmp_path):
    arm = arms["fig2b"]
    # gravity number rho g A L^3 / (E I) = 2.5 for this nondimensional arm (E = 1, L = 10)
    loads = Loads(gravity=(0.0, 0.0, -1e-4), density=1.0)
    free = reach_cloud(arm, 8, seed=5)
    a = reach_cloud(arm, 8, seed=5, loads=loads, chunk=3)
    with ProcessPoolExecutor(2) as ex:
        _same(a, reach_cloud(arm, 8, seed=5, loads=loads, chunk=3, executor=ex))
    assert a.loaded and a.count + a.rejected + a.failed == 8
    both = np.isin(free.gamma, a.gamma).all(axis=1)
    assert np.mean(a.tip[:, 2]) < np.mean(free.tip[both, 2])  # gravity along -z lowers tips


def test_npz_roundtrip(arms, tmp_path):
    cloud = reach_cloud(arms["fig3a"], 500, seed=0)
    path = save_cloud(cloud, tmp_path / "c.npz", csv=tmp_path / "c.csv")
    _same(cloud, load_cloud(path))
    rows = np.loadtxt(tmp_path / "c.csv", delimiter=",", skiprows=1)
    assert rows.shape == (cloud.count, 6 + 3 + 3 + 1)


def test_cli_reach_json(tmp_path, capsys):
    rc = main(["reach", str(ARMS / "fig2b.toml"), "--samples", "3000", "--seed", "0",
               "--workers", "2", "--chunk", "1000", "--out", str(tmp_path), "--json",
               "--no-plot"])
    assert rc == 0
    out = capsys.readouterr()
    data = json.loads(out.out)
    for key in ("cloud", "count", "time_s", "rejected", "volume", "voxel", "ball_fraction",
                "max_distance", "reach_+x", "reach_-x", "reach_+y", "reach_-y", "reach_+z",
                "reach_-z"):
        assert key in data
    # a run of a second stays quiet; on a slow (shared) machine the progress reporter may
    # speak after QUIET_S, but nothing else may reach stderr (no warning, no traceback)
    assert all(line.startswith("twin reach: ") and "/" in line
               for line in out.err.splitlines()), out.err
    with np.load(data["cloud"]) as f:
        n = data["count"]
        assert f["gamma"].shape == (n, 3)
        assert f["tip"].shape == (n, 3)
        assert f["tip_direction"].shape == (n, 3)
    assert n + data["rejected"] == 3000


def test_cli_reach_under_loads_and_plot(tmp_path, capsys):
    scen = tmp_path / "s.toml"
    scen.write_text(
        f'arm = "{(ARMS / "fig2b.toml").as_posix()}"\n'
        '[objective]\ntype = "endpoint"\ntarget = [3.0, 3.0, 3.0]\n'
        '[loads]\ngravity = [0.0, 0.0, -1e-4]\ndensity = 1.0\n'
    )
    rc = main(["reach", str(ARMS / "fig2b.toml"), "--samples", "4", "--under-loads", str(scen),
               "--workers", "1", "--out", str(tmp_path), "--json", "--quiet"])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert data["under_loads"] == str(scen) and data["count"] + data["rejected"] <= 4
    assert Path(data["plot"]).exists()


def test_cli_compare_arms(tmp_path, capsys):
    rc = main(["compare-arms", str(ARMS / "fig2a.toml"), str(ARMS / "fig3a.toml"),
               "--samples", "1000", "--out", str(tmp_path), "--json", "--quiet"])
    assert rc == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["arm"] for r in rows] == ["fig2a", "fig3a"]
    assert all("volume" in r and "rejected" in r for r in rows)
    assert Path(rows[0]["plot"]).exists()
    rc = main(["compare-arms", str(ARMS / "fig2a.toml"), str(ARMS / "fig2b.toml"),
               "--samples", "500", "--out", str(tmp_path), "--quiet"])
    assert rc == 0
    assert "ball frac" in capsys.readouterr().out


def test_loaded_chunks_share_one_statics_grid(arms):
    # _loaded_tips keeps the statics grid of (arm, loads) across chunks (issue 13): each
    # sample's tip is still solve_statics' own on its rod, bit for bit
    from twin.analysis.reach import LOADED_STATICS_STEPS, _loaded_grid, _loaded_tips
    from twin.model.rod import rod_fields
    from twin.model.statics import solve_statics

    arm = arms["fig2b"]
    loads = Loads(gravity=(0.0, 0.0, -1e-4), density=1.0)
    g = np.array([[-1.0, -0.5, -2.0], [-3.0, 0.0, -0.2]])
    tip, d3, ok = _loaded_tips(arm, g, loads)
    tip2, _, _ = _loaded_tips(arm, g[::-1].copy(), loads)  # the cached grid, another chunk
    assert _loaded_grid.cache_info().hits >= 1 and ok.all()
    np.testing.assert_array_equal(tip, tip2[::-1])
    for i in range(2):
        ref = solve_statics(rod_fields(arm, g[i], loads), loads, n_steps=LOADED_STATICS_STEPS)
        np.testing.assert_allclose(tip[i], ref.r[-1], rtol=0, atol=1e-12 * arm.length)
        np.testing.assert_allclose(d3[i], ref.D[-1][:, 2], rtol=0, atol=1e-12)
