"""Hosts keep their physics (issue 24, finding 7): the twin changes only the host options it
needs and reports each with both values; the arm's settle and its instability test are judged
on the arm's own degrees of freedom, so a host mechanism that keeps moving (an undamped
pendulum, a cart its own motor drives fast) is reported apart by name and neither turns the
arm's verdict into "not settled" nor raises TwinUnstable. Reference: the standalone twin's
settled shape (the arm in a fixed or uniformly moving mount's frame is the same rod)."""

import numpy as np
import pytest

from tests.conftest import ARMS
from twin.sim import Twin, TwinParams, settle
from twin.spec.arm import load_arm
from twin.spec.loads import Loads

GAMMA = np.array([-0.8, -1.5, -2.0])

HOST = """
<mujoco model="bench">
  <option timestep="0.002" integrator="RK4" impratio="3" noslip_iterations="5"/>
  <worldbody>
    <body name="stand" pos="0 0 1">
      <site name="arm_mount" pos="0 0 0" quat="0 1 0 0" size="0.01"/>
    </body>
    <body name="pendulum" pos="0.5 0 1">
      <joint name="swing" type="hinge" axis="0 1 0" damping="0"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.01" mass="0.2"
            contype="0" conaffinity="0"/>
    </body>
    <body name="cart" pos="-0.5 0 1.2">
      <joint name="track" type="slide" axis="1 0 0" damping="0.01"/>
      <geom type="box" size="0.02 0.02 0.02" mass="1" contype="0" conaffinity="0"/>
      <site name="cart_mount" pos="0 0 -0.02" quat="0 1 0 0" size="0.01"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="push" joint="track" gear="1"/>
  </actuator>
</mujoco>
"""


@pytest.fixture(scope="module")
def arm():
    return load_arm(ARMS / "si_one_ring.toml")


def params(tmp_path, **kw):
    host = tmp_path / "bench.xml"
    host.write_text(HOST)
    return TwinParams(loads=Loads(gravity=(0.0, 0.0, 9.81)), n_segments=10, host=str(host),
                      **kw)


def test_only_the_needed_options_change_and_each_is_reported(arm, tmp_path):
    tw = Twin(arm, params(tmp_path, mount="arm_mount"))
    changed = {o.name: o for o in tw.host_options}
    # the host's Newton solver is the twin's already: not changed, not reported
    assert set(changed) == {"timestep", "integrator", "tolerance", "ccd_tolerance"}
    assert changed["timestep"].host == 0.002 and changed["timestep"].twin == tw.timestep
    assert changed["integrator"].host == "mjINT_RK4"
    m = tw.model
    assert m.opt.impratio == 3 and m.opt.noslip_iterations == 5  # the host's own, kept


def test_undamped_host_pendulum_is_reported_apart(arm, tmp_path):
    alone = settle(Twin(arm, TwinParams(loads=Loads(gravity=(0.0, 0.0, 9.81)),
                                        n_segments=10)), GAMMA)
    tw = Twin(arm, params(tmp_path, mount="arm_mount"))
    tw.data.qvel[tw.model.joint("swing").dofadr[0]] = 2.0  # the host's state, kept on reset
    res = settle(tw, GAMMA)
    assert res.settled, res.diagnosis
    assert res.host_moving == ("swing",)
    # gravity is given in the arm's frame (the mount's): the same rod as the standalone one
    assert np.max(np.abs(res.centerline - alone.centerline)) < 1e-12 * arm.length  # 6e-16


def test_a_fast_host_cart_does_not_make_the_arm_unstable(arm, tmp_path):
    """The cart's own motor drives it to ~100 m/s (force / damping); the arm rides along and
    settles in the cart's frame."""
    tw = Twin(arm, params(tmp_path, mount="cart_mount"))
    tw.data.ctrl[tw.model.actuator("push").id] = 1.0  # terminal speed 1 / 0.01 = 100 m/s
    tw.data.qvel[tw.model.joint("track").dofadr[0]] = 100.0
    res = settle(tw, GAMMA)
    v = tw.data.qvel[tw.model.joint("track").dofadr[0]]
    assert v == pytest.approx(100.0, rel=1e-3)
    assert res.settled and res.host_moving == ("track",)
    alone = settle(Twin(arm, TwinParams(loads=Loads(gravity=(0.0, 0.0, 9.81)),
                                        n_segments=10)), GAMMA)
    # a uniformly moving frame is inertial: the same rest (the motor's force is balanced by
    # the cart's damping, so the cart's acceleration is below the settle tolerance)
    assert np.max(np.abs(res.centerline - alone.centerline)) < 1e-7 * arm.length  # 9.5e-9
