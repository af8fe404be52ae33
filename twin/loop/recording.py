"""Where and how a run is recorded: the one set of recording options that ``simulate`` and
``validate`` (library and CLI) share."""

from __future__ import annotations

import io
import os
from dataclasses import dataclass
from pathlib import Path

from twin.errors import LoopError
from twin.record.layout import DEFAULT_DIRECTORY, DEFAULT_RECORD_EVERY, RECORD_DIR_ENV
from twin.record.run_log import RunLogger, default_recording_path
from twin.sim import Twin


@dataclass(frozen=True)
class RecordOptions:
    """How to record a run (``None`` instead of options: do not record).

    Attributes:
        path: the MCAP file; ``None``: ``<directory>/<command>_<scenario>_<time>.mcap``.
        directory: where default paths go (default ``$TWIN_RECORD_DIR``, else ``recordings``).
        every: full state and scene every this many steps (the inputs are logged every step).
    """

    path: str | Path | None = None
    directory: str | Path | None = None
    every: int = DEFAULT_RECORD_EVERY

    def __post_init__(self):
        if not (isinstance(self.every, int) and self.every >= 1):
            raise LoopError(f"record every: got {self.every!r}, expected an integer >= 1")

    def resolve(self, command: str, name: str) -> Path:
        """The file this run will be written to."""
        if self.path is not None:
            return Path(self.path)
        directory = self.directory or os.environ.get(RECORD_DIR_ENV) or DEFAULT_DIRECTORY
        return default_recording_path(command, name, directory)


def open_logger(options: RecordOptions | None, command: str, name: str, twin: Twin,
                target_point=None, live=None) -> RunLogger | None:
    """The :class:`~twin.record.run_log.RunLogger` the options ask for (None: no recording).
    ``live``: a :class:`~twin.record.live.LiveServer` the run is also streamed to (without
    recording options the file is an in-memory buffer, dropped at the end)."""
    if options is None and live is None:
        return None
    if options is None:
        return RunLogger(io.BytesIO(), twin, command=command, target_point=target_point,
                         live=live)
    return RunLogger(options.resolve(command, name), twin, record_every=options.every,
                     command=command, target_point=target_point, live=live)


__all__ = ["RECORD_DIR_ENV", "RecordOptions", "open_logger"]
