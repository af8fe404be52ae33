"""Errors and warnings of the recording layer.

Every error raised while reading or writing a recording derives from
:class:`twin.errors.RecordingError`, so callers need one ``except`` clause; reader errors name the
file and what is wrong with it.
"""

from __future__ import annotations

from twin.errors import RecordingError


class RecorderClosed(RecordingError):
    """A write was attempted on a `Recorder` that has already finished."""


class RecordingInUse(RecordingError):
    """The file is being written by another run (its exclusive lock is held)."""


class UnknownSchema(RecordingError):
    """No schema of that name ships with twin, or a topic has no schema assigned."""


class ChannelConflict(RecordingError):
    """A topic was registered again with a different schema."""


class NotAnMcapFile(RecordingError):
    """The file does not start with the MCAP magic bytes (or is empty)."""


class TruncatedRecording(RecordingError):
    """The file ends before the MCAP footer: the writer was killed or the copy is partial."""


class CorruptRecording(RecordingError):
    """The file is an MCAP file but its contents are inconsistent or cannot be decoded."""


class EmptyRecording(RecordingError):
    """Nothing usable is left: no messages (or, for a truncated file, not even the run's
    metadata) survived. Inspecting, replaying or exporting it would report success on nothing,
    so the commands refuse it (one error line, exit 2)."""


class RecordingWarning(UserWarning):
    """A recording could only be read in part (e.g. it is truncated)."""


__all__ = ["ChannelConflict", "CorruptRecording", "EmptyRecording", "NotAnMcapFile",
           "RecorderClosed", "RecordingInUse",
           "RecordingError", "RecordingWarning", "TruncatedRecording", "UnknownSchema"]
