"""Recording twin runs: layout, schemas, robustness when the run fails midway."""

import io
import json
from pathlib import Path

import numpy as np
import pytest

from twin.cli import main
from twin.record import open_recording
from twin.record.metadata import MODEL_ATTACHMENT, arm_to_dict, params_from_dict, params_to_dict
from twin.record.replay import load_run, replay
from twin.record.run_log import RunLogger
from twin.record.schemas import validate
from twin.sim import Twin, TwinParams, play_path, settle, to_mjcf
from twin.spec.arm import arm_from_dict
from twin.spec.loads import Loads
from twin.spec.obstacles import Box, Cylinder, HalfSpace, Sphere

ARMS = Path(__file__).resolve().parents[2] / "models" / "arms"

GAMMA = np.array([-1.0, -0.5, -2.0])
# the sphere is touched by the sagging arm; the others are far away (drawn in the scene)
OBSTACLES = ({"type": "sphere", "center": (0.0, -4.0, 8.0), "radius": 0.5},
             {"type": "cylinder", "center": (30.0, 0.0, 0.0), "axis": (0.0, 0.0, 1.0),
              "radius": 1.0},
             {"type": "box", "center": (-30.0, 0.0, 0.0), "half_sizes": (0.5, 1.0, 1.5)},
             {"type": "halfspace", "point": (0.0, 0.0, -30.0), "normal": (0.0, 0.0, 1.0)})


def small_twin(arms, **kw):
    params = TwinParams(n_segments=6, loads=Loads(density=2e-4, gravity=(0.0, -1.0, 0.0)), **kw)
    return Twin(arms["fig2b"], params, GAMMA)


def record_path(arms, target, *, record_every=3, on_step=None):
    """A three-waypoint path, recorded; returns the twin."""
    tw = small_twin(arms, obstacles=OBSTACLES)
    G = np.linspace(0.0, 1.0, 3)[:, None] * GAMMA
    with RunLogger(target, tw, record_every=record_every, command="test",
                   target_point=(3.0, 3.0, 3.0)) as log:
        log.describe(build_gamma=tw.rest_gamma, settle_options={"max_steps": 400})
        log.expect_path([0.0, 0.5, 1.0])
        hook = log.on_step if on_step is None else (lambda t, k: (on_step(t, k),
                                                                  log.on_step(t, k)))
        res = play_path(tw, G, max_steps=400, on_step=hook)
        log.settle_results(res.waypoints)
    return tw, res


def test_every_message_validates_against_its_schema(arms):
    buf = io.BytesIO()
    _, res = record_path(arms, buf)
    rec = open_recording(buf.getvalue())
    assert rec.complete and rec.profile == "twin"
    expected = {"/twin/activation", "/twin/state", "/twin/segments", "/twin/centerline",
                "/model/centerline", "/twin/contacts", "/twin/settle", "/twin/scene", "/tf",
                "/log"}
    assert expected <= set(rec.topics)
    scene = next(rec.messages(["/twin/scene"])).data
    ids = {e["id"] for e in scene["entities"]}
    assert ids == {"arm", "intrinsic", "target", "obstacles"}
    obstacles = next(e for e in scene["entities"] if e["id"] == "obstacles")
    assert (len(obstacles["spheres"]), len(obstacles["cylinders"]), len(obstacles["cubes"])) == \
        (1, 1, 2)
    arm = next(e for e in scene["entities"] if e["id"] == "arm")
    assert len(arm["cylinders"]) == 6 and len(arm["spheres"]) == 7  # capsule chain, N = 6
    checked = 0
    for topic, info in rec.channels.items():
        schema = rec.schema(info.schema_name)  # the schema stored in the file
        for m in rec.messages([topic]):
            validate(m.data, schema)
            validate(m.data, info.schema_name)  # and the shipped one
            checked += 1
    assert checked == rec.message_count
    # one activation per step and one at each waypoint start
    steps = sum(w.steps for w in res.waypoints)
    assert rec.channels["/twin/activation"].message_count == steps + 3
    assert rec.channels["/twin/settle"].message_count == 3


