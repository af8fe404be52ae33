"""Batch settles: many twin settles as chunks of :func:`twin.batch.run_chunks`.

A batch is a list of :class:`SettleJob`, each an arm, its twin parameters (loads, segments,
obstacles, ...) and the activations ``(B, n_gamma)`` to settle it at, each from rest (a list of
activations x loads is one job per load case; Monte Carlo samples are one job per perturbed
arm). Every job is cut into chunks of at most ``chunk`` activations; a chunk builds the twin of
its job and settles its activations with today's batch settle of the simulation stage
(:func:`twin.sim.run.settle_batch`, one thread: the executor's workers already share the
cores). A settle is a deterministic MuJoCo run from a state fixed by the job, so the results
are identical whatever runs the chunks (this process, a local pool, a Dask cluster), and come
back in job order, activation by activation.

A run that goes unstable (:class:`twin.errors.TwinUnstable`) is a result, not an error: it is
reported as not settled with cause ``"unstable"`` and NaN poses.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from twin.batch.run import ChunkStore, run_chunks
from twin.sim.errors import TwinUnstable
from twin.sim.params import TwinParams
from twin.sim.run import SettleCause, settle_batch
from twin.sim.twin import Twin
from twin.spec.arm import Arm

#: Settles per chunk (a chunk compiles its twin once: ~10-50 ms at N = 40).
CHUNK = 8
#: The ``cause`` codes of :class:`BatchSettleResult` (index = code): the settle's own causes
#: (:class:`~twin.sim.run.SettleCause`, ``""`` = settled) in their order, then ``unstable``.
CAUSES = (*(c.value for c in SettleCause), "unstable")


@dataclass(frozen=True)
class SettleJob:
    """One twin (``arm`` under ``params``) settled at each row of ``gammas (B, n_gamma)``."""

    arm: Arm
    params: TwinParams
    gammas: np.ndarray = field(repr=False)


@dataclass(frozen=True, eq=False)
class BatchSettleResult:
    """The settles of a batch, concatenated in job order (``n`` settles in all).

    Attributes:
        job: ``(n,)`` the job each settle belongs to; gamma: ``(n, n_gamma)`` when all jobs
            have the same number of activations (else a list).
        tip: ``(n, 3)``; tip_frame: ``(n, 3, 3)``; centerline: ``(n, N+1, 3)`` when all jobs
            have the same segments (else a list of arrays); NaN where unstable.
        settled, steps, contacts (count at rest), motion, cause (:data:`CAUSES` codes).
        time_s: wall-clock time of the batch.
    """

    job: np.ndarray
    tip: np.ndarray
    tip_frame: np.ndarray
    centerline: np.ndarray | list
    settled: np.ndarray
    steps: np.ndarray
    contacts: np.ndarray
    motion: np.ndarray
    cause: np.ndarray
    time_s: float

    @property
    def n(self) -> int:
        return int(self.job.size)

    def causes(self) -> list[str]:
        return [CAUSES[int(c)] for c in self.cause]


def settle_chunk(arm: Arm, params: TwinParams, gammas: np.ndarray,
                 settle_kw: dict) -> tuple[np.ndarray, ...]:
    """A chunk: the twin of ``arm`` under ``params`` settled at each row of ``gammas`` by
    :func:`twin.sim.run.settle_batch` (``settle_kw`` its keywords). Returns ``(tip (B, 3),
    tip_frame (B, 3, 3), centerline (B, N+1, 3), settled, steps, contacts, motion, cause)``;
    an unstable run (a settle that raises :class:`TwinUnstable`) is settled again alone so the
    rest of the chunk keeps its results."""
    G = np.asarray(gammas, dtype=float)
    twin = Twin(arm, params)  # compiled at zero activation whatever the chunk holds
    try:
        results = settle_batch(twin, G, nthread=1, **settle_kw)
    except TwinUnstable:
        results = []
        for g in G:
            try:
                results.append(settle_batch(twin, g[None], nthread=1, **settle_kw)[0])
            except TwinUnstable:
                results.append(None)
    n1 = twin.n_segments + 1
    out = (np.full((len(G), 3), np.nan), np.full((len(G), 3, 3), np.nan),
           np.full((len(G), n1, 3), np.nan), np.zeros(len(G), bool), np.zeros(len(G), int),
           np.zeros(len(G), int), np.full(len(G), np.nan),
           np.full(len(G), CAUSES.index("unstable")))
    for i, r in enumerate(results):
        if r is None:
            continue
        out[0][i], out[1][i], out[2][i] = r.tip, r.tip_frame, r.centerline
        out[3][i], out[4][i], out[5][i] = r.settled, r.steps, r.contacts.count
        out[6][i] = r.motion
        out[7][i] = CAUSES.index(r.cause) if r.cause in CAUSES else len(CAUSES) - 1
    return out


def settle_chunks(jobs: Sequence[SettleJob], chunk: int, settle_kw: dict
                  ) -> tuple[list[tuple], list[int]]:
    """The chunk arguments of :func:`settle_chunk` and the job of each chunk."""
    chunks, owner = [], []
    for j, job in enumerate(jobs):
        G = np.atleast_2d(np.asarray(job.gammas, dtype=float))
        if G.shape[1] != job.arm.n_gamma or not len(G):
            raise ValueError(f"job {j}: gammas must have shape (B >= 1, {job.arm.n_gamma}), "
                             f"got {G.shape}")
        for s in range(0, len(G), chunk):
            chunks.append((job.arm, job.params, G[s:s + chunk], dict(settle_kw)))
            owner.append(j)
    return chunks, owner


def _stack(parts: list[np.ndarray]):
    shapes = {p.shape[1:] for p in parts}
    return np.concatenate(parts) if len(shapes) == 1 else [x for p in parts for x in p]


def batch_settle(jobs: Sequence[SettleJob], *, chunk: int = CHUNK, executor=None,
                 progress=None, store: ChunkStore | None = None,
                 **settle_kw) -> BatchSettleResult:
    """Settle every job's activations (module docstring) on ``executor``; ``settle_kw`` are
    :func:`twin.sim.run.settle` keywords (``tol``, ``max_steps``, ``warm_start``, ...);
    ``progress(done, total)`` counts settles; ``store`` resumes from finished chunks."""
    if not (isinstance(chunk, (int, np.integer)) and chunk >= 1):
        raise ValueError(f"chunk must be an integer >= 1, got {chunk!r}")
    t0 = time.perf_counter()
    chunks, owner = settle_chunks(jobs, int(chunk), settle_kw)
    res = run_chunks(settle_chunk, chunks, executor=executor, progress=progress,
                     sizes=[len(c[2]) for c in chunks], store=store)
    job = np.concatenate([np.full(len(c[2]), j) for c, j in zip(chunks, owner, strict=True)])
    return BatchSettleResult(
        job=job, tip=np.concatenate([r[0] for r in res]),
        tip_frame=np.concatenate([r[1] for r in res]), centerline=_stack([r[2] for r in res]),
        settled=np.concatenate([r[3] for r in res]).astype(bool),
        steps=np.concatenate([r[4] for r in res]).astype(int),
        contacts=np.concatenate([r[5] for r in res]).astype(int),
        motion=np.concatenate([r[6] for r in res]).astype(float),
        cause=np.concatenate([r[7] for r in res]).astype(int), time_s=time.perf_counter() - t0)


__all__ = ["BatchSettleResult", "CAUSES", "CHUNK", "SettleJob", "batch_settle",
           "settle_chunk", "settle_chunks"]
