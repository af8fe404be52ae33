"""Batch work on any executor: deterministic chunks, worker-death retries, resume from a chunk
directory, a local process pool by default and a Dask cluster with ``--scheduler``
(:mod:`twin.batch.run`)."""

from twin.batch.run import (
    CLUSTER_HINT,
    DEFAULT_RETRIES,
    ChunkCrash,
    ChunkError,
    ChunkStore,
    LocalPool,
    fingerprint,
    import_distributed,
    open_executor,
    parse_scheduler,
    process_pool,
    run_chunks,
    tune_worker,
)

__all__ = ["CLUSTER_HINT", "ChunkCrash", "ChunkError", "ChunkStore", "DEFAULT_RETRIES", "LocalPool",
           "fingerprint", "import_distributed", "open_executor", "parse_scheduler", "process_pool",
           "run_chunks", "tune_worker"]