def test_metadata_attachment_and_time_base(arms):
    buf = io.BytesIO()
    tw, res = record_path(arms, buf)
    rec = open_recording(buf.getvalue())
    md = rec.metadata
    for name in ("twin.run", "twin.versions", "twin.arm", "twin.params", "twin.resets",
                 "twin.outcome"):
        assert name in md, name
    assert md["twin.outcome"]["status"] == "completed"
    assert set(md["twin.versions"]) >= {"twin", "mujoco", "numpy"}
    (att,) = [a for a in rec.attachments if a.name == MODEL_ATTACHMENT]
    assert att.media_type == "application/xml" and att.data.decode() == to_mjcf(tw.spec)
    # log times are integer ns of simulated time: the state's own time, one reset at 0
    last = -1
    for m in rec.messages(["/twin/state"]):
        assert m.log_time_ns == round(m.data["time"] * 1e9)
        assert m.log_time_ns >= last
        last = m.log_time_ns
    assert last == round(tw.time * 1e9)
    final = list(rec.messages(["/twin/centerline"]))[-1].data["points"]
    assert np.allclose([[p["x"], p["y"], p["z"]] for p in final], res.waypoints[-1].centerline,
                       rtol=0, atol=0)


def test_identical_runs_give_identical_bytes(arms):
    a, b = io.BytesIO(), io.BytesIO()
    record_path(arms, a)
    record_path(arms, b)
    assert a.getvalue() == b.getvalue()


def test_exception_inside_the_run_loop_leaves_a_finished_file(arms, tmp_path):
    path = tmp_path / "crash.mcap"

    def boom(twin, k):
        if twin.steps == 7:
            raise RuntimeError("sensor on fire")

    with pytest.raises(RuntimeError, match="sensor on fire"):
        record_path(arms, path, on_step=boom)
    rec = open_recording(path, strict=True)  # finished: footer and summary written
    assert rec.complete
    logs = [m.data for m in rec.messages(["/log"])]
    assert "sensor on fire" in logs[-1]["message"] and logs[-1]["level"] == 4
    outcome = rec.metadata["twin.outcome"]
    assert outcome["status"] == "failed" and "RuntimeError" in outcome["reason"]
    assert int(outcome["steps"]) == 6  # the hook raised before logging step 7
    # what was recorded still replays
    res = replay(path)
    assert res.verified and res.steps == 6


def test_keyboard_interrupt_is_recorded(arms, tmp_path):
    path = tmp_path / "ctrl_c.mcap"

    def interrupt(twin, k):
        if twin.steps == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        record_path(arms, path, on_step=interrupt)
    rec = open_recording(path, strict=True)
    assert "KeyboardInterrupt" in rec.metadata["twin.outcome"]["reason"]
    assert "KeyboardInterrupt" in list(rec.messages(["/log"]))[-1].data["message"]


def test_specs_round_trip_through_metadata(arms):
    for arm in arms.values():
        assert arm_from_dict(json.loads(json.dumps(arm_to_dict(arm)))) == arm
    obstacles = (Sphere((0, 1, 2), 0.5), Cylinder((0, -1.2, 6), (1, 0, 0), 0.5, None, "c"),
                 Box((1, 1, 1), (0.5, 0.2, 0.1)), HalfSpace((0, 0, -1), (0, 0, 1)))
    p = TwinParams(n_segments=7, loads=Loads(density=2e-4, gravity=(0, -1, 0),
                                             tip_force=(0.1, 0, 0)),
                   gamma_range=((-8.0, -8.0, -8.0), (0.0, 0.0, 0.0)), obstacles=obstacles)
    assert params_from_dict(json.loads(json.dumps(params_to_dict(p)))) == p
    # format 1 (twin 0.1) kept the loads flat in the twin parameters: still readable
    flat = params_to_dict(p)
    loads = flat.pop("loads")
    assert loads.pop("fluid_density") == 0.0  # format 1 had no fluids
    assert loads.pop("fluid_viscosity") == 0.0
    assert loads.pop("tip_volume") == 0.0
    flat.update(loads, mass_per_length=None)
    assert params_from_dict(json.loads(json.dumps(flat))) == p


