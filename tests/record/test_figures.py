"""`twin export --png`: figures that say what the run was (targets, base, obstacles, loads), a
render dressed for a picture without touching the physics, nothing in the working directory."""

from __future__ import annotations

import io
import os
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pytest

from twin.cli import main
from twin.record.metadata import MODEL_ATTACHMENT
from twin.record.replay import load_run
from twin.record.run_log import RunLogger
from twin.sim import Twin, TwinParams, settle
from twin.spec.loads import Loads
from twin.spec.obstacles import obstacle_from_dict
from twin.spec.scenario import load_scenario
from twin.viz import recording as viz

pytest.importorskip("matplotlib")

ROOT = Path(__file__).resolve().parents[2]
GAMMA = np.array([-1.0, -0.5, -2.0])
OBSTACLES = tuple(obstacle_from_dict(d) for d in (
    {"type": "sphere", "center": (-2.0, 0.0, 5.0), "radius": 1.0, "name": "ball"},
    {"type": "box", "center": (3.0, -2.0, 2.0), "half_sizes": (0.5, 1.0, 1.5)},
    {"type": "cylinder", "center": (0.0, 3.0, 3.0), "axis": (1.0, 0.0, 0.0), "radius": 0.4,
     "length": 3.0},
    {"type": "halfspace", "point": (0.0, 0.0, -1.0), "normal": (0.0, 0.0, 1.0)},
    {"type": "sphere", "center": (40.0, 0.0, 0.0), "radius": 1.0, "name": "far"},
))


NO_LOADS = Loads()


def _record_bytes(arms, *, loads=NO_LOADS, scenario=None, target=None, statics=False,
                  obstacles=OBSTACLES, arm="fig2b") -> bytes:
    tw = Twin(arms[arm], TwinParams(n_segments=6, loads=loads, obstacles=obstacles),
              GAMMA[: arms[arm].n_gamma] if arms[arm].n_gamma == 3 else None)
    g = tw.rest_gamma
    buf = io.BytesIO()
    with RunLogger(buf, tw, record_every=5, command="test", target_point=target) as log:
        log.describe(build_gamma=g, scenario=scenario)
        log.settle_results([settle(tw, g, on_step=log.on_step, max_steps=60)])
        if statics:
            log.statics(tw.node_positions())
    return buf.getvalue()


def _record(arms, **kw):
    return load_run(_record_bytes(arms, **kw))


def _labels(fig) -> list[str]:
    assert len(fig.legends) == 1
    return [t.get_text() for t in fig.legends[0].get_texts()]


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    viz.pyplot().close("all")


def test_unloaded_run_legend_is_true_to_the_run(arms):
    fig = viz.centerline_figure(_record(arms, target=(3.0, 3.0, 4.0)))
    labels = _labels(fig)
    assert labels[:2] == ["twin", "intrinsic model (no loads)"]
    assert not any("loaded" in label for label in labels)
    assert not any("statics" in label for label in labels), "statics were not recorded"
    assert "base (clamp) and its axis" in labels and "target (endpoint)" in labels
    assert [label for label in labels if label.startswith("obstacle")] == [
        "obstacle 0: sphere 'ball'", "obstacle 1: box", "obstacle 2: cylinder",
        "obstacle 3: half-space", "obstacle 4: sphere 'far' (outside the view)"]
    ax3 = fig.axes[0]
    assert ax3.get_xlabel() == "x (nondimensional)" and ax3.get_zlabel() == "z (nondimensional)"
    assert [ax.get_title() for ax in fig.axes[1:]] == [
        "top view (x-y)", "side view (x-z)", "side view (y-z)"]
    assert fig.axes[1].get_ylabel() == "y (nondimensional)"
    # the four near obstacles are drawn in each projection (one hull each), the far one not
    assert all(len(ax.patches) == 4 for ax in fig.axes[1:])
    lo, hi = ax3.get_xlim(), ax3.get_zlim()
    assert lo[0] <= -3.0 and lo[1] >= 3.5 and hi[0] <= -1.0, "the near obstacles are in view"


