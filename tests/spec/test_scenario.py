"""Scenario specs (twin/spec/scenario.py): the shipped scenarios load, defaults are as
documented, and every invalid key or value is an error that names its dotted path."""

import math
from pathlib import Path

import pytest

from twin.errors import SpecError
from twin.spec.obstacles import Box, Cylinder, HalfSpace, Sphere
from twin.spec.scenario import (
    ZETA_FLOOR,
    ConfigurationTerm,
    DirectionTerm,
    EndpointTerm,
    load_scenario,
)

ROOT = Path(__file__).resolve().parents[2]
ARM = (ROOT / "models" / "arms" / "fig2b.toml").as_posix()

BASE = f"""
arm = "{ARM}"
[objective]
type = "endpoint"
target = [3.3333333333, 3.3333333333, 3.3333333333]
[constraints]
gamma_min = -8.0
gamma_max = 0.0
u_max = 2.2
u_max_at = 11
[[obstacles]]
type = "cylinder"
center = [2.0, 2.5, 0.0]
axis = [0.0, 0.0, 1.0]
radius = 0.5
[solver]
starts = 32
seed = 0
"""


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_the_contract_example_loads(tmp_path):
    sc = load_scenario(write(tmp_path, BASE))
    assert sc.arm.name == "fig2b" and sc.name == "fig2b"
    (term,) = sc.objective.terms
    assert isinstance(term, EndpointTerm) and term.target == (3.3333333333,) * 3
    c = sc.constraints
    assert c.gamma_min == (-8.0,) * 3 and c.gamma_max == (0.0,) * 3
    assert c.u_max == 2.2 and c.u_max_at == 11 and c.zeta_min is None and c.direction is None
    (ob,) = sc.obstacles
    assert isinstance(ob, Cylinder) and ob.radius == 0.5 and ob.length is None
    assert sc.solver.starts == 32 and sc.solver.seed == 0 and sc.solver.method == "gradient"
    assert sc.path == tmp_path / "s.toml" and sc.raw["solver"]["starts"] == 32
    assert ZETA_FLOOR > 0


def test_shipped_scenarios_load():
    names = sorted(p.stem for p in (ROOT / "models" / "scenarios").glob("*.toml"))
    expected = {f"fig2{c}" for c in "abcd"} | {f"fig3{c}_{k}" for c in "abcd"
                                             for k in ("obstacle", "curve")} | {"default"}
    assert expected <= set(names)
    for n in names:
        sc = load_scenario(ROOT / "models" / "scenarios" / f"{n}.toml")
        assert sc.constraints.u_max == 2.2 and sc.constraints.gamma_min[0] == -8.0
    curve = load_scenario(ROOT / "models" / "scenarios" / "fig3a_curve.toml")
    (term,) = curve.objective.terms
    assert isinstance(term, ConfigurationTerm) and len(term.points) == 17
    assert term.at[0] == 0.0 and term.at[-1] == 10.0 and term.points[0] == (0.0, 0.0, 0.0)


def test_relative_arm_path_inline_arm_and_loads_defaults(tmp_path):
    (tmp_path / "arms").mkdir()
    (tmp_path / "arms" / "a.toml").write_text((ROOT / "models/arms/fig2a.toml").read_text())
    (tmp_path / "sc").mkdir()
    sc = load_scenario(write(tmp_path / "sc", BASE.replace(ARM, "../arms/a.toml")))
    assert sc.arm.name == "fig2a"
    assert sc.loads.gravity == (0.0, 0.0, 0.0) and sc.loads.density == 1.0
    assert sc.loads.tip_mass == 0.0 and sc.loads.tip_force == (0.0, 0.0, 0.0)
    assert sc.twin.segments == 40 and sc.twin.tolerance == 0.02 and sc.twin.timestep is None
    inline = BASE.replace(f'arm = "{ARM}"', "") + """
[arm]
name = "inline"
length = 5.0
density = 1100.0
[[arm.rings]]
inner_radius = 0.1
outer_radius = 0.2
"""
    sc = load_scenario(write(tmp_path, inline))
    assert sc.arm.name == "inline" and sc.arm.length == 5.0 and sc.loads.density == 1100.0