def test_settle_hook_sees_every_step(arms):
    tw = small_twin(arms)
    seen = []
    res = settle(tw, GAMMA, on_step=lambda t, k: seen.append((k, t.steps)))
    assert seen == [(k, k) for k in range(res.steps + 1)]


def test_simulate_records_by_default_into_the_record_dir(arms, tmp_path, monkeypatch, capsys):
    scenario = tmp_path / "s.toml"
    scenario.write_text(f'name = "s"\narm = "{ARMS / "fig2b.toml"}"\n[objective]\n'
                        'type = "endpoint"\ntarget = [3.0, 3.0, 3.0]\n[loads]\n'
                        'gravity = [0.0, -1.0, 0.0]\ndensity = 0.0002\n[twin]\nsegments = 6\n')
    monkeypatch.setenv("TWIN_RECORD_DIR", str(tmp_path / "recs"))
    assert main(["simulate", str(scenario), "--gamma=-1,-0.5,-2", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    (made,) = (tmp_path / "recs").glob("simulate_s_*.mcap")
    assert data["recording"] == str(made)
    run = load_run(made)
    assert run.command == "simulate" and run.params.n_segments == 6
    assert "/statics/centerline" in run.recording.topics
    assert main(["simulate", str(scenario), "--gamma=-1,-0.5,-2", "--no-record"]) == 0
    assert len(list((tmp_path / "recs").glob("*.mcap"))) == 1


def test_recording_does_not_change_the_run(arms):
    G = np.linspace(0.0, 1.0, 3)[:, None] * GAMMA
    plain = play_path(small_twin(arms, obstacles=OBSTACLES), G, max_steps=400)
    _, recorded = record_path(arms, io.BytesIO(), record_every=1)
    for a, b in zip(plain.waypoints, recorded.waypoints, strict=True):
        assert a.steps == b.steps
        assert np.array_equal(a.centerline, b.centerline)
        assert a.contacts == b.contacts


def test_unstable_twin_leaves_a_finished_file_that_says_why(arms, tmp_path):
    from twin.sim import TwinUnstable

    tw = Twin(arms["fig2b"], TwinParams(n_segments=6,
                                        loads=Loads(density=2e-4, gravity=(0.0, -1.0, 0.0)),
                                        integrator="euler", timestep=5.0), GAMMA)
    path = tmp_path / "unstable.mcap"
    with pytest.raises(TwinUnstable), RunLogger(path, tw, record_every=1) as log:
        log.describe(build_gamma=GAMMA)
        settle(tw, GAMMA, on_step=log.on_step)
    rec = open_recording(path, strict=True)
    last = list(rec.messages(["/log"]))[-1].data
    assert last["level"] == 4 and "TwinUnstable" in last["message"]
    assert rec.metadata["twin.outcome"]["status"] == "failed"
    assert replay(path).verified  # the steps before the instability replay exactly


def test_tapered_arm_specs_round_trip_through_the_recording_metadata():
    """Replay rebuilds the arm from the recorded [arm] table: tapers and profiles included."""
    import numpy as np

    from twin.spec.arm import Arm, RadiusProfile, Ring, arm_from_dict, load_arm

    arms = Path(__file__).resolve().parents[2] / "models" / "arms"
    p = RadiusProfile(Z=(0.0, 4.0, 10.0), inner=(0.2, 0.17, 0.1), outer=(0.3, 0.26, 0.16))
    table = Arm(10.0, (Ring(0.2, 0.3, -np.pi / 8, profile=p, fiber_angle_out_of_plane=0.1),),
                name="table")
    for arm in (table, load_arm(arms / "trunk.toml"), load_arm(arms / "fig3c.toml")):
        assert arm_from_dict(arm_to_dict(arm)) == arm