def test_loaded_run_with_statics(arms):
    loads = Loads(density=2e-4, gravity=(0.0, -1.0, 0.0))
    run = _record(arms, loads=loads, statics=True, obstacles=())
    fig = viz.centerline_figure(run)
    # G = rho |g| A L^3 / (E I) = 4 rho |g| L^3 / (E R0^2) (filled section) = 5 for fig2b
    assert _labels(fig) == ["twin (loaded)", "intrinsic model (no loads)",
                            "loaded statics (Kirchhoff rod)", "base (clamp) and its axis",
                            "gravity: gravity number 5 (|g| = 1)"]
    assert "gravity (0, -1, 0)" in fig.get_suptitle()


def test_target_curve_comes_from_the_scenario(arms):
    sc = load_scenario(ROOT / "models" / "scenarios" / "fig3a_curve.toml")
    run = _record(arms, scenario=sc, obstacles=(), arm="fig3a")
    (target,) = viz.run_targets(run)
    assert target.kind == "curve" and target.label == "target curve"
    assert np.array_equal(target.points, np.array(sc.objective.terms[0].points))
    assert "target curve" in _labels(viz.centerline_figure(run))


def test_export_png_without_opengl_keeps_the_figure(tmp_path, arms, monkeypatch):
    def no_gl(*args, **kwargs):
        raise RuntimeError("no EGL here")

    monkeypatch.setattr(viz, "render_final", no_gl)
    with pytest.warns(UserWarning, match="no EGL here"):
        files = viz.export_png(_record(arms), tmp_path / "png")
    assert [Path(f).name for f in files] == ["centerlines.png"]
    img = viz.pyplot().imread(files[0])
    assert img.shape[:2] == (960, 1050)  # figsize (10.5, 9.6) at 100 dpi


def test_render_spec_adds_only_visuals(arms):
    run = _record(arms, target=(3.0, 3.0, 4.0))
    twin = run.build_twin()
    xml = next(a for a in run.recording.attachments if a.name == MODEL_ATTACHMENT).data.decode()
    pts = np.vstack([twin.node_positions(), [[3.0, 3.0, 4.0]]])
    m = viz.render_spec(run, xml, pts).compile()
    tm = twin.model
    assert (m.nbody, m.njnt, m.nq, m.nv, m.nu) == (tm.nbody, tm.njnt, tm.nq, tm.nv, tm.nu)
    assert np.array_equal(m.body_mass, tm.body_mass) and m.opt.timestep == tm.opt.timestep

    def colliding(model):
        return {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
                for g in range(model.ngeom) if model.geom_contype[g] or model.geom_conaffinity[g]}

    assert colliding(m) == colliding(tm)
    added = [g for g in range(m.ngeom)
             if mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g).startswith("render_")]
    assert {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in added} == {
        "render_floor", "render_clamp", "render_target0"}
    assert all(m.geom_group[g] == 2 and m.geom_bodyid[g] == 0 for g in added)
    assert np.array_equal(m.geom("render_target0").pos, [3.0, 3.0, 4.0])
    # the floor is under the half-space obstacle at z = -1, so that one shows above it
    assert m.geom("render_floor").pos[2] < -1.0 and m.geom("render_floor").matid >= 0
    assert m.cam("render_view").id == 0


