"""The CLI contract: `twin forward` JSON keys, one-line errors with exit code 2."""

import json
import subprocess
import sys

import numpy as np

from tests.conftest import ARMS
from twin.cli import main
from twin.model.kinematics import intrinsic_shape


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_forward_json_contract(capsys, arms):
    code, out, err = run_cli(capsys, "forward", str(ARMS / "fig2b.toml"), "--gamma=-1,-0.5,-2",
                             "--json", "--points", "4")
    assert code == 0 and err == ""
    data = json.loads(out)
    assert np.allclose(data["Z"], [0, 2.5, 5, 7.5, 10])
    shape = intrinsic_shape(arms["fig2b"], np.array([-1, -0.5, -2.0]), np.array(data["Z"]))
    np.testing.assert_allclose(data["centerline"], shape.r, atol=1e-12)
    # directors as rows d1, d2, d3
    np.testing.assert_allclose(np.array(data["directors"])[3, 2], shape.D[3, :, 2], atol=1e-12)
    assert len(data["zeta_hat"]) == 5 and np.array(data["u_hat"]).shape == (5, 3)


def test_forward_errors_are_one_line(capsys, tmp_path):
    code, out, err = run_cli(capsys, "forward", str(ARMS / "fig2b.toml"), "--gamma=-1,-0.5")
    assert code == 2 and out == "" and err.count("\n") == 1 and "3 sectors" in err
    bad = tmp_path / "bad.toml"
    bad.write_text((ARMS / "fig2b.toml").read_text().replace("poisson = 0.5", "poisson = 0.7"))
    code, out, err = run_cli(capsys, "forward", str(bad), "--gamma=-1,-0.5,-2")
    assert code == 2 and "arm.rings[0].poisson" in err and err.count("\n") == 1
    code, out, err = run_cli(capsys, "forward", str(ARMS / "fig2b.toml"), "--gamma=-40,-40,-40",
                             "--gamma-min=-50")
    assert code == 2 and "zeta_hat" in err


def test_forward_plot_writes_png(capsys, tmp_path):
    png = tmp_path / "arm.png"
    code, _, _ = run_cli(capsys, "forward", str(ARMS / "fig3c.toml"),
                         "--gamma=-1,0,0,0,-2,0", "--plot", str(png), "--view=20,-40")
    assert code == 0 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_python_dash_m_entry_point():
    out = subprocess.run([sys.executable, "-m", "twin", "--version"], capture_output=True,
                         text=True, check=True)
    assert out.stdout.startswith("twin ")


def test_a_bug_is_reported_as_a_bug(capsys, monkeypatch, tmp_path):
    # anything that is not a TwinError is an internal error: said so, the traceback kept in a
    # file the message names, exit 70 (a bare ValueError from a shape bug is not a user error)
    import twin.commands.forward as forward

    def broken(args):
        raise ValueError("operands could not be broadcast together")

    monkeypatch.setattr(forward, "run", broken)
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.delenv("TWIN_TRACEBACK", raising=False)
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", None)
    code, out, err = run_cli(capsys, "forward", str(ARMS / "fig2b.toml"), "--gamma=0,0,0")
    assert code == 70 and out == ""
    assert "internal error (a bug in twin" in err and "ValueError: operands" in err
    files = list(tmp_path.glob("twin-forward-*.traceback.txt"))
    assert len(files) == 1 and "Traceback" in files[0].read_text()
    assert str(files[0]) in err
    monkeypatch.setenv("TWIN_TRACEBACK", "1")
    code, out, err = run_cli(capsys, "forward", str(ARMS / "fig2b.toml"), "--gamma=0,0,0")
    assert code == 70 and "Traceback (most recent call last)" in err


def test_twin_errors_are_user_errors_and_only_they(capsys, monkeypatch):
    import twin.commands.forward as forward
    from twin.errors import ModelError

    def refuses(args):
        raise ModelError("no equilibrium under these loads")

    monkeypatch.setattr(forward, "run", refuses)
    code, out, err = run_cli(capsys, "forward", str(ARMS / "fig2b.toml"), "--gamma=0,0,0")
    assert code == 2 and out == ""
    assert err == "twin forward: error: no equilibrium under these loads\n"


def test_control_names_are_the_functions_whatever_the_import_order():
    # twin 0.1 exported lazily: `from twin.control import solve` gave the module or the
    # function depending on what was imported first
    code = ("import twin.control.path, twin.control.solver\n"
            "from twin.control import solve, obstacle_aware_path\n"
            "assert callable(solve) and solve.__module__ == 'twin.control.solver'\n"
            "assert obstacle_aware_path.__module__ == 'twin.control.path'\n")
    subprocess.run([sys.executable, "-c", code], check=True)

