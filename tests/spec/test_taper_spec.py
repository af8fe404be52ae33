"""Tapered arm specs (docs/physics.md Sec. 5): linear tapers, tabulated profiles, and errors that
name the field and the Z where the check fails."""

import copy
from pathlib import Path

import numpy as np
import pytest

from twin.errors import SpecError
from twin.spec.arm import Arm, Ring, arm_from_dict, load_arm

ROOT = Path(__file__).resolve().parents[2]


def two_rings(**outer):
    inner = {"inner_radius": 0.3, "outer_radius": 0.4, "inner_radius_tip": 0.12,
             "outer_radius_tip": 0.16}
    ring = {"inner_radius": 0.4, "outer_radius": 0.5, "inner_radius_tip": 0.16,
            "outer_radius_tip": 0.2, "helix_angle": 0.3}
    ring.update(outer)
    return {"length": 10.0, "rings": [inner, {k: v for k, v in ring.items() if v is not None}]}


PROFILE = {"Z": [0.0, 4.0, 10.0], "inner": [0.4, 0.304, 0.16], "outer": [0.5, 0.42, 0.2]}


def test_linear_taper_loads_and_interpolates():
    arm = arm_from_dict(two_rings())
    assert arm.tapered and arm.rings[1].tapered
    R1, R2 = arm.radii([0.0, 5.0, 10.0])
    np.testing.assert_allclose(R2[1], [0.5, 0.35, 0.2])
    np.testing.assert_allclose(arm.radii([3.0], 1)[0][:, 0], [-0.018, -0.024])


def test_untapered_defaults_and_equal_tip_radii():
    d = two_rings(inner_radius_tip=None, outer_radius_tip=None)
    d["rings"][0].update(inner_radius_tip=0.3, outer_radius_tip=0.4)  # = base: no taper
    arm = arm_from_dict(d)
    assert not arm.tapered and arm.single_helix_rate is False  # two different helix rates
    assert not arm_from_dict({"length": 1.0, "rings": [{"inner_radius": 0.1,
                                                          "outer_radius": 0.2}]}).tapered


def test_profile_table_is_pchip_through_the_nodes():
    d = two_rings(inner_radius_tip=None, outer_radius_tip=None, inner_radius=None,
                  outer_radius=None, profile=PROFILE)
    arm = arm_from_dict(d)
    assert arm.rings[1].inner_radius == 0.4 and arm.knots == (4.0,)
    R1, R2 = arm.radii(PROFILE["Z"])
    np.testing.assert_allclose(R1[1], PROFILE["inner"], rtol=1e-15)
    np.testing.assert_allclose(R2[1], PROFILE["outer"], rtol=1e-15)
    Z = np.linspace(0, 10, 101)
    assert np.all(np.diff(arm.radii(Z)[1][1]) < 0)  # monotone data stay monotone


def test_fiber_angle_out_of_plane():
    arm = arm_from_dict(two_rings(fiber_angle_out_of_plane=0.2))
    assert arm.rings[1].fiber_angle_out_of_plane == 0.2
    assert arm.rings[0].fiber_angle_out_of_plane == 0


@pytest.mark.parametrize("change,field,text", [
    (dict(outer_radius_tip=0.15), "arm.rings[1].outer_radius_tip", "Z = 10.0"),
    (dict(inner_radius_tip=0.1), "arm.rings[1].inner_radius_tip", "overlaps ring 0"),
    (dict(outer_radius_tip=-0.1), "arm.rings[1].outer_radius_tip", "expected 0.0 <"),
    (dict(fiber_angle_out_of_plane=2.0), "arm.rings[1].fiber_angle_out_of_plane", "< 1.57"),
    (dict(profile=PROFILE), "arm.rings[1].profile", "not both"),
])
def test_linear_taper_errors_name_field_and_z(change, field, text):
    with pytest.raises(SpecError) as e:
        arm_from_dict(two_rings(**change))
    assert e.value.field == field and text in str(e.value)


def profile_arm(**prof):
    p = copy.deepcopy(PROFILE)
    p.update(prof)
    return two_rings(inner_radius_tip=None, outer_radius_tip=None, inner_radius=None,
                     outer_radius=None, profile=p)


@pytest.mark.parametrize("prof,field,text", [
    (dict(Z=[0.0, 4.0, 9.0]), "arm.rings[1].profile.Z", "Z = L = 10.0"),
    (dict(Z=[0.0, 4.0, 4.0]), "arm.rings[1].profile.Z", "strictly increasing"),
    (dict(inner=[0.4, 0.3]), "arm.rings[1].profile.inner", "one per Z node"),
    (dict(outer=[0.5, 0.29, 0.2]), "arm.rings[1].profile.outer", "Z = 4.0"),
    (dict(inner=[0.4, 0.2, 0.16]), "arm.rings[1].profile.inner", "overlaps ring 0"),
    (dict(Z=[0.0, 10.0], inner=[0.4, 0.16], outer=[0.5], ), "arm.rings[1].profile.outer",
     "one per Z node"),
])
def test_profile_errors_name_field_and_z(prof, field, text):
    with pytest.raises(SpecError) as e:
        arm_from_dict(profile_arm(**prof))
    assert e.value.field == field and text in str(e.value), str(e.value)


def test_crossing_between_profile_nodes_is_caught():
    """At every node the outer ring's R1 is >= the inner ring's (linear) R2, but the PCHIP leaves
    the node Z = 2 (where they touch) more steeply than the line: they cross between nodes."""
    d = profile_arm(Z=[0.0, 1.0, 2.0, 10.0], inner=[0.4, 0.4, 0.352, 0.16],
                    outer=[0.5, 0.5, 0.45, 0.2])
    with pytest.raises(SpecError) as e:
        arm_from_dict(d)
    assert e.value.field == "arm.rings[1].profile.inner" and "overlaps" in str(e.value)
    z = float(str(e.value).split("at Z = ")[1].split(":")[0])
    assert 2.0 < z < 10.0


def test_python_built_arm_is_validated_too():
    with pytest.raises(SpecError, match=r"rings\[0\].outer_radius_tip"):
        Arm(length=1.0, rings=(Ring(0.1, 0.2, outer_radius_tip=0.05),))


def test_shipped_trunk_arm():
    arm = load_arm(ROOT / "models" / "arms" / "trunk.toml")
    assert arm.tapered and arm.n_gamma == 6
    R1, R2 = arm.radii([0.0, 10.0])
    np.testing.assert_allclose(R2[-1], [0.5, 0.2])
