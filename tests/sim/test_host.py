"""The twin built into a host model (twin.sim.host): the example gantry scene of models/hosts."""

import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pytest

from twin.sim import Twin, TwinBuildError, TwinParams, settle
from twin.spec.arm import load_arm
from twin.spec.loads import Loads
from twin.spec.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
HOST = ROOT / "models" / "hosts" / "gantry.xml"
GAMMA = np.array([-0.8, -1.5, -2.0])


@pytest.fixture(scope="module")
def arm():
    return load_arm(ROOT / "models" / "arms" / "si_one_ring.toml")


def _params(**kw):
    # gravity in the arm's frame: across and along the hanging arm
    return TwinParams(loads=Loads(gravity=(0.0, 2.943, 9.81)), n_segments=10, **kw)


def test_fixed_mount_settles_to_the_standalone_shape(arm):
    """With the carriage held by its servo, the hosted arm settles to the standalone twin's
    shape in the arm's frame (measured 3e-10 L at tol 1e-10), and the mount carries exactly the
    arm's weight (the interaction force of the mount body, measured to 1e-9 relative)."""
    alone = settle(Twin(arm, _params()), GAMMA, tol=1e-10)
    tw = Twin(arm, _params(host=str(HOST), mount="arm_mount"))
    res = settle(tw, GAMMA, tol=1e-10)
    assert alone.settled and res.settled
    assert np.max(np.abs(res.centerline - alone.centerline)) < 1e-8 * arm.length
    mujoco.mj_rnePostConstraint(tw.model, tw.data)
    mount = tw.model.body("twin/mount").id
    m = tw.model
    mass = float(np.sum(m.body_mass[m.body("twin/seg0").id:m.body("twin/tip").id + 1]))
    expect = -mass * np.asarray(tw.model.opt.gravity)  # what the mount holds up
    assert np.allclose(tw.data.cfrc_int[mount, 3:], expect, rtol=1e-6, atol=1e-9 * mass)


def test_names_prefixed_and_host_untouched(arm):
    tw = Twin(arm, _params(host=str(HOST), mount="arm_mount"))
    m = tw.model
    assert m.actuator(0).name == "rail_drive" and m.nu == 1 + arm.n_gamma
    assert [m.actuator(i).name for i in range(1, m.nu)] == ["twin/gamma0_0", "twin/gamma0_1",
                                                          "twin/gamma0_2"]
    assert m.sensor("rail_pos") is not None and m.body("twin/tip") is not None
    tw.data.ctrl[0] = 0.05
    tw.set_ctrl(GAMMA)
    tw.reset(GAMMA)  # resets the twin's own state only: the host's control stays
    assert tw.data.ctrl[0] == 0.05 and np.array_equal(tw.ctrl, GAMMA)


def test_moving_mount_carries_the_arm(arm):
    """The host's position servo still drives the rail: at rest the carriage is where it was
    told (no force along the rail at rest), and the clamp follows the mount site exactly."""
    tw = Twin(arm, _params(host=str(HOST), mount="arm_mount"))
    tw.data.ctrl[0] = 0.05
    site = tw.model.site("arm_mount").id
    for _ in range(30):
        tw.step()
        assert np.allclose(tw.clamp_position(), tw.data.site_xpos[site], atol=1e-12)
    res = settle(tw, GAMMA, reset=False, tol=1e-9)
    assert res.settled
    assert tw.data.qpos[tw.model.joint("rail").qposadr[0]] == pytest.approx(0.05, abs=1e-7)
    assert tw.data.sensor("rail_pos").data[0] == pytest.approx(0.05, abs=1e-7)


def test_bad_mount_and_scenario_keys(arm, tmp_path):
    with pytest.raises(TwinBuildError, match="no site 'nope'.*arm_mount"):
        Twin(arm, _params(host=str(HOST), mount="nope"))
    with pytest.raises(TwinBuildError, match="give both"):
        _params(host=str(HOST))
    sc = load_scenario(ROOT / "models" / "scenarios" / "si_gantry.toml")
    assert Path(sc.twin.host) == HOST.resolve() and sc.twin.mount == "arm_mount"
    text = (ROOT / "models" / "scenarios" / "si_gantry.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('arm = "../arms/si_one_ring.toml"',
                                f'arm = "{ROOT / "models/arms/si_one_ring.toml"}"'))
    from twin.errors import SpecError

    with pytest.raises(SpecError, match="twin.host.*no such file"):
        load_scenario(bad)
    assert dataclasses.replace(sc.twin, host="").host == ""


def test_hosted_run_records_and_replays_bitwise(capsys, tmp_path):
    """A hosted run's recording rebuilds the hosted twin (host path, mount, objects in the
    params metadata) and replays bitwise; an MjSpec host travels as its MJCF text."""
    import json

    from twin.cli import main
    from twin.record.metadata import params_from_dict, params_to_dict

    rec = tmp_path / "g.mcap"
    sc = str(ROOT / "models" / "scenarios" / "si_gantry.toml")
    assert main(["simulate", sc, "--gamma=-0.1,-0.03,0", "--record", str(rec), "--json"]) == 0
    capsys.readouterr()
    assert main(["replay", str(rec), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["verified"] is True and data["max_state_error"] == 0.0
    box = {"type": "box", "center": (0.0, 0.1, 0.2), "half_sizes": (0.01, 0.01, 0.01),
           "mass": 0.01, "target": (0.0, 0.1, 0.1), "target_tolerance": 0.01}
    p = _params(host=mujoco.MjSpec.from_file(str(HOST)), mount="arm_mount", objects=(box,))
    back = params_from_dict(json.loads(json.dumps(params_to_dict(p))))
    assert back.objects == p.objects and back.mount == "arm_mount"
    a, b = Twin(load_arm(ROOT / "models/arms/si_one_ring.toml"), p), Twin(
        load_arm(ROOT / "models/arms/si_one_ring.toml"), back)
    assert a.model.nq == b.model.nq and np.array_equal(a.model.body_mass, b.model.body_mass)


def test_one_fluid_for_host_and_arm(arm, tmp_path):
    """A host that carries a fluid of its own and a scenario without one would give the arm
    drag and no buoyancy (or the host's bodies another fluid than the arm): refused by name.
    With the scenario's fluid, the host takes it, and no attach conflict is warned about."""
    wet = tmp_path / "wet.xml"
    wet.write_text(HOST.read_text().replace('<mujoco model="gantry">',
                                            '<mujoco model="gantry">\n  <option density="1000"/>'))
    with pytest.raises(TwinBuildError, match="fluid"):
        Twin(arm, _params(host=str(wet), mount="arm_mount"))
    loads = Loads(gravity=(0.0, 0.0, 9.81), fluid_density=1000.0, fluid_viscosity=1e-3)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tw = Twin(arm, TwinParams(loads=loads, n_segments=10, host=str(wet), mount="arm_mount"))
    assert tw.model.opt.density == 1000.0 and tw.model.opt.viscosity == 1e-3
