"""Monte Carlo validation: no spread reproduces the nominal check, the draws are the
distributions the scenario names, the interval is the exact binomial one, and the CLI records
the summary."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twin.analysis.monte_carlo import clopper_pearson, draw, monte_carlo, perturbed
from twin.control.loaded import LoadedProblem
from twin.errors import SpecError
from twin.spec.arm import read_toml
from twin.spec.scenario import scenario_from_dict

ROOT = Path(__file__).resolve().parents[2]
MC = ROOT / "models" / "scenarios" / "default_monte_carlo.toml"
PLAN = np.array([-1.72, -0.35, -1.32])  # near the default scenario's loaded plan


def _scenario(**mc):
    doc = read_toml(MC)
    doc["monte_carlo"] = mc
    return scenario_from_dict(doc, base=MC.parent)


def test_no_spread_is_the_nominal_check():
    sc = _scenario()
    res, _ = monte_carlo(sc, 8, gamma=PLAN)
    assert np.all(res.errors == res.nominal_error)  # every sample is the nominal arm
    assert res.met in (0, 8)


def test_draws_follow_the_table():
    sc = _scenario(payload=[0.1, 0.3], modulus_spread=0.1, gain_spread=0.05,
                   gravity_direction_spread=10.0)
    d = draw(sc, 4000, 7)
    assert np.all((d.tip_mass >= 0.1) & (d.tip_mass <= 0.3))
    # log-normal modulus factors and normal gains: sample std within 5% of the spread
    assert np.std(np.log(d.young)) == pytest.approx(0.1, rel=0.05)
    assert np.std(d.gain) == pytest.approx(0.05, rel=0.05)
    g = np.asarray(sc.loads.gravity)
    # tilts keep |g|; the tilt angle is Rayleigh with scale 10 deg: mean sigma sqrt(pi/2)
    assert np.allclose(np.linalg.norm(d.gravity, axis=1), np.linalg.norm(g), rtol=1e-12)
    ang = np.degrees(np.arccos(np.clip(d.gravity @ g / (g @ g), -1, 1)))
    assert np.mean(ang) == pytest.approx(10.0 * math.sqrt(math.pi / 2), rel=0.05)
    assert np.array_equal(draw(sc, 4000, 7).gain, d.gain)  # seeded


def test_gain_spread_acts_through_the_spec_gain():
    # a gain factor f on a sector is the arm spec's gain: with offset 0 the model sees
    # f * gamma, so the perturbed arm at PLAN equals the nominal arm at PLAN * f (the effective
    # activation is linear in the gain; both sides run the same statics, to round-off)
    sc = _scenario()
    f = np.array([1.1, 0.9, 1.05])
    one = np.ones(len(sc.arm.rings))
    p1, l1 = perturbed(sc, one, sc.loads.tip_mass, np.asarray(sc.loads.gravity), f)
    assert p1.arm.rings[0].gain == tuple(f)
    p0, l0 = perturbed(sc, one, sc.loads.tip_mass, np.asarray(sc.loads.gravity))
    assert p0.arm.rings[0].gain == sc.arm.rings[0].gain  # no factors: the spec's gain unchanged
    a = LoadedProblem(p1, l1).evaluate(PLAN, jac=False).statics
    b = LoadedProblem(p0, l0).evaluate(PLAN * f, jac=False).statics
    assert np.max(np.abs(a.r - b.r)) <= 1e-10 * sc.arm.length


def test_clopper_pearson():
    n = 50
    # all successes: lower bound (alpha/2)^(1/n); none: upper bound 1 - (alpha/2)^(1/n)
    assert clopper_pearson(n, n, 0.95)[0] == pytest.approx(0.025 ** (1 / n), rel=1e-10)
    assert clopper_pearson(0, n, 0.95)[1] == pytest.approx(1 - 0.025 ** (1 / n), rel=1e-10)
    lo, hi = clopper_pearson(25, n, 0.95)
    assert lo == pytest.approx(1 - hi, rel=1e-10) and lo < 0.5 < hi  # symmetric at k = n/2


def test_a_heavier_payload_moves_the_tip_further():
    light, _ = monte_carlo(_scenario(payload=[0.0, 0.0]), 4, gamma=PLAN)
    heavy, _ = monte_carlo(_scenario(payload=[0.5, 0.5]), 4, gamma=PLAN)
    assert np.all(heavy.errors > light.errors)


def test_bad_table_is_an_error():
    with pytest.raises(SpecError, match="monte_carlo.payload"):
        _scenario(payload=[0.3, 0.1])
    with pytest.raises(SpecError, match="monte_carlo"):
        _scenario(gain_sprad=0.1)


def test_cli_records_the_summary(tmp_path):
    from mcap.reader import make_reader

    out = tmp_path / "mc.mcap"
    run = subprocess.run([sys.executable, "-m", "twin", "validate", str(MC), "--monte-carlo",
                          "16", "--seed", "2", "--json", "--quiet", "--record", str(out)],
                         capture_output=True, text=True)
    assert run.returncode in (0, 1), run.stderr
    data = json.loads(run.stdout)
    mc = data["monte_carlo"]
    assert mc["samples"] == 16 and mc["seed"] == 2 and 0 <= mc["met"] <= 16
    assert mc["ci_low"] <= mc["probability"] <= mc["ci_high"]
    assert run.returncode == (0 if mc["robust"] else 1)
    q = mc["tip_error"]
    assert q["q05"] <= q["q50"] <= q["q95"] <= q["max"] == mc["worst"]["tip_error"]
    with open(out, "rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert json.loads(meta["twin.monte_carlo"]["met"]) == mc["met"]
    assert json.loads(meta["twin.monte_carlo"]["probability"]) == mc["probability"]
