"""Arm spec loading: every error path names the field, the value and the allowed range."""

import math

import pytest

from twin.errors import SpecError
from twin.spec.arm import load_arm

GOOD = """
[arm]
name = "t"
length = 10.0
filled = true
[[arm.rings]]
inner_radius = 0.3
outer_radius = 0.4
helix_angle = 0.3
young = 1.0
poisson = 0.5
[arm.rings.sectors]
count = 3
width = 0.785
offset = 0.0
"""


def write(tmp_path, text):
    p = tmp_path / "arm.toml"
    p.write_text(text)
    return p


def test_good_spec_loads(tmp_path):
    arm = load_arm(write(tmp_path, GOOD))
    assert arm.n_gamma == 3 and arm.outer_radius == 0.4 and arm.rings[0].sectors.width == 0.785


def test_shipped_arms_load(arms):
    assert set(arms) == {f"fig{f}{c}" for f in (2, 3) for c in "abcd"}
    assert arms["fig2c"].rings[0].helix_angle == pytest.approx(-math.pi / 8)


@pytest.mark.parametrize(
    "old,new,field,hint",
    [
        ("length = 10.0", "length = -1.0", "arm.length", "0.0 < length"),
        ("length = 10.0", "length = \"ten\"", "arm.length", "expected a number"),
        ("inner_radius = 0.3", "inner_radius = -0.1", "arm.rings[0].inner_radius",
         "0.0 <= inner_radius"),
        ("outer_radius = 0.4", "outer_radius = 0.2", "arm.rings[0].outer_radius", "<"),
        ("helix_angle = 0.3", "helix_angle = 1.6", "arm.rings[0].helix_angle", "helix_angle <"),
        ("young = 1.0", "young = 0.0", "arm.rings[0].young", "0.0 < young"),
        ("poisson = 0.5", "poisson = 0.6", "arm.rings[0].poisson", "poisson <= 0.5"),
        ("poisson = 0.5", "poisson = -1.0", "arm.rings[0].poisson", "-1.0 < poisson"),
        ("count = 3", "count = 0", "arm.rings[0].sectors.count", "1 <= count"),
        ("count = 3", "count = 2.5", "arm.rings[0].sectors.count", "integer"),
        ("width = 0.785", "width = 2.5", "arm.rings[0].sectors.width", "2 pi / count"),
        ("width = 0.785", "width = 0.0", "arm.rings[0].sectors.width", "0.0 < width"),
        ("filled = true", "filled = 1", "arm.filled", "true or false"),
        ("offset = 0.0", "offset = 0.0\ncolour = 1", "arm.rings[0].sectors.colour", "unknown"),
        ("name = \"t\"", "name = \"t\"\ndensity = -3.0", "arm.density", "0.0 < density"),
        ("name = \"t\"", "name = \"t\"\nlenght = 3.0", "arm.lenght", "unknown key"),
        ("inner_radius = 0.3\n", "", "arm.rings[0].inner_radius", "required"),
    ],
)
def test_errors_name_the_field(tmp_path, old, new, field, hint):
    assert old in GOOD
    with pytest.raises(SpecError) as e:
        load_arm(write(tmp_path, GOOD.replace(old, new, 1)))
    msg = str(e.value)
    assert field in msg and hint in msg, msg
    assert e.value.field == field


def test_overlapping_rings(tmp_path):
    text = GOOD + GOOD[GOOD.index("[[arm.rings]]"):].replace("inner_radius = 0.3",
                                                              "inner_radius = 0.35")
    text = text.replace("outer_radius = 0.4", "outer_radius = 0.5")
    with pytest.raises(SpecError, match=r"arm\.rings\[1\]\.inner_radius.*overlaps"):
        load_arm(write(tmp_path, text))


def test_file_errors(tmp_path):
    with pytest.raises(SpecError, match="no such file"):
        load_arm(tmp_path / "missing.toml")
    with pytest.raises(SpecError, match="not valid TOML"):
        load_arm(write(tmp_path, "[arm\nlength = "))
    with pytest.raises(SpecError, match=r"missing \[arm\]"):
        load_arm(write(tmp_path, "x = 1"))
