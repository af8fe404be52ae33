"""Reachability clouds: tip positions of many activations, and workspace metrics.

Samples ``gamma`` in the box ``gamma_min <= gamma <= gamma_max`` (the paper's box is
``-8 <= gamma <= 0``), drops the non-physical ones (``zeta_hat <= 0`` anywhere along the arm,
docs/physics.md Sec. 3), evaluates the intrinsic shape (Sec. 4; closed form for one-ring arms,
sixth-order Magnus for arms with several helix rates) or, with ``loads``, the loaded
equilibrium of the morphoelastic rod (Sec. 8, :func:`twin.model.rod.rod_fields` and
:func:`twin.model.statics.solve_statics`) at ``Z = L``.

Determinism: all samples are drawn up front from ``seed`` and cut into fixed-size chunks; each
chunk is evaluated by a pure function of its samples, so the cloud is bit-identical whether the
chunks run in this process or on any :class:`concurrent.futures.Executor` with any number of
workers (a ``ProcessPoolExecutor``, a Dask ``distributed.Client.get_executor()``, Ray's
``RayExecutor``; see docs/reach.md).
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.stats import qmc  # at import, not in a cloud's time_s (~0.85 s: issue 27)

from twin.batch import ChunkStore, process_pool, run_chunks, tune_worker
from twin.model.activation import fourier_coefficients
from twin.model.kinematics import intrinsic_shape
from twin.model.rod import rod_fields
from twin.model.statics import solve_statics_batch
from twin.model.statics.grid import build_grid, fine_abscissae
from twin.model.strains import bound_grid, strain_field, u_hat, zeta_hat
from twin.spec.arm import Arm
from twin.spec.loads import Loads
from twin.spec.scenario import Constraints

__all__ = [
    "Cloud",
    "reach_cloud",
    "sample_activations",
    "sobol_unit",
    "nonphysical_mask",
    "workspace_metrics",
    "save_cloud",
    "load_cloud",
    "process_pool",
    "tune_worker",
    "PAPER_GAMMA_MIN",
    "PAPER_GAMMA_MAX",
]

#: The paper's activation box (RA-L 2023, Figs. 2-3): -8 <= gamma <= 0.
PAPER_GAMMA_MIN = Constraints.DEFAULT_GAMMA_MIN
PAPER_GAMMA_MAX = Constraints.DEFAULT_GAMMA_MAX
DEFAULT_CHUNK = 1 << 16  # samples per chunk (intrinsic shape)
DEFAULT_CHUNK_LOADED = 256  # samples per chunk (one statics solve per sample)

Progress = Callable[[int, int], None]  # (samples done, samples total)


#: RKMK4 intervals of the statics solver for loaded clouds (tip error ~1e-8 L on Fig. 2).
LOADED_STATICS_STEPS = 100


@dataclass(frozen=True)
class Cloud:
    """Tips of the physical samples of an activation box.

    ``gamma``, ``tip``, ``tip_direction`` (``d3(L)``) and ``zeta_hat`` hold only the samples
    that were evaluated (``zeta_hat > 0`` and, for loaded clouds, statics converged), in sample
    order. ``rejected`` counts samples with ``zeta_hat <= 0``; ``failed`` loaded solves that did
    not converge and tips that are not finite; ``requested = count + rejected + failed``.
    """

    arm: str
    gamma: np.ndarray  # (n, n_gamma)
    tip: np.ndarray  # (n, 3)
    tip_direction: np.ndarray  # (n, 3)
    zeta_hat: np.ndarray  # (n,); tapered arms: the minimum over Z (cloud_zeta_hat)
    rejected: int
    requested: int
    time_s: float
    length: float
    method: str = "sobol"
    seed: int = 0
    gamma_min: float = PAPER_GAMMA_MIN
    gamma_max: float = PAPER_GAMMA_MAX
    failed: int = 0
    loaded: bool = False

    @property
    def count(self) -> int:
        return int(self.tip.shape[0])


# ---------------------------------------------------------------------------------------------
# sampling


def sobol_unit(d: int, n: int, seed: int) -> np.ndarray:
    """``n`` scrambled Sobol points ``(n, d)`` in the unit cube (scipy.stats.qmc, scrambling
    seeded by ``seed``): activation boxes here, design spaces in :mod:`twin.analysis.sweep`."""
    try:
        engine = qmc.Sobol(d, scramble=True, rng=np.random.default_rng(seed))
    except TypeError:  # scipy < 1.15
        engine = qmc.Sobol(d, scramble=True, seed=np.random.default_rng(seed))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "balance properties ... 2^m"
        return engine.random(n)


def sample_activations(
    arm: Arm, n: int, *, gamma_min: float = PAPER_GAMMA_MIN, gamma_max: float = PAPER_GAMMA_MAX,
    method: str = "sobol", seed: int = 0,
) -> np.ndarray:
    """``n`` activations ``(n, n_gamma)`` in the box ``[gamma_min, gamma_max]^n_gamma``.

    ``sobol``: scrambled Sobol sequence (scipy.stats.qmc, scrambling seeded by ``seed``), low
    discrepancy (best balanced for ``n`` a power of two); ``uniform``: i.i.d. uniform from
    ``numpy.random.default_rng(seed)``.
    """
    n = int(n)
    if n < 1:
        raise ValueError(f"number of samples must be >= 1, got {n}")
    if not (math.isfinite(gamma_min) and math.isfinite(gamma_max) and gamma_min < gamma_max):
        raise ValueError(f"need finite gamma_min < gamma_max, got {gamma_min}, {gamma_max}")
    d = arm.n_gamma
    if method == "sobol":
        u = sobol_unit(d, n, seed)
    elif method == "uniform":
        u = np.random.default_rng(seed).random((n, d))
    else:
        raise ValueError(f"method must be 'sobol' or 'uniform', got {method!r}")
    return gamma_min + (gamma_max - gamma_min) * u


def cloud_zeta_hat(arm: Arm, gamma: np.ndarray) -> np.ndarray:
    """``zeta_hat (n,)`` of activations ``gamma (n, n_gamma)``: its minimum along the arm (on
    :func:`twin.model.strains.bound_grid`; the value itself on a uniform arm), the value that
    decides physicality (docs/taper.md)."""
    field = strain_field(arm)
    coef = fourier_coefficients(arm, np.asarray(gamma, dtype=float))
    return np.min(zeta_hat(field, coef, bound_grid(field)), axis=-1)


def nonphysical_mask(arm: Arm, gamma: np.ndarray) -> np.ndarray:
    """``True`` where ``zeta_hat <= 0`` (docs/physics.md Sec. 3; anywhere along a tapered arm)."""
    return ~(cloud_zeta_hat(arm, gamma) > 0)


# ---------------------------------------------------------------------------------------------
# evaluation (module-level functions: picklable for process pools)


def _eval_chunk(arm: Arm, gamma: np.ndarray, loads: Loads | None):
    """Evaluate one chunk. Returns ``(keep mask, tip, tip_direction, zeta_hat, n_rejected)``."""
    z = cloud_zeta_hat(arm, gamma)
    ok = z > 0
    g = gamma[ok]
    if loads is None:
        tip = np.empty((g.shape[0], 3))
        dirs = np.empty((g.shape[0], 3))
        if g.shape[0]:
            # zeta_hat(Z) was checked along the arm by cloud_zeta_hat
            shape = intrinsic_shape(arm, g, np.array([arm.length]), check=False)
            tip = shape.r[:, -1, :]
            dirs = shape.D[:, -1, :, 2]
        keep = ok.copy()  # marked below where a tip is not finite; ok counts rejections
    else:
        tip, dirs, conv = _loaded_tips(arm, g, loads)
        keep = ok.copy()
        keep[np.flatnonzero(ok)[~conv]] = False
        tip, dirs = tip[conv], dirs[conv]
    # a tip that overflowed (activations far outside the paper's range) is a failed sample,
    # never a reachable point: NaN would pass every metric's comparisons unnoticed
    finite = np.isfinite(tip).all(axis=1) & np.isfinite(dirs).all(axis=1)
    if not finite.all():
        keep[np.flatnonzero(keep)[~finite]] = False
        tip, dirs = tip[finite], dirs[finite]
    return keep, tip, dirs, z[keep], int((~ok).sum())


def _loaded_tips(arm: Arm, gamma: np.ndarray, loads: Loads):
    # One batch of compiled solves (solve_statics of each sample, on the kernel's threads):
    # the strains of the whole chunk at once, failures reported per sample.
    if gamma.shape[0] == 0:
        return np.empty((0, 3)), np.empty((0, 3)), np.zeros(0, dtype=bool)
    field = strain_field(arm)
    Zf = fine_abscissae(arm.length, LOADED_STATICS_STEPS)
    coef = fourier_coefficients(arm, gamma)
    res = solve_statics_batch(
        rod_fields(arm, gamma[0], loads, check=False), loads, zeta_hat(field, coef, Zf),
        u_hat(field, coef, Zf), lambda i: rod_fields(arm, gamma[i], loads, check=False),
        inextensible=arm.inextensible, n_steps=LOADED_STATICS_STEPS,
        grid=_loaded_grid(arm, loads))
    return res.tip, res.tip_direction, res.converged


@lru_cache(maxsize=8)
def _loaded_grid(arm: Arm, loads: Loads):
    # the statics grid of a chunk's rods, once per arm and loads (every chunk of a cloud): its
    # stiffness and weight do not depend on the activation, its strains are each rod's
    return build_grid(rod_fields(arm, np.zeros(arm.n_gamma), loads, check=False), loads,
                      LOADED_STATICS_STEPS, arm.inextensible)


def reach_cloud(
    arm: Arm, n: int, *, gamma_min: float = PAPER_GAMMA_MIN,
    gamma_max: float = PAPER_GAMMA_MAX, method: str = "sobol", seed: int = 0,
    chunk: int | None = None, executor: Executor | None = None,
    progress: Progress | None = None, loads: Loads | None = None,
    gamma: np.ndarray | None = None, store: ChunkStore | None = None,
) -> Cloud:
    """Reachability cloud of ``n`` sampled activations (see the module docstring).

    Args:
        chunk: samples per task (default 65536 unloaded, 256 loaded). Part of the result's
            definition for multi-ring arms (the Magnus step is chosen per chunk), so keep it
            fixed when comparing runs; the number of workers never changes the result.
        executor: any ``concurrent.futures.Executor``; ``None`` evaluates in this process.
        progress: called as ``progress(done, total)`` after each chunk, in chunk order.
        loads: evaluate the loaded equilibrium under these loads (one statics solve per
            sample) instead of the intrinsic shape.
        gamma: evaluate these activations ``(n, n_gamma)`` instead of sampling.
        store: a :class:`twin.batch.ChunkStore`: chunks already there are read back, new
            ones written (resume a long cloud).
    """
    t0 = time.perf_counter()
    if gamma is None:
        gamma = sample_activations(arm, n, gamma_min=gamma_min, gamma_max=gamma_max,
                                   method=method, seed=seed)
    else:
        gamma = np.asarray(gamma, dtype=float)
        if gamma.ndim != 2 or gamma.shape[1] != arm.n_gamma:
            raise ValueError(f"gamma must have shape (n, {arm.n_gamma}), got {gamma.shape}")
    total = gamma.shape[0]
    chunk = int(chunk or (DEFAULT_CHUNK if loads is None else DEFAULT_CHUNK_LOADED))
    if chunk < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk}")
    starts = range(0, total, chunk)
    pieces = [gamma[s:s + chunk] for s in starts]
    results = run_chunks(_eval_chunk, [(arm, p, loads) for p in pieces], executor=executor,
                         progress=progress, sizes=[p.shape[0] for p in pieces], store=store)
    keep = np.concatenate([r[0] for r in results])
    rejected = sum(r[4] for r in results)
    tip = np.concatenate([r[1] for r in results]).reshape(-1, 3)
    dirs = np.concatenate([r[2] for r in results]).reshape(-1, 3)
    zh = np.concatenate([r[3] for r in results])
    failed = total - rejected - int(keep.sum())
    return Cloud(
        arm=arm.name, gamma=gamma[keep], tip=tip, tip_direction=dirs, zeta_hat=zh,
        rejected=int(rejected), requested=int(total), time_s=time.perf_counter() - t0,
        length=float(arm.length), method=method, seed=int(seed), gamma_min=float(gamma_min),
        gamma_max=float(gamma_max), failed=int(failed), loaded=loads is not None,
    )


# ---------------------------------------------------------------------------------------------
# metrics


def voxel_volume(points: np.ndarray, voxel: float) -> tuple[float, int]:
    """Volume ``(count * voxel^3, count)`` of the cubic voxels (edge ``voxel``, aligned with the
    origin) that contain at least one point."""
    points = np.asarray(points, dtype=float)
    if points.shape[0] == 0:
        return 0.0, 0
    idx = np.floor(points / voxel).astype(np.int64)
    idx -= idx.min(axis=0)
    span = idx.max(axis=0) + 1
    key = (idx[:, 0] * span[1] + idx[:, 1]) * span[2] + idx[:, 2]
    count = int(np.unique(key).size)
    return count * voxel**3, count


def workspace_metrics(cloud: Cloud, arm: Arm | None = None, *, voxel: float | None = None
                      ) -> dict:
    """Workspace metrics of a cloud (lengths in the arm's units; see docs/reach.md).

    ``voxel`` is the voxel edge (default ``L/50``). ``volume`` = occupied voxels x voxel^3 (an
    estimate that converges from below as samples grow and from above as the voxel shrinks);
    ``reach_+x`` = max x, ``reach_-x`` = max(-x) (the distance reached along -x; negative if the
    cloud never crosses x = 0), likewise y, z; ``max_distance`` = max |tip|;
    ``ball_fraction`` = volume / (4/3 pi L^3); ``volume_half_samples`` is the volume from the
    first half of the tips: far below ``volume`` means the estimate is sample-limited at this
    voxel size (use more samples or a coarser voxel).
    """
    L = float(arm.length if arm is not None else cloud.length)
    h = float(voxel) if voxel is not None else L / 50
    if not h > 0:
        raise ValueError(f"voxel must be > 0, got {voxel}")
    vol, nvox = voxel_volume(cloud.tip, h)
    vol_half, _ = voxel_volume(cloud.tip[: cloud.count // 2], h)
    out: dict = {"arm": cloud.arm, "length": L, "count": cloud.count,
                 "requested": cloud.requested, "rejected": cloud.rejected,
                 "failed": cloud.failed, "voxel": h, "voxels": nvox, "volume": vol,
                 "volume_half_samples": vol_half,
                 "ball_fraction": vol / (4.0 / 3.0 * math.pi * L**3)}
    tip = cloud.tip
    for j, ax in enumerate("xyz"):
        out[f"reach_+{ax}"] = float(tip[:, j].max()) if cloud.count else None
        out[f"reach_-{ax}"] = float((-tip[:, j]).max()) if cloud.count else None
    dist = np.linalg.norm(tip, axis=1)
    out["max_distance"] = float(dist.max()) if cloud.count else None
    out["min_distance"] = float(dist.min()) if cloud.count else None
    return out


# ---------------------------------------------------------------------------------------------
# files and figures


def save_cloud(cloud: Cloud, path: str | Path, *, csv: str | Path | None = None) -> Path:
    """Write ``.npz`` with arrays ``gamma``, ``tip``, ``tip_direction``, ``zeta_hat`` and the
    scalars; optionally a CSV (header ``gamma_0..,tip_x,tip_y,tip_z,dir_x,dir_y,dir_z,
    zeta_hat``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, gamma=cloud.gamma, tip=cloud.tip, tip_direction=cloud.tip_direction,
             zeta_hat=cloud.zeta_hat, arm=np.array(cloud.arm), rejected=cloud.rejected,
             requested=cloud.requested, failed=cloud.failed, time_s=cloud.time_s,
             length=cloud.length, method=np.array(cloud.method), seed=cloud.seed,
             gamma_min=cloud.gamma_min, gamma_max=cloud.gamma_max, loaded=cloud.loaded)
    if csv is not None:
        k = cloud.gamma.shape[1]
        header = ",".join([f"gamma_{i}" for i in range(k)]
                          + ["tip_x", "tip_y", "tip_z", "dir_x", "dir_y", "dir_z", "zeta_hat"])
        data = np.column_stack([cloud.gamma, cloud.tip, cloud.tip_direction, cloud.zeta_hat])
        np.savetxt(csv, data, delimiter=",", header=header, comments="", fmt="%.10g")
    return path


def load_cloud(path: str | Path) -> Cloud:
    with np.load(path) as f:
        return Cloud(
            arm=str(f["arm"]), gamma=f["gamma"], tip=f["tip"], tip_direction=f["tip_direction"],
            zeta_hat=f["zeta_hat"], rejected=int(f["rejected"]), requested=int(f["requested"]),
            time_s=float(f["time_s"]), length=float(f["length"]), method=str(f["method"]),
            seed=int(f["seed"]), gamma_min=float(f["gamma_min"]),
            gamma_max=float(f["gamma_max"]), failed=int(f["failed"]), loaded=bool(f["loaded"]),
        )
