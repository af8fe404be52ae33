"""Calibration parameters are typed objects (quantity, ring, sector, index, bounds, frozen),
like MuJoCo's sysid ``Parameter``; ``gain[0][2]`` is their text form, read without parsing."""

from __future__ import annotations

import numpy as np
import pytest

from twin.control.calibrate import CalibrationError, apply, parameters, synthetic_run
from twin.spec.arm import load_arm

ARM = "models/arms/si_one_ring.toml"


@pytest.fixture(scope="module")
def arm_and_data():
    arm = load_arm(ARM)
    return arm, synthetic_run(arm, np.zeros((1, arm.n_gamma)), np.linspace(0.05, 0.3, 4))


def test_names_are_the_text_form_of_typed_parameters(arm_and_data):
    arm, data = arm_and_data
    (g,) = parameters(arm, data, ["gain[0][2]"])
    assert (g.quantity, g.ring, g.sector, g.index, g.frozen) == ("gain", 0, 2, None, False)
    assert g.name == "gain[0][2]" and g.lower == 0.05
    assert g.nominal == arm.rings[0].per_sector("gain")[2]
    pose = parameters(arm, data, ["base_pose"])
    assert [p.name for p in pose] == [f"base_rotation[{k}]" for k in range(3)] + [
        f"base_translation[{k}]" for k in range(3)]
    assert all(p.ring is None and p.sector is None for p in pose)
    # a group is every parameter of its quantity, in ring and sector order
    gains = parameters(arm, data, ["gain"])
    assert [(p.ring, p.sector) for p in gains] == [(0, j) for j in range(arm.n_gamma)]
    with pytest.raises(CalibrationError, match="gain\\[0\\]\\[2\\]"):
        parameters(arm, data, ["gains"])


def test_apply_writes_the_parameter_where_it_says(arm_and_data):
    arm, data = arm_and_data
    params = parameters(arm, data, ["gain[0][2]", "helix_angle[0]", "base_translation[1]"])
    value = {"gain[0][2]": 1.3, "helix_angle[0]": 0.2, "base_translation[1]": 0.01}
    new, extra = apply(arm, params, [value[p.name] for p in params])  # in the fixed order
    gains = new.rings[0].per_sector("gain")
    old = arm.rings[0].per_sector("gain")
    assert gains[2] == 1.3 and gains[:2] == old[:2] and gains[3:] == old[3:]
    assert new.rings[0].helix_angle == 0.2
    assert extra["base_translation"].tolist() == [0.0, 0.01, 0.0]