def test_loads_and_twin_tables(tmp_path):
    sc = load_scenario(write(tmp_path, BASE + """
[loads]
gravity = [-9.81, 0.0, 0.0]
density = 1100.0
tip_mass = 0.01
tip_force = [0.0, 0.1, 0.0]
tip_moment = [0.0, 0.0, 0.2]
[twin]
segments = 20
timestep = 0.001
damping = 2.0
tolerance = 0.05
settle_speed = 1e-5
settle_max_steps = 500
"""))
    assert sc.loads.gravity == (-9.81, 0.0, 0.0) and sc.loads.density == 1100.0
    assert sc.loads.tip_mass == 0.01 and sc.loads.tip_moment == (0.0, 0.0, 0.2)
    t = sc.twin
    assert (t.segments, t.timestep, t.damping, t.tolerance) == (20, 0.001, 2.0, 0.05)
    assert t.settle_speed == 1e-5 and t.settle_max_steps == 500


def test_complex_objectives_and_every_obstacle_kind(tmp_path):
    text = BASE.split("[objective]")[0] + """
[objective]
[[objective.terms]]
type = "endpoint"
target = [3.0, 3.0, 3.0]
weight = 2.0
[[objective.terms]]
type = "direction"
direction = [0.0, 0.0, 2.0]
weight = 0.5
[[objective.terms]]
type = "configuration"
points = [[0.0, 0.0, 2.0], [0.5, 0.5, 4.0], [1.0, 1.0, 6.0]]
[constraints]
gamma_min = [-8.0, -4.0, -2.0]
gamma_max = [0.0, 0.0, 1.0]
zeta_min = 0.5
zeta_max = 1.2
direction = [1.0, 0.0, 1.0]
direction_tolerance = 0.3
[[obstacles]]
type = "sphere"
center = [1.0, 1.0, 1.0]
radius = 0.3
[[obstacles]]
type = "cylinder"
center = [0.0, 3.0, 5.0]
axis = [1.0, 0.0, 0.0]
radius = 0.2
length = 2.0
[[obstacles]]
type = "box"
center = [4.0, 4.0, 5.0]
half_sizes = [0.5, 1.0, 1.5]
quat = [1.0, 0.0, 0.0, 1.0]
[[obstacles]]
type = "halfspace"
point = [0.0, 0.0, -1.0]
normal = [0.0, 0.0, 3.0]
"""
    sc = load_scenario(write(tmp_path, text))
    e, d, c = sc.objective.terms
    assert isinstance(e, EndpointTerm) and e.weight == 2.0
    assert isinstance(d, DirectionTerm) and d.direction == (0.0, 0.0, 1.0)
    assert isinstance(c, ConfigurationTerm) and c.at == (0.0, 5.0, 10.0) and c.weights == (1.0,) * 3
    k = sc.constraints
    assert k.gamma_min == (-8.0, -4.0, -2.0) and k.gamma_max == (0.0, 0.0, 1.0)
    assert k.direction == pytest.approx((math.sqrt(0.5), 0.0, math.sqrt(0.5)))
    s, cy, b, h = sc.obstacles
    assert isinstance(s, Sphere) and isinstance(cy, Cylinder) and cy.length == 2.0
    assert isinstance(b, Box) and b.half_sizes == (0.5, 1.0, 1.5)
    assert b.rotation[0] == pytest.approx((0.0, -1.0, 0.0))  # 90 degrees about z
    assert isinstance(h, HalfSpace) and h.normal == (0.0, 0.0, 1.0)


def sub(old, new):
    assert old in BASE, old
    return BASE.replace(old, new)


