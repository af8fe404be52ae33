"""``twin solve`` and ``twin path``: the JSON contract and one-line user errors."""

import json
from pathlib import Path

import numpy as np

from twin.cli import main

ROOT = Path(__file__).resolve().parents[2]
FIG2B = str(ROOT / "models" / "scenarios" / "fig2b.toml")


def copied(tmp_path, name, old="", new="", extra=""):
    """The Fig. 2(b) scenario with its arm path made absolute, edited, written to tmp_path."""
    arm = (ROOT / "models" / "arms" / "fig2b.toml").as_posix()
    text = Path(FIG2B).read_text().replace("../arms/fig2b.toml", arm).replace(old, new) + extra
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def run(capsys, *argv):
    try:
        code = main(list(argv))
    except SystemExit as e:  # argparse's own errors (a missing file, a bad number)
        code = e.code
    out = capsys.readouterr()
    return code, out.out, out.err


def test_solve_json_contract(capsys):
    code, out, _ = run(capsys, "solve", FIG2B, "--starts", "4", "--json")
    assert code == 0
    d = json.loads(out)
    for key in ("gamma", "cost", "endpoint", "feasible", "zeta_hat", "time_s", "reached",
                "nfev", "optima", "constraints"):
        assert key in d, key
    assert len(d["gamma"]) == 3 and len(d["endpoint"]) == 3
    assert d["feasible"] is True and d["reached"] is True and d["cost"] < 1e-12
    assert np.allclose(d["endpoint"], [10 / 3] * 3, atol=1e-6)


def test_solve_nelder_mead_text_and_plot(capsys, tmp_path):
    png = tmp_path / "s.png"
    code, out, _ = run(capsys, "solve", FIG2B, "--method", "nelder-mead", "--starts", "2",
                       "--plot", str(png))
    assert code == 0 and "reached" in out and png.stat().st_size > 10_000


def test_path_json_contract(capsys, tmp_path):
    sc = copied(tmp_path, "p.toml", "starts = 32", "starts = 8", """
[[obstacles]]
type = "cylinder"
center = [1.5, 1.0, 0.0]
axis = [0.0, 0.0, 1.0]
radius = 0.4
""")
    code, out, _ = run(capsys, "path", sc, "--steps", "4", "--json")
    assert code == 0
    d = json.loads(out)
    assert len(d["s"]) == len(d["gamma"]) and d["s"][0] == 0.0 and d["s"][-1] == 1.0
    assert d["clear"] is True and d["scaling"]["collisions"]
    code, out, _ = run(capsys, "path", sc, "--kind", "scaling", "--steps", "4", "--json")
    d = json.loads(out)
    assert d["clear"] is False and len(d["s"]) == 5


def test_scenario_errors_are_one_line_naming_the_key(capsys, tmp_path):
    bad = copied(tmp_path, "bad.toml", "u_max = 2.2", "u_mx = 2.2")
    code, out, err = run(capsys, "solve", bad)
    assert code == 2 and "constraints.u_mx" in err and err.count("\n") == 1
    code, _, err = run(capsys, "path", str(tmp_path / "missing.toml"))
    assert code == 2 and "no such file" in err
