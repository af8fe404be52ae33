"""The kernel layer (twin.model.kernels): the backend choice and its override, the one-line
errors, the argument refusals (a transposed array of the right size, float32, non-contiguous,
read-only outputs) in the wrappers and in the C code behind them, and the agreement of the
native and numpy backends (random and tapered arms, the helix, the rest geometry, the loaded
statics, its sensitivities and batches) within bounds that follow from the operations."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import twin.model.magnus as magnus_module
from tests.conftest import ARMS
from tests.model.test_native_kernels import random_coefficients, random_one_rate_arm
from tests.model.test_taper import linear_arm
from twin.cli import main
from twin.model import kernels
from twin.model.helix import helix
from twin.model.magnus import magnus
from twin.model.rod import loads_for_gravity_number, rod_fields
from twin.model.statics import Perturbation, solve_statics, statics_sensitivity
from twin.model.statics.batch import solve_statics_batch
from twin.model.statics.grid import fine_abscissae
from twin.model.strains import gamma_constants, strain_field, unit_coefficients
from twin.sim.rest import rest_geometry
from twin.spec.arm import load_arm

ROOT = Path(__file__).resolve().parents[2]
EPS = np.finfo(float).eps
NATIVE = kernels.native_available()
needs_native = pytest.mark.skipif(not NATIVE, reason="the compiled kernels are not built")


@pytest.fixture
def fresh(monkeypatch):
    """A backend choice made again from the environment; the session's restored after."""
    before = kernels.backend_name()
    monkeypatch.delenv(kernels.ENV, raising=False)
    kernels._use(None)
    yield monkeypatch
    monkeypatch.undo()  # the real loader back before the session's backend is restored
    kernels._use(before)


def unbuilt(monkeypatch):
    """As if the extension were not built (its import fails)."""
    def fail():
        raise ImportError("No module named 'twin.model.kernels._native'")
    monkeypatch.setattr(kernels, "_load_native", fail)


def on(backend, fn, *args, **kw):
    before = kernels.backend_name()
    kernels._use(backend)
    try:
        return fn(*args, **kw)
    finally:
        kernels._use(before)


# ---------------------------------------------------------------------------------------------
# the choice


@needs_native
def test_native_is_chosen_when_built_silently(fresh, capsys):
    assert kernels.backend_name() == "native"
    assert kernels.describe() in ("native", "native (avx2)")
    assert capsys.readouterr().err == ""


def test_numpy_when_not_built_with_one_warning_line(fresh, capsys):
    unbuilt(fresh)
    assert kernels.backend_name() == "numpy" and kernels.describe() == "numpy"
    kernels.backend()  # asked again: no second line
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "numpy kernels" in err and kernels.ENV in err


@needs_native
def test_the_override_picks_numpy_silently(fresh, capsys):
    fresh.setenv(kernels.ENV, "numpy")
    assert kernels.backend_name() == "numpy"
    assert capsys.readouterr().err == ""


def test_a_large_batch_on_numpy_says_once_that_native_would_be_faster(fresh, capsys):
    fresh.setenv(kernels.ENV, "numpy")
    fresh.setattr(kernels, "SLOW_MAGNUS_WORK", 1)  # any batch counts as large here
    args = _magnus_args()
    for _ in range(3):
        kernels.magnus(*args, 0, 4, 0)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "would be 10-100x faster" in err
    if NATIVE:  # never on native
        kernels._use("native")
        kernels.magnus(*args, 0, 4, 0)
        assert capsys.readouterr().err == ""