@pytest.mark.parametrize("text,key", [
    ("bogus = 1\n" + BASE, "bogus"),
    (sub("type = \"endpoint\"", "type = \"endpoint\"\ntargte = [1, 2, 3]"), "objective.targte"),
    (sub("u_max = 2.2", "u_max = 2.2\numax_at = 3"), "constraints.umax_at"),
    (sub("radius = 0.5", "radius = 0.5\nradiu = 1"), "obstacles[0].radiu"),
    (sub("seed = 0", "seed = 0\nstart = 3"), "solver.start"),
    (BASE + "[loads]\ngravty = [0, 0, 0]\n", "loads.gravty"),
    (BASE + "[twin]\nsegment = 3\n", "twin.segment"),
    (BASE + "[path]\nstep = 3\n", "path.step"),
    (sub("target = [3.3333333333, 3.3333333333, 3.3333333333]", "target = [1.0, 2.0]"),
     "objective.target"),
    (sub("type = \"endpoint\"", "type = \"endpiont\""), "objective.type"),
    (sub("gamma_min = -8.0", "gamma_min = [-8.0, -8.0]"), "constraints.gamma_min"),
    (sub("gamma_max = 0.0", "gamma_max = -9.0"), "constraints.gamma_max"),
    (sub("u_max = 2.2", "u_max = -1.0"), "constraints.u_max"),
    (sub("u_max_at = 11", "u_max_at = 11\ndirection = [0, 0, 1]"),
     "constraints.direction_tolerance"),
    (sub("u_max_at = 11", "u_max_at = 11\nzeta_min = 1.5\nzeta_max = 1.2"), "constraints.zeta_max"),
    (sub("type = \"cylinder\"", "type = \"cone\""), "obstacles[0].type"),
    (sub("axis = [0.0, 0.0, 1.0]", "axis = [0.0, 0.0, 0.0]"), "obstacles[0].axis"),
    (sub("radius = 0.5", "radius = 0.0"), "obstacles[0].radius"),
    (sub("starts = 32", "starts = 0"), "solver.starts"),
    (sub("seed = 0", "method = \"newton\""), "solver.method"),
    (BASE + "[twin]\nsegments = 0\n", "twin.segments"),
    (BASE + "[loads]\ndensity = -1.0\n", "loads.density"),
    (BASE.replace(f'arm = "{ARM}"', 'arm = "nowhere.toml"'), "arm"),
    (BASE.replace(f'arm = "{ARM}"', "arm = 3"), "arm"),
    (BASE.replace("[objective]\ntype = \"endpoint\"\ntarget = [3.3333333333, 3.3333333333, "
                  "3.3333333333]\n", ""), "objective"),
])
def test_errors_name_the_key(tmp_path, text, key):
    with pytest.raises(SpecError) as e:
        load_scenario(write(tmp_path, text))
    assert e.value.field == key, str(e.value)
    assert key in str(e.value)


def test_configuration_and_box_errors_name_the_key(tmp_path):
    head = BASE.split("[objective]")[0]
    rest = "[constraints]" + BASE.split("[constraints]")[1]
    bad_points = head + '[objective]\ntype = "configuration"\npoints = [[0, 0], [1, 1, 1]]\n' + rest
    with pytest.raises(SpecError, match=r"objective\.points\[0\]"):
        load_scenario(write(tmp_path, bad_points))
    bad_at = head + ('[objective]\ntype = "configuration"\npoints = [[0, 0, 1]]\nat = [11.0]\n'
                     + rest)
    with pytest.raises(SpecError, match=r"objective\.at"):
        load_scenario(write(tmp_path, bad_at))
    box = BASE + ('[[obstacles]]\ntype = "box"\ncenter = [0, 0, 0]\nhalf_sizes = [1, 1, 1]\n'
                  'rotation = [[1, 0, 0], [0, 1, 0], [0, 0, -1]]\n')
    with pytest.raises(SpecError, match=r"obstacles\[1\]\.rotation"):
        load_scenario(write(tmp_path, box))
    both = BASE.split("[objective]")[0] + '[objective]\ntype = "endpoint"\nterms = []\n' + rest
    with pytest.raises(SpecError, match=r"objective\.type"):
        load_scenario(write(tmp_path, both))