def test_export_writes_nothing_in_the_working_directory(tmp_path, arms, monkeypatch, capsys):
    """CSV, the figure and (when EGL works) the render in its child process: only DIR gets
    files. The render is then a picture of the scene, not of a black void."""
    path = tmp_path / "run.mcap"
    path.write_bytes(_record_bytes(arms, target=(3.0, 3.0, 4.0)))
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        code = main(["export", str(path), "--csv", str(tmp_path / "out"), "--png",
                     str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 0, err
    assert os.listdir(cwd) == []
    names = {p.name for p in (tmp_path / "out").iterdir()}
    assert {"centerlines.png", "activation.csv"} <= names
    render = "render_final.png" in names
    # without OpenGL here, the one warning line says so (the fallback)
    assert render or "offscreen MuJoCo render not available" in err
    if render:
        img = viz.pyplot().imread(tmp_path / "out" / "render_final.png")[..., :3]
        assert img.shape[:2] == (480, 640)
        # floor and sky fill the frame: almost no pixel is black (the bare model: ~85 %)
        assert np.mean(img.max(axis=-1) < 0.05) < 0.01


def _gravity_artists(fig) -> list:
    return [a for ax in fig.axes for a in (*ax.lines, *ax.texts, *ax.collections)
            if a.get_gid() == "gravity"]


def test_validate_figure_shows_each_waypoint_and_gravity(tmp_path, capsys):
    """A validate recording (the README's job, small): one faint line per waypoint, the
    settled pose there (its tip is the one the run reported), the final pose bold, and an
    arrow along the recorded gravity labelled with its gravity number."""
    import json

    path = tmp_path / "v.mcap"
    sc = ROOT / "models" / "scenarios" / "default.toml"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        code = main(["validate", str(sc), "--under-loads", "--segments", "8", "--steps", "3",
                     "--record", str(path), "--json", "--quiet"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["segments"] == 8
    tips = np.array([w["tip_twin"] for w in out["waypoints"]])
    assert len(tips) == 4
    run = load_run(path)
    poses = viz.waypoint_poses(run)
    assert [p.shape for p in poses] == [(9, 3)] * 4
    # the recorded sample at each waypoint's end is the state the run judged (same floats)
    assert np.allclose([p[-1] for p in poses], tips, rtol=0, atol=1e-12)
    fig = viz.centerline_figure(run)
    for ax in fig.axes:
        lines = [ln for ln in ax.lines if ln.get_gid() == "waypoint"]
        assert len(lines) == 4
        assert all(ln.get_alpha() < 1 and ln.get_linewidth() < 2 for ln in lines)
    labels = _labels(fig)
    assert labels[:2] == ["twin (loaded), final pose", "twin settled at each of the 4 waypoints"]
    # default.toml: gravity (-4e-5, 0, 0) with density 1 is gravity number 1.0 (its comment)
    assert "gravity: gravity number 1 (|g| = 4e-05)" in labels
    # the arrow points along -x: in the x-y and x-z views its head is left of its tail
    arrows = [a for ax in fig.axes[1:3] for a in ax.texts
              if a.get_gid() == "gravity" and a.arrow_patch is not None]
    assert len(arrows) == 2
    for a in arrows:
        (hx, hy), (tx, ty) = a.xy, a.xyann
        assert hx < tx and hy == pytest.approx(ty, abs=1e-12)
    # the y-z view looks along -x (out of the page is +x): gravity goes into it, a cross
    (mark,) = [ln for ln in fig.axes[3].lines if ln.get_gid() == "gravity"]
    assert mark.get_marker() == r"$\otimes$"


def test_simulate_figure_without_gravity_has_no_arrow_nor_waypoints(arms):
    fig = viz.centerline_figure(_record(arms, obstacles=()))
    assert _gravity_artists(fig) == []
    assert not any("gravity" in label or "waypoint" in label for label in _labels(fig))
    # one waypoint: its settled pose is the final one, drawn once
    assert not any(ln.get_gid() == "waypoint" for ax in fig.axes for ln in ax.lines)


def test_gravity_arrow_follows_a_tilted_gravity(arms):
    loads = Loads(density=2e-4, gravity=(0.0, -3.0, 4.0))
    run = _record(arms, loads=loads, obstacles=())
    # 4 rho |g| L^3 / (E R0^2) = 4 * 2e-4 * 5 * 1000 / 0.16 (fig2b: L = 10, R0 = 0.4, E = 1)
    assert viz.gravity_label(run) == "gravity: gravity number 25 (|g| = 5)"
    fig = viz.centerline_figure(run)
    (quiver,) = [a for a in fig.axes[0].collections if a.get_gid() == "gravity"]
    # every projection sees part of it: an arrow in each, along the projected (g_i, g_j)
    for ax, (i, j) in zip(fig.axes[1:], ((0, 1), (0, 2), (1, 2)), strict=True):
        (a,) = [t for t in ax.texts if t.get_gid() == "gravity" and t.arrow_patch is not None]
        d = np.subtract(a.xy, a.xyann)
        g = np.array(loads.gravity)[[i, j]]
        assert np.allclose(d / np.linalg.norm(d), g / np.linalg.norm(g), atol=1e-12)
