"""``--scheduler`` and ``--chunk-dir``: where batch work runs (:mod:`twin.batch`), shared by
``reach``, ``compare-arms``, ``sweep`` and ``validate --monte-carlo``."""

from __future__ import annotations

import argparse

from twin.commands._args import cap_workers, output_dir


def scheduler(text: str) -> str:
    """argparse type of ``--scheduler``: ``local:N`` or an address (checked, not connected)."""
    from twin.batch import parse_scheduler

    try:
        parsed = parse_scheduler(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    if parsed.startswith("local:"):  # a cluster started here: its workers share these cores
        n = cap_workers(int(parsed.removeprefix("local:")), "--scheduler local:N, N =")
        return f"local:{n}"
    if parsed.endswith(".json"):  # Dask would wait for a scheduler file forever
        from twin.commands._args import input_file

        input_file(parsed)
    return parsed


def add_batch_options(p: argparse.ArgumentParser, chunk_dir_help: str | None = None) -> None:
    p.add_argument("--scheduler", type=scheduler, default=None, metavar="ADDRESS|local:N",
                   help="run the chunks on a Dask cluster: a scheduler address "
                   "(tcp://HOST:PORT or a scheduler.json) or local:N to start a LocalCluster "
                   'of N worker processes (needs pip install -e ".[cluster]")')
    p.add_argument("--chunk-dir", type=output_dir, default=None, metavar="DIR",
                   help=chunk_dir_help or "write each finished chunk to DIR and read back the "
                   "ones already there (resume an interrupted run)")


def batch_executor(args: argparse.Namespace, workers: int):
    """The executor context of the run (:func:`twin.batch.open_executor`); checks up front that
    Dask is installed when ``--scheduler`` is given."""
    from twin.batch import import_distributed, open_executor

    if args.scheduler is not None:
        import_distributed()
    return open_executor(args.scheduler, workers)


def chunk_store(args: argparse.Namespace, default=None):
    """The :class:`twin.batch.ChunkStore` of ``--chunk-dir`` (or ``default``), or None."""
    from twin.batch import ChunkStore

    d = args.chunk_dir or default
    return ChunkStore(d) if d is not None else None


__all__ = ["add_batch_options", "batch_executor", "chunk_store", "scheduler"]