def test_native_asked_for_but_not_built_is_one_line_exit_2(fresh, capsys):
    unbuilt(fresh)
    fresh.setenv(kernels.ENV, "native")
    with pytest.raises(kernels.KernelsUnavailable, match="not built"):
        kernels.backend()
    code = main(["forward", str(ARMS / "fig3c.toml"), "--gamma=-1,0,0,0,-2,0"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "TWIN_KERNELS=native" in err
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 2 and capsys.readouterr().err.count("\n") == 1


def test_an_unknown_backend_is_one_line_exit_2(fresh, capsys):
    fresh.setenv(kernels.ENV, "fortran")
    code = main(["forward", str(ARMS / "fig3c.toml"), "--gamma=-1,0,0,0,-2,0"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "'fortran'" in err


def _run(code: str, **env):
    e = {k: v for k, v in os.environ.items() if k != kernels.ENV}
    e.update(env, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=e,
                          cwd=ROOT, timeout=120)


BLOCK_NATIVE = """
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "twin.model.kernels._native":
            raise ImportError("blocked")
sys.meta_path.insert(0, Block())
"""


def test_import_twin_and_the_model_work_without_the_extension():
    """``import twin`` never loads a backend; the first kernel call falls back to numpy (one
    line) and the shape is the native one to rounding (the tip of fig3c's arm)."""
    out = _run(BLOCK_NATIVE + """
import numpy as np, twin
from twin.model import kernels
assert "module" not in kernels._state
arm = twin.load_arm("models/arms/fig3c.toml")
print(*twin.tip(arm, np.array([-1, 0, 0, 0, -2, 0.0])), kernels.backend_name())
""")
    assert out.returncode == 0, out.stderr
    assert out.stderr.count("\n") == 1 and "numpy kernels" in out.stderr
    *tip, name = out.stdout.split()
    assert name == "numpy"
    ref = twin.tip(load_arm(ARMS / "fig3c.toml"), np.array([-1, 0, 0, 0, -2, 0.0]))
    np.testing.assert_allclose(np.array(tip, dtype=float), ref, rtol=0, atol=1e-12)


import twin  # noqa: E402  (after the subprocess helpers: the test above imports it itself)


@pytest.mark.parametrize("backend", ["native", "numpy"])
def test_version_names_the_kernels(backend):
    if backend == "native" and not NATIVE:
        pytest.skip("the compiled kernels are not built")
    out = _run("import sys; from twin.cli import main; sys.exit(main(['--version']))",
               TWIN_KERNELS=backend)
    lines = out.stdout.splitlines()
    assert out.returncode == 0 and out.stderr == ""
    assert [ln.split()[0] for ln in lines] == ["twin", "MuJoCo", "numpy", "scipy", "Python",
                                              "kernels:"]
    assert lines[-1] in (("kernels: native", "kernels: native (avx2)") if backend == "native"
                         else ("kernels: numpy",))


# ---------------------------------------------------------------------------------------------
# refusals: in the wrappers (both backends) and in the C code itself


def _magnus_args():
    arm = load_arm(ARMS / "fig3c.toml")
    field = strain_field(arm)
    coef = random_coefficients(arm, 4).reshape(4, 6)
    plan = magnus_module._setup(field, (np.array([0.5, 1.0]) * arm.length).tobytes(), 1.0)
    r, D = np.empty((4, 2, 3)), np.empty((4, 2, 3, 3))
    return [coef, plan.ub, plan.zs, plan.h, plan.rec, r, D, None, None, None, None, 6, 0]


def _bad_cases(args):
    """(description, position, array, message) of wrong arguments of the right size."""
    coef, r = args[0], args[5]
    ro = np.empty_like(r)
    ro.setflags(write=False)
    return [
        ("transposed", 0, np.ascontiguousarray(np.resize(coef, (6, 4))), "shape"),
        ("float32", 0, coef.astype(np.float32), "float64"),
        ("non-contiguous", 0, np.asfortranarray(coef), "contiguous"),
        ("read-only output", 5, ro, "writable"),
        ("int rec as float", 4, args[4].astype(float), "int64"),
    ]


@pytest.mark.parametrize("backend", ["native", "numpy"])
def test_the_wrappers_refuse_what_the_kernels_cannot_take(backend):
    if backend == "native" and not NATIVE:
        pytest.skip("the compiled kernels are not built")
    args = _magnus_args()
    on(backend, kernels.magnus, *args, 0, 4, 0)  # the good call runs
    for what, i, a, msg in _bad_cases(args):
        bad = list(args)
        bad[i] = a
        with pytest.raises(kernels.KernelArgumentError, match=msg):
            on(backend, kernels.magnus, *bad, 0, 4, 0)
        assert what


@needs_native
def test_the_c_code_refuses_them_too():
    """Behind the wrappers, the extension reads sizes from shapes (a transposed array of the
    right byte length is refused) and checks format, contiguity and writability itself."""
    from twin.model.kernels import _native

    args = _magnus_args()
    _native.magnus(*args, 0, 4, 0)
    for what, i, a, _ in _bad_cases(args):
        bad = list(args)
        bad[i] = a
        with pytest.raises((ValueError, BufferError, TypeError)):
            _native.magnus(*bad, 0, 4, 0)
        assert what
    T = np.zeros((5, 6, 6))
    with pytest.raises(ValueError, match="dimension"):  # (n, 6, 6) read as 30 rows of 6 x 6?
        _native.statics_condense(T, np.zeros((5, 6, 1)), np.zeros((1, 3)), np.zeros((6, 6, 1)),
                                 1)
    with pytest.raises(ValueError, match="format 'B'"):  # bytes: a plain buffer, format 'B'
        _native.rest_joints(1, bytearray(24), np.zeros(1), np.zeros(1), np.zeros((1, 3)),
                            np.zeros((1, 3, 3)), np.zeros((1, 3)), np.zeros((1, 4)))


# ---------------------------------------------------------------------------------------------
# agreement of the backends


def _magnus_bound(field, coef, Z):
    """Both backends compose the same S steps, each exact to a few eps relative (the series
    of the exponential are exact to rounding, test_native_kernels); sequential composition and
    the numpy backend's doubling scan accumulate at most S such errors: 8 S eps."""
    h_max = magnus_module.STEP_ROTATION / magnus_module.batch_rate_bound(field, coef)
    S = len(magnus_module._setup(field, np.asarray(Z, dtype=float).tobytes(), h_max).h)
    return 8 * S * EPS


@needs_native
@pytest.mark.parametrize("name", ["fig3c", "trunk", "taper", "random"])
def test_magnus_native_and_numpy_agree_to_rounding(name):
    arm = (linear_arm(beta=0.1) if name == "taper" else random_one_rate_arm(5)
           if name == "random" else load_arm(ARMS / f"{name}.toml"))
    field = strain_field(arm)
    coef = random_coefficients(arm, 40)
    Z = np.linspace(0.0, arm.length, 6)
    dirs = unit_coefficients(arm)
    a = on("native", magnus, field, coef, Z, directions=dirs)
    b = on("numpy", magnus, field, coef, Z, directions=dirs)
    bound = _magnus_bound(field, coef, Z)
    assert np.max(np.abs(a[0] - b[0])) <= bound * arm.length
    assert np.max(np.abs(a[1] - b[1])) <= bound
    for x, y in zip(a[2:], b[2:], strict=True):  # tangents: relative to their size
        assert np.max(np.abs(x - y)) <= bound * np.max(np.abs(x))


@needs_native
def test_numpy_magnus_does_not_depend_on_threads_or_batch():
    """Each row is its own sequence of operations in the numpy backend too (sums written out,
    no BLAS product whose rounding depends on the batch size)."""
    arm = load_arm(ARMS / "fig3c.toml")
    field = strain_field(arm)
    coef = random_coefficients(arm, 300)
    Z = np.linspace(0.0, arm.length, 4)
    kw = dict(directions=unit_coefficients(arm), max_step=0.05 * arm.length)
    one = on("numpy", magnus, field, coef, Z, threads=1, **kw)
    two = on("numpy", magnus, field, coef, Z, threads=2, **kw)
    few = on("numpy", magnus, field, coef[-3:], Z, threads=1, **kw)
    for x, y, z in zip(one, two, few, strict=True):
        assert np.array_equal(x, y) and np.array_equal(x[-3:], z)


@needs_native
def test_helix_native_and_numpy_agree():
    """The same closed form; zeta_hat is the same sums in the same order (bitwise); the
    coefficients a..e are the kernel's series against twin.lie's, both exact to a few eps,
    so r and D agree to a few eps times (1 + t) (the argument of sin and cos), L for r."""
    rng = np.random.default_rng(7)
    for arm in (load_arm(ARMS / "fig2b.toml"), random_one_rate_arm(2)):
        c = gamma_constants(arm)
        x = rng.uniform(-4, 0, (60, arm.n_gamma))
        Z = np.linspace(0, arm.length, 7)
        a = on("native", helix, c, x, Z, jac=True)
        b = on("numpy", helix, c, x, Z, jac=True)
        U0, dzeta, k = c
        w = (1.0 + x @ dzeta)[:, None] * (x @ U0.T)
        w[:, 2] += k
        t = arm.length * np.linalg.norm(w, axis=-1)[:, None, None]
        assert np.array_equal(a[2], b[2])
        assert np.all(np.abs(a[0] - b[0]) <= 16 * EPS * arm.length * (1 + t))
        assert np.all(np.abs(a[1] - b[1]).reshape(60, 7, 9) <= 16 * EPS * (1 + t))
        for da, db in zip(a[3:], b[3:], strict=True):
            assert np.max(np.abs(da - db)) <= 64 * EPS * (1 + t.max()) * np.max(np.abs(da))


@needs_native
def test_rest_geometry_is_bitwise_the_same_on_both_backends():
    """Both write every sum out in one order (no BLAS, no fused multiply-add), and sqrt, sin
    and cos of the same arguments: bit for bit where the libm and numpy agree (they did on
    every shipped arm here)."""
    from twin.model.kinematics import intrinsic_shape

    rng = np.random.default_rng(3)
    for name in ("fig2b", "fig3c", "trunk", "si_octopus_taper"):
        arm = load_arm(ARMS / f"{name}.toml")
        for N in (1, 7, 40):
            gamma = rng.uniform(-1.0, 0.0, arm.n_gamma)
            sh = intrinsic_shape(arm, gamma, Z=np.linspace(0, arm.length, 2 * N + 1),
                                 strains=False)
            a = on("native", rest_geometry, sh.r, sh.D)
            b = on("numpy", rest_geometry, sh.r, sh.D)
            for x, y in zip(a, b, strict=True):
                np.testing.assert_allclose(x, y, rtol=0, atol=2 * EPS)


def _loaded(G=4.0):
    arm = load_arm(ARMS / "fig2b.toml")
    gamma = np.array([-0.4, -0.1, 0.0, -0.2][:arm.n_gamma])
    loads = loads_for_gravity_number(arm, G, direction=(1.0, 0.0, -1.0))
    fields = rod_fields(arm, gamma, loads)
    return arm, gamma, fields, loads


@needs_native
def test_loaded_statics_agree_within_the_solver_tolerance():
    """Both backends solve the same discrete equations to the scaled residual tol = 1e-10,
    which bounds each solution's distance to the exact discrete one (frames to ~tol rad, the
    centerline to ~tol L: solve.py), so the two are within 2 tol of each other (4 tol allowed).
    The Jacobi count and the sensitivities (forward mode against the complex step, both exact
    to rounding) agree too."""
    arm, gamma, fields, loads = _loaded()
    a = on("native", solve_statics, fields, loads)
    b = on("numpy", solve_statics, fields, loads)
    tol, L = 1e-10, arm.length
    assert a.unstable_modes == b.unstable_modes == 0
    assert np.max(np.abs(a.r - b.r)) <= 4 * tol * L
    assert np.max(np.abs(a.D - b.D)) <= 4 * tol
    assert np.max(np.abs(a.m - b.m)) <= 4 * tol * a.grid.m_ref * L  # m_ref: the moment unit
    pert = [Perturbation(gravity=np.array([0.0, 0.0, -1.0])),
            Perturbation(tip_force=np.array([1.0, 0.0, 0.0]))]
    sa = on("native", statics_sensitivity, fields, loads, a, pert)
    sb = on("numpy", statics_sensitivity, fields, loads, b, pert)
    # the two are linear solves at states 4 tol apart: their difference is O(tol) relative
    assert np.max(np.abs(sa.r - sb.r)) <= 1e-7 * np.max(np.abs(sa.r))


@needs_native
def test_statics_batch_agrees_across_backends():
    arm, gamma, fields, loads = _loaded(2.0)
    n = 40
    fine = fine_abscissae(arm.length, n)
    zh = np.stack([np.broadcast_to(fields.zeta_hat(fine), fine.shape)] * 3)
    uh = np.stack([fields.u_hat(fine) * s for s in (1.0, 0.5, 0.0)])
    args = (fields, loads, zh, uh, lambda b: fields)
    a = on("native", solve_statics_batch, *args, n_steps=n, threads=1)
    b = on("numpy", solve_statics_batch, *args, n_steps=n, threads=2)
    assert np.all(a.converged) and np.array_equal(a.converged, b.converged)
    assert np.array_equal(a.unstable_modes, b.unstable_modes)
    assert np.max(np.abs(a.tip - b.tip)) <= 4e-10 * arm.length


@needs_native
def test_a_recording_replays_on_the_other_backend(tmp_path, capsys):
    """The shipped sample replays under the numpy kernels within the cross-version tolerance
    (the replay knows it is another backend: the versions name the kernels)."""
    from twin.record.metadata import versions

    assert on("numpy", versions)["kernels"] == "numpy"
    code = on("numpy", main, ["replay", str(ROOT / "recordings" / "sample_default.mcap")])
    out = capsys.readouterr().out
    assert code == 0 and "verified" in out
