"""MCAP recordings: Foxglove-readable channels, metadata, attachments; robust reading."""

from twin.record.errors import (
    CorruptRecording,
    EmptyRecording,
    NotAnMcapFile,
    RecordingError,
    RecordingWarning,
    TruncatedRecording,
)
from twin.record.reader import Recording, open_recording
from twin.record.writer import Recorder

__all__ = [
    "CorruptRecording", "EmptyRecording", "NotAnMcapFile", "Recorder", "Recording",
    "RecordingError", "RecordingWarning", "TruncatedRecording", "open_recording",
]
